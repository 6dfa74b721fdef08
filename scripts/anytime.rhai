// anytime.rhai — solve % against time budget (an anytime curve) and the
// search-effort histogram, for both baselines at 3 objects.
// Run: metatamp run scripts/anytime.rhai
let d = load_domain("domains/tabletop.rhai");
let n = if profile() == "quick" { 20 } else { 50 };
let budgets = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0];
let curves = #{};
for s in ["random", "handcrafted"] {
    let r = evaluate(d, #{ strategy: s, objects: 3, problems: n, timeout: 10.0, seed: seed() });
    let pts = [];
    for b in budgets {
        let k = 0;
        for t in r.times { if t >= 0.0 && t <= b { k += 1; } }
        pts.push([b, 100.0 * k / r.problems]);
    }
    curves[s] = pts;
    print(s + ": " + r.solved + "/" + r.problems + " solved within 10 s");
}
plot_budget("anytime", "Tabletop, 3 objects: solve % against time budget", "time budget (s)", curves);
write_json("anytime.json", curves);
let v = plan_view(d, #{ task: "eval_mix_all", objects: 5, seed: 2, timeout: 30.0, attempts: true }, "plan-5-objects.html");
print("plan viewer page: " + v.bytes + " bytes, solved " + v.solved);

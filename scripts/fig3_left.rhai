// Figure 3 left of the paper, from checkpoints you already have: final-task
// solve % against the batches of final-task training data used at
// deployment, from meta-trained specializers and from the untrained set
// (the same networks at MetaLearn iteration 0).
//
//   metatamp run scripts/fig3_left.rhai --out OUT \
//       --arg trained=ad3_s0.json,ad3_s1.json --arg untrained=init3_s0.json
//
// Optional: --arg objects=3 --arg batches=0,1,2,5,10 --arg problems=50
// --arg seed=7 --arg effort_per_object=15 --arg timeout=10 --arg label=...
// --arg baselines=false (no hand-crafted and random lines)
//
// Each point is Table 1's protocol for one learned row (tools/eval_learned.sh):
// for each evaluation task, `adapt` on k batches (seed `seed`), then the
// search on that task's `problems` problems (problem seed `seed`, effort
// <= effort_per_object x objects, `timeout` s), so the point at 10 batches
// is the table's row. Writes fig3_left.{svg,png,csv,md}.

let d = load_domain(arg("domain", "domains/tabletop.rhai"));
let n = arg("objects", 3);
let problems = arg("problems", 50);
let seed = arg("seed", 7);
let effort = arg("effort_per_object", 15) * n;
let timeout = arg("timeout", 10.0);
let batches = [];
for b in arg("batches", "0,1,2,5,10").split(",") {
    b.trim();
    batches.push(parse_int(b));
}
// `trained` and `untrained` may each name several checkpoints (seeds),
// comma-separated: each meta-trained one is a curve, and with more than one
// their pooled solve % (all seeds' problems together) is another; the
// untrained seeds are drawn pooled only (every seed is in the CSV).
fn paths(list) {
    let out = [];
    for p in list.split(",") { p.trim(); if p != "" { out.push(p); } }
    out
}
let label = arg("label", "meta-trained AD");
let groups = [[label, paths(arg("trained"))], ["untrained set", paths(arg("untrained"))]];

fn pct(solved, total) { 100.0 * solved.to_float() / total.to_float() }
// [x, solve %, lo, hi]: the point with its 95 % Wilson interval.
fn point(x, solved, total) {
    let w = wilson(solved, total);
    [x, pct(solved, total), w[0], w[1]]
}
let curves = #{};
// [series, batches, solved, problems] per point, written out at the end.
let counts = [];
for g in groups {
    let pooled = [];
    for k in batches { pooled.push([0, 0]); }
    for i in 0..g[1].len() {
        let parts = g[1][i].split("/");
        let stem = parts[parts.len() - 1];
        stem.replace(".json", "");
        let name = if g[1].len() == 1 { g[0] } else { g[0] + " (" + stem + ")" };
        let set = load_specializers(d, g[1][i]);
        let pts = [];
        for j in 0..batches.len() {
            let k = batches[j];
            let solved = 0;
            let total = 0;
            for t in tasks(d, "eval") {
                let rs = adapt_and_evaluate(d, set, #{ learner: "ad", batches: k, objects: n, tasks: [t], problems: problems,
                                                       seed: seed, timeout: timeout, max_effort: effort, label: g[0] + " " + k + " b " + t });
                solved += rs.solved;
                total += rs.problems;
            }
            pooled[j][0] += solved;
            pooled[j][1] += total;
            pts.push(point(k, solved, total));
            counts.push([name, k, solved, total]);
            print(`  ${name}, ${k} batches: ${solved} / ${total} solved`);
        }
        // Each seed's own curve for the meta-trained group; the untrained
        // seeds only pooled (their curves lie on each other at 0).
        if g[1].len() == 1 || g[0] != "untrained set" { curves[name] = #{ points: pts, style: "bars", width: 1 }; }
    }
    if g[1].len() > 1 {
        let name = g[0] + " (" + g[1].len() + " seeds pooled)";
        let pts = [];
        for j in 0..batches.len() {
            pts.push(point(batches[j], pooled[j][0], pooled[j][1]));
            counts.push([name, batches[j], pooled[j][0], pooled[j][1]]);
        }
        curves[name] = #{ points: pts, style: "band", width: 3 };
    }
}
// The baselines on the same problems, drawn flat (they take no training data).
if arg("baselines", true) {
    for st in [["hand-crafted", "handcrafted"], ["random", "random"]] {
        let solved = 0;
        let total = 0;
        for t in tasks(d, "eval") {
            let r = evaluate(d, #{ strategy: st[1], objects: n, tasks: [t], problems: problems, seed: seed, timeout: timeout, max_effort: effort });
            solved += r.solved;
            total += r.problems;
        }
        let pts = [];
        for k in batches { pts.push(point(k, solved, total)); }
        curves[st[0]] = #{ points: pts, dashed: true };
        counts.push([st[0], (), solved, total]);
        print(`  ${st[0]}: ${solved} / ${total} solved`);
    }
}
plot_percent("fig3_left", "Final-task learning curves, " + n + " objects (" + problems + " problems per task, seed " + seed + ")\n" +
             "95 % Wilson intervals (bars: single checkpoints; bands: pooled); baselines dashed, on the same problems",
             "batches of final-task training data", "final-task solve %", curves);
let csv = "series,batches,solved,problems,solve_pct,se_pct\n";
let rows = [];
for c in counts {
    let p = c[2].to_float() / c[3].to_float();
    let se = 100.0 * sqrt(p * (1.0 - p) / c[3].to_float());
    // A baseline takes no training data: `all` batches in the CSV, `(none)` in the table.
    csv += c[0] + "," + (if c[1] == () { "all" } else { c[1] }) + "," + c[2] + "," + c[3] + "," + fmt(100.0 * p, 1) + "," + fmt(se, 1) + "\n";
    rows.push([c[0], if c[1] == () { "(none)" } else { c[1] }, c[2] + " / " + c[3], fmt(100.0 * p, 1) + " ± " + fmt(se, 1)]);
}
write_text("fig3_left.csv", csv);
write_text("fig3_left.md", table_md(["series", "batches", "solved", "solve % ± s.e."], rows));

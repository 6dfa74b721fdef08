// baselines.rhai — the paper's two baselines (random conditional sampler,
// hand-crafted specializers) on the tabletop domain's evaluation tasks, under
// the paper's 30 s timeout and under the compute-comparable budget (search
// effort ≤ 15 per object). Run: metatamp run scripts/baselines.rhai [--profile full]
//
// quick: 3 and 5 objects, 20 problems per row (a few minutes on 2 cores)
// full:  3, 5 and 7 objects, 50 problems per row (the paper's protocol)

let quick = profile() == "quick";
let counts = if quick { [3, 5] } else { [3, 5, 7] };
let problems = if quick { 20 } else { 50 };
let d = load_domain("domains/tabletop.rhai");

// The paper's Table 1 baseline rows: solve % and search effort.
let paper = #{ random: #{ "3": [24, 52.2], "5": [14, 81.3], "7": [0, 0.0] },
               handcrafted: #{ "3": [68, 12.1], "5": [44, 34.3], "7": [18, 64.0] } };

let budgets = [
    #{ name: "paper: 30 s timeout", timeout: 30.0, per_object: 0 },
    #{ name: "compute-comparable: search effort <= 15 per object (10 s cap)", timeout: 10.0, per_object: 15 },
];

let rows = [];
let all = [];
for b in budgets {
    for n in counts {
        for s in ["random", "handcrafted"] {
            let opts = #{ strategy: s, objects: n, problems: problems, timeout: b.timeout, seed: seed() };
            if b.per_object > 0 { opts.max_effort = b.per_object * n; }
            let r = evaluate(d, opts);
            r.budget = b.name;
            all.push(r);
            let p = paper[s][n.to_string()];
            rows.push([b.name, n, s, 100.0 * r.solve_rate, p[0], r.search_effort, p[1],
                       fmt(r.median_time_s, 3), fmt(r.wall_time_s, 1)]);
            print(`${b.name} | ${n} obj | ${s}: ${r.solved}/${r.problems} solved, effort ${r.search_effort}`);
        }
    }
}

let md = "# Baselines on the tabletop domain\n\n";
md += "Profile " + profile() + ", seed " + seed() + ", " + problems + " problems per row over the evaluation tasks, planner rrt-connect.\n";
md += "Machine: " + machine() + ". Finished " + now() + " after " + fmt(elapsed(), 0) + " s.\n\n";
md += table_md(["budget", "objects", "system", "solve % (ours)", "solve % (paper)", "search effort (ours)",
                "search effort (paper)", "median time s", "wall time s"], rows);
md += "\nThe paper's numbers are for its 30 s timeout; our planner is far faster, so the compute-comparable rows are the fair comparison.\n";
write_text("baselines.md", md);
write_json("baselines.json", all);
print(md);

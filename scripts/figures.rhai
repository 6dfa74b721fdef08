// The figures of docs/results.md, redrawn from committed results (no
// training, no evaluation: about a second):
//
//   metatamp run scripts/figures.rhai --out docs
//
// writes img/fig2_ad3.{svg,png}, img/fig3_left.{svg,png} and
// img/effort_fresh8.{svg,png}, and the numbers drawn (solved / problems and
// the 95 % interval of every point, the five numbers of every box) in
// data/issue20/{fig2_ad3,fig3_left,effort_fresh8}.csv under the output folder.
//
// Intervals are 95 % Wilson score intervals of solved / problems at each
// point (binomial over problems; not over seeds, which the per-seed curves
// show). Optional: --arg data=docs/data/issue14 --arg curve_problems=30.

let data = arg("data", "docs/data/issue14");
let curve_n = arg("curve_problems", 30);
let eval_tasks = ["eval_cyl_mid", "eval_bowl_large", "eval_mix_all"];

fn pct(k, n) { 100.0 * k.to_float() / n.to_float() }
// [x, y, lo, hi] of k solved out of n.
fn point(x, k, n) {
    let w = wilson(k, n);
    [x, pct(k, n), w[0], w[1]]
}
fn row_csv(series, x, k, n) {
    let w = wilson(k, n);
    series + "," + x + "," + k + "," + n + "," + fmt(pct(k, n), 1) + "," + fmt(w[0], 1) + "," + fmt(w[1], 1) + "\n"
}
// Solved and problems of one row's three evaluation reports.
fn eval_row(dir, row, tasks) {
    let k = 0;
    let n = 0;
    for t in tasks {
        let r = read_json(dir + "/" + row + "_eval_" + t + ".json");
        k += r.solved;
        n += r.problems;
    }
    [k, n]
}
fn flat(name, xs, k, n) {
    let pts = [];
    for x in xs { pts.push(point(x, k, n)); }
    pts
}
fn sum_rows(dir, rows, tasks) {
    let k = 0;
    let n = 0;
    for r in rows {
        let c = eval_row(dir, r, tasks);
        k += c[0];
        n += c[1];
    }
    [k, n]
}

// ---- Figure 2: final-task solve % against MetaLearn iteration ----------
// The three 3-object AD runs of the default, to 15000 iterations (their
// rows up to 10⁴ are docs/data/issue14/m3/innerkeep3_sS.curve.csv, the
// same runs); each point is the curve's evaluation on 30 problems (10 per
// final task, problem seed = training seed).
let seeds = [0, 1, 2];
let per_seed = [];
let pooled = #{};
let iters = [];
let csv = "series,iteration,solved,problems,solve_pct,lo95,hi95\n";
for s in seeds {
    let rows = read_csv(data + "/long3/ad3_15k_s" + s + ".curve.csv");
    let pts = [];
    for r in rows {
        let p = r.solve_rate.to_float();
        let k = (p * curve_n.to_float()).round().to_int();
        // The curve's own standard error says how many problems it had.
        if p > 0.0 && p < 1.0 {
            let n_implied = p * (1.0 - p) / (r.solve_se * r.solve_se);
            if (n_implied - curve_n.to_float()).abs() > 1.5 {
                throw `ad3_15k_s${s}: iteration ${r.iteration} looks like ${n_implied} problems, not ${curve_n}`;
            }
        }
        pts.push(point(r.iteration, k, curve_n));
        csv += row_csv("AD seed " + s, r.iteration, k, curve_n);
        let key = "" + r.iteration;
        if key in pooled { pooled[key] += k; } else { pooled[key] = k; iters.push(r.iteration); }
    }
    per_seed.push(["AD seed " + s, #{ points: pts, style: "bars", width: 1 }]);
}
let pool_pts = [];
for it in iters {
    let k = pooled["" + it];
    pool_pts.push(point(it, k, curve_n * seeds.len()));
    csv += row_csv("AD 3 seeds pooled", it, k, curve_n * seeds.len());
}
// Baselines: not measured on the curves' problems; the nearest are Table 1's
// 150 seed-7 problems (same tasks, same budget).
let m3 = data + "/m3";
let hc = eval_row(m3, "handcrafted3", eval_tasks);
let rnd = eval_row(m3, "random3", eval_tasks);
let unt = sum_rows(m3, ["untrained3_s0", "untrained3_s1", "untrained3_s2"], eval_tasks);
let xs = [iters[0], iters[iters.len() - 1]];
let series = per_seed;
series.push(["AD, 3 seeds pooled", #{ points: pool_pts, style: "band", width: 3 }]);
series.push(["hand-crafted (seed-7 problems)", #{ points: flat("", xs, hc[0], hc[1]), dashed: true }]);
series.push(["random (seed-7 problems)", #{ points: flat("", xs, rnd[0], rnd[1]), dashed: true }]);
series.push(["untrained, 3 seeds (seed-7 problems)", #{ points: flat("", xs, unt[0], unt[1]), dashed: true }]);
for b in [["hand-crafted", hc], ["random", rnd], ["untrained 3 seeds pooled", unt]] {
    csv += row_csv(b[0] + " (seed-7 problems)", "all", b[1][0], b[1][1]);
}
plot_percent("img/fig2_ad3",
    "Figure 2: MetaLearn AD, 3 objects, training seeds 0, 1, 2\n" +
    "final-task solve % after adaptation; 30 problems per seed per point (90 pooled): one problem = 3.3 points\n" +
    "95 % Wilson intervals (bars: seeds, dodged; band: pooled); dashed: baselines on other problems (Table 1's, seed 7)",
    "MetaLearn iteration", "final-task solve %", series);
write_text("data/issue20/fig2_ad3.csv", csv);
print(`Figure 2: ${iters.len()} iterations, pooled at the last ${pooled["" + iters[iters.len() - 1]]} / ${curve_n * seeds.len()}; hand-crafted ${hc[0]} / ${hc[1]}, random ${rnd[0]} / ${rnd[1]}, untrained ${unt[0]} / ${unt[1]}`);

// ---- Figure 3 left: final-task solve % against deployment batches ------
// scripts/fig3_left.rhai's counts (docs/data/issue14/fig3/fig3_left.csv):
// AD 10⁴ checkpoints of seeds 0-2 and their untrained sets, 50 problems
// per evaluation task (problem seed 7), baselines on the same problems.
let rows = read_csv(data + "/fig3/fig3_left.csv");
let groups = #{};
let order = [];
let bases = [];
for r in rows {
    if r.batches == "all" { bases.push(r); continue; }
    if !(r.series in groups) { groups[r.series] = []; order.push(r.series); }
    groups[r.series].push(point(r.batches, r.solved, r.problems));
}
let batches = [];
for p in groups[order[0]] { batches.push(p[0]); }
let csv = "series,batches,solved,problems,solve_pct,lo95,hi95\n";
for r in rows { csv += row_csv(r.series, r.batches, r.solved, r.problems); }
let series = [];
for name in order {
    if name.contains("untrained") && !name.contains("pooled") { continue; }
    let label = name;
    label.replace("meta-trained AD", "AD 10⁴");
    if name.contains("pooled") {
        label.replace(" (3 seeds pooled)", ", 3 seeds pooled");
        series.push([label, #{ points: groups[name], style: "band", width: 3 }]);
    } else {
        label.replace("(ad3_s", "seed ");
        label.replace(")", "");
        series.push([label, #{ points: groups[name], style: "bars", width: 1 }]);
    }
}
for b in bases {
    series.push([b.series, #{ points: flat("", [batches[0], batches[batches.len() - 1]], b.solved, b.problems), dashed: true }]);
}
plot_percent("img/fig3_left",
    "Figure 3 left: AD deployed on the final tasks, 3 objects, seeds 0, 1, 2 (10⁴ iterations)\n" +
    "150 problems per seed per point (50 per task, problem seed 7), 450 pooled: one problem = 0.7 points\n" +
    "95 % Wilson intervals (bars: seeds, dodged; bands: pooled and baselines); baselines on the same problems",
    "batches of final-task training data at deployment", "final-task solve %", series);
write_text("data/issue20/fig3_left.csv", csv);
print(`Figure 3 left: ${order.len()} series x ${batches.len()} batch counts, ${bases.len()} baselines`);

// ---- Search effort per system on the fresh problems (seed 8) ----------
let fresh = data + "/fresh8";
let systems = [
    ["random", ["random3"]],
    ["hand-crafted", ["handcrafted3"]],
    ["untrained ×3", ["untrained3_s0", "untrained3_s1", "untrained3_s2"]],
    ["AD 10⁴ ×3", ["ad3_10k_s0", "ad3_10k_s1", "ad3_10k_s2"]],
    ["AD 15000 ×3", ["ad3_15k_s0", "ad3_15k_s1", "ad3_15k_s2"]],
];
let groups = [];
let csv = "system,problems,which,n,q1,median,q3,low,high,mean\n";
let cap = 0;
for s in systems {
    let solved = [];
    let all = [];
    for row in s[1] {
        for t in eval_tasks {
            let r = read_json(fresh + "/" + row + "_eval_" + t + ".json");
            for p in r.results {
                all.push(p.search_effort);
                if p.solved { solved.push(p.search_effort); }
                if p.search_effort > cap { cap = p.search_effort; }
            }
        }
    }
    groups.push([s[0] + " (" + solved.len() + "/" + all.len() + ")", [solved, all]]);
    for w in [["solved", solved], ["all", all]] {
        let b = box_stats(w[1]);
        if type_of(b) == "()" {
            csv += s[0] + "," + all.len() + "," + w[0] + ",0,,,,,,\n";
        } else {
            csv += s[0] + "," + all.len() + "," + w[0] + "," + b.n + "," + fmt(b.q1, 1) + "," + fmt(b.median, 1) + "," + fmt(b.q3, 1) + "," + fmt(b.low, 1) + "," + fmt(b.high, 1) + "," + fmt(b.mean, 1) + "\n";
        }
    }
}
plot_box("img/effort_fresh8",
    "Search effort per problem, 3 objects, fresh problems (seed 8)\n" +
    "150 problems per system, 450 for three-seed rows (×3); box: quartiles, black: median, ◇: mean, whiskers: 1.5 IQR\n" +
    "effort = skeletons + θ candidates tried, capped at 15 × 3 = " + cap + " (10 s); a failure counts what it spent",
    "search effort", ["solved problems", "all problems"], groups);
write_text("data/issue20/effort_fresh8.csv", csv);
print(`effort: ${systems.len()} systems, largest effort ${cap}`);

// ---- Figure 2, every meta-training run -----------------------------------
// Each learner and object count that was meta-trained, from its curve CSV:
// AD at 3 objects with seed 3 (75 problems per point, so one problem is 1.3
// points: the only curve that meets "≤ 2 points"), AD at 5 objects (3 seeds
// and seed 0 continued), SS and greedy_ss at 3 objects (30 problems per
// point). Seven objects was never meta-trained.
fn curve_points(path, n, label) {
    let pts = [];
    let csv = "";
    for r in read_csv(path) {
        let p = r.solve_rate.to_float();
        if p > 0.0 && p < 1.0 {
            let n_implied = p * (1.0 - p) / (r.solve_se * r.solve_se);
            if (n_implied - n.to_float()).abs() > 1.5 {
                throw `${path}: iteration ${r.iteration} looks like ${n_implied} problems, not ${n}`;
            }
        }
        let k = (p * n.to_float()).round().to_int();
        pts.push(point(r.iteration, k, n));
        csv += row_csv(label, r.iteration, k, n);
    }
    [pts, csv]
}
let runs = [
    ["AD, 3 objects, seed 3 (75 problems per point)", data + "/f2/ad3_s3.curve.csv", 75, 3],
    ["AD, 5 objects, seed 0", data + "/m5/ad5_s0_long.curve.csv", 30, 1],
    ["AD, 5 objects, seed 1", data + "/m5/ad5_s1.curve.csv", 30, 1],
    ["AD, 5 objects, seed 2", data + "/m5/ad5_s2.curve.csv", 30, 1],
    ["SS, 3 objects, seed 0", data + "/m3/ss3_s0.curve.csv", 30, 1],
    ["greedy_ss, 3 objects, seed 0", data + "/gss3/gss3_s0.json.curve.csv", 30, 1],
];
let series = [];
let csv = "series,iteration,solved,problems,solve_pct,lo95,hi95\n";
for r in runs {
    let c = curve_points(r[1], r[2], r[0]);
    // The one curve with many problems per point gets a band (not dodged);
    // the others, near 0 %, bars.
    series.push([r[0], #{ points: c[0], style: if r[2] > 30 { "band" } else { "bars" }, width: r[3] }]);
    csv += c[1];
}
let xs = [0, 22680];
series.push(["hand-crafted, 3 objects (seed-7 problems)", #{ points: flat("", xs, hc[0], hc[1]), dashed: true }]);
let hc5 = eval_row(data + "/m5", "handcrafted5", eval_tasks);
series.push(["hand-crafted, 5 objects (seed-7 problems)", #{ points: flat("", xs, hc5[0], hc5[1]), dashed: true }]);
csv += row_csv("hand-crafted 5 objects (seed-7 problems)", "all", hc5[0], hc5[1]);
plot_percent("img/fig2_all",
    "Figure 2, every meta-training run\n" +
    "AD at 3 objects (seed 3) and at 5 objects (seeds 0-2), SS and greedy_ss at 3 objects (seed 0)\n" +
    "75 problems per point for AD 3 objects (1.3 points each), 30 for the others; 95 % Wilson intervals\n" +
    "dashed: hand-crafted on Table 1's seed-7 problems (not the curves'); 7 objects never meta-trained",
    "MetaLearn iteration", "final-task solve %", series);
write_text("data/issue20/fig2_all.csv", csv);
print(`Figure 2, every run: ${runs.len()} curves`);

// ---- Figure 3 right: AD trained on 2, 4 and 6 of the training tasks --------
// Seed 0, 10⁴ iterations each (scripts/fig3_right.rhai; 6 tasks is the
// default run), evaluated by Table 1's protocol on the replication's 300
// fresh problems (seed 9) and on Table 1's 150 (seed 7).
let f3 = data + "/fig3r";
let rep = data + "/rep9";
let series = [];
let csv = "series,training_tasks,solved,problems,solve_pct,lo95,hi95\n";
for set in [["fresh problems (seed 9, 300)", "_seed9", rep], ["Table 1's problems (seed 7, 150)", "_seed7", m3]] {
    let pts = [];
    for k in [2, 4, 6] {
        let c = eval_row(f3, "ad3_" + k + "tasks_s0" + set[1], eval_tasks);
        pts.push(point(k, c[0], c[1]));
        csv += row_csv("AD, " + set[0], k, c[0], c[1]);
    }
    series.push(["AD seed 0, " + set[0], #{ points: pts, style: "bars", width: 2 }]);
}
for b in [["hand-crafted", "handcrafted3"], ["random", "random3"]] {
    for set in [["seed 9", rep], ["seed 7", m3]] {
        let c = eval_row(set[1], b[1], eval_tasks);
        series.push([b[0] + " (" + set[0] + ")", #{ points: flat("", [2, 6], c[0], c[1]), dashed: true }]);
        csv += row_csv(b[0] + " (" + set[0] + ")", "all", c[0], c[1]);
    }
}
plot_percent("img/fig3_right",
    "Figure 3 right: AD meta-trained on 2, 4 and 6 of the 6 training tasks, 3 objects, seed 0\n" +
    "10⁴ MetaLearn iterations each, deployed on 10 batches; 300 fresh problems (seed 9) and Table 1's 150 (seed 7)\n" +
    "95 % Wilson intervals; dashed: the baselines on the same problems",
    "training tasks seen in meta-training", "final-task solve %", series);
write_text("data/issue20/fig3_right.csv", csv);
print(`Figure 3 right: ${series.len()} series`);

// table1.rhai — the paper's Table 1 and Figures 2-3 (Chitnis et al., ICRA 2019,
// "Experiments") on the tabletop domain, with the paper's numbers beside ours.
//
//   metatamp run scripts/table1.rhai                  # quick: <= 10 min on 2 cores
//   metatamp run scripts/table1.rhai --profile full   # the paper's settings (days)
//
// Rows: 3, 5, 7 objects x {random, hand-crafted, untrained set, meta-learned AD,
// meta-learned SS}. The tabletop's networks are the paper's form (one
// kind-blind frame per operator, random initialisation; ARCHITECTURE.md): the
// "untrained set" row (the same networks before any meta-training, deployed
// as AD) is iteration 0, so the learned rows are credited only with what
// meta-training adds. Search effort is given in this project's units and in
// the paper's words (skeletons + alternative specializers searched over).
// Protocol (the paper's): meta-train on the 6 training tasks; at deployment, for
// each of the 3 evaluation tasks AD optimises a copy on 10 batches of that task's
// training data and SS chooses one specializer per operator on one batch; then
// plan on the task's test problems. Baselines and learned rows are measured on
// the same problem instances (same tasks, count and seed).
//
// Two budgets per row: the paper's time limit (30 s; the quick profile uses a
// shorter one, labelled) and the compute-comparable budget (search effort <= 15 per
// object, 10 s cap) that scripts/baselines.rhai uses: this implementation is far
// faster than the paper's, so under 30 s brute force solves what the paper's
// baselines could not.
//
// Writes table1.md, table1.csv, table1.json, fig2, fig3_left, fig3_right and
// anytime_<n>obj plots (SVG + PNG) under the output folder.

let quick = profile() == "quick";

// ---- settings -------------------------------------------------------------
let S = if quick {
    #{
        counts: [3, 5],
        seeds: [seed()],
        iters: 300,              // AD meta-training iterations (paper: 10^4)
        ss_iters: 30,            // SS meta-training iterations (SS scores 27 subsets per iteration)
        ss_batch: 4,             // SS: problems per L_S batch (full profile and default: 16)
        fig3r_iters: 100,        // Figure 3 right's AD runs on 2 and 4 training tasks
        eval_every: 50,          // Figure 2 points
        curve_problems: 2,       // per final task, per Figure 2 point
        problems: 15,            // final-task test problems per row (paper: 50)
        time_budget: 5.0,        // the "paper budget" row's time limit (paper: 30 s)
        fig3_batches: [0, 2, 5, 10],
        fig3_problems: 6,
        fig3_tasks: [2, 4],      // Figure 3 right: training tasks kept (6 = the main run)
    }
} else {
    #{
        counts: [3, 5, 7],
        seeds: [seed(), seed() + 1, seed() + 2],
        iters: 10000,
        ss_iters: 10000,
        ss_batch: 16,
        fig3r_iters: 10000,
        eval_every: 500,
        curve_problems: 4,
        problems: 50,
        time_budget: 30.0,
        fig3_batches: [0, 1, 2, 5, 10],
        fig3_problems: 30,
        fig3_tasks: [2, 4],
    }
};
let adapt_batches = 10;          // the paper: 10 batches of the final task's data
let comp_per_object = 15;        // compute-comparable search effort per object
let comp_cap_s = 10.0;

let time_label = if S.time_budget == 30.0 { "paper budget: 30 s timeout" }
                 else { "time budget: " + S.time_budget + " s timeout (quick profile; paper: 30 s)" };
let comp_label = "compute-comparable: search effort <= " + comp_per_object + " per object, " + comp_cap_s + " s cap";

// ---- the paper's Table 1 (solve %, train iters to 50 %, search effort, train hours) ----
let paper = #{
    "3": #{ random: [24, (), 52.2, ()], handcrafted: [68, (), 12.1, ()], untrained: [(), (), (), ()], ad: [100, 500, 2.5, 4.3], ss: [100, 500, 2.0, 0.6] },
    "5": #{ random: [14, (), 81.3, ()], handcrafted: [44, (), 34.3, ()], untrained: [(), (), (), ()], ad: [88, 2100, 8.6, 7.4], ss: [72, 6800, 4.1, 1.5] },
    "7": #{ random: [0, (), (), ()], handcrafted: [18, (), 64.0, ()], untrained: [(), (), (), ()], ad: [76, 5100, 18.3, 12.3], ss: [54, 9200, 7.8, 2.1] },
};
let systems = ["random", "handcrafted", "untrained", "ad", "ss"];
let system_name = #{ random: "Baseline: Random", handcrafted: "Baseline: Hand-crafted", untrained: "Untrained set (iteration 0)", ad: "Meta-learning: AD", ss: "Meta-learning: SS" };

// ---- helpers ----------------------------------------------------------------
fn mean(v) { if v.len() == 0 { return (); } let s = 0.0; for x in v { s += x; } s / v.len() }
fn sd(v) {
    if v.len() < 2 { return (); }
    let m = mean(v); let s = 0.0;
    for x in v { s += (x - m) * (x - m); }
    sqrt(s / (v.len() - 1))
}
// "mean ± sd" (sd only with several seeds); "–" for no value.
fn cell(v, decimals) {
    if v.len() == 0 { return "–"; }
    let m = fmt(mean(v), decimals);
    if v.len() > 1 { m + " ± " + fmt(sd(v), decimals) } else { m }
}
fn flt(x) { if type_of(x) == "i64" { x.to_float() } else { x } }
// A number for the CSV: empty when missing.
fn num(x, decimals) { if x == () { "" } else { fmt(flt(x), decimals) } }
fn paper_cell(p, decimals) { if p == () { "N/A" } else { fmt(flt(p), decimals) } }
// Solve % within each budget, from per-problem times (-1: unsolved).
fn anytime(times, budgets) {
    let pts = [];
    for b in budgets {
        let n = 0;
        for t in times { if t >= 0.0 && t <= b { n += 1; } }
        pts.push([b, 100.0 * n / times.len()]);
    }
    pts
}

let d = load_domain("domains/tabletop.rhai");
let train_tasks = tasks(d, "train");
let budgets = [
    #{ key: "time", label: time_label, timeout: S.time_budget, max_effort: () },
    #{ key: "comp", label: comp_label, timeout: comp_cap_s, per_object: comp_per_object },
];
// Why searches ended, as table text: "NoMoreSkeletons 5, Solved 15".
fn stop_text(m) {
    let keys = m.keys();
    keys.sort();
    let t = "";
    for k in keys { if t != "" { t += ", "; } t += k + " " + m[k]; }
    t
}
fn budget_opts(b, n) {
    let o = #{ timeout: b.timeout, label: b.label };
    if b.key == "comp" { o.max_effort = b.per_object * n; }
    o
}

print("table1: profile " + profile() + ", object counts " + S.counts + ", seeds " + S.seeds + ", " + S.iters + " meta-iterations, "
      + S.problems + " problems per row; machine: " + machine());

// results[budget][n][system] = array over seeds of result maps
let results = #{ time: #{}, comp: #{} };
let runs = [];                 // every meta-training run (curves, times)
let times_by = #{};            // anytime: times[n][system] (first seed, time budget)
let handles = #{};             // trained specializers of the first seed, by "ad3" etc.

for s in S.seeds {
    for n in S.counts {
        let key = n.to_string();
        for b in budgets { if !(key in results[b.key]) { results[b.key][key] = #{ random: [], handcrafted: [], untrained: [], ad: [], ss: [] }; } }
        // Baselines: the same problems as the learned rows.
        for sys in ["random", "handcrafted"] {
            for b in budgets {
                let o = budget_opts(b, n);
                o.strategy = sys; o.objects = n; o.problems = S.problems; o.seed = s;
                let r = evaluate(d, o);
                results[b.key][key][sys].push(r);
                print(`  ${n} obj ${sys} [${b.key}] seed ${s}: ${r.solved}/${r.problems} solved, effort ${fmt(r.search_effort, 1)}, ${fmt(r.wall_time_s, 1)} s`);
                if b.key == "time" && s == S.seeds[0] { if !(key in times_by) { times_by[key] = #{}; } times_by[key][sys] = r.times; }
            }
        }
        // The networks before meta-training, deployed as AD (what the rules they
        // correct give by themselves).
        {
            let bs = [];
            for b in budgets { bs.push(budget_opts(b, n)); }
            let u = init_specializers(d, #{ objects: n, seed: s });
            let rs = adapt_and_evaluate(d, u, #{ learner: "ad", batches: adapt_batches, problems: S.problems, seed: s, budgets: bs });
            for i in 0..budgets.len() {
                results[budgets[i].key][key].untrained.push(rs[i]);
                print(`  ${n} obj untrained [${budgets[i].key}] seed ${s}: ${rs[i].solved}/${rs[i].problems} solved, effort ${fmt(rs[i].search_effort, 1)}`);
                if budgets[i].key == "time" && s == S.seeds[0] { times_by[key].untrained = rs[i].times; }
            }
        }
        // Meta-learning: train, then deploy per final task under both budgets.
        for learner in ["ad", "ss"] {
            let iters = if learner == "ss" { S.ss_iters } else { S.iters };
            let t = meta_train(d, #{
                learner: learner, objects: n, iters: iters, eval_every: S.eval_every,
                eval_problems: S.curve_problems, eval_timeout: comp_cap_s, eval_effort_per_object: comp_per_object,
                adapt_batches: adapt_batches, seed: s, label: learner + " " + n + " obj seed " + s,
                checkpoint: "checkpoints/" + learner + n + "-seed" + s + ".json", reuse: true,
                ss_batch: S.ss_batch,
            });
            let again = if t.reused { " (reused from an earlier run of this script)" } else { "" };
            print(`  ${n} obj meta-train ${learner} seed ${s}${again}: ${t.iters} iterations, training ${fmt(t.train_time_s, 1)} s, wall ${fmt(t.wall_time_s, 1)} s, curve final ${fmt(100.0 * t.final_solve_rate, 0)} %, iters to 50 %: ${t.iters_to_50}`);
            let bs = [];
            for b in budgets { bs.push(budget_opts(b, n)); }
            let rs = adapt_and_evaluate(d, t.specializers, #{ learner: learner, batches: adapt_batches, problems: S.problems, seed: s, budgets: bs, ss_batch: S.ss_batch });
            for i in 0..budgets.len() {
                let r = rs[i];
                r.train_time_s = t.train_time_s;
                r.iters_to_50 = t.iters_to_50;
                results[budgets[i].key][key][learner].push(r);
                print(`  ${n} obj ${learner} [${budgets[i].key}] seed ${s}: ${r.solved}/${r.problems} solved, effort ${fmt(r.search_effort, 1)}, adapt ${fmt(r.adapt_time_s, 1)} s`);
                if budgets[i].key == "time" && s == S.seeds[0] { times_by[key][learner] = r.times; }
            }
            runs.push(#{ learner: learner, objects: n, seed: s, iters: t.iters, curve: t.curve, loss_curve: t.loss_curve,
                         final_solve_rate: t.final_solve_rate, iters_to_50: t.iters_to_50, train_time_s: t.train_time_s,
                         eval_time_s: t.eval_time_s, wall_time_s: t.wall_time_s, checkpoint: t.checkpoint, reused: t.reused });
            if s == S.seeds[0] { handles[learner + n] = t.specializers; }
        }
    }
}
let main_done_s = elapsed();

// ---- Figure 3 left: final-task learning curves at 3 objects (first seed) ----
let n3 = S.counts[0];
let s0 = S.seeds[0];
let comp3 = budget_opts(budgets[1], n3);
let fig3l = #{};
let random_init = init_specializers(d, #{ objects: n3, seed: s0 + 1000 });
for series in [["meta-trained AD", handles["ad" + n3], "ad"], ["meta-trained SS", handles["ss" + n3], "ss"], ["untrained set, AD", random_init, "ad"]] {
    let pts = [];
    let ss_after = ();
    for k in S.fig3_batches {
        let y = ();
        // SS deploys by choosing a subset on one batch: every k >= 1 gives the same result.
        if series[2] == "ss" && k > 0 && ss_after != () { y = ss_after; }
        else {
            let o = comp3; o.learner = series[2]; o.batches = k; o.problems = S.fig3_problems; o.seed = s0;
            y = 100.0 * adapt_and_evaluate(d, series[1], o).solve_rate;
            if series[2] == "ss" && k > 0 { ss_after = y; }
        }
        pts.push([k, y]);
    }
    fig3l[series[0]] = pts;
    print(`  Figure 3 left, ${series[0]}: ${pts}`);
}
plot_percent("fig3_left", "Final-task learning curves, " + n3 + " objects (compute-comparable budget)",
           "batches of final-task training data", "final-task solve %", fig3l);

// ---- Figure 3 right: AD trained on 2, 4 and 6 of the training tasks --------
let fig3r = [];
for k in S.fig3_tasks {
    let sub = [];
    for i in 0..k { sub.push(train_tasks[i]); }
    let t = meta_train(d, #{ learner: "ad", objects: n3, iters: S.fig3r_iters, eval_every: 0, eval_problems: S.curve_problems,
                             eval_timeout: comp_cap_s, eval_effort_per_object: comp_per_object, adapt_batches: adapt_batches,
                             seed: s0, train_tasks: sub, label: "ad " + n3 + " obj, " + k + " tasks",
                             checkpoint: "checkpoints/ad" + n3 + "-" + k + "tasks-seed" + s0 + ".json", reuse: true });
    let o = comp3; o.batches = adapt_batches; o.problems = S.problems; o.seed = s0;
    let r = adapt_and_evaluate(d, t.specializers, o);
    fig3r.push([k, 100.0 * r.solve_rate]);
    runs.push(#{ learner: "ad", objects: n3, seed: s0, train_tasks: sub, iters: t.iters, train_time_s: t.train_time_s,
                 wall_time_s: t.wall_time_s, final_solve_rate: r.solve_rate, reused: t.reused });
    print(`  Figure 3 right, ${k} training tasks: ${fmt(100.0 * r.solve_rate, 0)} %`);
}
let full6 = results.comp[n3.to_string()].ad[0];
fig3r.push([train_tasks.len(), 100.0 * full6.solve_rate]);
plot_percent("fig3_right", "Training tasks withheld: AD, " + n3 + " objects (compute-comparable budget)",
           "training tasks", "final-task solve %", #{ "meta-learned AD": fig3r });

// ---- Figure 2: final-task solve % against meta-training iteration ----------
let fig2 = #{};
for n in S.counts {
    for learner in ["ad", "ss"] {
        // Mean over seeds at each evaluated iteration.
        let per = [];
        for r in runs { if r.objects == n && r.learner == learner && !("train_tasks" in r) { per.push(r.curve); } }
        let pts = [];
        for i in 0..per[0].len() {
            let ys = [];
            for c in per { if i < c.len() { ys.push(c[i][1]); } }
            pts.push([per[0][i][0], mean(ys)]);
        }
        fig2[learner.to_upper() + ", " + n + " obj"] = pts;
    }
}
plot_percent("fig2", "Final-task solve % during meta-training (compute-comparable budget)",
           "meta-training iteration", "final-task solve % (after deployment)", fig2);

// ---- anytime: solve % against time budget, from the time-budget evaluations ----
let grid = [];
for b in [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0] { if b <= S.time_budget { grid.push(b); } }
for n in S.counts {
    let key = n.to_string();
    let series = #{};
    for sys in systems { series[system_name[sys]] = anytime(times_by[key][sys], grid); }
    plot_budget_log("anytime_" + n + "obj", "Solve % against time budget, " + n + " objects",
                    "time budget per problem (s)", series);
}

// ---- the table ------------------------------------------------------------
let header = ["setting", "system", "solve % (ours)", "solve % (paper)", "train iters to 50 % (ours)", "(paper)",
              "search effort (ours)", "paper's measure (ours)", "(paper)", "train time h (ours)", "(paper)"];
let csv = "budget,objects,system,seeds,solve_pct_mean,solve_pct_sd,solve_pct_paper,iters_to_50_mean,iters_to_50_reached,iters_to_50_paper,search_effort_mean,search_effort_sd,search_effort_paper,train_hours_mean,train_hours_paper,median_time_s\n";
let tables = #{};
let json_rows = [];
let stop_rows = [];
for b in budgets {
    let rows = [];
    for n in S.counts {
        let key = n.to_string();
        for sys in systems {
            let rs = results[b.key][key][sys];
            let p = paper[key][sys];
            let solve = []; let effort = []; let peffort = []; let hours = []; let i50 = []; let med = [];
            for r in rs {
                solve.push(100.0 * r.solve_rate); effort.push(r.search_effort); peffort.push(r.paper_effort); med.push(r.median_time_s);
                if "train_time_s" in r { hours.push(r.train_time_s / 3600.0); if r.iters_to_50 >= 0 { i50.push(flt(r.iters_to_50)); } }
            }
            let learned = sys == "ad" || sys == "ss";
            let i50_cell = if !learned { "N/A" } else if i50.len() == 0 { "not reached in " + (if sys == "ss" { S.ss_iters } else { S.iters }) }
                           else { cell(i50, 0) + (if i50.len() < rs.len() { " (" + i50.len() + "/" + rs.len() + " seeds)" } else { "" }) };
            let hours_cell = if learned { cell(hours, 4) } else { "N/A" };
            rows.push([n + " obj.", system_name[sys], cell(solve, 1), paper_cell(p[0], 0), i50_cell, paper_cell(p[1], 0),
                       cell(effort, 1), cell(peffort, 1), paper_cell(p[2], 1), hours_cell, paper_cell(p[3], 1)]);
            csv += b.key + "," + n + "," + sys + "," + rs.len() + "," + num(mean(solve), 2) + "," + num(sd(solve), 2) + "," + num(p[0], 0) + ","
                 + num(mean(i50), 0) + "," + i50.len() + "," + num(p[1], 0) + "," + num(mean(effort), 2) + "," + num(sd(effort), 2) + "," + num(p[2], 1) + ","
                 + num(mean(hours), 5) + "," + num(p[3], 1) + "," + num(mean(med), 4) + "\n";
            stop_rows.push([b.key, n + " obj.", system_name[sys], stop_text(rs[0].stop_reasons)]);
            let jr = #{ budget: b.label, budget_key: b.key, objects: n, system: sys, paper: p, runs: [] };
            for r in rs { let c = r; c.times = (); jr.runs.push(c); }
            json_rows.push(jr);
        }
    }
    tables[b.key] = table_md(header, rows);
}

let wall_rows = [];
for r in runs {
    let what = if "train_tasks" in r { "AD on " + r.train_tasks.len() + " training tasks (Figure 3 right)" } else { r.learner.to_upper() };
    let p = if "train_tasks" in r { "–" } else { paper_cell(paper[r.objects.to_string()][r.learner][3], 1) };
    if r.reused { what += " (reused)"; }
    wall_rows.push([r.objects + " obj.", what, r.seed, r.iters, fmt(r.train_time_s, 1), fmt(r.train_time_s / 3600.0, 4), p, fmt(r.wall_time_s, 1)]);
}

let md = "# Table 1, reproduced\n\n";
md += "Profile **" + profile() + "**; seeds " + S.seeds + " (" + S.seeds.len() + " per cell; cells are mean ± sample sd over seeds when there are several); ";
md += S.iters + " AD and " + S.ss_iters + " SS meta-training iterations (paper: 10^4); " + S.problems + " final-task test problems per row (paper: 50) over the 3 evaluation tasks; planner rrt-connect; backend native.\n\n";
md += "Machine: " + machine() + ". Finished " + now() + "; total wall time " + fmt(elapsed(), 0) + " s (" + fmt(elapsed() / 60.0, 1) + " min).\n\n";
md += "Deployment (as the paper): AD optimises a copy on " + adapt_batches + " batches of each final task's training data, SS chooses k = 1 specializer per operator on one batch; baselines and learned rows are solved on the same problem instances. ";
md += "Train iterations to 50 % come from the Figure 2 curve (evaluated every " + S.eval_every + " iterations on " + S.curve_problems + " problems per final task under the compute-comparable budget). Search effort = skeletons + θ candidates tried (this project's units); the paper's measure = skeletons + alternative specializers tried (candidates beyond the first at each search node); both means over all problems. Train time excludes the curve evaluations.\n\n";
md += "Each cell: ours, then the paper's number in the next column.\n\n";
md += "## " + time_label + "\n\n" + tables.time + "\n";
md += "## " + comp_label + "\n\n" + tables.comp + "\n";
md += "The paper's numbers are for its 30 s timeout (on its slower implementation); the compute-comparable rows are the fair comparison of search effort.\n\n";
md += "## How the searches ended (first seed)\n\n";
md += "`time` = " + time_label + "; `comp` = " + comp_label + ". Solved; EffortBudget / Timeout: the budget ran out; NoMoreSkeletons / SkeletonLimit: every skeleton was tried with every candidate.\n\n";
md += table_md(["budget", "setting", "system", "stop reasons"], stop_rows) + "\n";
md += "## Meta-training runs\n\n";
md += table_md(["setting", "run", "seed", "iterations", "train time s", "train time h", "paper h", "wall time s (with curve evaluations)"], wall_rows);
md += "\nA run marked (reused) was loaded from its checkpoint and summary in this output folder (same settings, domain and seed), with the times it took then; delete `checkpoints/` to train again.\n";
md += "\nFigures: `fig2` (final-task solve % against meta-training iteration), `fig3_left` (final-task learning curves, " + n3 + " objects: batches " + S.fig3_batches + "), `fig3_right` (AD trained on " + S.fig3_tasks + " and " + train_tasks.len() + " training tasks), `anytime_<n>obj` (solve % against time budget, from the " + time_label + " rows). SVG and PNG each.\n";
md += "\nFigure 3 left: " + fig3l + "\n\nFigure 3 right: " + fig3r + "\n";

write_text("table1.md", md);
write_text("table1.csv", csv);
write_json("table1.json", #{ profile: profile(), seeds: S.seeds, settings: S, machine: machine(), finished: now(), wall_time_s: elapsed(),
                             main_rows_wall_time_s: main_done_s, budgets: budgets, rows: json_rows, runs: runs,
                             fig3_left: fig3l, fig3_right: fig3r, fig2: fig2 });
print(md);

// Figure 3 right: MetaLearn AD on the first K of the domain's training
// tasks (the paper: 2, 4 and all 6), one seed, written as a checkpoint that
// `tools/eval_learned.sh` then evaluates by Table 1's protocol:
//
//   metatamp run scripts/fig3_right.rhai --out DIR --arg tasks=2 --arg iters=10000 --arg seed=0
//
// writes DIR/ad3_Ktasks_sS.json (and its .run.json). Optional: --arg objects=3.
let d = load_domain("domains/tabletop.rhai");
let k = arg("tasks", 2);
let iters = arg("iters", 10000);
let seed = arg("seed", 0);
let n = arg("objects", 3);
let all = tasks(d, "train");
if k < 1 || k > all.len() { throw `tasks=${k}: the domain has ${all.len()} training tasks`; }
let sub = [];
for i in 0..k { sub.push(all[i]); }
let t = meta_train(d, #{ learner: "ad", objects: n, iters: iters, eval_every: 0, eval_problems: 4, seed: seed,
                         train_tasks: sub, label: "ad " + n + " obj, " + k + " tasks",
                         checkpoint: "ad" + n + "_" + k + "tasks_s" + seed + ".json", reuse: true });
print(`AD on ${k} training tasks (${sub}): ${t.iters} iterations in ${fmt(t.train_time_s, 0)} s; checkpoint ${t.checkpoint}`);

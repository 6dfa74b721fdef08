//! Diagnostics for single-task AD-Learn: where PlanT's plans fail, how the
//! loss moves, and what the learned specializers solve afterwards.
//!
//! `cargo run --release -p metatamp-tamp --example learn_diag -- TASK OBJECTS ITERS [SEED]`

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use rand::SeedableRng;

use metatamp_rrt_connect::RrtConnect;
use metatamp_specializer_native::NativeBackend;
use metatamp_tamp::eval::{EvalConfig, StrategySpec, evaluate};
use metatamp_tamp::learn::ad::{AdConfig, TaskData};
use metatamp_tamp::learn::plan_t::plan_t;
use metatamp_tamp::learn::specializers::{SharedSpecializers, SpecializerSet, PAPER_HIDDEN};
use metatamp_tamp::learn::GradBuffer;
use metatamp_tamp::search::SearchConfig;
use metatamp_tamp::{Domain, generate};
use metatamp_world::SeededRng;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = args.get(1).cloned().unwrap_or_else(|| "eval_cyl_mid".into());
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let iters: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(200);
    let seed: u64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(0);
    let p = std::env::var("DIAG_DOMAIN").map(PathBuf::from).unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai"));
    let d = Domain::load(&p).unwrap_or_else(|e| panic!("{e}"));
    // DIAG_EVAL_DOMAIN: evaluate with another script of the same operators and
    // features (e.g. train against tightened losses, accept at nominal ones).
    let eval_domain = std::env::var("DIAG_EVAL_DOMAIN").ok().map(|p| Domain::load(std::path::Path::new(&p)).unwrap_or_else(|e| panic!("{e}")));
    // TASK may list several training tasks (comma-separated): multi-task
    // AD-Learn; DIAG_EVAL_TASKS (comma-separated) then names what to evaluate.
    let train_tasks: Vec<String> = task.split(',').map(str::to_string).collect();
    let eval_tasks: Vec<String> = std::env::var("DIAG_EVAL_TASKS").map(|s| s.split(',').map(str::to_string).collect()).unwrap_or_else(|_| train_tasks.clone());
    let probe = generate(&d, &train_tasks[0], n, 0).unwrap();
    let mut set = SpecializerSet::new(&d, &probe, Box::new(NativeBackend::new()), "native", &PAPER_HIDDEN, seed).unwrap();
    let mut cfg = AdConfig::default();
    if let Some(b) = std::env::var("DIAG_BATCH").ok().and_then(|s| s.parse().ok()) {
        cfg.batch = b;
    }
    if let Some(n) = std::env::var("DIAG_NPLANS").ok().and_then(|s| s.parse().ok()) {
        cfg.plan_t.n_plans = n;
    }
    if std::env::var("DIAG_PARTIAL").is_ok() {
        cfg.plan_t.partial_plans = true;
    }
    if let Some(lr) = std::env::var("DIAG_LR").ok().and_then(|s| s.parse().ok()) {
        cfg.adam.lr = lr;
    }
    if std::env::var("DIAG_PER_STEP").is_ok() {
        cfg.plan_t.per_step = true;
    }
    if std::env::var("DIAG_IK_FIRST").is_ok() {
        cfg.plan_t.exec.ik.avoid_self_collision = false;
    }
    let data = TaskData { tasks: train_tasks.clone(), n_objects: n, test: false };
    let mut rng = SeededRng::seed_from_u64(seed);
    let mut planner = RrtConnect::new(seed);
    let mut buf = GradBuffer::new();
    let mut hist: BTreeMap<String, usize> = BTreeMap::new();
    let (mut feas, mut part, mut loss, mut used) = (0, 0, 0.0, 0);
    // Plans by the number of steps executed before the first failure.
    let mut reached = vec![0usize; 4 * n + 1];
    // Mean L_τ term by step index (feasible plans).
    let mut by_step = vec![(0.0f64, 0usize); 4 * n];
    let t0 = Instant::now();
    let eval_every: usize = std::env::var("DIAG_EVAL_EVERY").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let report = |set: &SpecializerSet, it: usize| {
        for et in &eval_tasks {
        let shared = SharedSpecializers::new(set.try_clone().unwrap());
        let ecfg = EvalConfig {
            tasks: vec![et.clone()],
            n_objects: n,
            problems: 10,
            seed: 1000,
            search: SearchConfig { timeout: Duration::from_secs(10), max_effort: Some(15 * n), record_attempts: false, ik: metatamp_tamp::search::IkOptionsConfig { avoid_self_collision: std::env::var("DIAG_IK_FIRST").is_err(), ..SearchConfig::default().ik }, ..SearchConfig::default() },
            validation_refinement: 0.125,
        };
        let r = evaluate(eval_domain.as_ref().unwrap_or(&d), &ecfg, &StrategySpec::Learned { set: shared }, "rrt-connect", &|| Ok(Box::new(RrtConnect::new(7)) as Box<_>), &|_, _| {}, None).unwrap();
        let solved = r.solved;
        println!("  [it {it}] learned eval {et}: {solved}/10 solved");
        }
    };
    report(&set, 0);
    for k in 0..iters {
        let problem = data.sample(&d, &mut rng).unwrap();
        let mut prng = SeededRng::seed_from_u64(rand::RngExt::random::<u64>(&mut rng));
        let pi = plan_t(&d, &problem, &mut set, Some(k as u64), &cfg.plan_t, &mut planner, &mut prng).unwrap();
        if let Some(pi) = pi {
            if pi.complete {
                feas += 1;
            } else {
                part += 1;
                if let Some((j, why)) = &pi.trace.failure {
                    let w: String = why.split('[').next().unwrap_or("").chars().take(110).collect();
                    *hist.entry(format!("step {j}: {w}")).or_default() += 1;
                    if std::env::var("DIAG_DETAIL").is_ok() && k > iters / 2 {
                        let st = pi.trace.steps.last().unwrap();
                        let objs: Vec<String> = problem.scene.objects.iter().enumerate().map(|(i, o)| {
                            let p = st.post.object_pose(i).translation.vector;
                            format!("{} {:?} r {:.3} h {:.3} at [{:.3},{:.3},{:.3}]", o.name, o.kind.kind_name(), o.kind.footprint_radius(), o.kind.height(), p.x, p.y, p.z)
                        }).collect();
                        println!("DETAIL {why}\n   args {:?} theta {:?} step loss {:?}\n   {}", st.args, st.theta, pi.loss.per_step.last(), objs.join("\n   "));
                    }
                }
            }
            loss += pi.loss.value;
            used += 1;
            for (j, l) in pi.loss.per_step.iter().enumerate() {
                if let Some(b) = by_step.get_mut(j) {
                    b.0 += l;
                    b.1 += 1;
                }
            }
            let executed = pi.trace.steps.len() - usize::from(pi.trace.failure.is_some());
            let last = reached.len() - 1;
            reached[executed.min(last)] += 1;
            buf.push(&mut set, pi.loss.grads, cfg.batch, &cfg.adam).unwrap();
        }
        if (k + 1) % 50 == 0 && ((k + 1) % eval_every == 0 || eval_every <= 1000) {
            println!("it {}: feasible {feas} partial {part} mean loss {:.4}  ({:.1} s)", k + 1, loss / used.max(1) as f64, t0.elapsed().as_secs_f64());
            println!("    steps executed: {reached:?}");
            println!("    mean loss by step: {:?}", by_step.iter().map(|(l, c)| format!("{:.2}", l / (*c).max(1) as f64)).collect::<Vec<_>>());
            by_step.iter_mut().for_each(|b| *b = (0.0, 0));
            reached.iter_mut().for_each(|r| *r = 0);
            let mut v: Vec<_> = hist.iter().collect();
            v.sort_by(|a, b| b.1.cmp(a.1));
            for (w, c) in v.iter().take(12) {
                println!("    {c:4}  {w}");
            }
            hist.clear();
            feas = 0;
            part = 0;
            loss = 0.0;
            used = 0;
            if (k + 1) % eval_every == 0 {
                report(&set, k + 1);
                if let Ok(path) = std::env::var("DIAG_SAVE") {
                    let ck = metatamp_tamp::learn::checkpoint::Checkpoint::capture(&d, &set, metatamp_tamp::learn::meta::Learner::ad(), (k + 1) as u64, serde_json::json!({"diag": task})).unwrap();
                    ck.save(std::path::Path::new(&path)).unwrap();
                }
            }
        }
    }
}

//! Learning specializers end to end on the tabletop domain: the trajectory
//! loss's gradient against finite differences, descent on it, determinism,
//! checkpoints (round trip, resume, refusals), subset selection, and the
//! in-process pipeline meta-train → adapt → evaluate.

use std::path::PathBuf;
use std::time::Duration;

use rand::SeedableRng;

use metatamp_plugin_api::MotionPlanner;
use metatamp_plugin_api::specializer::AdamConfig;
use metatamp_rrt_connect::RrtConnect;
use metatamp_specializer_native::NativeBackend;
use metatamp_tamp::eval::{EvalConfig, StrategySpec, evaluate};
use metatamp_learner_ad::AdLearn;
use metatamp_learner_ss::SubsetLearn;
use metatamp_tamp::learn::ad::AdConfig;
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::meta::{AdaptConfig, Learner, MetaConfig, MetaState, adapt, meta_learn_iteration};
use metatamp_tamp::learn::plan_t::{PlanTConfig, boltzmann, plan_t};
use metatamp_tamp::learn::specializers::{LearnedStrategy, SharedSpecializers, SpecializerSet};
use metatamp_tamp::learn::subset::{SubsetConfig, zero_one_loss};
use metatamp_tamp::learn::trajectory::{PlanTrace, accumulate_gradient, execute_assignment, trajectory_loss};
use metatamp_tamp::learn::{CoreServices, GradBuffer, LearnError, LearnRequest, LearnRule};
use metatamp_tamp::search::{SearchConfig, Searcher};
use metatamp_tamp::skeleton::SkeletonGenerator;
use metatamp_tamp::step::StepExecutor;
use metatamp_tamp::{Domain, Problem, generate};
use metatamp_world::SeededRng;

mod common;
use common::script_loss_domain;

fn domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    Domain::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn set(d: &Domain, n: usize, hidden: &[usize], seed: u64) -> SpecializerSet {
    let probe = generate(d, "train_cyl_wide", n, 0).unwrap_or_else(|e| panic!("{e}"));
    SpecializerSet::new(d, &probe, Box::new(NativeBackend::new()), "native", hidden, seed).unwrap_or_else(|e| panic!("{e}"))
}

/// Small PlanT settings. These tests train networks from scratch on the
/// kind-blind references, whose first plans are hardly ever feasible, so
/// they learn from PlanT's longest executed prefixes (`partial_plans`).
fn small_plan_t() -> PlanTConfig {
    PlanTConfig {
        n_plans: 2,
        n_skeletons: 1,
        partial_plans: true,
        exec: SearchConfig { timeout: Duration::from_secs(3), motion_restarts: 1, motion_iterations: 600, ..PlanTConfig::default().exec },
        ..PlanTConfig::default()
    }
}

fn all_params(s: &SpecializerSet) -> Vec<Vec<f64>> {
    s.all_nets().into_iter().map(|(a, i)| s.params(a, i).unwrap()).collect()
}

/// Executes the first skeleton with network 0 everywhere; the longest of a
/// few problems' traces (so the loss covers several steps).
fn some_trace(d: &Domain, s: &mut SpecializerSet, task: &str, n: usize) -> (Problem, PlanTrace) {
    let mut best: Option<(Problem, PlanTrace)> = None;
    for seed in 0..6 {
        let p = generate(d, task, n, seed).unwrap();
        let sk = SkeletonGenerator::new(d, &p).unwrap().next_skeleton().unwrap().unwrap();
        let assignment = vec![0; sk.steps.len()];
        let mut planner = RrtConnect::new(seed);
        let cfg = small_plan_t().exec;
        let mut exec = StepExecutor::new(d, &p, &cfg, seed, std::time::Instant::now()).unwrap();
        let t = execute_assignment(&mut exec, s, &sk, &assignment, &mut planner).unwrap();
        if best.as_ref().is_none_or(|(_, b)| t.steps.len() > b.steps.len()) {
            best = Some((p, t));
        }
    }
    best.unwrap()
}

#[test]
fn trajectory_loss_gradient_matches_finite_differences() {
    let d = script_loss_domain();
    // Random networks: the first set whose trace executes two steps or more.
    let (mut s, trace) = (0..20)
        .map(|seed| {
            let mut s = set(&d, 1, &[4], seed);
            let (_, t) = some_trace(&d, &mut s, "train_cyl_wide", 1);
            (s, t)
        })
        .find(|(_, t)| t.steps.len() >= 2)
        .expect("no set of 20 executed two steps");
    assert!(trace.steps.len() >= 2, "need a trace of at least two steps, got {}: {:?}", trace.steps.len(), trace.failure);
    let loss = trajectory_loss(&d, &mut s, &trace).unwrap();
    assert!(loss.value > 0.0, "untrained networks should violate some effect (loss {})", loss.value);
    s.backend_mut().zero_grad();
    let used = accumulate_gradient(&mut s, &loss.grads, 1.0).unwrap();
    let mut checked = 0;
    let mut nonzero = 0;
    for (a, i) in used {
        let id = s.net_id(a, i);
        let p0 = s.params(a, i).unwrap();
        let mut g = vec![0.0; p0.len()];
        s.backend().get_grad(id, &mut g).unwrap();
        // A spread of weights: first layer, hidden biases, output layer.
        for k in (0..p0.len()).step_by((p0.len() / 9).max(1)) {
            let h = 1e-6;
            let mut p = p0.clone();
            p[k] = p0[k] + h;
            s.set_params(a, i, &p).unwrap();
            let lp = trajectory_loss(&d, &mut s, &trace).unwrap().value;
            p[k] = p0[k] - h;
            s.set_params(a, i, &p).unwrap();
            let lm = trajectory_loss(&d, &mut s, &trace).unwrap().value;
            s.set_params(a, i, &p0).unwrap();
            let fd = (lp - lm) / (2.0 * h);
            assert!((fd - g[k]).abs() <= 1e-5 + 1e-4 * fd.abs().max(g[k].abs()), "net ({a},{i}) weight {k}: analytic {} vs central difference {fd}", g[k]);
            checked += 1;
            nonzero += usize::from(g[k].abs() > 1e-8);
        }
    }
    assert!(checked >= 9 && nonzero >= 3, "checked {checked} weights, {nonzero} with a nonzero gradient");
}

#[test]
fn descent_on_a_fixed_plan_reduces_the_trajectory_loss() {
    let d = script_loss_domain();
    let mut s = set(&d, 1, &[16], 5);
    let (_, trace) = some_trace(&d, &mut s, "train_cyl_wide", 1);
    let l0 = trajectory_loss(&d, &mut s, &trace).unwrap().value;
    let adam = AdamConfig { lr: 3e-3, ..AdamConfig::default() };
    for _ in 0..30 {
        let l = trajectory_loss(&d, &mut s, &trace).unwrap();
        let mut buf = GradBuffer::new();
        buf.push(&mut s, l.grads, 1000, &adam).unwrap();
        buf.flush(&mut s, &adam).unwrap();
    }
    let l1 = trajectory_loss(&d, &mut s, &trace).unwrap().value;
    assert!(l1 < 0.5 * l0, "30 Adam steps on L_τ: {l0} → {l1}");
}

#[test]
fn learned_strategy_offers_the_active_networks_within_bounds() {
    let d = domain();
    let mut s = set(&d, 2, &[8], 1);
    let p = generate(&d, "eval_mix_all", 2, 4).unwrap();
    let view = p.view();
    let args = vec![p.scene.objects[0].name.clone()];
    let ctx = metatamp_tamp::search::StepContext { domain: &d, operator: 0, args: &args, step: 0, state: &view, memo: None };
    use metatamp_tamp::ThetaStrategy;
    let c = LearnedStrategy { set: &mut s }.candidates(&ctx).unwrap();
    assert_eq!(c.iter().map(|c| c.label.as_str()).collect::<Vec<_>>(), ["net 0", "net 1", "net 2"]);
    let op = &d.operators[0];
    for cand in &c {
        for (k, v) in cand.theta.iter().enumerate() {
            assert!((op.params.lower[k]..=op.params.upper[k]).contains(v));
        }
    }
    s.set_active(0, &[false, true, false]).unwrap();
    let c = LearnedStrategy { set: &mut s }.candidates(&ctx).unwrap();
    assert_eq!(c.len(), 1);
    assert_eq!(c[0].source, metatamp_tamp::search::ThetaSourceKind::Learned(1));
    assert!(s.set_active(0, &[false, false, false]).is_err());
    // Features built for 2 objects refuse a 3-object state, saying why.
    let p3 = generate(&d, "eval_mix_all", 3, 4).unwrap();
    let v3 = p3.view();
    let ctx3 = metatamp_tamp::search::StepContext { domain: &d, operator: 0, args: &args, step: 0, state: &v3, memo: None };
    let e = LearnedStrategy { set: &mut s }.candidates(&ctx3).err().unwrap().to_string();
    assert!(e.contains("2 objects"), "{e}");
}

#[test]
fn boltzmann_anneals_to_the_best_plan() {
    let mut rng = SeededRng::seed_from_u64(0);
    let scores = [-3.0, -1.0, -2.0];
    assert_eq!(boltzmann(&scores, 0.0, &mut rng), 1);
    let mut counts = [0; 3];
    for _ in 0..3000 {
        counts[boltzmann(&scores, 1.0, &mut rng)] += 1;
    }
    // p ∝ e^-3, e^-1, e^-2 = 0.090, 0.665, 0.245
    assert!(counts[1] > 1800 && counts[0] > 150 && counts[2] > 550, "{counts:?}");
}

#[test]
fn plan_t_and_ad_learn_are_deterministic_and_move_only_used_networks() {
    // Kind-blind references: the tabletop's own bases are the hand-crafted
    // rules, whose plans at one object often have zero loss (nothing to learn).
    let d = script_loss_domain();
    let cfg = AdConfig { plan_t: small_plan_t(), batch: 8, ..AdConfig::default() };
    let run = || {
        let mut s = set(&d, 1, &[8], 11);
        let before = all_params(&s);
        let mut planner = RrtConnect::new(0);
        let mut rng = SeededRng::seed_from_u64(42);
        let (tasks, sub) = (["train_cyl_wide".to_string()], SubsetConfig::default());
        let req = LearnRequest { iterations: 2, clock: 1, problems: 1, subset_size: 1 };
        let stats = CoreServices::new(&d, &tasks, &mut s, &cfg, &sub, &mut planner, &mut rng).run(&mut AdLearn, &req).unwrap();
        let stepped: Vec<bool> = s.all_nets().into_iter().map(|(a, i)| s.steps_taken(a, i).unwrap() > 0).collect();
        (before, all_params(&s), stats, stepped)
    };
    let (b1, a1, st1, stepped) = run();
    let (_, a2, _, _) = run();
    assert_eq!(a1, a2, "same seed, different weights");
    assert!(st1.feasible + st1.partial > 0, "{st1:?}");
    // Only networks that took an Adam step or were re-initialised changed
    // (a stepped network whose samples all had zero gradient stays put).
    let moved = b1.iter().zip(&a1).filter(|(b, a)| b != a).count();
    assert!(stepped.iter().any(|s| *s) && moved >= 1, "nothing learned: {st1:?}");
    let unexplained = (0..b1.len()).filter(|&k| b1[k] != a1[k] && !stepped[k]).count();
    assert!(unexplained as u64 <= st1.reinitialized, "{unexplained} networks changed without a step: {st1:?}");
    // PlanT itself is deterministic given its RNG.
    let p = generate(&d, "train_cyl_wide", 1, 9).unwrap();
    let mut l = Vec::new();
    for _ in 0..2 {
        // A fresh set each time: PlanT may re-initialise untrained networks.
        let mut s = set(&d, 1, &[8], 11);
        let mut rng = SeededRng::seed_from_u64(5);
        let pi = plan_t(&d, &p, &mut s, Some(0), &small_plan_t(), &mut RrtConnect::new(0), &mut rng).unwrap().unwrap();
        l.push((pi.loss.value, pi.trace.steps.iter().map(|s| s.net).collect::<Vec<_>>()));
    }
    assert_eq!(l[0], l[1]);
}

fn meta_cfg(d: &Domain, learner: Learner) -> MetaConfig {
    let mut c = MetaConfig::new(d, learner, 1, 7);
    c.train_tasks = vec!["train_cyl_wide".into(), "train_cyl_thin".into()];
    c.inner_iters = 1;
    c.n_grad_est = 1;
    c.ss_batch = 1;
    c.ad = AdConfig { plan_t: small_plan_t(), batch: 8, ..AdConfig::default() };
    c.subset = SubsetConfig { search: SearchConfig { timeout: Duration::from_millis(800), max_effort: Some(8), record_attempts: false, ..SearchConfig::default() }, ..SubsetConfig::default() };
    c
}

#[test]
fn meta_learning_resumed_from_a_checkpoint_matches_the_uninterrupted_run() {
    let d = domain();
    let cfg = meta_cfg(&d, Learner::ad());
    let mut planner = RrtConnect::new(0);
    let mut full = MetaState { set: set(&d, 1, &[8], 7), iteration: 0 };
    for _ in 0..2 {
        meta_learn_iteration(&d, &cfg, &mut full, &mut AdLearn, &mut planner).unwrap();
    }
    let mut half = MetaState { set: set(&d, 1, &[8], 7), iteration: 0 };
    meta_learn_iteration(&d, &cfg, &mut half, &mut AdLearn, &mut planner).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.json");
    Checkpoint::capture(&d, &half.set, Learner::ad(), half.iteration, serde_json::json!({})).unwrap().save(&path).unwrap();
    drop(half);
    let ck = Checkpoint::load(&path).unwrap();
    let mut resumed = MetaState { set: ck.restore(&path, &d, Box::new(NativeBackend::new())).unwrap(), iteration: ck.iteration };
    meta_learn_iteration(&d, &cfg, &mut resumed, &mut AdLearn, &mut planner).unwrap();
    assert_eq!(all_params(&full.set), all_params(&resumed.set));
    for (a, i) in full.set.all_nets() {
        assert_eq!(full.set.optimizer_state(a, i).unwrap(), resumed.set.optimizer_state(a, i).unwrap());
    }
    assert!(full.set.all_nets().iter().any(|&(a, i)| full.set.steps_taken(a, i).unwrap() > 0), "meta-training stepped no network");
}

/// `MetaConfig::inner_keep_optimizer`: the inner `Learn` on `W_j` starts
/// from `W`'s Adam state instead of fresh moments, which changes the inner
/// steps once `W` has stepped (and so the outer step); each is deterministic.
#[test]
fn the_inner_learn_continues_the_outer_adam_state_only_when_told() {
    let d = domain();
    let run = |keep: bool| {
        let cfg = MetaConfig { inner_keep_optimizer: keep, ..meta_cfg(&d, Learner::ad()) };
        let mut st = MetaState { set: set(&d, 1, &[8], 7), iteration: 0 };
        let mut planner = RrtConnect::new(0);
        for _ in 0..4 {
            meta_learn_iteration(&d, &cfg, &mut st, &mut AdLearn, &mut planner).unwrap();
        }
        all_params(&st.set)
    };
    let (fresh, kept) = (run(false), run(true));
    assert_ne!(fresh, kept, "continuing W's Adam state changed nothing in 4 MetaLearn iterations");
    assert_eq!(kept, run(true), "same seed, same weights");
}

#[test]
fn checkpoints_round_trip_and_refuse_what_does_not_fit() {
    let d = domain();
    let mut s = set(&d, 2, &[6], 9);
    s.set_active(2, &[false, false, true]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.json");
    let ck = Checkpoint::capture(&d, &s, Learner::ss(), 4, serde_json::json!({"k": 1})).unwrap();
    ck.save(&path).unwrap();
    assert!(!dir.path().join("s.json.tmp").exists());
    let back = Checkpoint::load(&path).unwrap();
    assert_eq!(back, ck);
    let r = back.restore(&path, &d, Box::new(NativeBackend::new())).unwrap();
    assert_eq!(all_params(&r), all_params(&s));
    assert_eq!(r.masks(), s.masks());

    let refused = |text: String, what: &str| {
        let p = dir.path().join(format!("{what}.json"));
        std::fs::write(&p, text).unwrap();
        let e = match Checkpoint::load(&p) {
            Err(e) => e.to_string(),
            Ok(ck) => match ck.restore(&p, &d, Box::new(NativeBackend::new())) {
                Err(e) => e.to_string(),
                Ok(_) => panic!("{what}: accepted"),
            },
        };
        assert!(e.contains(&p.display().to_string()), "{what}: error does not name the file: {e}");
        e
    };
    let json = std::fs::read_to_string(&path).unwrap();
    let e = refused(json[..json.len() / 2].to_string(), "truncated");
    assert!(e.contains("corrupt"), "{e}");
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["version"] = 99.into();
    assert!(refused(v.to_string(), "version").contains("version 99"));
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["domain_hash"] = 1.into();
    assert!(refused(v.to_string(), "hash").contains("hash"));
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["n_objects"] = 3.into();
    assert!(refused(v.to_string(), "shape").contains("needs"));
}

/// A warm start at more objects: on the features of a real three-object
/// state, every widened network computes what the two-object network computes
/// on the same state without the third object's block (whose weights start
/// at zero); weights are copied, moments fresh; and the refusals say what to do.
#[test]
fn warm_start_at_more_objects_keeps_each_networks_function() {
    let d = domain();
    let mut small = set(&d, 2, &[6, 4], 3);
    small.set_active(1, &[true, false, true]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two.json");
    Checkpoint::capture(&d, &small, Learner::ad(), 7, serde_json::Value::Null).unwrap().save(&path).unwrap();
    let ck = Checkpoint::load(&path).unwrap();
    // tabletop's features: hand (5), base (3), ?o (9), each object (9), …
    let at = 17 + 9 * 2;
    let mut big = ck.warm_start(&path, &d, Box::new(NativeBackend::new()), "native", 3, 11, Some(at)).unwrap();
    assert_eq!(big.n_objects, 3);
    assert_eq!(big.masks(), small.masks());
    let p3 = generate(&d, "train_cyl_wide", 3, 5).unwrap();
    let view = p3.view();
    let args = vec![p3.scene.objects[1].name.clone()];
    for (a, i) in big.all_nets() {
        let x3 = big.features(&d, a, &view, &args, 0).unwrap();
        assert_eq!(x3.len(), big.spec(a).inputs);
        let mut x2 = x3.clone();
        x2.drain(at..at + 9);
        assert_eq!(x2.len(), small.spec(a).inputs);
        // Equal up to the summation order of a longer dot product.
        let (y3, y2) = (big.forward(a, i, &x3).unwrap(), small.forward(a, i, &x2).unwrap());
        assert!(y3.iter().zip(&y2).all(|(u, v)| (u - v).abs() <= 1e-12 * (1.0 + v.abs())), "network {a}[{i}]: {y3:?} against {y2:?}");
        assert_eq!(big.steps_taken(a, i).unwrap(), 0, "fresh moments");
    }
    let e = ck.warm_start(&path, &d, Box::new(NativeBackend::new()), "native", 3, 11, None).unwrap_err().to_string();
    assert!(e.contains(&path.display().to_string()) && e.contains("--warm-start-inputs-at"), "{e}");
    let e = ck.warm_start(&path, &d, Box::new(NativeBackend::new()), "native", 1, 11, Some(0)).unwrap_err().to_string();
    assert!(e.contains("narrower"), "{e}");
    // The same object count needs no place and copies the weights exactly.
    let same = ck.warm_start(&path, &d, Box::new(NativeBackend::new()), "native", 2, 11, None).unwrap();
    assert_eq!(all_params(&same), all_params(&small));
}

#[test]
fn migration_follows_edits_that_keep_what_the_networks_see_and_refuses_the_rest() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    let src = std::fs::read_to_string(&path).unwrap();
    let load = |text: &str, file: &str| Domain::load_str(text, file, path.parent().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    let d = domain();
    let s = set(&d, 2, &[6], 4);
    let ck = Checkpoint::capture(&d, &s, Learner::ad(), 12, serde_json::json!({"k": 1})).unwrap();
    let ck_path = PathBuf::from("trained.json");
    // A comment changes no network input.
    let edited = load(&format!("// edited after training\n{src}"), "edited.rhai");
    assert_ne!(edited.source_hash, d.source_hash);
    assert!(ck.restore(&ck_path, &edited, Box::new(NativeBackend::new())).is_err(), "the hash ties a checkpoint to its script");
    let (m, report) = ck.migrate(&ck_path, &d, &edited, 2).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((m.domain_hash, &m.networks), (edited.source_hash, &ck.networks));
    assert_eq!(m.settings["k"], 1);
    assert_eq!(m.settings["migrated"][0]["to_file"], "edited.rhai");
    assert!(report.tasks == d.tasks.len() && report.problems == 2 * d.tasks.len() && report.feature_calls > 0 && report.base_calls > 0, "{report:?}");
    let back = m.restore(&ck_path, &edited, Box::new(NativeBackend::new())).unwrap();
    assert_eq!(all_params(&back), all_params(&s));
    // Refused: the wrong old script, nothing to do, and edits the networks would see.
    let err = |r: Result<(Checkpoint, metatamp_tamp::learn::checkpoint::Migration), LearnError>| r.map(|_| ()).unwrap_err().to_string();
    assert!(err(ck.migrate(&ck_path, &edited, &d, 2)).contains("was trained on a script with source hash"));
    assert!(err(ck.migrate(&ck_path, &d, &d, 2)).contains("nothing to migrate"));
    let feature = "f += [s.held_index() * 1.0];";
    assert!(src.contains(feature), "the test expects `{feature}` in tabletop.rhai");
    let scaled = load(&src.replacen(feature, "f += [s.held_index() * 2.0];", 1), "scaled.rhai");
    let e = err(ck.migrate(&ck_path, &d, &scaled, 2));
    assert!(e.contains("`features` of") && e.contains("the networks would see other inputs"), "{e}");
    let bound = "let pose_upper = [1.2, 1.2, 0.8, 3.1416, 1.7708];";
    assert!(src.contains(bound), "the test expects `{bound}` in tabletop.rhai");
    let widened = load(&src.replacen(bound, "let pose_upper = [1.3, 1.2, 0.8, 3.1416, 1.7708];", 1), "widened.rhai");
    let e = err(ck.migrate(&ck_path, &d, &widened, 2));
    assert!(e.contains("operator `moveToGrasp` (#0): `params` changed"), "{e}");
}

#[test]
fn subset_selection_picks_one_network_per_operator() {
    let d = domain();
    let mut s = set(&d, 1, &[4], 2);
    let p = generate(&d, "train_cyl_wide", 1, 1).unwrap();
    let cfg = SubsetConfig { search: SearchConfig { timeout: Duration::from_millis(500), max_effort: Some(6), record_attempts: false, ..SearchConfig::default() }, ..SubsetConfig::default() };
    let mut rng = SeededRng::seed_from_u64(0);
    let (tasks, ad) = (["train_cyl_wide".to_string()], AdConfig::default());
    let req = LearnRequest { iterations: 0, clock: 0, problems: 1, subset_size: 1 };
    let mut planner = RrtConnect::new(0);
    let st = CoreServices::new(&d, &tasks, &mut s, &ad, &cfg, &mut planner, &mut rng).run(&mut SubsetLearn, &req).unwrap();
    assert_eq!(st.combinations, 27);
    let masks = s.masks().to_vec();
    for (a, m) in masks.iter().enumerate() {
        assert_eq!(m.iter().filter(|b| **b).count(), 1, "operator {a}: {m:?}");
    }
    assert!((0.0..=1.0).contains(&st.subset_loss));
    // The search then only offers the chosen networks.
    let search = SearchConfig { timeout: Duration::from_millis(500), max_effort: Some(6), ..SearchConfig::default() };
    let mut planner = RrtConnect::new(0);
    let mut strategy = LearnedStrategy { set: &mut s };
    let out = Searcher { domain: &d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &search, stop: None }.run().unwrap();
    for a in &out.attempts {
        let (op, _) = d.operator(&a.operator).unwrap();
        let i: usize = a.candidate.trim_start_matches("net ").parse().unwrap();
        assert!(masks[op][i], "{} used net {i}", a.operator);
    }
}

/// The graded `L_S`: the 0-1 count less half a problem's worth of how far
/// the failed searches got (each search's own `progress`), never below the
/// count of one fewer failure; a solved search has progress 1; under a bound
/// that is passed the count alone is returned.
#[test]
fn graded_subset_loss_breaks_ties_by_how_far_failed_searches_got() {
    let d = domain();
    let mut s = set(&d, 2, &[4], 5);
    let problems: Vec<Problem> = (0..4).map(|k| generate(&d, "train_cyl_wide", 2, 40 + k).unwrap()).collect();
    let search = SearchConfig { timeout: Duration::from_millis(800), max_effort: Some(8), record_attempts: false, ..SearchConfig::default() };
    let mut planner = RrtConnect::new(0);
    let binary = zero_one_loss(&d, &problems, &mut s, &search, false, &mut planner, None, None).unwrap();
    let graded = zero_one_loss(&d, &problems, &mut s, &search, true, &mut planner, None, None).unwrap();
    // The same searches, one by one, as `zero_one_loss` seeds them.
    let (mut failed, mut got) = (0.0, 0.0);
    for p in &problems {
        planner.set_seed(p.seed ^ 0x5eed);
        let cfg = SearchConfig { seed: p.seed, ..search.clone() };
        let mut strategy = LearnedStrategy { set: &mut s };
        let out = Searcher { domain: &d, problem: p, planner: &mut planner, strategy: &mut strategy, config: &cfg, stop: None }.run().unwrap();
        assert!((0.0..=1.0).contains(&out.stats.progress));
        if !out.solved() {
            failed += 1.0;
            got += out.stats.progress;
        }
    }
    let n = problems.len() as f64;
    assert_eq!(binary, failed / n);
    assert!(failed > 0.0, "the untrained set should fail some of these problems");
    assert!(got > 0.0, "no failed search got anywhere: the tie-break is not exercised");
    assert!((graded - (failed - 0.5 * got / failed) / n).abs() < 1e-12, "graded {graded}, binary {binary}, progress {got}");
    assert!(graded < binary && graded >= (failed - 0.5) / n);
    // A bound already passed: the count, no tie-break.
    let bounded = zero_one_loss(&d, &problems, &mut s, &search, true, &mut planner, Some(0), None).unwrap();
    assert!(bounded >= 1.0 / n && (bounded * n).fract() == 0.0, "{bounded}");
    // A solved search has progress 1.
    let p = generate(&d, "eval_cyl_mid", 1, 0).unwrap();
    let cfg = SearchConfig { timeout: Duration::from_secs(10), seed: 0, ..SearchConfig::default() };
    let out = Searcher { domain: &d, problem: &p, planner: &mut RrtConnect::new(0), strategy: &mut metatamp_tamp::Handcrafted, config: &cfg, stop: None }.run().unwrap();
    assert!(out.solved());
    assert_eq!(out.stats.progress, 1.0);
}

#[test]
fn pipeline_meta_train_adapt_evaluate() -> Result<(), LearnError> {
    let d = domain();
    for learner in [Learner::ad(), Learner::ss()] {
        let cfg = meta_cfg(&d, learner.clone());
        let mut planner = RrtConnect::new(0);
        let mut st = MetaState { set: set(&d, 1, &[8], 7), iteration: 0 };
        let mut rule: Box<dyn LearnRule> = if learner == Learner::ad() { Box::new(AdLearn) } else { Box::new(SubsetLearn) };
        let stats = meta_learn_iteration(&d, &cfg, &mut st, rule.as_mut(), &mut planner)?;
        assert_eq!(st.iteration, 1);
        assert!(stats.test_plans <= 1);
        let acfg = AdaptConfig { learner: learner.clone(), batches: 1, batch_samples: 4, ss_batch: 1, ad: AdConfig { batch: 4, ..cfg.ad.clone() }, subset: cfg.subset.clone(), seed: 1, keep_optimizer: false };
        adapt(&d, "eval_cyl_mid", &mut st.set, &acfg, rule.as_mut(), &mut planner)?;
        if learner == Learner::ss() {
            assert!(st.set.masks().iter().all(|m| m.iter().filter(|b| **b).count() == 1));
        }
        let ecfg = EvalConfig {
            tasks: vec!["eval_cyl_mid".into()],
            n_objects: 1,
            problems: 2,
            seed: 0,
            search: SearchConfig { timeout: Duration::from_secs(2), max_effort: Some(15), record_attempts: false, ..SearchConfig::default() },
            validation_refinement: 0.25,
        };
        let spec = StrategySpec::Learned { set: SharedSpecializers::new(st.set) };
        let make = || -> Result<Box<dyn metatamp_plugin_api::MotionPlanner>, String> { Ok(Box::new(RrtConnect::new(0))) };
        let report = evaluate(&d, &ecfg, &spec, "rrt-connect", &make, &|_, _| {}, None).map_err(LearnError::Setup)?;
        assert_eq!(report.problems, 2);
        assert_eq!(report.strategy, "learned");
        for r in &report.results {
            assert!(r.error.is_none(), "{:?}", r.error);
        }
        assert_eq!(report.validator_rejections, 0);
    }
    Ok(())
}

/// Learning works end to end: single-task AD from the paper-form networks
/// (random initialisation, paper-sized) on one-object problems, with the
/// paper's execution semantics, learns specializers that solve (validated)
/// problems the untrained ones do not.
#[test]
fn ad_learn_from_scratch_solves_one_object_problems() -> Result<(), LearnError> {
    let d = script_loss_domain();
    let ecfg = EvalConfig {
        tasks: vec!["eval_cyl_mid".into()],
        n_objects: 1,
        problems: 10,
        seed: 0,
        search: SearchConfig { timeout: Duration::from_secs(10), max_effort: Some(15), record_attempts: false, ..SearchConfig::default() },
        validation_refinement: 0.125,
    };
    let make = || -> Result<Box<dyn metatamp_plugin_api::MotionPlanner>, String> { Ok(Box::new(RrtConnect::new(0))) };
    let solved = |s: &SpecializerSet| -> Result<usize, LearnError> {
        let spec = StrategySpec::Learned { set: SharedSpecializers::new(s.try_clone()?) };
        let r = evaluate(&d, &ecfg, &spec, "rrt-connect", &make, &|_, _| {}, None).map_err(LearnError::Setup)?;
        assert_eq!(r.validator_rejections, 0);
        Ok(r.solved)
    };
    let mut s = set(&d, 1, &metatamp_tamp::learn::specializers::PAPER_HIDDEN, 0);
    let before = solved(&s)?;
    // About 1200 AD-Learn iterations (480 batches · 1 sample · 10 networks / 4
    // steps) with the defaults: batch 1, lr 1e-3, partial plans.
    let acfg = AdaptConfig { learner: Learner::ad(), batches: 480, batch_samples: AdConfig::default().batch, ss_batch: 1, ad: AdConfig::default(), subset: SubsetConfig::default(), seed: 0, keep_optimizer: false };
    let stats = adapt(&d, "eval_cyl_mid", &mut s, &acfg, &mut AdLearn, &mut RrtConnect::new(0))?.stats;
    assert!(stats.feasible >= 10, "{stats:?}");
    let after = solved(&s)?;
    assert!(after >= 3 && after > before, "solved {before}/10 before AD, {after}/10 after ({stats:?})");
    Ok(())
}

/// A rule that draws one problem and asks for plans of made-up ids.
struct BadIds;

impl LearnRule for BadIds {
    fn name(&self) -> &str {
        "bad-ids"
    }
    fn learn(&mut self, s: &mut dyn metatamp_tamp::learn::LearnerServices, _: &LearnRequest) -> Result<metatamp_tamp::learn::LearnStats, metatamp_tamp::learn::LearnerError> {
        let p = s.sample_problem(metatamp_plugin_api::ProblemSplit::Train)?;
        assert!(s.accumulate_gradient(7).unwrap_err().message.contains("unknown plan id 7"));
        s.plan_t(p + 5, None, 0)?;
        unreachable!("plan_t accepted an unknown problem id")
    }
}

#[test]
fn learner_services_report_the_typed_error_behind_a_failure() {
    let d = domain();
    let mut s = set(&d, 1, &[4], 0);
    let (ad, sub) = (AdConfig::default(), SubsetConfig::default());
    let req = LearnRequest { iterations: 1, clock: 0, problems: 1, subset_size: 1 };
    let mut rng = SeededRng::seed_from_u64(0);
    let mut planner = RrtConnect::new(0);
    // The learner's own refusal: named after the learner.
    let e = CoreServices::new(&d, &["train_cyl_wide".to_string()], &mut s, &ad, &sub, &mut planner, &mut rng).run(&mut BadIds, &req).unwrap_err();
    assert!(matches!(&e, LearnError::Learner { learner, message } if learner == "bad-ids" && message.contains("unknown problem id 5")), "{e:?}");
    // A service's typed error (here the domain's: no such task) comes back as itself.
    let e = CoreServices::new(&d, &["no_such_task".to_string()], &mut s, &ad, &sub, &mut planner, &mut rng).run(&mut AdLearn, &req).unwrap_err();
    assert!(matches!(e, LearnError::Script(_)), "{e:?}");
    assert!(e.to_string().contains("no_such_task"), "{e}");
}

/// AD deployment continues from the Adam moments training left (their step
/// count goes on from where it was) unless `reset_optimizer` asks for fresh
/// ones; both are deterministic.
#[test]
fn deployment_keeps_the_trained_adam_moments_unless_told_to_reset() -> Result<(), LearnError> {
    let d = script_loss_domain();
    let ad = AdConfig { plan_t: small_plan_t(), batch: 4, ..AdConfig::default() };
    // A set whose networks have taken Adam steps: 20 AD-Learn iterations.
    let mut trained = set(&d, 1, &[8], 5);
    {
        let mut planner = RrtConnect::new(0);
        let mut rng = SeededRng::seed_from_u64(5);
        let tasks = ["train_cyl_wide".to_string()];
        let req = LearnRequest { iterations: 20, clock: 1, problems: 1, subset_size: 1 };
        CoreServices::new(&d, &tasks, &mut trained, &ad, &SubsetConfig::default(), &mut planner, &mut rng).run(&mut AdLearn, &req)?;
    }
    let steps = |s: &SpecializerSet| -> Vec<f64> { s.all_nets().into_iter().map(|(a, i)| s.optimizer_state(a, i).unwrap()[0]).collect() };
    let before = steps(&trained);
    assert!(before.iter().any(|t| *t > 0.0), "training took no Adam step: {before:?}");
    let deploy = |reset: bool| -> Result<SpecializerSet, LearnError> {
        let mut s = trained.try_clone()?;
        let acfg = AdaptConfig { learner: Learner::ad(), batches: 2, batch_samples: ad.batch, ss_batch: 1, ad: ad.clone(), subset: SubsetConfig::default(), seed: 1, keep_optimizer: !reset };
        adapt(&d, "eval_cyl_mid", &mut s, &acfg, &mut AdLearn, &mut RrtConnect::new(0))?;
        Ok(s)
    };
    let (kept, fresh) = (deploy(false)?, deploy(true)?);
    let (tk, tf) = (steps(&kept), steps(&fresh));
    for k in 0..before.len().min(tk.len()) {
        assert!(tk[k] >= before[k], "network {k}: kept moments restarted ({} -> {})", before[k], tk[k]);
    }
    // With fresh moments a network's count is only its deployment steps.
    assert!(tk.iter().zip(&tf).any(|(k, f)| k > f), "kept {tk:?} vs fresh {tf:?}");
    assert!(tk.iter().sum::<f64>() > tf.iter().sum::<f64>());
    let all = |s: &SpecializerSet| -> Vec<Vec<f64>> { s.all_nets().into_iter().map(|(a, i)| s.params(a, i).unwrap()).collect() };
    assert_eq!(all(&kept), all(&deploy(false)?), "same seed, same deployment");
    Ok(())
}

#[test]
fn failure_lessons_add_the_failing_steps_gradient_and_leave_the_plan_alone() {
    // Three cylinders: of the plans PlanT draws, some fail (an arm in a
    // neighbour, no motion) and some are feasible (the residual form starts
    // on the hand-crafted rules, so some plans are feasible untrained).
    let d = common::residual_domain();
    let draw = |p: &Problem, w: f64| {
        let mut s = set(&d, 3, &[8], 11);
        let cfg = PlanTConfig { n_plans: 4, max_reinit_rounds: 0, failure_weight: w, ..small_plan_t() };
        let mut rng = SeededRng::seed_from_u64(3);
        plan_t(&d, p, &mut s, Some(0), &cfg, &mut RrtConnect::new(0), &mut rng).unwrap()
    };
    let mut checked = false;
    for seed in 0..12 {
        let p = generate(&d, "eval_cyl_mid", 3, seed).unwrap();
        let (Some(paper), Some(one), Some(two)) = (draw(&p, 0.0), draw(&p, 1.0), draw(&p, 2.0)) else { continue };
        assert_eq!(paper.lessons, 0, "weight 0 is the paper's PlanT");
        assert_eq!(paper.loss.grads.len(), paper.trace.steps.len());
        if !one.complete || one.lessons == 0 {
            continue;
        }
        // The returned plan and its score do not depend on the weight ...
        assert_eq!((one.loss.value, one.scored), (paper.loss.value, paper.scored));
        assert_eq!(one.trace.steps.iter().map(|s| s.net).collect::<Vec<_>>(), paper.trace.steps.iter().map(|s| s.net).collect::<Vec<_>>());
        let n = one.trace.steps.len();
        assert_eq!(one.loss.grads.len(), n + one.lessons);
        for (a, b) in one.loss.grads[..n].iter().zip(&paper.loss.grads) {
            assert_eq!(a.grad_y, b.grad_y);
        }
        // ... the lessons are the failing steps' gradients, scaled by it.
        assert_eq!(two.lessons, one.lessons);
        for (g1, g2) in one.loss.grads[n..].iter().zip(&two.loss.grads[n..]) {
            assert!(g1.grad_y.iter().any(|v| *v != 0.0), "a lesson without gradient: {:?}", g1.grad_y);
            for (x1, x2) in g1.grad_y.iter().zip(&g2.grad_y) {
                assert!((2.0 * x1 - x2).abs() <= 1e-12 * x2.abs().max(1.0), "{x1} vs {x2}");
            }
        }
        checked = true;
        break;
    }
    assert!(checked, "no 3-cylinder problem among 12 drew both a feasible plan and a failing one");
}

/// Resetting Adam's moments (MetaLearn's inner `Learn`, deployment) does not
/// make a trained network look fresh: PlanT's "randomly initialize more
/// specializers" may re-draw only networks that never stepped (measured
/// before the fix: MetaLearn AD at 1 object, 1500 iterations, solve 0 %, every
/// network's θ unreachable, because each inner loop re-drew trained networks).
/// A copy's re-draws replay on the original with the same seeds.
#[test]
fn reset_moments_keep_trained_networks_from_being_redrawn() -> Result<(), LearnError> {
    let d = domain();
    let mut s = set(&d, 1, &[8], 3);
    let nets = s.all_nets();
    let (a, i) = nets[0];
    let (b, j) = nets[1];
    // Step network (a, i) once.
    let x = vec![0.1; s.spec(a).inputs];
    let mut y = vec![0.0; s.spec(a).outputs];
    let id = s.net_id(a, i);
    s.backend_mut().zero_grad();
    s.backend_mut().forward(id, &x, 1, &mut y).unwrap();
    s.backend_mut().backward(id, &vec![1.0; y.len()]).unwrap();
    s.backend_mut().step(&[id], &AdamConfig::default()).unwrap();
    assert!(s.ever_trained(a, i)? && !s.ever_trained(b, j)?);
    s.reset_optimizer()?;
    assert_eq!(s.steps_taken(a, i)?, 0);
    assert!(s.ever_trained(a, i)?, "a reset of the moments forgot that the network was trained");
    assert!(!s.ever_trained(b, j)?);
    // The record survives a checkpoint.
    let ck = Checkpoint::capture(&d, &s, Learner::ad(), 0, serde_json::Value::Null)?;
    let dir = std::env::temp_dir().join(format!("metatamp-trained-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ck.json");
    ck.save(&path).unwrap();
    let back = Checkpoint::load(&path).unwrap().restore(&path, &d, Box::new(NativeBackend::new())).unwrap();
    assert!(back.ever_trained(a, i)? && !back.ever_trained(b, j)?);
    // Replaying a copy's re-draws gives the original the same networks.
    let mut copy = s.try_clone()?;
    copy.reinitialize(b, j)?;
    copy.reinitialize(a, i)?;
    assert!(!copy.ever_trained(a, i)?);
    assert_eq!(s.replay_reinitializations(&copy)?, 2);
    assert_eq!(all_params(&s), all_params(&copy));
    assert_eq!(s.replay_reinitializations(&copy)?, 0, "replayed twice");
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}

/// PlanT's per-step choice (`PlanTConfig::per_step`): at T = 0 the network
/// kept at step 0 is the one whose proposal, executed from the initial
/// state, has the least effects' loss among its motion-feasible siblings,
/// and the same seed gives the same plan.
#[test]
fn per_step_choice_keeps_the_least_loss_proposal() {
    use metatamp_tamp::learn::trajectory::{execute_per_step, step_loss};
    let d = script_loss_domain();
    let p = generate(&d, "train_cyl_wide", 1, 4).unwrap();
    let sk = SkeletonGenerator::new(&d, &p).unwrap().next_skeleton().unwrap().unwrap();
    let cfg = small_plan_t().exec;
    let run = |s: &mut SpecializerSet| {
        let mut exec = StepExecutor::new(&d, &p, &cfg, 3, std::time::Instant::now()).unwrap();
        execute_per_step(&mut exec, s, &sk, 0.0, &mut SeededRng::seed_from_u64(8), &mut RrtConnect::new(1)).unwrap()
    };
    let mut s = set(&d, 1, &[8], 21);
    let trace = run(&mut s);
    assert!(!trace.steps.is_empty());
    let chosen = trace.steps[0].net;
    // Every sibling's proposal at step 0, executed alone.
    let a = sk.steps[0].operator;
    let mut losses = Vec::new();
    for net in s.active_indices(a) {
        let mut assignment = vec![0; sk.steps.len()];
        assignment[0] = net;
        let one = metatamp_tamp::skeleton::Skeleton { steps: sk.steps[..1].into() };
        let mut exec = StepExecutor::new(&d, &p, &cfg, 3, std::time::Instant::now()).unwrap();
        let t = execute_assignment(&mut exec, &mut s, &one, &assignment[..1], &mut RrtConnect::new(1)).unwrap();
        if t.complete() {
            losses.push((net, step_loss(&d, &mut s, &t.steps[0]).unwrap().0));
        }
    }
    assert!(s.active_indices(a).len() >= 2, "the operator needs siblings for a choice");
    if let Some(best) = losses.iter().map(|(_, l)| *l).reduce(f64::min) {
        let mine = losses.iter().find(|(n, _)| *n == chosen).map(|(_, l)| *l);
        assert_eq!(mine, Some(best), "chose net {chosen}, losses {losses:?}");
    }
    let again = run(&mut s);
    assert_eq!(trace.steps.iter().map(|t| t.net).collect::<Vec<_>>(), again.steps.iter().map(|t| t.net).collect::<Vec<_>>());
}

/// PlanT's draws keep each state's features in a memo: the same
/// assignments executed with and without it give the same features and θ
/// at every step, and a second assignment, which reaches other states,
/// gets its own features, not the first one's.
#[test]
fn a_feature_memo_changes_no_executed_plan() {
    use metatamp_tamp::step::StepMemo;
    let d = domain();
    let cfg = small_plan_t().exec;
    // Runs networks 0…0, 1…1 (0 where an operator has one), 0…0 on one
    // executor, as PlanT's draws do.
    let run = |p: &Problem, s: &mut SpecializerSet, memo: Option<&StepMemo>| {
        let sk = SkeletonGenerator::new(&d, p).unwrap().next_skeleton().unwrap().unwrap();
        let mut exec = StepExecutor::new(&d, p, &cfg, 77, std::time::Instant::now()).unwrap();
        exec.memo = memo;
        let mut planner = RrtConnect::new(3);
        [0, 1, 0]
            .iter()
            .map(|&net| {
                let a: Vec<usize> = sk.steps.iter().map(|st| net.min(s.active_indices(st.operator).len() - 1)).collect();
                let t = execute_assignment(&mut exec, s, &sk, &a, &mut planner).unwrap();
                t.steps.iter().map(|st| (st.features.iter().chain(&st.theta).map(|v| v.to_bits()).collect::<Vec<_>>(), st.q.iter().map(|v| v.to_bits()).collect::<Vec<_>>())).collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    // Random networks: the first set whose two assignments both execute
    // their first step (so step 1 is reached from two different states).
    let mut compared = 0;
    for seed in 0..40 {
        let p = generate(&d, "train_cyl_wide", 1, seed).unwrap();
        let mut s = set(&d, 1, &[4], seed);
        let memo = StepMemo::caching();
        let with = run(&p, &mut s, Some(&memo));
        if with[0].len() < 2 || with[1].len() < 2 {
            continue;
        }
        assert_ne!(with[0][1], with[1][1], "the two assignments should reach different states at step 1");
        assert_eq!(with, run(&p, &mut s, None), "seed {seed}: the memo changed an executed plan");
        compared += 1;
        if compared == 2 {
            return;
        }
    }
    panic!("only {compared} of 40 sets executed two steps with both assignments");
}

//! The learners as LOADED plugins (`libmetatamp_learner_ad`, `_ss`,
//! `_greedy_ss`): the
//! same seed gives the same weights bit for bit through the library boundary
//! as in process, loading errors say what exists and what is wrong, and
//! `meta-train --learner ad|ss` runs end to end through the binary.
//!
//! `cargo test -p metatamp-core` builds the plugins (dev-dependencies) into
//! `target/<profile>/deps/`, where the loader looks next to test binaries.
//! Only the AD crate is linked in process (as the reference): every plugin
//! rlib exports the same C declaration symbol, so two would clash here.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use metatamp::learner::{LearnerPluginError, find_learner_plugin, open_learner};
use metatamp::plugin::{PluginError, find_planner_plugin, open_planner};
use metatamp::specializer::open_backend;
use metatamp_learner_ad::AdLearn;
use metatamp_plugin_api::{LearnRule, MotionPlanner, PlannerParams};
use metatamp_tamp::learn::ad::AdConfig;
use metatamp_tamp::learn::meta::{AdaptConfig, Learner, MetaConfig, MetaState, adapt, meta_learn_iteration};
use metatamp_tamp::learn::plan_t::PlanTConfig;
use metatamp_tamp::learn::specializers::SpecializerSet;
use metatamp_tamp::learn::subset::SubsetConfig;
use metatamp_tamp::search::SearchConfig;
use metatamp_tamp::{Domain, generate};

fn domain_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../domains/tabletop.rhai")
}

/// The tabletop domain as shipped: the paper-form networks (one kind-blind
/// frame per operator, random initialisation), so two MetaLearn iterations
/// move the weights.
fn domain() -> Domain {
    Domain::load(&domain_path()).unwrap_or_else(|e| panic!("{e}"))
}

fn set(d: &Domain, seed: u64) -> SpecializerSet {
    let probe = generate(d, "train_cyl_wide", 1, 0).unwrap_or_else(|e| panic!("{e}"));
    let backend = open_backend("native", &[]).unwrap_or_else(|e| panic!("{e}"));
    SpecializerSet::new(d, &probe, backend, "native", &[8], seed).unwrap_or_else(|e| panic!("{e}"))
}

fn planner() -> Box<dyn MotionPlanner> {
    open_planner("rrt-connect", &PlannerParams::default(), 0, &[]).unwrap_or_else(|e| panic!("{e}"))
}

fn learner(name: &str) -> Box<dyn LearnRule> {
    open_learner(name, &[]).unwrap_or_else(|e| panic!("{e}"))
}

fn meta_cfg(d: &Domain, learner: Learner, seed: u64) -> MetaConfig {
    let mut c = MetaConfig::new(d, learner, 1, seed);
    c.train_tasks = vec!["train_cyl_wide".into(), "train_cyl_thin".into()];
    c.inner_iters = 2;
    c.n_grad_est = 1;
    c.ss_batch = 1;
    // Untrained kind-blind networks hardly ever draw a feasible plan: learn
    // from PlanT's longest executed prefixes, so two iterations move weights.
    let plan_t = PlanTConfig {
        n_plans: 2,
        n_skeletons: 1,
        partial_plans: true,
        exec: SearchConfig { timeout: Duration::from_secs(3), motion_restarts: 1, motion_iterations: 600, ..PlanTConfig::default().exec },
        ..PlanTConfig::default()
    };
    c.ad = AdConfig { plan_t, batch: 4, ..AdConfig::default() };
    c.subset = SubsetConfig { search: SearchConfig { timeout: Duration::from_millis(500), max_effort: Some(4), record_attempts: false, ..SearchConfig::default() }, ..SubsetConfig::default() };
    c
}

/// Every network's parameters and optimiser state, and the masks.
type Snapshot = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<Vec<bool>>);

fn snapshot(s: &SpecializerSet) -> Snapshot {
    let nets = s.all_nets();
    (
        nets.iter().map(|&(a, i)| s.params(a, i).unwrap()).collect(),
        nets.iter().map(|&(a, i)| s.optimizer_state(a, i).unwrap()).collect(),
        s.masks().to_vec(),
    )
}

/// Two MetaLearn iterations with `rule`, then deployment on a final task.
fn train_and_adapt(d: &Domain, kind: Learner, seed: u64, rule: &mut dyn LearnRule) -> (Snapshot, Snapshot) {
    let cfg = meta_cfg(d, kind.clone(), seed);
    let mut p = planner();
    let mut st = MetaState { set: set(d, seed), iteration: 0 };
    for _ in 0..2 {
        meta_learn_iteration(d, &cfg, &mut st, rule, p.as_mut()).unwrap_or_else(|e| panic!("{e}"));
    }
    let trained = snapshot(&st.set);
    let acfg = AdaptConfig { learner: kind, batches: 1, batch_samples: cfg.ad.batch, ss_batch: 1, ad: cfg.ad.clone(), subset: cfg.subset.clone(), seed, keep_optimizer: false };
    adapt(d, "eval_cyl_mid", &mut st.set, &acfg, rule, p.as_mut()).unwrap_or_else(|e| panic!("{e}"));
    (trained, snapshot(&st.set))
}

#[test]
fn ad_through_the_plugin_gives_the_in_process_weights_bit_for_bit() {
    let d = domain();
    let reference = train_and_adapt(&d, Learner::ad(), 3, &mut AdLearn);
    let mut plugin = learner("ad");
    assert_eq!(plugin.name(), "ad");
    let through = train_and_adapt(&d, Learner::ad(), 3, plugin.as_mut());
    // `==` on f64 vectors: every weight, moment and step count identical.
    assert!(reference == through, "the AD plugin and the in-process rule disagree");
    let initial = snapshot(&set(&d, 3));
    assert!(reference.0.0 != initial.0, "two MetaLearn iterations moved no weight");
    assert!(reference.1.1.iter().any(|s| s[0] > 0.0), "deployment took no Adam step");
    let other = train_and_adapt(&d, Learner::ad(), 4, plugin.as_mut());
    assert!(other.1.0 != through.1.0, "another seed gave the same weights");
}

/// SS and the third learner, `greedy_ss` (written only against the plugin
/// API: `plugins/learner-greedy-ss`), through the library boundary.
#[test]
fn subset_learners_through_the_plugin_are_deterministic_and_choose_one_network_per_operator() {
    let d = domain();
    for name in ["ss", "greedy_ss"] {
        let kind = Learner::parse(name).unwrap();
        let mut plugin = learner(name);
        assert_eq!(plugin.name(), name);
        let a = train_and_adapt(&d, kind.clone(), 5, plugin.as_mut());
        let b = train_and_adapt(&d, kind.clone(), 5, learner(name).as_mut());
        assert!(a == b, "same seed, different result through the {name} plugin");
        for (op, m) in a.1.2.iter().enumerate() {
            assert_eq!(m.iter().filter(|x| **x).count(), 1, "{name}, operator {op}: {m:?}");
        }
        // Untrained, every combination ties; the seeded tie-break picks them.
        let differs = (6..10).any(|seed| train_and_adapt(&d, kind.clone(), seed, plugin.as_mut()).1.2 != a.1.2);
        assert!(differs, "{name}: four other seeds all chose the subsets of seed 5");
    }
}

#[test]
fn a_learner_of_another_kind_than_the_configuration_is_refused() {
    let d = domain();
    let cfg = meta_cfg(&d, Learner::ss(), 0);
    let mut st = MetaState { set: set(&d, 0), iteration: 0 };
    let e = meta_learn_iteration(&d, &cfg, &mut st, learner("ad").as_mut(), planner().as_mut()).expect_err("accepted ad for ss").to_string();
    assert!(e.contains("asks for learner `ss`") && e.contains("given learner `ad`"), "{e}");
    assert_eq!(st.iteration, 0);
}

fn one_paragraph(e: &LearnerPluginError) -> String {
    let m = e.to_string();
    assert!(!m.contains('\n'), "not one paragraph: {m}");
    m
}

#[test]
fn an_unknown_learner_lists_the_learners_there_are() {
    let e = open_learner("adam", &[]).err().expect("found a learner `adam`");
    assert!(matches!(e, LearnerPluginError::Unknown { .. }), "{e:?}");
    let m = one_paragraph(&e);
    for n in ["no learner plugin named `adam`", "`ad` (", "`ss` (", "libmetatamp_learner_ad", "searched ", "--plugin-dir", "METATAMP_PLUGIN_PATH"] {
        assert!(m.contains(n), "`{n}` missing from: {m}");
    }
}

#[test]
fn a_plugin_dir_comes_first_on_the_learner_search_path() {
    let built = find_learner_plugin("ad", &[]).unwrap().path;
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join(built.file_name().unwrap());
    std::fs::copy(&built, &copy).unwrap();
    let found = find_learner_plugin("ad", &[dir.path().to_path_buf()]).unwrap();
    assert_eq!(found.path, std::path::absolute(&copy).unwrap());
    assert_eq!(found.meta.name, "ad");
}

#[test]
fn a_planner_passed_as_a_learner_is_a_kind_mismatch() {
    let e = open_learner("rrt-connect", &[]).err().expect("rrt-connect accepted as a learner");
    let m = one_paragraph(&e);
    assert!(matches!(&e, LearnerPluginError::WrongKind { found: "motion-planner", .. }), "{e:?}");
    assert!(m.contains("is a motion-planner plugin (`rrt-connect`), not a learner") && m.contains("`ad`, `ss`"), "{m}");
    let file = find_planner_plugin("rrt-connect", &[]).unwrap().path;
    let e = open_learner(file.to_str().unwrap(), &[]).err().expect("a planner library accepted as a learner");
    assert!(matches!(&e, LearnerPluginError::WrongKind { .. }), "{e:?}");
    assert!(one_paragraph(&e).contains(&file.display().to_string()));
    // A path that is no library at all: the loader's own error, with the file.
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join(format!("libmetatamp_learner_junk{}", std::env::consts::DLL_SUFFIX));
    std::fs::write(&junk, "not a library").unwrap();
    let e = open_learner(junk.to_str().unwrap(), &[]).err().expect("junk accepted");
    assert!(matches!(&e, LearnerPluginError::Plugin(PluginError::NotALibrary { .. })), "{e:?}");
    // Found by name in a --plugin-dir: the broken file's error, not "unknown".
    let e = open_learner("junk", &[dir.path().to_path_buf()]).err().expect("junk accepted");
    assert!(matches!(&e, LearnerPluginError::Plugin(PluginError::NotALibrary { .. })), "{e:?}");
}

fn metatamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_metatamp")).args(args).env_remove("RUST_LOG").output().unwrap()
}

fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn meta_train(learner: &str, out: &Path) -> Output {
    let domain = domain_path();
    #[rustfmt::skip]
    let args = [
        "meta-train", "--domain", domain.to_str().unwrap(), "--learner", learner, "--objects", "1", "--iters", "2",
        "--out", out.to_str().unwrap(), "--quiet", "--hidden", "8", "--inner-iters", "1", "--n-grad-est", "1",
        "--n-plans", "1", "--plan-timeout", "1", "--batch", "4", "--adapt-batches", "1", "--eval-problems", "1",
        "--eval-timeout", "1", "--eval-effort-per-object", "2", "--ss-batch", "1", "--ss-timeout", "0.3",
        "--ss-effort-per-object", "2",
    ];
    metatamp(&args)
}

#[test]
fn meta_train_runs_end_to_end_with_each_learner_plugin() {
    let dir = tempfile::tempdir().unwrap();
    for l in ["ad", "ss", "greedy_ss"] {
        let out = dir.path().join(format!("{l}.json"));
        let o = meta_train(l, &out);
        let (stdout, stderr) = text(&o);
        assert!(o.status.success(), "--learner {l}: {stdout}\n{stderr}");
        assert!(stdout.contains(&format!("meta-train {l}: 2 iterations")) && stdout.contains("final-task solve rate"), "{stdout}");
        let ck: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        assert_eq!(ck["learner"], l);
        assert_eq!(ck["iteration"], 2);
        assert!(dir.path().join(format!("{l}.json.curve.csv")).is_file());
    }
    // Deployment of the AD checkpoint with the SS plugin, by flag.
    let o = metatamp(&[
        "adapt", "--domain", domain_path().to_str().unwrap(), "--specializers", dir.path().join("ad.json").to_str().unwrap(), "--task", "eval_cyl_mid",
        "--out", dir.path().join("adapted.json").to_str().unwrap(), "--learner", "ss", "--ss-batch", "1", "--ss-timeout", "0.3", "--ss-effort-per-object", "2",
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("adapt ss on eval_cyl_mid: 27 combinations"), "{stdout}");
    // The third learner chooses by coordinate descent: 3 + 3 + 3 evaluations.
    let o = metatamp(&[
        "adapt", "--domain", domain_path().to_str().unwrap(), "--specializers", dir.path().join("greedy_ss.json").to_str().unwrap(), "--task", "eval_cyl_mid",
        "--out", dir.path().join("adapted_greedy.json").to_str().unwrap(), "--ss-batch", "1", "--ss-timeout", "0.3", "--ss-effort-per-object", "2",
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("adapt greedy_ss on eval_cyl_mid: 9 combinations"), "{stdout}");
}

#[test]
fn the_cli_lists_learners_and_refuses_unknown_ones_in_one_paragraph() {
    let o = metatamp(&["plugins", "--brief"]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    for n in ["learner ad ", "learner ss ", "learner greedy_ss ", "libmetatamp_learner_ad", "libmetatamp_learner_greedy_ss", "AD-Learn", "Subset selection", "Greedy subset selection"] {
        assert!(stdout.contains(n), "`{n}` missing:\n{stdout}");
    }
    let dir = tempfile::tempdir().unwrap();
    let o = meta_train("maml", &dir.path().join("x.json"));
    let (_, stderr) = text(&o);
    assert!(!o.status.success());
    assert!(!stderr.contains("panicked"), "{stderr}");
    let msg = stderr.trim();
    assert!(!msg.contains('\n'), "not one paragraph: {msg}");
    assert!(msg.contains("no learner plugin named `maml`") && msg.contains("`ad` (") && msg.contains("`ss` ("), "{msg}");
    assert!(!dir.path().join("x.json").exists(), "a checkpoint was written for an unknown learner");
}

/// `bench learn` runs meta-train through this binary and a "baseline" (here
/// the same binary) with the same flags, and reports it/s, the ratio, the
/// phase split and allocations, in the table and the JSON.
#[test]
fn bench_learn_prints_throughput_phases_and_the_baseline_ratio() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let domain = domain_path();
    let me = env!("CARGO_BIN_EXE_metatamp");
    let mut args = vec!["bench", "learn", "--learners", "ad,ss", "--objects", "1", "--iters", "2", "--ss-iters", "1", "--baseline", me, "--json", json.to_str().unwrap()];
    let extra = format!(
        "--domain={} --hidden=8 --inner-iters=1 --n-grad-est=1 --n-plans=1 --plan-timeout=1 --batch=4 --adapt-batches=1 --eval-timeout=1 \
         --eval-effort-per-object=2 --ss-batch=2 --ss-timeout=0.3 --ss-effort-per-object=2",
        domain.display()
    );
    let extra: Vec<String> = extra.split_whitespace().map(|f| format!("--extra={f}")).collect();
    args.extend(extra.iter().map(String::as_str));
    let o = metatamp(&args);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    for s in ["| learner | objects | iterations | it/s | baseline it/s | ratio | allocations / it |", "| ad | 1 | 2 |", "| ss | 1 | 1 |", "collision checks", "script calls"] {
        assert!(stdout.contains(s), "`{s}` missing:\n{stdout}");
    }
    let cells: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(cells.as_array().unwrap().len(), 2);
    for c in cells.as_array().unwrap() {
        assert!(c["it_per_s"].as_f64().unwrap() > 0.0 && c["baseline_it_per_s"].as_f64().unwrap() > 0.0, "{c}");
        let p = &c["profile"];
        assert!(p["allocations_per_iteration"].as_f64().unwrap() > 0.0, "{p}");
        let phases: f64 = p["phase_s"].as_object().unwrap().values().map(|v| v.as_f64().unwrap()).sum();
        assert!(phases > 0.0 && p["phase_s"]["script calls"].as_f64().unwrap() > 0.0, "{p}");
    }
    // A missing baseline is refused before anything runs.
    let o = metatamp(&["bench", "learn", "--baseline", "/nonexistent/metatamp"]);
    assert!(!o.status.success() && text(&o).1.contains("--baseline /nonexistent/metatamp: no such file"), "{:?}", text(&o));
}

/// A `metatamp run` killed with SIGKILL in the middle of a meta-training run
/// and started again with the same command resumes that run from its last
/// progress checkpoint and ends with the results of an uninterrupted run.
#[test]
fn a_killed_experiment_resumes_to_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let script = dir.path().join("exp.rhai");
    std::fs::write(
        &script,
        r#"
let d = load_domain("domains/tabletop.rhai");
let r = meta_train(d, #{ learner: "ad", objects: 1, iters: 12, eval_every: 1, eval_problems: 1, eval_timeout: 2.0, eval_effort_per_object: 4,
    adapt_batches: 1, hidden: [8], inner_iters: 1, n_grad_est: 1, n_plans: 1, n_skeletons: 1, plan_timeout: 2.0,
    checkpoint: "k.json", reuse: true });
write_json("result.json", #{ curve: r.curve, loss_curve: r.loss_curve, iters: r.iters, final_solve_rate: r.final_solve_rate });
"#,
    )
    .unwrap();
    let run = |out: &Path| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_metatamp"));
        c.current_dir(&root).args(["run", script.to_str().unwrap(), "--quiet", "--out", out.to_str().unwrap()]).env_remove("RUST_LOG");
        c
    };
    let whole = dir.path().join("whole");
    let o = run(&whole).output().unwrap();
    assert!(!whole.join("k.json.progress.json").exists(), "a finished run leaves no progress record");
    assert!(o.status.success(), "{:?}", text(&o));
    let killed = dir.path().join("killed");
    let mut child = run(&killed).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let progress = killed.join("k.json.progress.json");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(600);
    let at = loop {
        if let Some(it) = std::fs::read_to_string(&progress).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()).and_then(|v| v["iteration"].as_u64()).filter(|i| *i >= 2) {
            break it;
        }
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it could be killed");
        assert!(std::time::Instant::now() < deadline, "no progress checkpoint within 600 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    // The run may have gone on a little between the read and the kill.
    let at = serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&progress).unwrap()).unwrap()["iteration"].as_u64().unwrap_or(at);
    assert!(!killed.join("result.json").exists() && at < 12, "killed at {at}, before the end");
    let o = run(&killed).arg("-v").output().unwrap();
    assert!(o.status.success(), "{:?}", text(&o));
    assert!(text(&o).1.contains(&format!("resuming at iteration {at} of 12")), "the second run did not resume from iteration {at}: {:?}", text(&o));
    let read = |d: &Path| std::fs::read_to_string(d.join("result.json")).unwrap();
    assert_eq!(read(&whole), read(&killed), "resumed from iteration {at}");
    assert!(!progress.exists() && killed.join("k.json").is_file(), "the progress files go when the run finishes");
    assert_eq!(std::fs::read(whole.join("k.json")).unwrap(), std::fs::read(killed.join("k.json")).unwrap(), "same weights, bit for bit");
}

//! `metatamp plan --explain` on a small problem that fails (issue 20 item
//! 4): the skeletons' operator sequences, where the time went, the effects'
//! losses with the θ asked for and a suggestion are printed, and `--json`
//! carries the same under `explanation`.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn explain_prints_skeletons_phase_times_losses_and_suggestions() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("plan.json");
    // Two objects, one random sample per step, 30 units of search effort:
    // the budget runs out after several skeletons (well under a second).
    let o = Command::new(env!("CARGO_BIN_EXE_metatamp"))
        .current_dir(root())
        .args(["plan", "--strategy", "random", "--objects", "2", "--seed", "4", "--samples-per-step", "1", "--max-effort", "30", "--explain", "--json"])
        .arg(&json)
        .env_remove("RUST_LOG")
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(2), "no plan: exit 2\n{out}\n{err}");
    assert!(out.contains("search stopped: search-effort budget used up"), "{out}");
    // (a) each skeleton's operator sequence, candidates per step and where it stopped.
    let sk = out.lines().find(|l| l.trim_start().starts_with("skeleton 1 (")).unwrap_or_else(|| panic!("no skeleton line in\n{out}"));
    assert!(sk.contains("moveToGrasp(") && sk.contains(" → ") && sk.contains(" ×1") && sk.contains('✗') && sk.contains("stopped at step"), "{sk}");
    assert!(out.lines().any(|l| l.trim_start().starts_with("at ") && l.contains("1× ")), "the failing step's cause: {out}");
    // (b) time per phase, and the profiler's split by kind of work.
    let t = out.lines().find(|l| l.trim_start().starts_with("time ") && l.contains("task planning")).unwrap_or_else(|| panic!("no time line in\n{out}"));
    for phase in ["proposals", "apply (script, IK)", "motion planner", "path re-checks", "effect losses"] {
        assert!(t.contains(phase), "{phase} missing: {t}");
    }
    assert!(out.contains("by kind of work (profiler, exclusive): IK ") && out.contains("collision checks"), "{out}");
    // (c) the loss and the θ asked for of an effect not achieved.
    let eff = out.lines().find(|l| l.contains("AtPlace(") && l.contains("loss min")).unwrap_or_else(|| panic!("no effect line in\n{out}"));
    assert!(eff.contains("θ = [") && eff.contains("median"), "{eff}");
    // (d) suggestions from the stop and the ranked causes.
    let s: Vec<&str> = out.lines().skip_while(|l| !l.contains("suggestions:")).skip(1).collect();
    assert!(!s.is_empty() && s.len() <= 2, "one or two suggestions: {out}");
    assert!(s[0].contains("raise --max-effort"), "{out}");
    assert!(s.iter().any(|l| l.contains("effect AtPlace was not achieved") || l.contains("IK") || l.contains("colliding")), "{out}");

    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let e = &v["explanation"];
    let sk = e["skeletons"].as_array().unwrap();
    assert_eq!(sk.len() as u64, v["stats"]["skeletons"].as_u64().unwrap(), "{e}");
    assert!(sk[0]["steps"][0].as_str().unwrap().starts_with("moveTo") && sk[0]["candidates"].is_array(), "{e}");
    assert!(e["phase_times_s"]["motion_planner"].is_number() && e["phase_times_s"]["profiler_exclusive"]["collision checks"].is_number(), "{e}");
    assert!(e["effect_failures"][0]["loss"].as_f64().unwrap() > 0.0 && e["effect_failures"][0]["theta"].as_array().unwrap().len() == 5, "{e}");
    assert!(e["suggestions"][0].as_str().unwrap().contains("--max-effort"), "{e}");
    // The old keys stay.
    assert!(v["stats"]["motion_time_s"].is_number() && v["stats"]["time_s"].is_number() && e["ranked_causes"].is_array(), "{v}");
}

/// `plan` and `eval` share one search-then-validate path
/// (`eval::solve_and_validate`), so `plan --seed S` on an evaluation's
/// problem of seed S finds what the evaluation found: the same effort,
/// motion calls, plan length and validator verdict. Random sampling and a
/// motion planner given 20 iterations per call, so the outcome depends on
/// both the strategy's and the planner's seeds (before the shared path,
/// `plan` seeded its planner differently and problem 4000014 took effort 57
/// where the evaluation took 45).
#[test]
fn plan_on_an_evaluation_problem_finds_what_the_evaluation_found() {
    let dir = tempfile::tempdir().unwrap();
    let ev = dir.path().join("eval.json");
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_metatamp")).current_dir(root()).args(args).env_remove("RUST_LOG").env("RAYON_NUM_THREADS", "1").output().unwrap();
        assert!(o.status.code().is_some(), "{o:?}");
        o
    };
    let common = ["--strategy", "random", "--objects", "4", "--task", "eval_mix_all", "--max-effort", "60", "--motion-iterations", "20", "--motion-restarts", "1"];
    let o = run(&[&["eval"][..], &common, &["--problems", "4", "--seed", "4", "--json", ev.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&ev).unwrap()).unwrap();
    let results = e["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    for r in results {
        let seed = r["problem"]["seed"].as_u64().unwrap().to_string();
        let pj = dir.path().join(format!("plan_{seed}.json"));
        let o = run(&[&["plan"][..], &common, &["--seed", &seed, "--json", pj.to_str().unwrap()]].concat());
        let p: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&pj).unwrap()).unwrap();
        let valid = p["validation"]["valid"].as_bool().unwrap_or(false);
        assert_eq!(o.status.code(), Some(if valid { 0 } else { 2 }), "exit status follows the validator");
        if valid {
            // The step table names θ by the operator's own parameters.
            let out = String::from_utf8_lossy(&o.stdout);
            let step = out.lines().find(|l| l.contains("moveToGrasp") && l.contains("sample")).unwrap_or_else(|| panic!("no moveToGrasp step in\n{out}"));
            assert!(["x ", "y ", "z ", "yaw ", "pitch "].iter().all(|n| step.contains(n)), "{step}");
        }
        assert_eq!(valid, r["valid"].as_bool().unwrap(), "seed {seed}: validator verdict");
        assert_eq!(p["search_effort"], r["search_effort"], "seed {seed}: search effort");
        assert_eq!(p["stats"]["motion_calls"], r["motion_calls"], "seed {seed}: motion calls");
        let steps = p["plan"]["steps"].as_array().map_or(0, |s| s.len()) as u64;
        assert_eq!(steps, r["plan_steps"].as_u64().unwrap(), "seed {seed}: plan length");
    }
}

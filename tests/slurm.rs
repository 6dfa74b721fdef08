//! `metatamp run --executor slurm` (issue 16), through the binary.
//!
//! The sweep tests need a running cluster (`bash tools/slurm-local.sh start`,
//! which `.ci/run` does): without one they say why they were skipped, unless
//! `METATAMP_REQUIRE_SLURM` is set, when they fail. The error tests use
//! stand-ins for the Slurm tools and run everywhere.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn metatamp(args: &[&str], path: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_metatamp"));
    c.current_dir(root()).args(args).env_remove("RUST_LOG");
    if let Some(p) = path {
        c.env("PATH", p);
    }
    c.output().unwrap()
}

/// Why there is no cluster to test against, if there is none.
fn no_cluster() -> Option<String> {
    let ping = Command::new("scontrol").arg("ping").output();
    match ping {
        Err(e) => Some(format!("no scontrol ({e}); start a cluster with `bash tools/slurm-local.sh start`")),
        Ok(o) if !String::from_utf8_lossy(&o.stdout).contains("is UP") => Some(format!("the Slurm controller is not up ({}); `bash tools/slurm-local.sh start`", String::from_utf8_lossy(&o.stdout).trim())),
        Ok(_) => Command::new("sbatch").arg("--version").output().err().map(|e| format!("no sbatch ({e})")),
    }
}

/// `true` when the test should go on against the cluster.
fn need_cluster(test: &str) -> bool {
    match no_cluster() {
        None => true,
        Some(why) if std::env::var_os("METATAMP_REQUIRE_SLURM").is_some() => panic!("{test}: METATAMP_REQUIRE_SLURM is set but {why}"),
        Some(why) => {
            eprintln!("{test}: skipped: {why}");
            false
        }
    }
}

/// A sweep of two independent evaluations and a table from both.
fn two_unit_script(dir: &Path, planner: &str) -> PathBuf {
    let p = dir.join("two.rhai");
    let domain = root().join("domains/tabletop.rhai");
    std::fs::write(
        &p,
        format!(
            r#"let d = load_domain("{}");
let rows = [];
for sys in ["handcrafted", "random"] {{
    let r = evaluate(d, #{{ strategy: sys, objects: 1, problems: 2, tasks: ["eval_cyl_mid"], timeout: 5.0, max_effort: 40, seed: 11, planner: "{planner}" }});
    print(`${{sys}}: ${{r.solved}}/${{r.problems}}`);
    rows.push([sys, r.solved, r.problems, r.search_effort, r.paper_effort, r.validator_rejections]);
}}
write_json("two.json", rows);
"#,
            domain.display()
        ),
    )
    .unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The driver's record (`OUT/slurm/state.json` or `OUT/jobs/state.json`).
fn record(out: &Path, folder: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join(folder).join("state.json")).unwrap()).unwrap()
}

fn state(out: &Path) -> serde_json::Value {
    record(out, "slurm")
}

/// Runs the two-unit script through a driver (`driver` flags, its record in
/// `OUT/folder`) and in one process, and checks: the same printed lines and
/// JSON; one round of the two units, each COMPLETED with its stored result;
/// and that a second driven run submits nothing and leaves the table as it
/// is. Returns the script and the driven output folder.
fn driven_equals_one_process(dir: &Path, driver: &[&str], folder: &str) -> (PathBuf, PathBuf) {
    let script = two_unit_script(dir, "rrt-connect");
    let (driven, local) = (dir.join("driven-out"), dir.join("local-out"));
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec!["run", s(&script), "--out", s(out), "--quiet"];
        args.extend_from_slice(extra);
        metatamp(&args, None)
    };
    let o = run(&driven, driver);
    assert!(o.status.success(), "{driver:?} run failed: {}", String::from_utf8_lossy(&o.stderr));
    let printed = String::from_utf8_lossy(&o.stdout).to_string();
    let o = run(&local, &[]);
    assert!(o.status.success(), "local run failed: {}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(printed, String::from_utf8_lossy(&o.stdout), "the scripts' printed lines differ");
    let table = std::fs::read_to_string(local.join("two.json")).unwrap();
    assert_eq!(std::fs::read_to_string(driven.join("two.json")).unwrap(), table, "the collected table differs from the local one");
    // One round of two units, both completed, each with its stored result.
    let st = record(&driven, folder);
    let jobs = st["jobs"].as_array().unwrap();
    assert_eq!(jobs.len(), 1, "{st}");
    assert_eq!(jobs[0]["keys"].as_array().unwrap().len(), 2, "{st}");
    assert!(jobs[0]["states"].as_object().unwrap().values().all(|v| v == "COMPLETED"), "{st}");
    for k in jobs[0]["keys"].as_array().unwrap() {
        assert!(driven.join(format!("units/{}.json", k.as_str().unwrap())).is_file());
    }
    // Run again: everything is stored, nothing is submitted.
    let o = run(&driven, driver);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(record(&driven, folder)["jobs"].as_array().unwrap().len(), 1, "a second run ran units again");
    assert_eq!(std::fs::read_to_string(driven.join("two.json")).unwrap(), table);
    (script, driven)
}

#[test]
fn a_two_unit_sweep_through_slurm_equals_the_local_run() {
    if !need_cluster("a_two_unit_sweep_through_slurm_equals_the_local_run") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    driven_equals_one_process(dir.path(), &["--executor", "slurm"], "slurm");
}

#[test]
fn a_crashing_unit_is_reported_with_its_log_and_retried() {
    if !need_cluster("a_crashing_unit_is_reported_with_its_log_and_retried") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // A planner that does not exist fails inside the unit, on the cluster.
    let script = two_unit_script(dir.path(), "no-such-planner");
    let out = dir.path().join("out");
    let o = metatamp(&["run", s(&script), "--out", s(&out), "--executor", "slurm", "--quiet", "--slurm-retries", "1"], None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a failing unit was reported as success");
    assert!(err.contains("ended without a result") && err.contains("round-0-0.log") && err.contains("no-such-planner"), "{err}");
    assert!(err.contains("was submitted 2 times without a result") && err.contains("round-1-"), "{err}");
    assert!(!out.join("two.json").exists(), "a table was written from failed units");
    assert_eq!(state(&out)["jobs"].as_array().unwrap().len(), 2, "one retry round expected");
}

/// A folder of stand-ins for the Slurm tools (`scontrol ping` answers `ping`).
fn fake_tools(dir: &Path, ping: &str) -> String {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let code = if ping.contains("is UP") { 0 } else { 1 };
    for (name, body) in [("sbatch", "echo 'sbatch: must not be called' >&2; exit 3".to_string()), ("squeue", "exit 0".to_string()), ("scontrol", format!("echo '{ping}'; exit {code}"))] {
        let p = bin.join(name);
        std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
        let mut perm = std::fs::metadata(&p).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut perm, 0o755);
        std::fs::set_permissions(&p, perm).unwrap();
    }
    format!("{}:/usr/bin:/bin", bin.display())
}

fn refused(o: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "not an error exit: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` missing from: {err}");
    }
}

#[test]
fn no_sbatch_on_path_is_a_clear_error_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let script = two_unit_script(dir.path(), "rrt-connect");
    let out = dir.path().join("out");
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = metatamp(&["run", s(&script), "--out", s(&out), "--executor", "slurm"], Some(s(&empty)));
    refused(&o, &["`sbatch` is not on PATH", "tools/slurm-local.sh start"]);
    assert!(!out.join("units").exists() && !out.join("slurm").exists());
}

#[test]
fn a_controller_that_does_not_answer_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let script = two_unit_script(dir.path(), "rrt-connect");
    let out = dir.path().join("out");
    let path = fake_tools(dir.path(), "Slurmctld(primary) at vm is DOWN");
    let o = metatamp(&["run", s(&script), "--out", s(&out), "--executor", "slurm"], Some(&path));
    refused(&o, &["the Slurm controller does not answer", "is DOWN", "tools/slurm-local.sh start"]);
    assert!(!out.join("units").exists());
}

#[test]
fn an_output_folder_that_cannot_be_written_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let script = two_unit_script(dir.path(), "rrt-connect");
    let file = dir.path().join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let out = file.join("out");
    let path = fake_tools(dir.path(), "Slurmctld(primary) at vm is UP");
    let o = metatamp(&["run", s(&script), "--out", s(&out), "--executor", "slurm"], Some(&path));
    refused(&o, &["output folder", "a-file/out"]);
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "not a folder");
}

/// A unit never runs twice at once: while one runner holds its lock, a
/// second `metatamp unit` of the same unit refuses to start (no cluster
/// needed: the unit is written by hand).
#[test]
fn a_unit_whose_lock_is_held_is_not_started_twice() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let units = out.join("units");
    std::fs::create_dir_all(&units).unwrap();
    let key = "evaluate-0000000000000001";
    let spec = serde_json::json!({
        "key": key, "func": "evaluate", "domain": root().join("domains/tabletop.rhai"), "domain_hash": 0,
        "specializers": null, "options": { "objects": 1, "problems": 1 }, "profile": "quick", "seed": 0,
        "origin": "test", "estimate_s": 1.0
    });
    std::fs::write(units.join(format!("{key}.unit.json")), serde_json::to_vec(&spec).unwrap()).unwrap();
    let lock = std::fs::File::create(units.join(format!("{key}.lock"))).unwrap();
    lock.lock().unwrap();
    let o = metatamp(&["unit", s(&out), "--key", key], None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("is running elsewhere") && err.contains(".lock"), "{err}");
    assert!(!units.join(format!("{key}.json")).exists());
    // Released, the runner goes on (and here refuses the domain, whose
    // recorded hash does not match: a unit is never run on a changed domain).
    lock.unlock().unwrap();
    let o = metatamp(&["unit", s(&out), "--key", key], None);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("the domain changed since the unit was submitted"), "{err}");
}

/// `run --jobs 2` (issue 15 item 6) runs the same units in two local
/// processes: the same printed lines and JSON as one process, one round of
/// two COMPLETED units, and nothing run again on a second call.
#[test]
fn local_jobs_give_the_results_of_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let (script, jobs) = driven_equals_one_process(dir.path(), &["--jobs", "2"], "jobs");
    // --detach is for Slurm only.
    let o = metatamp(&["run", s(&script), "--out", s(&jobs), "--jobs", "2", "--detach"], None);
    refused(&o, &["--detach needs --executor slurm"]);
}

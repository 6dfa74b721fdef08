//! Bad input from issue 19, through the binary as a user types it: each gets
//! a clear error (exit ≠ 0, one paragraph naming the input and the cause),
//! and no input file is overwritten.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn metatamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_metatamp")).current_dir(root()).args(args).env_remove("RUST_LOG").output().unwrap()
}

/// Runs and expects a refusal whose stderr contains every one of `needles`.
fn refused(args: &[&str], needles: &[&str]) {
    let o = metatamp(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded:\n{}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(o.status.code(), Some(1), "{args:?}: not an error exit (a panic or a signal?): {err}");
    assert!(err.starts_with("error: ") && !err.contains("panicked"), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` missing from: {err}");
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The shipped domain with `old` replaced by `new` once, written as
/// `dir/name`; fails when `old` is no longer in the domain.
fn patched_domain(dir: &Path, name: &str, old: &str, new: &str) -> PathBuf {
    let src = std::fs::read_to_string(root().join("domains/tabletop.rhai")).unwrap();
    let patched = src.replacen(old, new, 1);
    assert_ne!(patched, src, "`{old}`, the part to patch, is gone from the domain");
    let p = dir.join(name);
    std::fs::write(&p, patched).unwrap();
    p
}

#[test]
fn huge_time_limits_are_errors_not_panics() {
    refused(&["plan", "--objects", "1", "--timeout", "1e300"], &["--timeout 1e300 s is longer than the longest limit accepted"]);
    refused(&["plan", "--objects", "1", "--timeout", "1e19"], &["--timeout", "longest limit"]);
    refused(&["eval", "--objects", "1", "--problems", "1", "--timeout", "inf"], &["--timeout must be a positive number of seconds"]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.json");
    for (flag, name) in [("--plan-timeout", "plan_timeout"), ("--ss-timeout", "ss_timeout"), ("--eval-timeout", "eval_timeout")] {
        refused(&["meta-train", "--objects", "1", "--iters", "1", "--out", s(&out), flag, "1e300"], &[name, "longest limit"]);
    }
    assert!(!out.exists());
}

#[test]
fn resolution_and_object_counts_out_of_range_are_refused() {
    refused(&["plan", "--objects", "1", "--resolution", "1e-12"], &["--resolution 1e-12 rad is outside [0.0001, 0.2]"]);
    refused(&["plan", "--objects", "1", "--resolution", "1e300"], &["--resolution", "is outside [0.0001, 0.2]"]);
    refused(&["eval", "--objects", "18446744073709551615", "--problems", "3"], &["--objects: 18446744073709551615 objects: a problem has 1 to 64 objects"]);
    refused(&["plan", "--objects", "0"], &["--objects: 0 objects"]);
    refused(&["eval", "--objects", "1", "--problems", "1", "--threads", "100000"], &["--threads 100000: give 1 to 256"]);
}

#[test]
fn outputs_never_overwrite_inputs_and_are_checked_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let victim = dir.path().join("victim.rhai");
    std::fs::copy(root().join("domains/tabletop.rhai"), &victim).unwrap();
    let before = std::fs::read(&victim).unwrap();
    refused(&["plan", "--objects", "1", "--domain", s(&victim), "--json", s(&victim)], &["--json", "is the --domain input; refusing to overwrite it"]);
    // The same file by another spelling.
    let other = format!("{}/./victim.rhai", dir.path().display());
    refused(&["plan", "--objects", "1", "--domain", s(&victim), "--view", &other], &["--view", "is the --domain input"]);
    assert_eq!(std::fs::read(&victim).unwrap(), before, "the domain script was changed");

    // An untrained checkpoint (no iterations, no evaluation).
    let ck = dir.path().join("c.json");
    let o = metatamp(&["meta-train", "--objects", "1", "--iters", "0", "--hidden", "8", "--out", s(&ck), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ck_bytes = std::fs::read(&ck).unwrap();
    refused(&["eval", "--objects", "1", "--problems", "1", "--strategy", "learned", "--specializers", s(&ck), "--json", s(&ck)], &["--json", "is the --specializers input"]);
    refused(&["adapt", "--specializers", s(&ck), "--task", "eval_cyl_mid", "--out", s(&ck)], &["--out", "is the --specializers input"]);
    // A new run does not replace a trained checkpoint unless told to.
    refused(&["meta-train", "--objects", "1", "--iters", "0", "--hidden", "8", "--out", s(&ck), "--quiet"], &["exists; a new run would replace it", "--resume", "--force"]);
    assert_eq!(std::fs::read(&ck).unwrap(), ck_bytes, "the checkpoint was changed");
    let o = metatamp(&["meta-train", "--objects", "1", "--iters", "0", "--hidden", "8", "--out", s(&ck), "--quiet", "--force"]);
    assert!(o.status.success(), "--force replaces: {}", String::from_utf8_lossy(&o.stderr));

    // A missing output folder is an error before the evaluation starts.
    let t = std::time::Instant::now();
    refused(&["eval", "--objects", "1", "--problems", "50", "--json", "/nonexistent/dir/f.json"], &["--json /nonexistent/dir/f.json: folder /nonexistent/dir does not exist"]);
    assert!(t.elapsed().as_secs_f64() < 20.0, "the error came after the work");
}

#[test]
fn a_fifo_or_folder_as_the_domain_is_refused_without_hanging() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("d.rhai");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    refused(&["plan", "--objects", "1", "--domain", s(&fifo)], &["d.rhai", "not a regular file"]);
    refused(&["plan", "--objects", "1", "--domain", s(dir.path())], &["not a regular file"]);
}

#[test]
fn a_checkpoint_with_impossible_weights_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("c.json");
    let o = metatamp(&["meta-train", "--objects", "1", "--iters", "0", "--hidden", "8", "--out", s(&ck), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&ck).unwrap()).unwrap();
    assert!(v["weights_checksum"].is_string(), "checkpoints carry a checksum of their weights");
    let out = dir.path().join("a.json");
    // A plausible edit (one weight moved a little): the checksum refuses it.
    let mut edited = v.clone();
    let w = edited["networks"][1]["params"][3].as_f64().unwrap();
    edited["networks"][1]["params"][3] = serde_json::json!(w + 1e-6);
    let bad = dir.path().join("edited.json");
    std::fs::write(&bad, serde_json::to_vec(&edited).unwrap()).unwrap();
    refused(&["adapt", "--specializers", s(&bad), "--task", "eval_cyl_mid", "--out", s(&out)], &["edited.json", "do not match their checksum", "changed or damaged"]);
    // An impossible weight in a file without a checksum (as written before
    // checksums existed): the value check refuses it.
    let mut poisoned = v.clone();
    poisoned["networks"][1]["params"][3] = serde_json::json!(1e300);
    poisoned.as_object_mut().unwrap().remove("weights_checksum");
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, serde_json::to_vec(&poisoned).unwrap()).unwrap();
    refused(&["adapt", "--specializers", s(&bad), "--task", "eval_cyl_mid", "--out", s(&out)], &["bad.json", "parameter 3 is 1e300", "damaged or edited checkpoint"]);
    assert!(!out.exists());
}

/// `migrate` never writes over its input or an existing file, and refuses a
/// wrong old script and an edit the networks would see, naming the cause;
/// a comment-only edit migrates and the result loads with the edited script.
#[test]
fn migrate_refuses_what_it_cannot_prove_and_never_overwrites() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("c.json");
    let o = metatamp(&["meta-train", "--objects", "1", "--iters", "0", "--hidden", "8", "--out", s(&ck), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = std::fs::read(&ck).unwrap();
    let old = root().join("domains/tabletop.rhai");
    let commented = dir.path().join("commented.rhai");
    std::fs::write(&commented, format!("// a comment\n{}", std::fs::read_to_string(&old).unwrap())).unwrap();
    refused(&["migrate", s(&ck), "--from-domain", s(&old), "--domain", s(&commented), "--out", s(&ck)], &["is the CHECKPOINT input", "refusing to overwrite it"]);
    refused(&["migrate", s(&ck), "--from-domain", s(&commented), "--domain", s(&old), "--out", s(&dir.path().join("x.json"))], &["c.json", "was trained on a script with source hash"]);
    let scaled = patched_domain(dir.path(), "scaled.rhai", "f += [s.held_index() * 1.0];", "f += [s.held_index() * 2.0];");
    refused(&["migrate", s(&ck), "--from-domain", s(&old), "--domain", s(&scaled), "--out", s(&dir.path().join("x.json"))], &["`features` of", "the networks would see other inputs"]);
    assert!(!dir.path().join("x.json").exists());
    let out = dir.path().join("m.json");
    let o = metatamp(&["migrate", s(&ck), "--from-domain", s(&old), "--domain", s(&commented), "--out", s(&out), "--problems", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    refused(&["migrate", s(&ck), "--from-domain", s(&old), "--domain", s(&commented), "--out", s(&out)], &["m.json exists", "--force"]);
    assert_eq!(std::fs::read(&ck).unwrap(), before, "the input checkpoint is untouched");
    let adapted = dir.path().join("a.json");
    let o = metatamp(&["adapt", "--domain", s(&commented), "--specializers", s(&out), "--task", "eval_cyl_mid", "--batches", "0", "--out", s(&adapted)]);
    assert!(o.status.success(), "the migrated checkpoint loads with the edited script: {}", String::from_utf8_lossy(&o.stderr));
}

/// A sampler that allocates without end never reaches the operation limit in
/// useful time; `plan --timeout 3` stops it anyway, with the cause named.
#[test]
fn a_runaway_script_stops_at_the_run_time_limit() {
    let dir = tempfile::tempdir().unwrap();
    let domain = patched_domain(dir.path(), "runaway.rhai", "fn sample_lift(s, args, rng) {", "fn sample_lift(s, args, rng) { loop { let b = []; b.pad(99999, 1.0); }");
    let t = std::time::Instant::now();
    let o = metatamp(&["plan", "--objects", "1", "--strategy", "random", "--domain", s(&domain), "--timeout", "3", "--explain"]);
    let took = t.elapsed().as_secs_f64();
    let out = String::from_utf8_lossy(&o.stdout);
    // No plan (exit 2), and the failure names the script and the cause.
    assert_eq!(o.status.code(), Some(2), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("runaway.rhai: script stopped: the run's time limit passed while it ran"), "{out}");
    assert!(took < 15.0, "took {took:.1} s under --timeout 3 (1 s of grace)");
}

/// A problem the domain cannot build is an error of the run (exit 1, the
/// script's message), not a 0 % row; the report is still written.
#[test]
fn eval_reports_problems_that_could_not_be_run() {
    let dir = tempfile::tempdir().unwrap();
    let domain = patched_domain(dir.path(), "broken.rhai", "fn initial_state(", "fn initial_state(spec, n, rng, s) { throw \"broken on purpose\"; }\nfn initial_state_unused(");
    let json = dir.path().join("r.json");
    refused(&["eval", "--objects", "1", "--problems", "2", "--domain", s(&domain), "--json", s(&json), "--quiet"], &["2 of 2 problems could not be run", "broken on purpose"]);
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert!(r["results"][0]["error"].as_str().unwrap().contains("broken on purpose"), "{r}");
}

/// Training that diverges stops at the iteration where it happened, before
/// a checkpoint no `load` would accept is written.
#[test]
fn diverging_training_is_an_error_naming_the_iteration() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.json");
    refused(&["meta-train", "--objects", "1", "--iters", "3", "--hidden", "8", "--lr", "1e30", "--out", s(&out), "--quiet"], &["MetaLearn iteration 0", "training diverged", "--lr"]);
    assert!(!out.exists(), "a diverged checkpoint was written");
}

#[test]
fn meaningless_learning_settings_and_ignored_flags_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.json");
    let base = ["meta-train", "--objects", "1", "--iters", "1", "--out", s(&out)];
    for (flag, value, needle) in [("--tau", "0", "tau (PlanT's temperature time constant, iterations) must be a positive number, got 0"), ("--t0", "-5", "t0 (PlanT's initial temperature) must be a positive number, got -5"), ("--n-grad-est", "0", "n_grad_est must be at least 1"), ("--inner-iters", "0", "inner_iters"), ("--lr", "0", "lr (the Adam learning rate)")] {
        let arg = format!("{flag}={value}");
        let mut args = base.to_vec();
        args.push(&arg);
        refused(&args, &[needle]);
    }
    assert!(!out.exists());
    refused(&["plan", "--objects", "1", "--strategy", "handcrafted", "--specializers", "whatever.json"], &["--specializers whatever.json is only used by --strategy learned"]);
}

/// Issue 19 item 11: a URDF whose mesh is missing names the link and the
/// file, and says the OS error once (not once per layer of the error chain).
#[test]
fn a_missing_mesh_is_reported_once() {
    let dir = tempfile::tempdir().unwrap();
    let urdf = std::fs::read_to_string(root().join("assets/iiwa14.urdf")).unwrap();
    let at = urdf.find("<collision>").unwrap();
    let g0 = at + urdf[at..].find("<geometry>").unwrap() + "<geometry>".len();
    let g1 = at + urdf[at..].find("</geometry>").unwrap();
    let bad = format!("{}<mesh filename=\"meshes/nowhere.stl\"/>{}", &urdf[..g0], &urdf[g1..]);
    let p = dir.path().join("nomesh.urdf");
    std::fs::write(&p, bad).unwrap();
    let o = metatamp(&["robot", s(&p)]);
    let err = String::from_utf8_lossy(&o.stderr);
    refused(&["robot", s(&p)], &["nomesh.urdf", "link `", "nowhere.stl", "No such file or directory"]);
    assert_eq!(err.matches("No such file or directory").count(), 1, "the cause is repeated: {err}");
}

/// Issue 19 item 7: a specializer that is wrong (here θ of the wrong length)
/// is an error of `plan` and `eval` (exit 1, the function and the script),
/// not a search that quietly finds nothing.
#[test]
fn a_wrong_specializer_is_an_error_of_plan_and_eval() {
    let dir = tempfile::tempdir().unwrap();
    let domain = patched_domain(dir.path(), "short.rhai", "fn grasp_front(s, args, step) { grasp_from(s, args[0], 0.0) }", "fn grasp_front(s, args, step) { [1.0, 2.0] }");
    refused(&["plan", "--objects", "1", "--domain", s(&domain), "--timeout", "5"], &["short.rhai", "`grasp_front` returned 2 values", "5 parameters"]);
    refused(&["eval", "--objects", "1", "--problems", "2", "--domain", s(&domain), "--timeout", "5", "--quiet"], &["2 of 2 problems could not be run", "`grasp_front` returned 2 values"]);
}

/// Issue 19 item 10: Ctrl-C during a long `eval` writes the problems that
/// finished (marked interrupted) and exits 130, instead of losing them.
#[test]
fn an_interrupted_eval_writes_what_finished() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("partial.json");
    let child = Command::new(env!("CARGO_BIN_EXE_metatamp"))
        .current_dir(root())
        .args(["eval", "--objects", "1", "--problems", "20000", "--timeout", "0.001", "--quiet", "--json", s(&json)])
        .env_remove("RUST_LOG")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(3));
    // SAFETY: signalling a child this test started.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted:") && err.contains("of 20000 problems finished"), "{err}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(r["interrupted"], true);
    let n = r["problems"].as_u64().unwrap();
    assert!(n < 20000 && r["results"].as_array().unwrap().len() as u64 == n, "{n}");
}

/// Issue 19 item 4, in training: a learned specializer's frame that never
/// ends stops at PlanT's plan deadline (plus the grace), as an error naming
/// the cause, instead of running until the operation limit.
#[test]
fn a_runaway_script_in_training_stops_at_the_plan_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let domain = patched_domain(dir.path(), "runaway.rhai", "fn frame_grasp(s, args, step) {", "fn frame_grasp(s, args, step) { loop { let b = []; b.pad(99999, 1.0); }");
    let t = std::time::Instant::now();
    refused(
        &["meta-train", "--domain", s(&domain), "--objects", "1", "--iters", "2", "--plan-timeout", "0.5", "--hidden", "8", "--out", s(&dir.path().join("c.json")), "--quiet"],
        &["runaway.rhai", "the run's time limit passed while it ran"],
    );
    assert!(t.elapsed().as_secs_f64() < 20.0, "took {:.1} s", t.elapsed().as_secs_f64());
}

/// Issue 19 item 14: `--resume` with other hidden layers than the
/// checkpoint's is refused (it was ignored); without `--hidden` the
/// checkpoint's are used, and the curve's wall time goes on from the last
/// point instead of restarting at 0.
#[test]
fn resume_keeps_the_checkpoints_network_shape_and_wall_time() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("c.json");
    let first = ["meta-train", "--objects", "1", "--iters", "2", "--hidden", "8", "--eval-every", "1", "--eval-problems", "1", "--eval-timeout", "2", "--quiet", "--out", s(&ck)];
    let o = metatamp(&first);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    refused(&["meta-train", "--objects", "1", "--iters", "3", "--hidden", "16", "--resume", s(&ck), "--out", s(&ck), "--quiet"], &["c.json", "hidden layers [8], not [16]", "leave --hidden out to resume"]);
    let curve = |p: &Path| -> Vec<(u64, f64)> {
        let mut c = p.as_os_str().to_owned();
        c.push(".curve.json");
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(PathBuf::from(c)).unwrap()).unwrap();
        v.as_array().unwrap().iter().map(|p| (p["iteration"].as_u64().unwrap(), p["wall_s"].as_f64().unwrap())).collect()
    };
    let before = curve(&ck);
    let o = metatamp(&["meta-train", "--objects", "1", "--iters", "3", "--eval-every", "1", "--eval-problems", "1", "--eval-timeout", "2", "--resume", s(&ck), "--out", s(&ck), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let after = curve(&ck);
    assert!(after.len() > before.len(), "{before:?} -> {after:?}");
    for w in after.windows(2) {
        assert!(w[1].0 > w[0].0 && w[1].1 >= w[0].1, "the curve's wall time went back after the resume: {after:?}");
    }
}

/// A negative number after a space is the flag's value, refused by its own
/// check (not "unexpected argument '-5'").
#[test]
fn a_negative_value_is_read_as_the_value_and_refused_with_why() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.json");
    refused(&["meta-train", "--t0", "-5", "--iters", "0", "--out", out.to_str().unwrap()], &["t0 (PlanT's initial temperature) must be a positive number, got -5"]);
    refused(&["plan", "--timeout", "-1"], &["--timeout must be a positive number of seconds, got -1"]);
    assert!(!out.exists());
}

/// The 1-based line of the first line of `domains/tabletop.rhai` that
/// starts with `start` (where a patch at that function lands).
fn line_of(start: &str) -> usize {
    let src = std::fs::read_to_string(root().join("domains/tabletop.rhai")).unwrap();
    src.lines().position(|l| l.starts_with(start)).map(|i| i + 1).unwrap_or_else(|| panic!("`{start}` is gone from the domain"))
}

/// `file:line:` followed by a column number, somewhere in `err`.
fn has_position(err: &str, file: &str, line: usize) -> bool {
    let at = format!("{file}:{line}:");
    err.match_indices(&at).any(|(i, _)| err[i + at.len()..].starts_with(|c: char| c.is_ascii_digit()))
}

/// Issue 17 item 4: a runtime error in a sampler or a specializer while
/// planning stops `plan` (with or without `--explain`) and `eval` with exit
/// 1 and the script's `file:line:col` and message; a search never reports
/// it as "no plan" or a 0 % row.
#[test]
fn a_runtime_error_while_planning_stops_plan_and_eval_at_its_position() {
    let dir = tempfile::tempdir().unwrap();
    let sampler = patched_domain(dir.path(), "sampler.rhai", "fn sample_lift(s, args, rng) {", "fn sample_lift(s, args, rng) { throw \"the lift sampler broke\";");
    let line = line_of("fn sample_lift(");
    for explain in [false, true] {
        let mut args = vec!["plan", "--objects", "1", "--strategy", "random", "--domain", s(&sampler), "--timeout", "5"];
        if explain {
            args.push("--explain");
        }
        let o = metatamp(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}\n{}", String::from_utf8_lossy(&o.stdout));
        assert!(has_position(&err, "sampler.rhai", line) && err.contains("the lift sampler broke"), "{args:?}: {err}");
    }
    let o = metatamp(&["eval", "--objects", "1", "--problems", "2", "--strategy", "random", "--domain", s(&sampler), "--timeout", "5", "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(has_position(&err, "sampler.rhai", line) && err.contains("the lift sampler broke"), "{err}");
    // No "0 % solved" table for problems that could not be run.
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!out.contains("solved"), "eval printed a table of problems it could not run:\n{out}");
    // The same for a hand-crafted specializer: a call that does not exist.
    let spec = patched_domain(dir.path(), "spec.rhai", "fn grasp_front(s, args, step) { grasp_from(s, args[0], 0.0) }", "fn grasp_front(s, args, step) { grasp_from_nowhere(s, args[0], 0.0) }");
    let line = line_of("fn grasp_front(");
    for cmd in ["plan", "eval"] {
        let mut args = vec![cmd, "--objects", "1", "--domain", s(&spec), "--timeout", "5"];
        if cmd == "eval" {
            args.extend(["--problems", "2", "--quiet"]);
        }
        let o = metatamp(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{cmd}: {err}");
        assert!(has_position(&err, "spec.rhai", line) && err.contains("grasp_from_nowhere"), "{cmd}: {err}");
    }
}

/// Issue 17 item 4: a loss that returns an integer is refused (not read as
/// a float) at the loss function's `file:line:col`, by `plan`, `meta-train`
/// and `check`.
#[test]
fn a_loss_returning_an_integer_is_refused_at_its_position() {
    let dir = tempfile::tempdir().unwrap();
    let int = patched_domain(dir.path(), "int.rhai", "fn loss_holding(th, s, args) {", "fn loss_holding(th, s, args) { if true { return 1; }");
    let at = format!("int.rhai:{}:", line_of("fn loss_holding("));
    let needles = [at.as_str(), "loss `loss_holding` returned the integer 1: a loss is a float or a dual"];
    refused(&["plan", "--objects", "1", "--domain", s(&int), "--timeout", "5"], &needles);
    refused(&["meta-train", "--domain", s(&int), "--objects", "1", "--iters", "1", "--hidden", "8", "--out", s(&dir.path().join("c.json")), "--quiet"], &needles);
    refused(&["check", s(&int), "--objects", "1", "--samples", "2"], &needles);
}

/// Issue 17 item 4: `metatamp check` passes the shipped domain (exit 0, a
/// row per loss predicate), and on a step-function loss (positive, no slope
/// in θ) warns naming the predicate, exit 0, or 1 with `--strict`;
/// `meta-train` prints that warning once at its start.
#[test]
fn check_passes_tabletop_and_warns_on_a_flat_loss() {
    let o = metatamp(&["check", "domains/tabletop.rhai"]);
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(0), "{out}\n{err}");
    for p in ["OnTable", "Holding", "AtGrasp", "AtPlace"] {
        assert!(out.lines().any(|l| l.starts_with(p)), "no row for {p}: {out}");
    }
    assert!(!err.contains("warning"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let flat = patched_domain(dir.path(), "flat.rhai", "fn loss_at_grasp(th, s, args) {", "fn loss_at_grasp(th, s, args) { if th[2] < 10.0 { return 1.0; }");
    let args = ["check", s(&flat), "--objects", "1", "--samples", "3"];
    let o = metatamp(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("warning: predicate `AtGrasp`: its loss `loss_at_grasp` is positive with a zero gradient in θ"), "{err}");
    assert_eq!(err.matches("warning:").count(), 1, "only AtGrasp is flat: {err}");
    let o = metatamp(&[&args[..], &["--strict"]].concat());
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    let o = metatamp(&["meta-train", "--domain", s(&flat), "--objects", "1", "--iters", "1", "--hidden", "8", "--eval-problems", "1", "--eval-timeout", "1", "--out", s(&dir.path().join("c.json")), "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert_eq!(err.matches("warning: predicate `AtGrasp`").count(), 1, "{err}");
}

/// Issue 17 item 4: `print` and `debug` in a domain script go to stderr with
/// `-v` and nowhere without it.
#[test]
fn script_print_and_debug_show_with_verbose() {
    let dir = tempfile::tempdir().unwrap();
    let d = patched_domain(dir.path(), "say.rhai", "fn grasp_front(s, args, step) {", "fn grasp_front(s, args, step) { print(\"printed by grasp_front\"); debug(\"debugged by grasp_front\");");
    let o = metatamp(&["-v", "plan", "--objects", "1", "--domain", s(&d), "--timeout", "5"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("printed by grasp_front") && err.contains(&format!("say.rhai:{}:", line_of("fn grasp_front("))) && err.contains("debugged by grasp_front"), "{err}");
    let o = metatamp(&["plan", "--objects", "1", "--domain", s(&d), "--timeout", "5"]);
    let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(!all.contains("by grasp_front"), "{all}");
}

//! The experiment scripting frontend: a tiny script runs an evaluation and
//! writes its files; mistakes are positioned errors.

use std::path::PathBuf;

use metatamp::experiment::{ExperimentContext, ScriptArgs, run_script};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(src: &str) -> (Result<(), String>, tempfile::TempDir) {
    run_with(src, &[])
}

fn run_with(src: &str, args: &[&str]) -> (Result<(), String>, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("tempdir");
    let script = dir.path().join("exp.rhai");
    std::fs::write(&script, src).expect("write script");
    let exp = ExperimentContext { profile: "quick".into(), out_dir: dir.path().join("out"), plugin_dirs: vec![], seed: 3, quiet: true, executor: Default::default(), args: ScriptArgs::parse(args).expect("args") };
    // Scripts name the domain relative to the workspace root.
    std::env::set_current_dir(root()).expect("cd");
    (run_script(&script, exp).map_err(|e| e.to_string()), dir)
}

#[test]
fn a_script_evaluates_and_writes_tables() {
    let (r, dir) = run(r#"
        let d = load_domain("domains/tabletop.rhai");
        let r = evaluate(d, #{ strategy: "handcrafted", objects: 2, problems: 2, timeout: 5.0, max_effort: 40 });
        if r.problems != 2 { throw "wrong problem count"; }
        write_json("r.json", r);
        write_text("t.md", table_md(["system", "solve %"], [["handcrafted", 100.0 * r.solve_rate]]));
        if tasks(d, "eval").len() != 3 { throw "expected 3 eval tasks"; }
        let v = plan_view(d, #{ task: "eval_cyl_mid", objects: 2, seed: 0, timeout: 10.0, attempts: true }, "plan.html");
        if v.bytes < 1000 { throw "page too small"; }
        // `solved` is the validator's verdict, as in evaluations (the same problem).
        let e = evaluate(d, #{ strategy: "handcrafted", objects: 2, problems: 1, timeout: 10.0, tasks: ["eval_cyl_mid"], seed: 0 });
        if v.solved != (e.solved == 1) || v.solved && v.steps == 0 { throw `plan_view says solved = ${v.solved}, evaluate ${e.solved}`; }
        plot_curve("curve", "solve % against iteration", "iteration", "solve %", #{ ad: [[0, 10.0], [100, 40.0]], ss: [[0, 20.0], [100, 30.0]] });
        plot_histogram("effort", "search effort", "effort", [1, 2, 2, 3, 5, 8], 4);
    "#);
    r.unwrap();
    for f in ["plan.html", "curve.svg", "curve.png", "effort.svg", "effort.png"] {
        let len = std::fs::metadata(dir.path().join("out").join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 500, "{f}: {len} bytes");
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/r.json")).unwrap()).unwrap();
    assert_eq!(json["problems"], 2);
    assert!(json["solve_rate"].as_f64().is_some());
    let md = std::fs::read_to_string(dir.path().join("out/t.md")).unwrap();
    assert!(md.starts_with("| system | solve % |\n|---|---|\n| handcrafted |"), "{md}");
}

#[test]
fn mistakes_are_positioned_errors() {
    let (r, _d) = run("let d = load_domain(\"domains/tabletop.rhai\");\nevaluate(d, #{ stratgy: \"random\" });");
    let e = r.unwrap_err();
    assert!(e.contains("exp.rhai:2:") && e.contains("unknown option `stratgy`"), "{e}");
    let (r, _d) = run("write_text(\"../escape.txt\", \"x\");");
    let e = r.unwrap_err();
    assert!(e.contains("exp.rhai:1:") && e.contains("inside the output folder"), "{e}");
    let (r, _d) = run("let d = load_domain(\"domains/nope.rhai\");");
    assert!(r.unwrap_err().contains("cannot read domain script"));
    let (r, _d) = run("let d = load_domain(\"domains/tabletop.rhai\");\nevaluate(d, #{ planner: \"no-such-planner\", problems: 1 });");
    assert!(r.unwrap_err().contains("no-such-planner"));
}

#[test]
fn script_arguments_are_typed_by_their_defaults_and_errors_name_the_key() {
    let src = r#"
        let n = arg("objects", 3);
        let lr = arg("lr", 0.5);
        let on = arg("on", false);
        let name = arg("name", "none");
        write_json("a.json", #{ n: n, lr: lr, on: on, name: name, path: arg("path") });
    "#;
    let (r, dir) = run_with(src, &["objects=5", "lr=1e-2", "on=true", "path=x/y.json"]);
    r.unwrap();
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/a.json")).unwrap()).unwrap();
    assert_eq!((j["n"].as_i64(), j["lr"].as_f64(), j["on"].as_bool()), (Some(5), Some(1e-2), Some(true)), "{j}");
    assert_eq!((j["name"].as_str(), j["path"].as_str()), (Some("none"), Some("x/y.json")), "{j}");
    // A value of the wrong type, a missing required argument: positioned errors naming the key.
    let (r, _d) = run_with(src, &["objects=five", "path=p"]);
    let e = r.unwrap_err();
    assert!(e.contains("exp.rhai:2:") && e.contains("--arg objects=five: expected an integer"), "{e}");
    let (r, _d) = run_with(src, &[]);
    let e = r.unwrap_err();
    assert!(e.contains("exp.rhai:6:") && e.contains("script argument `path` not given"), "{e}");
    // Malformed words never reach the script.
    for bad in [&["objects"][..], &["=3"], &["a=1", "a=2"]] {
        assert!(ScriptArgs::parse(bad).is_err(), "{bad:?}");
    }
    let given = ScriptArgs::parse(&["objcts=5"]).unwrap();
    assert_eq!(given.unread(), vec!["objcts".to_string()]);
}

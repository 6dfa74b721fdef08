//! The experiment frontend's learning API (`meta_train`, `adapt`,
//! `adapt_and_evaluate`, `evaluate` with learned specializers) on a tiny
//! configuration: one object, a few iterations, a one-problem budget.

use std::path::PathBuf;
use std::sync::Mutex;

use metatamp::experiment::{ExperimentContext, run_script};

/// The tests change the working directory: one at a time.
static CWD: Mutex<()> = Mutex::new(());

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(src: &str) -> (Result<(), String>, tempfile::TempDir) {
    let _g = CWD.lock().unwrap_or_else(|p| p.into_inner());
    let dir = tempfile::tempdir().expect("tempdir");
    let script = dir.path().join("exp.rhai");
    std::fs::write(&script, src).expect("write script");
    let exp = ExperimentContext { profile: "quick".into(), out_dir: dir.path().join("out"), plugin_dirs: vec![], seed: 5, quiet: true, executor: Default::default(), args: Default::default() };
    std::env::set_current_dir(root()).expect("cd");
    (run_script(&script, exp).map_err(|e| e.to_string()), dir)
}

/// Tiny, fast settings shared by the scripts below.
const TINY: &str = r#"
let d = load_domain("domains/tabletop.rhai");
let tiny = #{ objects: 1, iters: 2, eval_every: 1, eval_problems: 1, eval_timeout: 2.0, eval_effort_per_object: 4,
              adapt_batches: 1, hidden: [8], inner_iters: 1, n_grad_est: 1, n_plans: 1, n_skeletons: 1,
              plan_timeout: 2.0, ss_batch: 1, ss_timeout: 1.0, ss_effort_per_object: 2 };
"#;

#[test]
fn meta_train_adapt_and_evaluate_return_the_documented_fields() {
    let src = format!(
        r#"{TINY}
        let opts = tiny;
        opts.learner = "ad";
        opts.checkpoint = "ad1.json";
        opts.train_tasks = [tasks(d, "train")[0], tasks(d, "train")[1]];
        let r = meta_train(d, opts);
        for k in ["curve", "final_solve_rate", "iters_to_50", "train_time_s", "wall_time_s", "specializers", "checkpoint", "loss_curve", "final_per_task"] {{
            if !(k in r) {{ throw "meta_train result lacks " + k; }}
        }}
        if r.curve.len() != 3 {{ throw "expected 3 curve points (iterations 0, 1, 2), got " + r.curve.len(); }}
        if r.curve[0][0] != 0 || r.curve[2][0] != 2 {{ throw "curve iterations " + r.curve; }}
        if r.final_solve_rate < 0.0 || r.final_solve_rate > 1.0 {{ throw "solve rate out of range"; }}
        if r.iters_to_50 != -1 && r.iters_to_50 < 1 {{ throw "bad iters_to_50 " + r.iters_to_50; }}
        if r.train_time_s > r.wall_time_s {{ throw "training time exceeds wall time"; }}
        let s = r.specializers;
        if s.objects != 1 || s.learner != "ad" || s.iteration != 2 {{ throw "handle: " + s.to_string(); }}

        if r.reused {{ throw "a first run cannot be reused"; }}
        // The finished run stands in for an identical one...
        opts.reuse = true;
        let r2 = meta_train(d, opts);
        if !r2.reused || r2.curve.len() != 3 || r2.iters_to_50 != r.iters_to_50 || r2.specializers.iteration != 2 {{ throw "reuse: " + r2; }}
        // ...but not for other settings.
        opts.iters = 1;
        let r3 = meta_train(d, opts);
        if r3.reused || r3.iters != 1 {{ throw "reused a run with other settings"; }}

        let t = tasks(d, "eval")[0];
        let a = adapt(d, s, #{{ task: t, batches: 1, hidden_unused_check: 0 }});
    "#
    );
    // `adapt` refuses an unknown option, at its position.
    let (r, _dir) = run(&src);
    let e = r.unwrap_err();
    assert!(e.contains("exp.rhai:") && e.contains("adapt: unknown option `hidden_unused_check`"), "{e}");

    let src = format!(
        r#"{TINY}
        let opts = tiny;
        opts.learner = "ss";
        let r = meta_train(d, opts);
        let s = r.specializers;
        let t = tasks(d, "eval")[0];
        let a = adapt(d, s, #{{ task: t, n_plans: 1, plan_timeout: 2.0, ss_batch: 1, ss_timeout: 1.0, ss_effort_per_object: 2 }});
        if a.learner != "ss" {{ throw "adapt kept the learner? " + a.learner; }}
        let e = evaluate(d, #{{ strategy: "learned", specializers: a, tasks: [t], problems: 1, timeout: 2.0, max_effort: 4 }});
        if e.problems != 1 || e.objects != 1 {{ throw "evaluate learned: " + e.problems + " problems, " + e.objects + " objects"; }}
        let ae = adapt_and_evaluate(d, s, #{{ batches: 0, problems: 3, timeout: 2.0, max_effort: 4 }});
        for k in ["solve_rate", "search_effort", "times", "per_task", "adapt_time_s", "stop_reasons"] {{
            if !(k in ae) {{ throw "adapt_and_evaluate result lacks " + k; }}
        }}
        if ae.times.len() != 3 || ae.per_task.len() != 3 {{ throw "3 problems over 3 final tasks expected"; }}
        let rnd = init_specializers(d, #{{ objects: 1, hidden: [8], seed: 1 }});
        let ae2 = adapt_and_evaluate(d, rnd, #{{ learner: "ad", batches: 1, problems: 1, timeout: 2.0, max_effort: 4,
                                               n_plans: 1, n_skeletons: 1, plan_timeout: 2.0 }});
        write_json("ae.json", ae2);
        // One adaptation, two budgets: an array of two results.
        let two = adapt_and_evaluate(d, s, #{{ batches: 1, problems: 2, budgets: [#{{ timeout: 2.0, label: "time" }}, #{{ timeout: 2.0, max_effort: 3, label: "effort" }}] }});
        if two.len() != 2 || two[0].label != "time" || two[1].max_effort != 3 {{ throw "budgets: " + two; }}
        plot_budget_log("anytime", "anytime", "budget (s)", #{{ a: [[0.01, 0.0], [0.1, 50.0], [1.0, 100.0]] }});
        let p = save_specializers(d, a, "ss1.json");
        let back = load_specializers(d, p);
        if back.learner != "ss" || back.objects != 1 {{ throw "reloaded: " + back.to_string(); }}
    "#
    );
    let (r, dir) = run(&src);
    r.unwrap();
    for f in ["ae.json", "anytime.svg", "anytime.png", "ss1.json"] {
        assert!(dir.path().join("out").join(f).is_file(), "{f} missing");
    }
}

#[test]
fn learning_api_mistakes_are_positioned_errors() {
    let cases = [
        ("meta_train(d, #{ objects: 1, itres: 3 });", "meta_train: unknown option `itres`"),
        ("meta_train(d, #{ objects: 1, iters: \"many\" });", "`iters` must be an integer"),
        ("meta_train(d, #{ objects: 1, learner: \"sgd\" });", "no learner plugin named `sgd`"),
        ("meta_train(d, #{ objects: 1, train_tasks: [\"nope\"] });", "no task `nope`"),
        ("meta_train(d, #{ objects: 1, reuse: true });", "`reuse` needs `checkpoint`"),
        ("evaluate(d, #{ strategy: \"learned\", problems: 1 });", "needs `specializers`"),
        ("evaluate(d, #{ strategy: \"learned\", specializers: 3, problems: 1 });", "must be a Specializers value"),
        ("let s = init_specializers(d, #{ objects: 1, hidden: [8] });\nevaluate(d, #{ strategy: \"learned\", specializers: s, objects: 2 });", "built for 1 objects, not 2"),
        ("let s = init_specializers(d, #{ objects: 1, hidden: [8] });\nadapt(d, s, #{ batches: 1 });", "`task` is required"),
    ];
    for (body, want) in cases {
        let src = format!("let d = load_domain(\"domains/tabletop.rhai\");\n{body}");
        let (r, _dir) = run(&src);
        let e = r.unwrap_err();
        let line = 1 + body.lines().count();
        assert!(e.contains(&format!("exp.rhai:{line}:")) && e.contains(want), "{body}: {e}");
    }
}

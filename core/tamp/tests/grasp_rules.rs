//! Grasp rules are the domain's (issue 17): the engine's `side_grasp_legal`
//! and `lip_grasp_legal` take every threshold from the script, and a bad
//! rule is an error of the run at the call's position.

use std::path::PathBuf;
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_tamp::{Domain, Handcrafted, SearchConfig, Searcher, generate};

fn tabletop_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai")
}

/// Tabletop with `old` replaced by `new`, searched on one problem with the
/// hand-crafted rules: the search's error, if any.
fn search_error(old: &str, new: &str) -> Option<String> {
    let src = std::fs::read_to_string(tabletop_path()).unwrap();
    assert!(src.contains(old), "the test expects `{old}` in tabletop.rhai");
    let d = Domain::load_str(&src.replacen(old, new, 1), "bad.rhai", tabletop_path().parent().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    let p = generate(&d, "eval_mix_all", 2, 1).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = RrtConnect::new(1);
    let mut strategy = Handcrafted;
    let config = SearchConfig { timeout: Duration::from_secs(30), seed: 1, ..SearchConfig::default() };
    let mut s = Searcher { domain: &d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    s.run().err().map(|e| e.to_string())
}

fn line_of(needle: &str) -> usize {
    let src = std::fs::read_to_string(tabletop_path()).unwrap();
    src.lines().position(|l| l.contains(needle)).map(|i| i + 1).unwrap()
}

#[test]
fn tabletops_rules_plan_and_bad_rules_stop_the_run_at_the_call() {
    // The shipped rules plan (the comparison with the engine's former
    // built-in thresholds, problem by problem, is in docs/results.md).
    assert_eq!(search_error("", ""), None);
    let side = "const SIDE_GRASP = #{ offset: 0.01, low: 0.25, high: 0.8, pitch: 0.1 };";
    let call = line_of("w.side_grasp_legal(o, SIDE_GRASP)");
    let cases = [
        ("const SIDE_GRASP = #{ offset: 0.01, low: 0.25, high: 0.8 };", "side_grasp_legal: missing field `pitch` (the rule takes offset, low, high, pitch)"),
        ("const SIDE_GRASP = #{ offset: 0.01, low: 0.25, high: 0.8, pitch: 0.1, yaw: 1.0 };", "side_grasp_legal: unknown field `yaw`"),
        ("const SIDE_GRASP = #{ offset: -0.01, low: 0.25, high: 0.8, pitch: 0.1 };", "side_grasp_legal: `offset` must be a finite number ≥ 0, got -0.01"),
        ("const SIDE_GRASP = #{ offset: \"1 cm\", low: 0.25, high: 0.8, pitch: 0.1 };", "side_grasp_legal: `offset` must be a finite number ≥ 0, got 1 cm"),
    ];
    for (bad, want) in cases {
        let e = search_error(side, bad).unwrap_or_else(|| panic!("{bad}: the run went on"));
        assert!(e.contains(&format!("bad.rhai:{call}:")) && e.contains(want), "wanted `{want}` at line {call}: {e}");
    }
    // A lip rule on an object without a lip.
    let e = search_error("if w.object_kind(o) == \"cylinder\" { w.side_grasp_legal(o, SIDE_GRASP) }", "if false { w.side_grasp_legal(o, SIDE_GRASP) }").expect("an error");
    assert!(e.contains("lip_grasp_legal: object `cylinder_") && e.contains("(cylinder) has no lip"), "{e}");
}

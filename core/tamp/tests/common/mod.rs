//! Shared by the integration tests: the tabletop domain with only
//! script-written losses, and one validated hand-crafted search.

use std::path::PathBuf;
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_tamp::validate::validator_check;
use metatamp_tamp::{Domain, Handcrafted, SearchConfig, Searcher, validate_plan};

/// Searches one problem with the hand-crafted specializers (RRT-Connect
/// seeded by `seed`, 20 s); the plan, if found, must pass the validator.
#[allow(dead_code)]
pub fn solve_handcrafted(d: &Domain, p: &metatamp_tamp::Problem, seed: u64) -> Option<metatamp_tamp::search::SolvedPlan> {
    let mut planner = RrtConnect::new(seed);
    let mut strategy = Handcrafted;
    let config = SearchConfig { timeout: Duration::from_secs(20), seed, ..SearchConfig::default() };
    let mut s = Searcher { domain: d, problem: p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    let out = s.run().unwrap_or_else(|e| panic!("{e}"));
    let plan = out.plan?;
    let report = validate_plan(d, p, &plan, validator_check(&config, config.motion_resolution / 8.0), 1e-9);
    assert!(report.valid, "seed {seed}: {:?}", report.errors);
    Some(plan)
}

/// The tabletop domain with only script-written losses and the plainest
/// references: the native clearance/reach queries replaced by constants (their
/// slopes are themselves finite differences, which an exact-gradient check
/// cannot hold to 1e-4; `tests/arm_clearance.rs` tests them). The learned
/// specializers are the shipped paper-form ones (random initialisation), so
/// untrained networks violate effects and every layer has a gradient.
#[allow(dead_code)]
pub fn script_loss_domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    let src = std::fs::read_to_string(&p).unwrap();
    let swaps = [
        ("s.arm_clearance(th, o)", "dual(1.0)"),
        ("s.arm_clearance(back, o)", "dual(1.0)"),
        ("s.arm_clearance(th, \"\")", "dual(1.0)"),
        ("s.reach_error(th)", "dual(0.0)"),
        ("s.reach_error(back)", "dual(0.0)"),
    ];
    let mut src = src;
    for (from, to) in swaps {
        assert!(src.contains(from), "the test expects `{from}` in domains/tabletop.rhai");
        src = src.replace(from, to);
    }
    assert!(!src.contains("arm_clearance(") && !src.contains("reach_error("), "a native query was left in the script-loss domain");
    Domain::load_str(&src, "tabletop_script_losses.rhai", p.parent().unwrap()).unwrap_or_else(|e| panic!("{e}"))
}

/// The learned maps of `domains/tabletop.rhai` as shipped (the paper's form),
/// each with its residual form (an option, and the ablation of the paper's
/// form): network i of an operator corrects its i-th hand-crafted rule and
/// starts exactly on it (`init_scale: 0`).
pub const RESIDUAL_LEARNED: [(&str, &str); 4] = [
    (
        r#"learned: #{ count: 3, base: "frame_grasp", scale: [0.08, 0.08, 0.13, 3.1416, 0.95], init_scale: 1.0, bound: true, turn: ["x", "y", "yaw"] },"#,
        r#"learned: #{ count: 3, base: ["grasp_front", "grasp_left", "grasp_right"], scale: [0.06, 0.06, 0.12, 3.1416, 1.6], init_scale: 0.0, bound: true },"#,
    ),
    (
        r#"learned: #{ count: 3, base: "frame_lift", scale: [0.04, 0.04, 0.075, 0.3, 0.3], init_scale: 1.0, bound: true },"#,
        r#"learned: #{ count: 3, base: ["lift_short", "lift_medium", "lift_high"], scale: [0.03, 0.03, 0.2, 0.2, 0.2], init_scale: 0.0, bound: true },"#,
    ),
    (
        r#"learned: #{ count: 3, base: "frame_above_goal", scale: [0.32, 0.32, 0.035, 3.1416, 0.3], init_scale: 1.0, bound: true },"#,
        r#"learned: #{ count: 3, base: ["above_goal_front", "above_goal_middle", "above_goal_back"], scale: [0.2, 0.2, 0.1, 1.0, 0.3], init_scale: 0.0, bound: true },"#,
    ),
    (
        r#"learned: #{ count: 1, base: "frame_lower", scale: [0.03, 0.03, 0.045, 0.2, 0.2], init_scale: 1.0, bound: true },"#,
        r#"learned: #{ count: 1, base: "lower_onto_table", scale: [0.03, 0.03, 0.12, 0.2, 0.2], init_scale: 0.0, bound: true },"#,
    ),
];

/// The tabletop domain with the residual learned maps ([`RESIDUAL_LEARNED`]).
#[allow(dead_code)]
pub fn residual_domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    let mut src = std::fs::read_to_string(&p).unwrap();
    for (from, to) in RESIDUAL_LEARNED {
        assert!(src.contains(from), "the test expects `{from}` in domains/tabletop.rhai");
        src = src.replace(from, to);
    }
    Domain::load_str(&src, "tabletop_residual.rhai", p.parent().unwrap()).unwrap_or_else(|e| panic!("{e}"))
}

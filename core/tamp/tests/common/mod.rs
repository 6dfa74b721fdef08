//! Shared by the integration tests that need the tabletop domain with only
//! script-written losses.

use std::path::PathBuf;

use metatamp_tamp::Domain;

/// The tabletop domain with only script-written losses and the plainest
/// references: the native clearance/reach queries replaced by constants (their
/// slopes are themselves finite differences, which an exact-gradient check
/// cannot hold to 1e-4; `tests/arm_clearance.rs` tests them), and the
/// references of the kind-blind parametrisation (one per operator; lift and
/// place at the current pose) with the default output-layer scale, so
/// untrained networks violate effects and every layer has a gradient.
pub fn script_loss_domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    let src = std::fs::read_to_string(&p).unwrap();
    let swaps = [
        ("s.arm_clearance(th, o)", "dual(1.0)"),
        ("s.arm_clearance(back, o)", "dual(1.0)"),
        ("s.arm_clearance(th, \"\")", "dual(1.0)"),
        ("s.reach_error(th)", "dual(0.0)"),
        ("s.reach_error(back)", "dual(0.0)"),
        ("base: [\"grasp_front\", \"grasp_left\", \"grasp_right\"]", "base: \"base_grasp\""),
        ("base: [\"lift_short\", \"lift_medium\", \"lift_high\"]", "base: \"base_here\""),
        ("base: [\"next_slot_0\", \"next_slot_1\", \"next_slot_2\"]", "base: \"base_above_goal\""),
        ("base: \"base_lower\"", "base: \"base_here\""),
    ];
    let mut src = src;
    for (from, to) in swaps {
        assert!(src.contains(from), "the test expects `{from}` in domains/tabletop.rhai");
        src = src.replace(from, to);
    }
    let src = src.replace(", init_scale: 0.0", "");  // (`bound` stays: the check covers the tanh)
    assert!(!src.contains("arm_clearance(") && !src.contains("reach_error("), "a native query was left in the script-loss domain");
    Domain::load_str(&src, "tabletop_script_losses.rhai", p.parent().unwrap()).unwrap_or_else(|e| panic!("{e}"))
}

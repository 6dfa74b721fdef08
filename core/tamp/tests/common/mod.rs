//! Shared by the integration tests that need the tabletop domain with only
//! script-written losses.

use std::path::PathBuf;

use metatamp_tamp::Domain;

/// The tabletop domain with only script-written losses and the plainest
/// references: the native clearance/reach queries replaced by constants (their
/// slopes are themselves finite differences, which an exact-gradient check
/// cannot hold to 1e-4; `tests/arm_clearance.rs` tests them), and the
/// lift/place references at the current pose, so untrained networks violate
/// effects and there is something to learn.
pub fn script_loss_domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    let src = std::fs::read_to_string(&p).unwrap();
    let swaps = [
        ("s.arm_clearance(th, o)", "dual(1.0)"),
        ("s.arm_clearance(back, o)", "dual(1.0)"),
        ("s.arm_clearance(th, \"\")", "dual(1.0)"),
        ("s.reach_error(th)", "dual(0.0)"),
        ("s.reach_error(back)", "dual(0.0)"),
        ("base: \"base_lift\"", "base: \"base_here\""),
        ("base: \"base_lower\"", "base: \"base_here\""),
    ];
    let mut src = src;
    for (from, to) in swaps {
        assert!(src.contains(from), "the test expects `{from}` in domains/tabletop.rhai");
        src = src.replace(from, to);
    }
    assert!(!src.contains("arm_clearance(") && !src.contains("reach_error("), "a native query was left in the script-loss domain");
    Domain::load_str(&src, "tabletop_script_losses.rhai", p.parent().unwrap()).unwrap_or_else(|e| panic!("{e}"))
}

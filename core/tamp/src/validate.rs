//! The independent plan validator. It trusts nothing the search computed
//! except the plan itself (operators, arguments, θ, configurations, paths) and
//! replays it from the problem's initial state:
//! - symbolically: each action applicable in the original initial state's
//!   trajectory (no optimistic infeasibility fluents), goal contained at the end;
//! - geometrically: each `apply` re-run in replay mode (the recorded
//!   configuration must reach θ's pose; attach/release recomputed), each motion
//!   path starting and ending where it must and collision-free when re-checked
//!   with a fresh collision checker: certified (no collision between checked
//!   states) by default, or discretely at a resolution finer than planning
//!   used;
//! - each positive effect's predicate loss zero in the resulting world state,
//!   and each goal fluent's loss zero in the final state.

use std::time::Instant;

use serde::Serialize;

use crate::domain::Domain;
use crate::problem::Problem;
use crate::search::{SearchConfig, SearchStats, SolvedPlan};
use crate::skeleton::SymbolicReplay;
use crate::step::{StepExecutor, StepMode, StepSpec};
use metatamp_world::motion::MotionCheck;

#[derive(Debug, Clone, Serialize)]
pub struct ValidationReport {
    pub valid: bool,
    /// How motions were re-checked.
    pub check: MotionCheck,
    pub motions_checked: usize,
    pub effects_checked: usize,
    pub errors: Vec<String>,
}

/// Tool-pose tolerance (m) between a recorded configuration and θ's pose.
pub const POSE_TOLERANCE: f64 = 1e-3;

/// The coarsest re-check the validator accepts (rad): the default search's
/// 0.02 rad at 1/8. A coarser `resolution` (from a loosened search option) is
/// tightened to this, so no user option switches the validator off.
pub const MAX_VALIDATION_RESOLUTION: f64 = 0.0025;

/// The finest re-check (rad): below it a long motion would take minutes.
pub const MIN_VALIDATION_RESOLUTION: f64 = 1e-5;

/// The validator's motion check for a search configured as `search`: the
/// search's certified check, or a discrete one at `resolution` (which should
/// be finer than the search's).
pub fn validator_check(search: &SearchConfig, resolution: f64) -> MotionCheck {
    search.motion_check_at(resolution)
}

/// Replays and checks a plan. A discrete check's resolution is kept within
/// [`MIN_VALIDATION_RESOLUTION`, `MAX_VALIDATION_RESOLUTION`] (NaN counts as
/// the coarsest); a certified check's tolerance within (0, 1 mm] (else the
/// default), so no option switches the validator off.
pub fn validate_plan(domain: &Domain, problem: &Problem, plan: &SolvedPlan, check: MotionCheck, effect_tolerance: f64) -> ValidationReport {
    let check = match check {
        MotionCheck::Discrete { resolution } => MotionCheck::Discrete {
            resolution: if resolution.is_nan() { MAX_VALIDATION_RESOLUTION } else { resolution.clamp(MIN_VALIDATION_RESOLUTION, MAX_VALIDATION_RESOLUTION) },
        },
        MotionCheck::Certified { tolerance } => MotionCheck::Certified {
            tolerance: if tolerance > 0.0 && tolerance <= 1e-3 { tolerance } else { metatamp_world::collision::DEFAULT_CERTIFIED_TOLERANCE },
        },
    };
    let mut errors = Vec::new();
    let mut motions_checked = 0;
    let mut effects_checked = 0;

    // Symbolic replay.
    match SymbolicReplay::new(domain, problem) {
        Ok(mut sym) => {
            for (j, s) in plan.steps.iter().enumerate() {
                if let Err(e) = sym.apply(&s.operator, &s.args) {
                    errors.push(format!("step {} {}({}): {e}", j + 1, s.operator, s.args.join(", ")));
                    break;
                }
            }
            if errors.is_empty() {
                for g in sym.unmet_goals() {
                    errors.push(format!("goal {g} does not hold after the plan"));
                }
            }
        }
        Err(e) => errors.push(format!("cannot ground the problem: {e}")),
    }

    // Geometric replay: the one step executor in replay mode, with a
    // fresh collision checker.
    let config = SearchConfig { effect_tolerance, ..SearchConfig::default() };
    let mut exec = match StepExecutor::new(domain, problem, &config, problem.seed, Instant::now()) {
        Ok(e) => e,
        Err(e) => {
            errors.push(e.to_string());
            return ValidationReport { valid: false, check, motions_checked, effects_checked, errors };
        }
    };
    let mut stats = SearchStats::default();
    let mut state = problem.view();
    for (j, s) in plan.steps.iter().enumerate() {
        let here = format!("step {} {}({})", j + 1, s.operator, s.args.join(", "));
        let Some((a, op)) = domain.operator(&s.operator) else {
            errors.push(format!("{here}: unknown operator"));
            break;
        };
        let add = crate::skeleton::positive_effects(op, &s.args);
        let mode = StepMode::Replay { q: &s.q, path: s.path.as_deref(), check, tolerance: POSE_TOLERANCE };
        let spec = StepSpec { index: j, operator: a, args: &s.args, add: &add };
        match exec.execute(None, mode, spec, &state, &s.theta, &mut stats) {
            Ok(done) => {
                motions_checked += usize::from(op.motion);
                effects_checked += done.effects_checked;
                state = done.next;
            }
            Err(f) => {
                let why = match f.reason {
                    crate::search::FailureReason::EffectLoss { fluent, loss } => format!("effect {fluent} not achieved: loss {loss:.3e}"),
                    r @ crate::search::FailureReason::Script { .. } => r.summary(),
                    crate::search::FailureReason::Apply { detail } => detail,
                    crate::search::FailureReason::Motion { status, .. } => status,
                    r => r.summary(),
                };
                errors.push(format!("{here}: {why}"));
                break;
            }
        }
    }
    if errors.is_empty() {
        // A goal's loss is read at the hand's final pose (θ of the state):
        // a loss that scores the last release from θ then sees that release.
        let here = crate::script_api::theta_from_pose(&state.ee);
        for g in &problem.goal {
            match domain.effect_loss(&g.predicate, &g.args, &state, &here) {
                Ok(Some(l)) if l > effect_tolerance => errors.push(format!("goal {g} not achieved in the final world state: loss {l:.3e}")),
                Ok(_) => {}
                Err(e) => errors.push(format!("goal {g}: {e}")),
            }
        }
    }
    ValidationReport { valid: errors.is_empty(), check, motions_checked, effects_checked, errors }
}

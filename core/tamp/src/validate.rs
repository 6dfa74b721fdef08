//! The independent plan validator. It trusts nothing the search computed
//! except the plan itself (operators, arguments, θ, configurations, paths) and
//! replays it from the problem's initial state:
//! - symbolically: each action applicable in the original initial state's
//!   trajectory (no optimistic infeasibility fluents), goal contained at the end;
//! - geometrically: each `apply` re-run in replay mode (the recorded
//!   configuration must reach θ's pose; attach/release recomputed), each motion
//!   path starting and ending where it must and collision-free when re-checked
//!   at a resolution finer than planning used, with a fresh collision checker;
//! - each positive effect's predicate loss zero in the resulting world state,
//!   and each goal fluent's loss zero in the final state.

use std::sync::{Arc, Mutex};

use rhai::{Array, Dynamic};
use serde::Serialize;

use metatamp_plugin_api::Path as MotionPath;
use metatamp_world::collision::CollisionChecker;
use metatamp_world::motion::validate_path;

use crate::domain::Domain;
use crate::problem::Problem;
use crate::script_api::{ApplyRecord, MoveMode, ScriptWorld, WorldEdit};
use crate::search::{SolvedPlan, effect_loss, motion_world};
use crate::skeleton::SymbolicReplay;

#[derive(Debug, Clone, Serialize)]
pub struct ValidationReport {
    pub valid: bool,
    /// Joint-space distance between re-checked states (rad).
    pub resolution: f64,
    pub motions_checked: usize,
    pub effects_checked: usize,
    pub errors: Vec<String>,
}

/// Tool-pose tolerance (m) between a recorded configuration and θ's pose.
pub const POSE_TOLERANCE: f64 = 1e-3;

/// Replays and checks a plan; `resolution` should be finer than the search's.
pub fn validate_plan(domain: &Domain, problem: &Problem, plan: &SolvedPlan, resolution: f64, effect_tolerance: f64) -> ValidationReport {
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

    // Geometric replay.
    let mut checker = match CollisionChecker::new(&problem.scene) {
        Ok(c) => c,
        Err(e) => {
            errors.push(format!("cannot build the collision world: {e}"));
            return ValidationReport { valid: false, resolution, motions_checked, effects_checked, errors };
        }
    };
    let mut state = problem.view();
    for (j, s) in plan.steps.iter().enumerate() {
        let here = format!("step {} {}({})", j + 1, s.operator, s.args.join(", "));
        let Some((_, op)) = domain.operator(&s.operator) else {
            errors.push(format!("{here}: unknown operator"));
            break;
        };
        if s.theta.len() != op.params.dim() {
            errors.push(format!("{here}: θ has {} values, the operator {}", s.theta.len(), op.params.dim()));
            break;
        }
        for (i, v) in s.theta.iter().enumerate() {
            if *v < op.params.lower[i] - 1e-9 || *v > op.params.upper[i] + 1e-9 {
                errors.push(format!("{here}: θ[{i}] = {v} is outside [{}, {}]", op.params.lower[i], op.params.upper[i]));
            }
        }
        let edit = WorldEdit {
            view: state.clone(),
            mode: MoveMode::Replay { q: Some(s.q.clone()), tolerance: POSE_TOLERANCE },
            record: ApplyRecord::default(),
        };
        let world = ScriptWorld(Arc::new(Mutex::new(edit)));
        let args: Array = s.args.iter().map(|a| Dynamic::from(a.clone())).collect();
        let theta: Array = s.theta.iter().map(|x| Dynamic::from_float(*x)).collect();
        match domain.call::<bool>(&op.apply_fn, (world.clone(), args, theta)) {
            Ok(true) => {}
            Ok(false) => {
                let e = world.0.lock().expect("world lock");
                errors.push(format!("{here}: replay refused: {}", e.record.failure.clone().unwrap_or_default()));
                break;
            }
            Err(e) => {
                errors.push(format!("{here}: {e}"));
                break;
            }
        }
        let next = world.0.lock().expect("world lock").view.clone();
        if op.motion {
            match &s.path {
                None => errors.push(format!("{here}: motion step without a path")),
                Some(p) => {
                    let close = |a: &[f64], b: &[f64]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
                    if p.first().is_none_or(|q| !close(q, &state.ws.q)) {
                        errors.push(format!("{here}: the motion does not start at the previous configuration"));
                    }
                    if p.last().is_none_or(|q| !close(q, &s.q)) {
                        errors.push(format!("{here}: the motion does not end at the step's configuration"));
                    }
                    let mut path = MotionPath::new(s.q.len());
                    for q in p {
                        path.push(q);
                    }
                    let w = motion_world(&state.ws, &next.ws);
                    checker.set_state(&w);
                    if let Err(v) = validate_path(&mut checker, &path, resolution) {
                        errors.push(format!("{here}: motion not collision-free: {v}"));
                    }
                    motions_checked += 1;
                }
            }
        }
        for a in &op.add {
            if let crate::atoms::LiftedLiteral::Pos(atom) = a {
                let args = crate::skeleton::substitute(&atom.args, &op.args, &s.args);
                match effect_loss(domain, &atom.predicate, &args, &next, &s.theta) {
                    Ok(Some(l)) if l > effect_tolerance => {
                        errors.push(format!("{here}: effect {}({}) not achieved: loss {l:.3e}", atom.predicate, args.join(", ")))
                    }
                    Ok(Some(_)) => effects_checked += 1,
                    Ok(None) => {}
                    Err(e) => errors.push(format!("{here}: {e}")),
                }
            }
        }
        state = next;
    }
    if errors.is_empty() {
        // A goal's loss is read at the hand's final pose (θ of the state):
        // a loss that scores the last release from θ then sees that release.
        let here = crate::script_api::theta_from_pose(&state.ee);
        for g in &problem.goal {
            match effect_loss(domain, &g.predicate, &g.args, &state, &here) {
                Ok(Some(l)) if l > effect_tolerance => errors.push(format!("goal {g} not achieved in the final world state: loss {l:.3e}")),
                Ok(_) => {}
                Err(e) => errors.push(format!("goal {g}: {e}")),
            }
        }
    }
    ValidationReport { valid: errors.is_empty(), resolution, motions_checked, effects_checked, errors }
}

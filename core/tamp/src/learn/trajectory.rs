//! Executing a plan with a fixed specializer per step, and the trajectory loss
//!
//! ```text
//! L_τ(W; I, G, π) = Σ_j Σ_{φ ∈ eff⁺(a_j)} L_{p(φ)}(ō_j, θ_j, s_j),   θ_j = σ_j(I_j, ō_j, j; W)
//! ```
//!
//! [`execute_assignment`] runs a skeleton forward with network `assignment[j]`
//! at step `j`: `apply` (IK), the end configuration collision-free, a motion
//! plan from the previous configuration. Unlike the search it does not require
//! the effects' losses to be zero (that is what `L_τ` scores), and to be cheap
//! (the paper allows a crude feasibility check) it uses the smaller motion
//! allotment it is given and skips the search's fine re-check of found paths;
//! like the search it retreats and approaches along the tool axis (an
//! operator's `depart` / `approach`), since the free motion into a grasp
//! pose is otherwise hardly ever found. It stops at the first step that
//! cannot be executed and returns the executed prefix (including that step
//! when only its motion failed: its `apply` produced a state, in which its
//! effects' losses are defined). When `apply` itself refuses (an illegal
//! grasp, a release above the table, IK), the step is kept as `refused` with
//! its effects' losses evaluated in the state *before* it, where they are
//! still functions of θ_j (a held object's height above the goal table, a
//! grasp pose's distance from the lip); an effect whose loss needs the
//! step's result and errors there is skipped. Without this, a network whose
//! θ makes `apply` refuse never gets a gradient.
//!
//! [`trajectory_loss`] recomputes each θ_j from the current weights on the
//! recorded features, evaluates every positive effect's predicate loss in the
//! recorded resulting state `s_j` with its exact gradient ∂L/∂θ_j (dual
//! numbers), and chains it through θ = base + scale ⊙ y into ∂L/∂y_j. As in the
//! paper, the plan structure (skeleton, states) is held fixed.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rhai::{Array, Dynamic};

use metatamp_plugin_api::MotionPlanner;
use metatamp_world::SeededRng;
use metatamp_world::collision::CollisionChecker;
use metatamp_world::robot::IkOptions;

use super::specializers::{SpecializerSet, args_array};
use super::LearnError;
use crate::atoms::GroundAtom;
use crate::domain::Domain;
use crate::problem::Problem;
use crate::script_api::{ApplyRecord, MoveMode, ScriptState, ScriptWorld, StateView, WorldEdit};
use crate::search::{SearchConfig, motion_world};
use crate::skeleton::Skeleton;

/// One executed step.
#[derive(Clone)]
pub struct TraceStep {
    pub operator: usize,
    pub args: Vec<String>,
    /// Step index `j` in the plan.
    pub step: usize,
    /// Which of the operator's networks chose θ.
    pub net: usize,
    /// The network's input at the step (features of `I_j`).
    pub features: Vec<f64>,
    /// `base(I_j, ō_j, j)`.
    pub base: Vec<f64>,
    pub theta: Vec<f64>,
    /// Configuration after the step.
    pub q: Vec<f64>,
    /// The resulting world state `s_j`.
    pub post: StateView,
    /// Positive effects of the step (ground).
    pub add: Vec<GroundAtom>,
    /// `apply` refused the step, so `post` is the state *before* it (see
    /// [`execute_assignment`]).
    pub refused: bool,
}

/// An executed plan (or its executable prefix).
#[derive(Clone)]
pub struct PlanTrace {
    pub steps: Vec<TraceStep>,
    /// Length of the skeleton that was executed.
    pub skeleton_len: usize,
    /// Where and why execution stopped early (`None`: every step executed,
    /// so the plan is motion-feasible).
    pub failure: Option<(usize, String)>,
    /// The failure was an end configuration colliding with movable object
    /// `.0` (still on the start table) while handling object `.1`: the
    /// search's `Obstructs(.0, .1)` infeasibility fluent.
    pub obstruction: Option<(usize, String)>,
}

impl PlanTrace {
    pub fn complete(&self) -> bool {
        self.failure.is_none() && self.steps.len() == self.skeleton_len
    }
}

/// Runs `skeleton` with network `assignment[j]` of its operator at step `j`.
#[allow(clippy::too_many_arguments)]
pub fn execute_assignment(
    domain: &Domain,
    problem: &Problem,
    set: &mut SpecializerSet,
    skeleton: &Skeleton,
    assignment: &[usize],
    planner: &mut dyn MotionPlanner,
    checker: &mut CollisionChecker,
    cfg: &SearchConfig,
    ik_rng: &Arc<Mutex<SeededRng>>,
) -> Result<PlanTrace, LearnError> {
    let deadline = Instant::now() + cfg.timeout;
    let mut state = problem.view();
    let mut steps = Vec::with_capacity(skeleton.steps.len());
    let fail = |steps: Vec<TraceStep>, j: usize, why: String| Ok(PlanTrace { steps, skeleton_len: skeleton.steps.len(), failure: Some((j, why)), obstruction: None });
    for (j, st) in skeleton.steps.iter().enumerate() {
        let a = st.operator;
        let op = &domain.operators[a];
        let net = assignment[j];
        let features = set.features(domain, a, &state, &st.args, j)?;
        let base = set.base(domain, a, net, &state, &st.args, j)?;
        let theta = set.theta_from(domain, a, net, &features, &base)?;
        let edit = WorldEdit {
            view: state.clone(),
            mode: MoveMode::Solve { ik: IkOptions { max_restarts: cfg.ik.max_restarts, ..IkOptions::default() }, rng: ik_rng.clone() },
            record: ApplyRecord::default(),
        };
        let world = ScriptWorld(Arc::new(Mutex::new(edit)));
        let theta_arr: Array = theta.iter().map(|x| Dynamic::from_float(*x)).collect();
        let ok = domain.call::<bool>(&op.apply_fn, (world.clone(), args_array(&st.args), theta_arr))?;
        let (next, record) = {
            // Invariant: the script finished, nobody else holds the lock.
            let e = world.0.lock().expect("world lock");
            (e.view.clone(), e.record.clone())
        };
        if !ok {
            let why = record.failure.unwrap_or_else(|| format!("`{}` returned false", op.apply_fn));
            let q = state.ws.q.clone();
            steps.push(TraceStep { operator: a, args: st.args.clone(), step: j, net, features, base, theta, q, post: state.clone(), add: st.add.clone(), refused: true });
            return fail(steps, j, format!("{}: {why}", op.name));
        }
        let motion = if op.motion { motion_check(problem, planner, checker, cfg, ik_rng, deadline, op, j, &state, &next, record.target_q.as_deref()) } else { Ok(()) };
        // The step's apply succeeded, so its resulting state exists and its
        // effects' losses are defined: a step that fails only on motion stays
        // in the trace (it is the last one) so `L_τ` still teaches its network.
        steps.push(TraceStep { operator: a, args: st.args.clone(), step: j, net, features, base, theta, q: next.ws.q.clone(), post: next.clone(), add: st.add.clone(), refused: false });
        if let Err((why, blocker)) = motion {
            let manipulated = st.args.first().and_then(|x| problem.names.get(x).copied());
            let on_start = state.objects_on("start");
            let obstruction = blocker.filter(|b| Some(*b) != manipulated && on_start.contains(b)).zip(st.args.first().cloned());
            return Ok(PlanTrace { steps, skeleton_len: skeleton.steps.len(), failure: Some((j, format!("{}: {why}", op.name))), obstruction });
        }
        state = next;
    }
    Ok(PlanTrace { steps, skeleton_len: skeleton.steps.len(), failure: None, obstruction: None })
}

/// End configuration collision-free, straight legs, a motion plan: the
/// search's own [`crate::search::step_motion`], with failures in words.
#[allow(clippy::too_many_arguments)]
fn motion_check(
    problem: &Problem,
    planner: &mut dyn MotionPlanner,
    checker: &mut CollisionChecker,
    cfg: &SearchConfig,
    ik_rng: &Arc<Mutex<SeededRng>>,
    deadline: Instant,
    op: &crate::domain::OperatorDecl,
    j: usize,
    state: &StateView,
    next: &StateView,
    target: Option<&[f64]>,
) -> Result<(), (String, Option<usize>)> {
    use crate::search::{StepMotionError, step_motion};
    let Some(target) = target else { return Err((format!("motion operator `{}` did not call move_to", op.name), None)) };
    if deadline.saturating_duration_since(Instant::now()) == Duration::ZERO {
        return Err(("out of time".into(), None));
    }
    let w = motion_world(&state.ws, &next.ws);
    match step_motion(planner, checker, &problem.scene.robot, ik_rng, cfg, op, j, &w, &state.ws.q, target, deadline, None) {
        Err(StepMotionError::EndPose(c)) => {
            let object = [c.a, c.b].into_iter().find_map(|b| match b {
                metatamp_world::collision::BodyId::Object(o) => Some(o),
                _ => None,
            });
            Err((format!("end configuration: {} collides with {}", checker.body_name(c.a), checker.body_name(c.b)), object))
        }
        Err(StepMotionError::Leg(e)) => Err((e, None)),
        Ok(m) if !m.outcome.status.is_solved() => Err((format!("no motion ({})", m.outcome.status), None)),
        Ok(_) => Ok(()),
    }
}

/// `∂L_τ/∂y` for one step: what the network that chose θ_j must be told.
#[derive(Debug, Clone)]
pub struct StepGrad {
    pub operator: usize,
    pub net: usize,
    pub features: Vec<f64>,
    pub grad_y: Vec<f64>,
}

/// `L_τ` of a trace and its gradient, step by step.
#[derive(Debug, Clone)]
pub struct TrajectoryLoss {
    pub value: f64,
    pub per_step: Vec<f64>,
    pub grads: Vec<StepGrad>,
}

/// `L_τ(W; I, G, π)` and `∂L_τ/∂y_j` with the plan structure fixed.
pub fn trajectory_loss(domain: &Domain, set: &mut SpecializerSet, trace: &PlanTrace) -> Result<TrajectoryLoss, LearnError> {
    let mut value = 0.0;
    let mut per_step = Vec::with_capacity(trace.steps.len());
    let mut grads = Vec::with_capacity(trace.steps.len());
    for s in &trace.steps {
        let (l, g) = step_loss(domain, set, s)?;
        value += l;
        per_step.push(l);
        grads.push(g);
    }
    Ok(TrajectoryLoss { value, per_step, grads })
}

/// One step's term of `L_τ`, `Σ_{φ ∈ eff⁺(a_j)} L_{p(φ)}(ō_j, θ_j, s_j)`, and
/// its gradient with respect to the network output `y_j`.
pub fn step_loss(domain: &Domain, set: &mut SpecializerSet, s: &TraceStep) -> Result<(f64, StepGrad), LearnError> {
    let (theta, slope) = set.theta_and_slope(domain, s.operator, s.net, &s.features, &s.base)?;
    let mut l = 0.0;
    let mut g = vec![0.0; theta.len()];
    for phi in &s.add {
        let Some(p) = domain.predicate(&phi.predicate) else { continue };
        let Some(loss_fn) = &p.loss_fn else { continue };
        let a: Array = phi.args.iter().map(|x| Dynamic::from(x.clone())).collect();
        // Scored with the script's `training()` true (a domain may tighten its constraints).
        let scored = crate::script_api::while_training(|| metatamp_script::eval_loss(&domain.engine, &domain.ast, loss_fn, (ScriptState(Arc::new(s.post.clone())), a), &theta));
        let (v, dv) = match scored {
            Ok(r) => r,
            // A refused step's state is the one before it: a loss that
            // reads the step's result (e.g. the grasp pose) cannot apply.
            Err(_) if s.refused => continue,
            Err(e) => return Err(e.into()),
        };
        l += v;
        for (gk, dk) in g.iter_mut().zip(&dv) {
            *gk += dk;
        }
    }
    // θ = clamp(base + scale ⊙ y) (or ⊙ tanh y): ∂θ/∂y from theta_and_slope.
    let grad_y: Vec<f64> = g.iter().zip(&slope).map(|(gk, sk)| gk * sk).collect();
    Ok((l, StepGrad { operator: s.operator, net: s.net, features: s.features.clone(), grad_y }))
}

/// Adds `weight · ∇_W` of the given step gradients to the backend's gradient
/// buffers (one batched forward + backward per network used). Returns the
/// networks touched, as (operator, index).
pub fn accumulate_gradient(set: &mut SpecializerSet, grads: &[StepGrad], weight: f64) -> Result<Vec<(usize, usize)>, LearnError> {
    let mut by_net: BTreeMap<(usize, usize), Vec<&StepGrad>> = BTreeMap::new();
    for g in grads {
        by_net.entry((g.operator, g.net)).or_default().push(g);
    }
    let name = set.backend_name.clone();
    for (&(a, i), rows) in &by_net {
        let spec = set.spec(a).clone();
        let id = set.net_id(a, i);
        let n = rows.len();
        let mut x = Vec::with_capacity(n * spec.inputs);
        let mut gy = Vec::with_capacity(n * spec.outputs);
        for r in rows {
            x.extend_from_slice(&r.features);
            gy.extend(r.grad_y.iter().map(|v| v * weight));
        }
        let mut y = vec![0.0; n * spec.outputs];
        let be = set.backend_mut();
        be.forward(id, &x, n, &mut y).map_err(|source| LearnError::Backend { backend: name.clone(), context: format!("batched forward of network {i} of operator {a}"), source })?;
        be.backward(id, &gy).map_err(|source| LearnError::Backend { backend: name.clone(), context: format!("backward of network {i} of operator {a}"), source })?;
    }
    Ok(by_net.into_keys().collect())
}

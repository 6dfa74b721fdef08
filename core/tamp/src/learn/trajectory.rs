//! Executing a plan with a fixed specializer per step, and the trajectory loss
//!
//! ```text
//! L_τ(W; I, G, π) = Σ_j Σ_{φ ∈ eff⁺(a_j)} L_{p(φ)}(ō_j, θ_j, s_j),   θ_j = σ_j(I_j, ō_j, j; W)
//! ```
//!
//! [`execute_assignment`] runs a skeleton forward with network `assignment[j]`
//! at step `j`, each step through the one step executor
//! ([`crate::step::StepExecutor`], [`StepMode::Score`]): the paper's
//! execution semantics — every operator executes whatever θ it is given, as
//! a simulator would (a grasp that does not enclose the object closes on
//! nothing, a release drops the object where the scene puts it), and the
//! effects are *measured* by `L_τ`, not required. Only IK and motion
//! feasibility (end pose, straight legs, a motion plan with the smaller
//! allotment it is given; no fine re-check) stop a plan. It returns the
//! executed prefix, including the failing step: with its resulting state when
//! only its motion failed, or (`refused`) with the state before it when IK
//! failed.
//!
//! [`trajectory_loss`] recomputes each θ_j from the current weights on the
//! recorded features, evaluates every positive effect's predicate loss in the
//! recorded resulting state `s_j` with its exact gradient ∂L/∂θ_j (dual
//! numbers), and chains it through θ = base + scale ⊙ y into ∂L/∂y_j. As in the
//! paper, the plan structure (skeleton, states) is held fixed.

use std::collections::BTreeMap;
use std::time::Instant;

use metatamp_plugin_api::MotionPlanner;

use super::specializers::SpecializerSet;
use super::LearnError;
use crate::atoms::GroundAtom;
use crate::domain::Domain;
use crate::script_api::StateView;
use crate::search::SearchStats;
use crate::skeleton::Skeleton;
use crate::step::{Remembered, StepExecutor, StepMode, StepSpec};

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

/// One network's proposal at a step, executed: the step (with its
/// resulting state, or the state before it when `apply` refused) and, if
/// it did not execute, why and which movable object blocked it.
struct Proposal {
    step: TraceStep,
    failure: Option<(String, Option<(usize, String)>)>,
}

/// Executes network `net`'s θ for step `j` of `skeleton` from `state`
/// through the step executor in [`StepMode::Score`]. A step whose apply ran
/// keeps its resulting state (its effects' losses are defined there); a
/// refused one (IK) is kept with the state before it.
#[allow(clippy::too_many_arguments)]
fn propose(
    exec: &mut StepExecutor<'_>,
    set: &mut SpecializerSet,
    planner: &mut dyn MotionPlanner,
    skeleton: &Skeleton,
    j: usize,
    net: usize,
    state: &StateView,
    features: Vec<f64>,
    stats: &mut SearchStats,
) -> Result<Proposal, LearnError> {
    let domain = exec.domain;
    let st = &skeleton.steps[j];
    let a = st.operator;
    let base = set.base(domain, a, net, state, &st.args, j)?;
    let theta = set.theta_from(domain, a, net, &features, &base)?;
    let spec = StepSpec { index: j, operator: a, args: &st.args, add: &st.add };
    let step = |post: StateView, refused: bool, features, base, theta| TraceStep { operator: a, args: st.args.clone(), step: j, net, features, base, theta, q: post.ws.q.clone(), post, add: st.add.clone(), refused };
    match exec.execute(Some(planner), StepMode::Score, spec, state, &theta, stats) {
        Ok(done) => Ok(Proposal { step: step(done.next, false, features, base, theta), failure: None }),
        Err(f) => {
            if let Some(e) = f.error {
                return Err(e.into());
            }
            let why = format!("{}: {}", domain.operators[a].name, f.reason.summary());
            let obstruction = f.blockers.first().copied().zip(st.args.first().cloned());
            let (post, refused) = match f.next {
                Some(n) => (n, false),
                None => (state.clone(), true),
            };
            Ok(Proposal { step: step(post, refused, features, base, theta), failure: Some((why, obstruction)) })
        }
    }
}

/// The plan driver both assignments share: runs `skeleton` from the
/// problem's initial state, asking `choose` for step `j`'s executed
/// proposal (given the state and the step's features), and stops at the
/// first proposal that did not execute.
fn run_plan(
    exec: &mut StepExecutor<'_>,
    set: &mut SpecializerSet,
    skeleton: &Skeleton,
    planner: &mut dyn MotionPlanner,
    mut choose: impl FnMut(&mut StepExecutor<'_>, &mut SpecializerSet, &mut dyn MotionPlanner, usize, &StateView, Vec<f64>, &mut SearchStats) -> Result<Proposal, LearnError>,
) -> Result<PlanTrace, LearnError> {
    exec.deadline = crate::search::deadline_after(Instant::now(), exec.config.timeout);
    // Script calls of this plan stop at its deadline (plus the grace).
    let _scripts = crate::search::script_deadline(exec.deadline, exec.config.timeout);
    let mut state = exec.problem.view();
    let mut steps = Vec::with_capacity(skeleton.steps.len());
    let mut stats = SearchStats::default();
    for (j, st) in skeleton.steps.iter().enumerate() {
        // Features are a function of the state: with a memo, once per state.
        let features = match exec.memo {
            Some(m) => m.remember(Remembered::Features, &st.args, j, &state, &mut || set.features(exec.domain, st.operator, &state, &st.args, j))?,
            None => set.features(exec.domain, st.operator, &state, &st.args, j)?,
        };
        let p = choose(exec, set, planner, j, &state, features, &mut stats)?;
        if let Some((why, obstruction)) = p.failure {
            steps.push(p.step);
            return Ok(PlanTrace { steps, skeleton_len: skeleton.steps.len(), failure: Some((j, why)), obstruction });
        }
        state = p.step.post.clone();
        steps.push(p.step);
    }
    Ok(PlanTrace { steps, skeleton_len: skeleton.steps.len(), failure: None, obstruction: None })
}

/// Runs `skeleton` with network `assignment[j]` of its operator at step `j`,
/// each step through the one step executor in [`StepMode::Score`]: every
/// operator executes whatever θ it is given (a grasp that encloses nothing
/// closes on nothing), and only IK and motion feasibility stop the plan.
pub fn execute_assignment(
    exec: &mut StepExecutor<'_>,
    set: &mut SpecializerSet,
    skeleton: &Skeleton,
    assignment: &[usize],
    planner: &mut dyn MotionPlanner,
) -> Result<PlanTrace, LearnError> {
    run_plan(exec, set, skeleton, planner, |exec, set, planner, j, state, features, stats| propose(exec, set, planner, skeleton, j, assignment[j], state, features, stats))
}

/// Runs `skeleton` with, at each step, one of the step's candidate networks
/// ([`SpecializerSet::step_candidates`]: the active networks of its route
/// group) drawn uniformly with `rng` when the step is reached. PlanT's
/// uniform draw for a set with `learned.route`; without routes PlanT draws
/// the whole assignment before executing ([`execute_assignment`]), the same
/// distribution with the draws in another order.
pub fn execute_drawn(
    exec: &mut StepExecutor<'_>,
    set: &mut SpecializerSet,
    skeleton: &Skeleton,
    rng: &mut metatamp_world::SeededRng,
    planner: &mut dyn MotionPlanner,
) -> Result<PlanTrace, LearnError> {
    let domain = exec.domain;
    run_plan(exec, set, skeleton, planner, |exec, set, planner, j, state, features, stats| {
        let st = &skeleton.steps[j];
        let nets = set.step_candidates(domain, st.operator, state, &st.args)?;
        if nets.is_empty() {
            return Err(LearnError::Setup(format!("operator `{}` has no active network for this step's route group", domain.operators[st.operator].name)));
        }
        let net = nets[rand::RngExt::random_range(rng, 0..nets.len())];
        propose(exec, set, planner, skeleton, j, net, state, features, stats)
    })
}

/// Runs `skeleton` choosing the network at each step by its own effects'
/// loss (`PlanTConfig::per_step`): at step `j` every active network of
/// the operator proposes θ from the same state, each proposal is executed
/// ([`StepMode::Score`]) and scored by `Σ_{φ ∈ eff⁺} L_φ` in its resulting
/// state, and one of the motion-feasible proposals is drawn with probability
/// `∝ exp(−L / T)` (`T = 0`: the least loss, first on ties); the plan goes on
/// from its state. When no proposal is motion-feasible the plan stops there
/// with the one whose `apply` ran and whose loss is least (its effects'
/// losses carry the gradient, as for a partial plan). This is the search's
/// own order — every specializer of a step before the next step — with the
/// losses as the guide, so each network is trained on the states where it is
/// the best of its siblings and the siblings can specialise (e.g. side grasps
/// of cylinders, lip grasps of bowls); a uniform draw per step gives every
/// network the average of all of them.
pub fn execute_per_step(
    exec: &mut StepExecutor<'_>,
    set: &mut SpecializerSet,
    skeleton: &Skeleton,
    temperature: f64,
    rng: &mut metatamp_world::SeededRng,
    planner: &mut dyn MotionPlanner,
) -> Result<PlanTrace, LearnError> {
    let domain = exec.domain;
    run_plan(exec, set, skeleton, planner, |exec, set, planner, j, state, features, stats| {
        let a = skeleton.steps[j].operator;
        let mut feasible: Vec<(Proposal, f64)> = Vec::new();
        let mut failed: Vec<Proposal> = Vec::new();
        for net in set.step_candidates(domain, a, state, &skeleton.steps[j].args)? {
            let p = propose(exec, set, planner, skeleton, j, net, state, features.clone(), stats)?;
            if p.failure.is_some() {
                failed.push(p);
            } else {
                let (l, _) = step_loss(domain, set, &p.step)?;
                feasible.push((p, l));
            }
        }
        if !feasible.is_empty() {
            let scores: Vec<f64> = feasible.iter().map(|(_, l)| -l).collect();
            let k = super::plan_t::boltzmann(&scores, temperature, rng);
            return Ok(feasible.swap_remove(k).0);
        }
        // A proposal whose apply ran beats a refused one, then the least
        // loss (first on ties); losses only now, when one is needed.
        let mut best: Option<(Proposal, f64)> = None;
        for p in failed {
            let (l, _) = step_loss(domain, set, &p.step)?;
            let better = match &best {
                None => true,
                Some((b, bl)) => (b.step.refused && !p.step.refused) || (b.step.refused == p.step.refused && l < *bl),
            };
            if better {
                best = Some((p, l));
            }
        }
        best.map(|(p, _)| p).ok_or_else(|| LearnError::Setup(format!("operator `{}` has no active network", domain.operators[a].name)))
    })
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
    let (theta, jac) = set.theta_and_jacobian(domain, s.operator, s.net, &s.features, &s.base)?;
    let mut l = 0.0;
    let mut g = vec![0.0; theta.len()];
    for phi in &s.add {
        // Scored with the script's `training()` true (a domain may tighten its constraints).
        let scored = crate::script_api::while_training(|| domain.effect_loss_grad(&phi.predicate, &phi.args, &s.post, &theta));
        let (v, dv) = match scored {
            Ok(Some(r)) => r,
            Ok(None) => continue,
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
    // ∂L/∂y = (∂θ/∂y)ᵀ ∂L/∂θ
    let k = g.len();
    let grad_y: Vec<f64> = (0..k).map(|c| (0..k).map(|r| g[r] * jac[r * k + c]).sum()).collect();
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
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Network);
        be.forward(id, &x, n, &mut y).map_err(|source| LearnError::Backend { backend: name.clone(), context: format!("batched forward of network {i} of operator {a}"), source })?;
        be.backward(id, &gy).map_err(|source| LearnError::Backend { backend: name.clone(), context: format!("backward of network {i} of operator {a}"), source })?;
    }
    Ok(by_net.into_keys().collect())
}

//! The TAMP search: the paper's `Plan(A, I, G, Σ(W))` in the style of
//! Srivastava et al. (the paper's choice).
//!
//! ```text
//! loop until the timeout or budget:
//!     π̂ ← next skeleton from the FF plan generator (optimistic: abstract fluents)
//!     depth-first over π̂'s steps j, over the candidates θ_j the strategy offers
//!     (hand-crafted: each specializer σ_a^i; learned: each network; random:
//!     fresh conditional samples), backtracking on failure:
//!         apply(world, o_j, θ_j)              script: IK to the pose, attach/release
//!         end configuration collision-free?   native
//!         motion plan c_{j-1} → c_j            planner plugin (RRT-Connect, OMPL, ...)
//!         every positive effect's L_p == 0?   script predicate losses
//!     a motion failure caused by a movable object b while handling o adds the
//!     fluent Obstructs(b, o) to the initial state; the task planner replans.
//! ```
//!
//! Search effort (the paper: "average number of plan skeletons and
//! specializers searched over") is counted exactly as: skeletons tried + θ
//! candidates tried (each specializer or sample evaluated at any step).

use std::collections::{BTreeMap, HashSet};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use rhai::{Array, Dynamic, INT};
use serde::Serialize;

use metatamp_plugin_api::{MotionPlanner, PlannerStatus, PlanningProblem, Termination};
use metatamp_script::ScriptError;
use metatamp_world::collision::{BodyId, CollisionChecker};
use metatamp_world::motion::ArmSpace;
use metatamp_world::robot::IkOptions;
use metatamp_world::scene::WorldState;
use metatamp_world::SeededRng;

use crate::atoms::GroundAtom;
use crate::domain::Domain;
use crate::problem::{Problem, theta_from_dynamic};
use crate::script_api::{ApplyRecord, MoveMode, ScriptRng, ScriptState, ScriptWorld, StateView, WorldEdit};
use crate::skeleton::{Skeleton, SkeletonGenerator};

/// Where a step's θ comes from.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub enum ThetaSourceKind {
    /// Hand-crafted specializer `i` of the operator.
    Specializer(usize),
    /// Learned specializer network `i` of the operator.
    Learned(usize),
    /// Random conditional sample number `k` at this node.
    Sample(usize),
}

/// One θ offered for a step.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub source: ThetaSourceKind,
    pub label: String,
    pub theta: Vec<f64>,
}

/// What a strategy sees when asked for candidates.
pub struct StepContext<'a> {
    pub domain: &'a Domain,
    pub operator: usize,
    pub args: &'a [String],
    pub step: usize,
    pub state: &'a StateView,
}

/// The continuous-parameter search strategy: the baselines and learned specializers.
pub trait ThetaStrategy {
    fn name(&self) -> String;
    /// The candidates for one step, in the order to try them.
    fn candidates(&mut self, ctx: &StepContext<'_>) -> Result<Vec<Candidate>, ScriptError>;
    /// Does asking again give new candidates (so skeletons are worth retrying)?
    fn is_stochastic(&self) -> bool {
        false
    }
}

/// Hand-crafted, task-agnostic specializers written in the domain script.
pub struct Handcrafted;

impl ThetaStrategy for Handcrafted {
    fn name(&self) -> String {
        "handcrafted".into()
    }
    fn candidates(&mut self, ctx: &StepContext<'_>) -> Result<Vec<Candidate>, ScriptError> {
        let op = &ctx.domain.operators[ctx.operator];
        let args: Array = ctx.args.iter().map(|a| Dynamic::from(a.clone())).collect();
        let state = ScriptState(Arc::new(ctx.state.clone()));
        op.specializers
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let v: Dynamic = ctx.domain.call(f, (state.clone(), args.clone(), ctx.step as INT))?;
                Ok(Candidate {
                    source: ThetaSourceKind::Specializer(i),
                    label: f.clone(),
                    theta: theta_from_dynamic(ctx.domain, f, v, op.params.dim())?,
                })
            })
            .collect()
    }
}

/// The random conditional sampler baseline: `samples_per_step` fresh samples
/// per search node (then backtrack), from the operator's script sampler.
pub struct RandomSampler {
    pub samples_per_step: usize,
    pub rng: ScriptRng,
}

impl RandomSampler {
    pub fn new(samples_per_step: usize, seed: u64) -> Self {
        Self { samples_per_step, rng: ScriptRng::new(seed) }
    }
}

impl ThetaStrategy for RandomSampler {
    fn name(&self) -> String {
        "random".into()
    }
    fn is_stochastic(&self) -> bool {
        true
    }
    fn candidates(&mut self, ctx: &StepContext<'_>) -> Result<Vec<Candidate>, ScriptError> {
        let op = &ctx.domain.operators[ctx.operator];
        let Some(f) = &op.sampler else {
            return Err(ScriptError::at(&ctx.domain.file, op.pos, format!("operator `{}` has no `sampler`, needed by the random strategy", op.name)));
        };
        let args: Array = ctx.args.iter().map(|a| Dynamic::from(a.clone())).collect();
        let state = ScriptState(Arc::new(ctx.state.clone()));
        (0..self.samples_per_step)
            .map(|k| {
                let v: Dynamic = ctx.domain.call(f, (state.clone(), args.clone(), self.rng.clone()))?;
                Ok(Candidate { source: ThetaSourceKind::Sample(k), label: format!("sample {k}"), theta: theta_from_dynamic(ctx.domain, f, v, op.params.dim())? })
            })
            .collect()
    }
}

/// Search limits and settings. Defaults follow the paper where it says.
#[derive(Debug, Clone, Serialize)]
pub struct SearchConfig {
    /// Wall-clock limit per problem (the paper: 30 s).
    pub timeout: Duration,
    /// Optional cap on motion-planner calls.
    pub max_motion_calls: Option<u64>,
    /// Optional cap on search effort (skeletons + θ candidates): the
    /// compute-comparable budget (see ARCHITECTURE.md, "Budgets").
    pub max_effort: Option<usize>,
    /// Skeletons to try before giving up.
    pub max_skeletons: usize,
    /// Joint-space distance between collision checks along motions (rad).
    pub motion_resolution: f64,
    /// RRT-Connect restarts before a motion is judged infeasible (the paper's allotment).
    pub motion_restarts: u64,
    /// Tree extensions per restart.
    pub motion_iterations: u64,
    /// Effects hold when their predicate loss is at most this.
    pub effect_tolerance: f64,
    /// Found paths are re-checked at `motion_resolution / recheck_refinement`
    /// before they are accepted (the validator uses a finer resolution still).
    pub recheck_refinement: f64,
    pub ik: IkOptionsConfig,
    pub seed: u64,
    /// Keep every failed attempt for `--explain`.
    pub record_attempts: bool,
}

/// Serializable mirror of the IK options the search uses.
#[derive(Debug, Clone, Serialize)]
pub struct IkOptionsConfig {
    pub max_restarts: usize,
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            timeout: Duration::from_secs(30),
            max_motion_calls: None,
            max_effort: None,
            max_skeletons: 200,
            motion_resolution: 0.02,
            motion_restarts: 2,
            motion_iterations: 1500,
            effect_tolerance: 1e-9,
            recheck_refinement: 4.0,
            ik: IkOptionsConfig { max_restarts: 20 },
            seed: 0,
            record_attempts: true,
        }
    }
}

/// One step of a solved plan.
#[derive(Debug, Clone, Serialize)]
pub struct PlanStep {
    pub operator: String,
    pub args: Vec<String>,
    pub source: ThetaSourceKind,
    pub label: String,
    pub theta: Vec<f64>,
    /// Configuration after the step.
    pub q: Vec<f64>,
    /// The motion from the previous configuration (for motion steps).
    pub path: Option<Vec<Vec<f64>>>,
}

/// A complete solution: the plan and the world-state trajectory it induces.
#[derive(Debug, Clone, Serialize)]
pub struct SolvedPlan {
    pub steps: Vec<PlanStep>,
    #[serde(skip)]
    pub states: Vec<WorldState>,
}

/// Why a candidate θ failed, for `--explain`.
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FailureReason {
    /// The `apply` function refused (IK unreachable, illegal grasp, ...).
    Apply { detail: String },
    /// The end configuration collides. `q` is that configuration; `bodies`
    /// and `world` (the state the check ran in) let viewers draw it.
    EndPoseCollision {
        body_a: String,
        body_b: String,
        q: Vec<f64>,
        #[serde(skip)]
        bodies: [BodyId; 2],
        #[serde(skip)]
        world: Box<WorldState>,
    },
    /// The motion planner did not find a path.
    Motion { status: String, blamed: Vec<String> },
    /// A positive effect's predicate loss is above zero.
    EffectLoss { fluent: String, loss: f64 },
    /// The script raised an error in `apply`, a specializer or a loss.
    Script { message: String },
}

impl FailureReason {
    /// A short category for ranking causes.
    pub fn summary(&self) -> String {
        match self {
            // The category and its first clause ("departure: no IK solution ..."),
            // without the numbers that make every attempt different.
            FailureReason::Apply { detail } => {
                let head: Vec<&str> = detail.splitn(3, ':').collect();
                let s = if head.len() >= 2 && (head[0] == "departure" || head[0] == "approach") {
                    format!("{}:{}", head[0], head[1])
                } else {
                    head[0].to_string()
                };
                s.split(" [").next().unwrap_or(&s).trim().to_string()
            }
            FailureReason::EndPoseCollision { body_a, body_b, .. } => format!("end pose: {body_a} collides with {body_b}"),
            FailureReason::Motion { status, blamed } if blamed.is_empty() => format!("motion planner: {status}"),
            FailureReason::Motion { status, blamed } => format!("motion planner: {status}, blocked by {}", blamed.join(", ")),
            FailureReason::EffectLoss { fluent, .. } => {
                format!("effect {} not achieved", fluent.split('(').next().unwrap_or(fluent))
            }
            FailureReason::Script { message } => format!("script error: {message}"),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Attempt {
    pub skeleton: usize,
    pub step: usize,
    pub operator: String,
    pub args: Vec<String>,
    pub candidate: String,
    pub reason: FailureReason,
}

/// Why the search stopped.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Solved,
    Timeout,
    MotionBudget,
    /// The search-effort budget was used up.
    EffortBudget,
    /// The task planner has no more skeletons.
    NoMoreSkeletons,
    SkeletonLimit,
    /// The goal is unreachable even optimistically (symbolically).
    SymbolicallyUnsolvable,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct SearchStats {
    pub skeletons: usize,
    pub candidates: usize,
    pub motion_calls: u64,
    pub motion_time_s: f64,
    pub validity_checks: u64,
    pub ik_failures: usize,
    pub replans: usize,
    pub time_s: f64,
}

impl SearchStats {
    /// The paper's search effort: skeletons + specializers searched over.
    pub fn search_effort(&self) -> usize {
        self.skeletons + self.candidates
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct SearchOutcome {
    pub stop: StopReason,
    pub plan: Option<SolvedPlan>,
    pub stats: SearchStats,
    pub attempts: Vec<Attempt>,
    /// Infeasibility fluents added to the initial state, with why.
    pub infeasibility_fluents: Vec<(String, String)>,
    /// For `SymbolicallyUnsolvable`: the first goal fluent no operator achieves.
    pub unachievable_goal: Option<String>,
}

impl SearchOutcome {
    pub fn solved(&self) -> bool {
        self.stop == StopReason::Solved
    }

    /// Failure causes ranked by count ("place pose of bowl_2 collides with vase_1: 37").
    pub fn ranked_causes(&self) -> Vec<(String, usize)> {
        let mut m: BTreeMap<String, usize> = BTreeMap::new();
        for a in &self.attempts {
            *m.entry(format!("{}({}): {}", a.operator, a.args.join(", "), a.reason.summary())).or_default() += 1;
        }
        let mut v: Vec<_> = m.into_iter().collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        v
    }
}

/// Everything one search needs, borrowed.
pub struct Searcher<'a> {
    pub domain: &'a Domain,
    pub problem: &'a Problem,
    pub planner: &'a mut dyn MotionPlanner,
    pub strategy: &'a mut dyn ThetaStrategy,
    pub config: &'a SearchConfig,
    pub stop: Option<&'a AtomicBool>,
}

struct Run<'s, 'a> {
    s: &'s mut Searcher<'a>,
    checker: CollisionChecker,
    started: Instant,
    deadline: Instant,
    stats: SearchStats,
    attempts: Vec<Attempt>,
    new_fluents: Vec<(GroundAtom, String)>,
    known_fluents: HashSet<GroundAtom>,
    ik_rng: Arc<std::sync::Mutex<SeededRng>>,
    skeleton_index: usize,
    out_of_budget: Option<StopReason>,
}

/// The world a step's motion moves through: the arm carries whatever is held
/// after the step (grasp attaches, then lifts) or, failing that, before it
/// (place lowers, then releases).
pub fn motion_world(prev: &WorldState, next: &WorldState) -> WorldState {
    let mut w = next.clone();
    if w.held.is_none() {
        w.held = prev.held;
    }
    w.q = prev.q.clone();
    w
}

/// The motion of one step, planned: the end configuration checked, the
/// straight departure/approach legs found, and the free motion between them
/// asked of the planner. The planner's status is returned as it is (the
/// caller decides what a failure means); only the checks before planning are
/// errors.
pub struct StepMotion {
    /// Ends of the free-space motion (after the departure, before the approach).
    pub q_from: Vec<f64>,
    pub q_to: Vec<f64>,
    pub outcome: metatamp_plugin_api::SolveOutcome,
    /// Validity checks the planner used.
    pub checks: u64,
    pub planner_time_s: f64,
}

pub enum StepMotionError {
    /// The end configuration collides.
    EndPose(metatamp_world::collision::Collision),
    /// A straight leg failed: "departure: ..." or "approach: ...".
    Leg(String),
}

/// Plans step `j`'s motion from `start` to `target` in `world` (the motion
/// world, see [`motion_world`]). Shared by the search and the learners.
#[allow(clippy::too_many_arguments)]
pub fn step_motion(
    planner: &mut dyn MotionPlanner,
    checker: &mut CollisionChecker,
    robot: &metatamp_world::robot::Robot,
    ik_rng: &std::sync::Mutex<SeededRng>,
    cfg: &SearchConfig,
    op: &crate::domain::OperatorDecl,
    j: usize,
    world: &WorldState,
    start: &[f64],
    target: &[f64],
    deadline: Instant,
    stop: Option<&AtomicBool>,
) -> Result<StepMotion, StepMotionError> {
    checker.set_state(world);
    if let Some(c) = checker.first_collision(target) {
        return Err(StepMotionError::EndPose(c));
    }
    // Straight retreat from the start and straight approach into the target
    // along the tool axis, where the operator asks.
    let fine = cfg.motion_resolution / cfg.recheck_refinement;
    let depart = if j > 0 { op.depart } else { 0.0 };
    let q_from = straight_leg(robot, checker, world, start, -depart, fine, ik_rng).map_err(|e| StepMotionError::Leg(format!("departure: {e}")))?;
    let q_to = straight_leg(robot, checker, world, target, -op.approach, fine, ik_rng).map_err(|e| StepMotionError::Leg(format!("approach: {e}")))?;
    checker.set_state(world);
    let term = Termination {
        time_limit: Some(deadline.saturating_duration_since(Instant::now())),
        max_restarts: Some(cfg.motion_restarts),
        max_iterations: Some(cfg.motion_iterations),
        stop,
    };
    let t0 = Instant::now();
    let (outcome, checks) = {
        let mut space = ArmSpace::new(checker).with_resolution(cfg.motion_resolution);
        let out = planner.solve(&mut space, &PlanningProblem { start: &q_from, goal: &q_to }, &term);
        (out, space.checks())
    };
    planner.clear();
    Ok(StepMotion { q_from, q_to, outcome, checks, planner_time_s: t0.elapsed().as_secs_f64() })
}

/// The configuration `offset` metres along the tool axis from `q` (negative:
/// backwards), found by IK seeded at `q` (few restarts; a solution more than
/// 0.5 rad away is refused, since the straight joint-space segment would not be
/// a straight tool motion), with that segment collision-free at `fine`
/// resolution in `world`. `offset == 0` returns `q`. Shared by the search's
/// approach/departure legs and the learners' plan execution.
pub fn straight_leg(
    robot: &metatamp_world::robot::Robot,
    checker: &mut CollisionChecker,
    world: &WorldState,
    q: &[f64],
    offset: f64,
    fine: f64,
    ik_rng: &std::sync::Mutex<SeededRng>,
) -> Result<Vec<f64>, String> {
    if offset == 0.0 {
        return Ok(q.to_vec());
    }
    let pose = robot.ee_pose(q) * metatamp_world::geometry::Iso3::translation(0.0, 0.0, offset);
    let opts = IkOptions { max_restarts: 4, ..IkOptions::default() };
    let q2 = {
        let mut rng = ik_rng.lock().expect("ik rng lock");
        robot.ik(&pose, &opts, Some(q), &mut rng)
    };
    let Some(q2) = q2 else {
        return Err(format!("no IK solution {:.0} mm along the tool axis", offset.abs() * 1000.0));
    };
    if metatamp_plugin_api::distance(q, &q2) > 0.5 {
        return Err("the straight leg needs a large joint motion (near a singularity)".into());
    }
    checker.set_state(world);
    let mut leg = metatamp_plugin_api::Path::new(q.len());
    leg.push(q);
    leg.push(&q2);
    metatamp_world::motion::validate_path(checker, &leg, fine).map_err(|v| format!("the straight leg collides: {v}"))?;
    Ok(q2)
}

/// The scene object a collision body is, if it is one (resting or held).
fn body_object(id: BodyId) -> Option<usize> {
    match id {
        BodyId::Object(o) | BodyId::Held(o) => Some(o),
        _ => None,
    }
}

/// Result of evaluating a positive effect's predicate loss (`None`: the
/// predicate has no loss, so it holds by definition).
pub fn effect_loss(domain: &Domain, fluent_pred: &str, args: &[String], state: &StateView, theta: &[f64]) -> Result<Option<f64>, ScriptError> {
    let Some(p) = domain.predicate(fluent_pred) else { return Ok(None) };
    let Some(loss) = &p.loss_fn else { return Ok(None) };
    let a: Array = args.iter().map(|x| Dynamic::from(x.clone())).collect();
    let (v, _) = metatamp_script::eval_loss(&domain.engine, &domain.ast, loss, (ScriptState(Arc::new(state.clone())), a), theta)?;
    Ok(Some(v))
}

impl<'s, 'a> Run<'s, 'a> {
    fn budget_exhausted(&mut self) -> bool {
        if self.out_of_budget.is_some() {
            return true;
        }
        if Instant::now() >= self.deadline || self.s.stop.is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed)) {
            self.out_of_budget = Some(StopReason::Timeout);
            return true;
        }
        if let Some(m) = self.s.config.max_motion_calls
            && self.stats.motion_calls >= m {
                self.out_of_budget = Some(StopReason::MotionBudget);
                return true;
            }
        if let Some(m) = self.s.config.max_effort
            && self.stats.search_effort() >= m {
                self.out_of_budget = Some(StopReason::EffortBudget);
                return true;
            }
        false
    }

    fn fail(&mut self, step: usize, op: &str, args: &[String], candidate: &str, reason: FailureReason) {
        if self.s.config.record_attempts {
            self.attempts.push(Attempt {
                skeleton: self.skeleton_index,
                step,
                operator: op.to_string(),
                args: args.to_vec(),
                candidate: candidate.to_string(),
                reason,
            });
        }
    }

    /// Movable objects (still on the start table, not the manipulated one) that
    /// the straight line between two configurations passes through.
    fn blame_straight_line(&mut self, world: &WorldState, a: &[f64], b: &[f64], manipulated: Option<usize>) -> Vec<usize> {
        self.checker.set_state(world);
        let n = ((metatamp_plugin_api::distance(a, b) / self.s.config.motion_resolution).ceil() as usize).max(1);
        let mut q = vec![0.0; a.len()];
        let mut hit = Vec::new();
        for i in 0..=n {
            metatamp_plugin_api::interpolate(a, b, i as f64 / n as f64, &mut q);
            if let Some(c) = self.checker.first_collision(&q) {
                for id in [c.a, c.b] {
                    if let Some(o) = body_object(id)
                        && Some(o) != manipulated && !hit.contains(&o) && world.held.map(|h| h.object) != Some(o) {
                            hit.push(o);
                        }
                }
            }
        }
        hit
    }

    /// Records `Obstructs(blocker, target)` unless it would close a cycle of
    /// obstructions (a ↦ b ↦ ... ↦ a makes the task unsolvable symbolically;
    /// the geometric search then has to find another way instead).
    fn record_obstruction(&mut self, blocker: usize, target: &str, why: String) {
        if self.s.domain.predicate("Obstructs").is_none() {
            return;
        }
        let b = self.s.problem.scene.objects[blocker].name.clone();
        if b == target || self.obstructs_path(target, &b) {
            return;
        }
        let atom = GroundAtom { predicate: "Obstructs".into(), args: vec![b, target.to_string()] };
        if self.known_fluents.insert(atom.clone()) {
            self.new_fluents.push((atom, why));
        }
    }

    /// Is there a chain Obstructs(from, x1), Obstructs(x1, x2), ..., Obstructs(xk, to)?
    fn obstructs_path(&self, from: &str, to: &str) -> bool {
        let mut stack = vec![from.to_string()];
        let mut seen = HashSet::new();
        while let Some(x) = stack.pop() {
            if x == to {
                return true;
            }
            if !seen.insert(x.clone()) {
                continue;
            }
            for f in &self.known_fluents {
                if f.args.first() == Some(&x)
                    && let Some(y) = f.args.get(1) {
                        stack.push(y.clone());
                    }
            }
        }
        false
    }

    /// Depth-first search over the candidates of steps `j..`.
    fn dfs(&mut self, sk: &Skeleton, j: usize, state: &StateView, steps: &mut Vec<PlanStep>, states: &mut Vec<WorldState>) -> Result<bool, ScriptError> {
        if j == sk.steps.len() {
            return Ok(true);
        }
        let st = &sk.steps[j];
        let op = &self.s.domain.operators[st.operator];
        let ctx = StepContext { domain: self.s.domain, operator: st.operator, args: &st.args, step: j, state };
        let cands = match self.s.strategy.candidates(&ctx) {
            Ok(c) => c,
            Err(e) => {
                self.fail(j, &op.name, &st.args, "(strategy)", FailureReason::Script { message: e.to_string() });
                return Ok(false);
            }
        };
        let manipulated = st.args.first().and_then(|a| self.s.problem.names.get(a).copied());
        for cand in cands {
            if self.budget_exhausted() {
                return Ok(false);
            }
            self.stats.candidates += 1;
            if let Some(i) = (0..cand.theta.len()).find(|&i| !(op.params.lower[i]..=op.params.upper[i]).contains(&cand.theta[i])) {
                let detail = format!(
                    "θ out of bounds: {} = {:.4} is outside [{}, {}]",
                    op.params.names[i], cand.theta[i], op.params.lower[i], op.params.upper[i]
                );
                self.fail(j, &op.name, &st.args, &cand.label, FailureReason::Apply { detail });
                continue;
            }
            // 1. apply: the script changes the world (IK, attach, release).
            let edit = WorldEdit {
                view: state.clone(),
                mode: MoveMode::Solve { ik: IkOptions { max_restarts: self.s.config.ik.max_restarts, ..IkOptions::default() }, rng: self.ik_rng.clone() },
                record: ApplyRecord::default(),
            };
            let world = ScriptWorld(Arc::new(std::sync::Mutex::new(edit)));
            let args: Array = st.args.iter().map(|a| Dynamic::from(a.clone())).collect();
            let theta_arr: Array = cand.theta.iter().map(|x| Dynamic::from_float(*x)).collect();
            let ok = match self.s.domain.call::<bool>(&op.apply_fn, (world.clone(), args, theta_arr)) {
                Ok(b) => b,
                Err(e) => {
                    self.fail(j, &op.name, &st.args, &cand.label, FailureReason::Script { message: e.to_string() });
                    continue;
                }
            };
            let (next, record) = {
                let e = world.0.lock().expect("world lock");
                (e.view.clone(), e.record.clone())
            };
            if !ok {
                let detail = record.failure.clone().unwrap_or_else(|| format!("`{}` returned false", op.apply_fn));
                if detail.starts_with("IK") {
                    self.stats.ik_failures += 1;
                }
                self.fail(j, &op.name, &st.args, &cand.label, FailureReason::Apply { detail });
                continue;
            }
            // 2. motion: end pose valid, then a collision-free path.
            let mut path = None;
            if op.motion {
                let Some(target) = record.target_q.clone() else {
                    self.fail(j, &op.name, &st.args, &cand.label, FailureReason::Apply { detail: format!("motion operator `{}` did not call move_to", op.name) });
                    continue;
                };
                let motion_world = motion_world(&state.ws, &next.ws);
                let robot = self.s.problem.scene.robot.clone();
                let planned = step_motion(
                    self.s.planner, &mut self.checker, &robot, &self.ik_rng, self.s.config, op, j,
                    &motion_world, &state.ws.q, &target, self.deadline, self.s.stop,
                );
                let StepMotion { q_from, q_to, mut outcome, checks, planner_time_s } = match planned {
                    Ok(m) => m,
                    Err(StepMotionError::EndPose(c)) => {
                        let (na, nb) = (self.checker.body_name(c.a), self.checker.body_name(c.b));
                        for id in [c.a, c.b] {
                            if let (Some(o), Some(t)) = (body_object(id), st.args.first())
                                && Some(o) != manipulated && self.on_start_table(&state.ws, o) {
                                    self.record_obstruction(o, t, format!("{} end pose of {t} collides with it", op.name));
                                }
                        }
                        // The state copy is for viewers; only taken when attempts are kept.
                        if self.s.config.record_attempts {
                            let world = Box::new(WorldState { q: target.clone(), ..motion_world.clone() });
                            let reason = FailureReason::EndPoseCollision { body_a: na, body_b: nb, q: target.clone(), bodies: [c.a, c.b], world };
                            self.fail(j, &op.name, &st.args, &cand.label, reason);
                        }
                        continue;
                    }
                    Err(StepMotionError::Leg(detail)) => {
                        self.fail(j, &op.name, &st.args, &cand.label, FailureReason::Apply { detail });
                        continue;
                    }
                };
                self.stats.validity_checks += checks;
                self.stats.motion_calls += 1;
                self.stats.motion_time_s += planner_time_s;
                let fine = self.s.config.motion_resolution / self.s.config.recheck_refinement;
                let depart = if j > 0 { op.depart } else { 0.0 };
                if !outcome.status.is_solved() {
                    let mut blamed = Vec::new();
                    if outcome.status == PlannerStatus::Infeasible || outcome.status == PlannerStatus::Timeout {
                        let hit = self.blame_straight_line(&motion_world, &q_from, &q_to, manipulated);
                        for o in hit {
                            blamed.push(self.s.problem.scene.objects[o].name.clone());
                            if let Some(t) = st.args.first()
                                && self.on_start_table(&state.ws, o) {
                                    self.record_obstruction(o, t, format!("{} motion for {t} was blocked by it", op.name));
                                }
                        }
                    }
                    self.fail(j, &op.name, &st.args, &cand.label, FailureReason::Motion { status: outcome.status.to_string(), blamed });
                    continue;
                }
                // Full path: start → (retreat) → free motion → (approach) → target.
                let mut full = metatamp_plugin_api::Path::new(target.len());
                if depart > 0.0 {
                    full.push(&state.ws.q);
                }
                for q in outcome.path.states() {
                    full.push(q);
                }
                if op.approach > 0.0 {
                    full.push(&target);
                }
                outcome.path = full;
                // Discrete checking can step over a thin contact: re-check the
                // found path at a finer resolution before accepting it (the
                // validator re-checks at a finer one still).
                self.checker.set_state(&motion_world);
                if let Err(v) = metatamp_world::motion::validate_path(&mut self.checker, &outcome.path, fine) {
                    self.fail(j, &op.name, &st.args, &cand.label, FailureReason::Motion { status: format!("path grazes an obstacle between checked states ({v})"), blamed: Vec::new() });
                    continue;
                }
                path = Some(outcome.path.states().map(|s| s.to_vec()).collect::<Vec<_>>());
            }
            // 3. every positive effect's predicate loss is zero in the resulting state.
            let mut effect_failed = None;
            for fluent in &st.add {
                match effect_loss(self.s.domain, &fluent.predicate, &fluent.args, &next, &cand.theta) {
                    Ok(Some(l)) if l > self.s.config.effect_tolerance => {
                        effect_failed = Some(FailureReason::EffectLoss { fluent: fluent.to_string(), loss: l });
                        break;
                    }
                    Ok(_) => {}
                    Err(e) => {
                        effect_failed = Some(FailureReason::Script { message: e.to_string() });
                        break;
                    }
                }
            }
            if let Some(r) = effect_failed {
                self.fail(j, &op.name, &st.args, &cand.label, r);
                continue;
            }
            steps.push(PlanStep {
                operator: op.name.clone(),
                args: st.args.clone(),
                source: cand.source.clone(),
                label: cand.label.clone(),
                theta: cand.theta.clone(),
                q: next.ws.q.clone(),
                path,
            });
            states.push(next.ws.clone());
            if self.dfs(sk, j + 1, &next, steps, states)? {
                return Ok(true);
            }
            steps.pop();
            states.pop();
        }
        Ok(false)
    }

    fn on_start_table(&self, ws: &WorldState, o: usize) -> bool {
        crate::script_api::objects_on(&self.s.problem.scene, ws, "start").any(|i| i == o)
    }
}

impl Searcher<'_> {
    /// Runs `Plan` on the problem.
    pub fn run(&mut self) -> Result<SearchOutcome, ScriptError> {
        let checker = CollisionChecker::new(&self.problem.scene)
            .map_err(|e| ScriptError::in_file(&self.domain.file, format!("cannot build the collision world: {e}")))?;
        let started = Instant::now();
        let seed = self.config.seed;
        let timeout = self.config.timeout;
        let mut skeletons = SkeletonGenerator::new(self.domain, self.problem)?;
        if let Some(g) = skeletons.unachievable_goal() {
            return Ok(SearchOutcome {
                stop: StopReason::SymbolicallyUnsolvable,
                plan: None,
                stats: SearchStats { time_s: started.elapsed().as_secs_f64(), ..SearchStats::default() },
                attempts: Vec::new(),
                infeasibility_fluents: Vec::new(),
                unachievable_goal: Some(g),
            });
        }
        use rand::SeedableRng;
        let mut run = Run {
            s: self,
            checker,
            started,
            deadline: started + timeout,
            stats: SearchStats::default(),
            attempts: Vec::new(),
            new_fluents: Vec::new(),
            known_fluents: HashSet::new(),
            ik_rng: Arc::new(std::sync::Mutex::new(SeededRng::seed_from_u64(seed ^ 0x1357_9bdf))),
            skeleton_index: 0,
            out_of_budget: None,
        };
        let mut fluents_log: Vec<(String, String)> = Vec::new();
        let mut last_restart_at = 0;
        let stop = loop {
            if run.budget_exhausted() {
                break run.out_of_budget.unwrap_or(StopReason::Timeout);
            }
            if run.stats.skeletons >= run.s.config.max_skeletons {
                break StopReason::SkeletonLimit;
            }
            let sk = match skeletons.next_skeleton()? {
                Some(sk) => sk,
                // A stochastic strategy offers new θ on every pass: start the
                // skeletons over (with the infeasibility fluents found so far).
                None if run.s.strategy.is_stochastic() && run.stats.skeletons > last_restart_at => {
                    last_restart_at = run.stats.skeletons;
                    skeletons = SkeletonGenerator::new(run.s.domain, run.s.problem)?;
                    let facts: Vec<GroundAtom> = run.known_fluents.iter().cloned().collect();
                    if !facts.is_empty() {
                        skeletons.add_init_facts(&facts)?;
                    }
                    continue;
                }
                None => break StopReason::NoMoreSkeletons,
            };
            run.skeleton_index = run.stats.skeletons;
            run.stats.skeletons += 1;
            let view = run.s.problem.view();
            let mut steps = Vec::new();
            let mut states = vec![run.s.problem.init.clone()];
            if run.dfs(&sk, 0, &view, &mut steps, &mut states)? {
                run.stats.time_s = run.started.elapsed().as_secs_f64();
                fluents_log.extend(run.new_fluents.drain(..).map(|(a, w)| (a.to_string(), w)));
                return Ok(SearchOutcome {
                    stop: StopReason::Solved,
                    plan: Some(SolvedPlan { steps, states }),
                    stats: run.stats,
                    attempts: run.attempts,
                    infeasibility_fluents: fluents_log,
                    unachievable_goal: None,
                });
            }
            if !run.new_fluents.is_empty() {
                let facts: Vec<GroundAtom> = run.new_fluents.iter().map(|(a, _)| a.clone()).collect();
                fluents_log.extend(run.new_fluents.drain(..).map(|(a, w)| (a.to_string(), w)));
                skeletons.add_init_facts(&facts)?;
                run.stats.replans += 1;
            }
        };
        run.stats.time_s = run.started.elapsed().as_secs_f64();
        fluents_log.extend(run.new_fluents.drain(..).map(|(a, w)| (a.to_string(), w)));
        Ok(SearchOutcome {
            stop,
            plan: None,
            stats: run.stats,
            attempts: run.attempts,
            infeasibility_fluents: fluents_log,
            unachievable_goal: None,
        })
    }
}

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

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use rhai::{Dynamic, INT};
use serde::Serialize;

use metatamp_plugin_api::MotionPlanner;
use metatamp_script::ScriptError;
use metatamp_world::collision::BodyId;
use metatamp_world::scene::WorldState;

use crate::atoms::GroundAtom;
use crate::domain::Domain;
use crate::problem::Problem;
use crate::script_api::{ScriptRng, StateView};
use crate::skeleton::{Skeleton, Skeletons};
pub use crate::step::motion_world;
use crate::step::{Obstructions, StepExecutor, StepMode, StepSpec};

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
    /// The search's step memo, if it has one: a strategy whose proposals
    /// are functions of the state (the learned networks' features and
    /// bases) may keep them there ([`crate::step::StepMemo::remember`]).
    pub memo: Option<&'a crate::step::StepMemo>,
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
        op.specializers
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let theta = ctx.domain.theta_fn(ctx.operator, f, ctx.state, ctx.args, Dynamic::from(ctx.step as INT))?;
                Ok(Candidate { source: ThetaSourceKind::Specializer(i), label: f.clone(), theta })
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
        (0..self.samples_per_step)
            .map(|k| {
                let theta = ctx.domain.theta_fn(ctx.operator, f, ctx.state, ctx.args, Dynamic::from(self.rng.clone()))?;
                Ok(Candidate { source: ThetaSourceKind::Sample(k), label: format!("sample {k}"), theta })
            })
            .collect()
    }
}

/// The longest time limit accepted anywhere (11.6 days): beyond it a limit
/// is a typo, and far beyond it `Instant + Duration` overflows.
pub const MAX_TIME_LIMIT_S: f64 = 1e6;

/// A number as a user would write it in an error message: `1e300` and
/// `1e-12`, not 300 digits.
pub fn show_number(x: f64) -> String {
    if x.is_finite() && x != 0.0 && (x.abs() >= 1e6 || x.abs() < 1e-3) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// A time limit in seconds from user input (`what` names it in the error):
/// finite, positive and at most [`MAX_TIME_LIMIT_S`].
pub fn time_limit(secs: f64, what: &str) -> Result<Duration, String> {
    if !(secs.is_finite() && secs > 0.0) {
        return Err(format!("{what} must be a positive number of seconds, got {}", show_number(secs)));
    }
    if secs > MAX_TIME_LIMIT_S {
        return Err(format!("{what} {} s is longer than the longest limit accepted ({MAX_TIME_LIMIT_S} s, 11.6 days)", show_number(secs)));
    }
    Ok(Duration::from_secs_f64(secs))
}

/// `start + limit`, or a year from `start` when that would overflow (a
/// [`SearchConfig`] built by hand may hold any `Duration`).
pub fn deadline_after(start: Instant, limit: Duration) -> Instant {
    start.checked_add(limit).or_else(|| start.checked_add(Duration::from_secs(365 * 86_400))).unwrap_or(start)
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
    /// Used by discrete motion checking only.
    pub recheck_refinement: f64,
    /// How motions are checked, by the planner, the re-check, the straight
    /// legs and the validator (default certified: no collision between
    /// checked states; see `metatamp_world::motion::MotionCheck`).
    pub motion_check: MotionCheckKind,
    /// The certified check's tolerance (m): a checked state closer than this
    /// to contact refuses the motion.
    pub certified_tolerance: f64,
    pub ik: IkOptionsConfig,
    pub seed: u64,
    /// Keep every failed attempt for `--explain`.
    pub record_attempts: bool,
    /// With `record_attempts`: also keep each failed attempt's θ and the
    /// states before and after it (`Attempt::theta`, `before`, `after`), which
    /// only the viewer's `--view-attempts` draws; off by default, so the
    /// searches of evaluations and training do not copy states they never read.
    pub record_attempt_states: bool,
}

/// Which motion check the search uses (`--motion-check`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionCheckKind {
    /// Conservative advancement: certified collision-free (the default).
    Certified,
    /// States `motion_resolution` apart (OMPL's discrete motion validator).
    Discrete,
}

impl std::str::FromStr for MotionCheckKind {
    type Err = String;
    fn from_str(s: &str) -> Result<MotionCheckKind, String> {
        match s {
            "certified" => Ok(MotionCheckKind::Certified),
            "discrete" => Ok(MotionCheckKind::Discrete),
            other => Err(format!("unknown motion check `{other}` (expected certified or discrete)")),
        }
    }
}

impl std::fmt::Display for MotionCheckKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            MotionCheckKind::Certified => "certified",
            MotionCheckKind::Discrete => "discrete",
        })
    }
}

impl SearchConfig {
    /// The motion check this configuration asks for, with `resolution` for a
    /// discrete one.
    pub fn motion_check_at(&self, resolution: f64) -> metatamp_world::motion::MotionCheck {
        metatamp_world::motion::MotionCheck::new(self.motion_check == MotionCheckKind::Certified, self.certified_tolerance, resolution)
    }
}

/// Serializable mirror of the IK options the search uses.
#[derive(Debug, Clone, Serialize)]
pub struct IkOptionsConfig {
    pub max_restarts: usize,
    /// Spend the restarts on a configuration whose links clear each other
    /// when the first solution folds the arm into itself (default true): a
    /// 7-DOF arm reaches most tool poses in several ways, and a solver that
    /// returns the first self-colliding one rejects poses the robot can take
    /// (measured in docs/results.md, "IK that avoids self-collision").
    /// False: the first solution, as before.
    pub avoid_self_collision: bool,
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
            motion_check: MotionCheckKind::Certified,
            certified_tolerance: metatamp_world::collision::DEFAULT_CERTIFIED_TOLERANCE,
            ik: IkOptionsConfig { max_restarts: 20, avoid_self_collision: true },
            seed: 0,
            record_attempts: true,
            record_attempt_states: false,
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
    /// and `world` (the state the check ran in, kept only when the search
    /// records attempts) let viewers draw it.
    EndPoseCollision {
        body_a: String,
        body_b: String,
        q: Vec<f64>,
        #[serde(skip)]
        bodies: [BodyId; 2],
        #[serde(skip)]
        world: Option<Box<WorldState>>,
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
    /// For viewers (not serialised; only kept with `record_attempt_states`,
    /// except θ, which an `EffectLoss` failure always keeps for `--explain`):
    /// the candidate's θ, the state the step started from, and the state
    /// `apply` produced when it ran (the motion's goal configuration, where
    /// an effect's loss was evaluated). Recorded only, never read by the search.
    #[serde(skip)]
    pub theta: Vec<f64>,
    #[serde(skip)]
    pub before: Option<Box<WorldState>>,
    #[serde(skip)]
    pub after: Option<Box<WorldState>>,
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
    /// Search nodes expanded: steps at which candidates were offered (each
    /// node's first candidate is its default, the rest are alternatives).
    pub nodes: usize,
    pub motion_calls: u64,
    pub motion_time_s: f64,
    pub validity_checks: u64,
    pub ik_failures: usize,
    pub replans: usize,
    pub time_s: f64,
    /// Wall time per phase of the search (`--explain`'s "where the time
    /// went"; each is inside `time_s`): the task planner (skeletons, replans),
    /// the strategy's proposals (specializers, samplers, networks), `apply`
    /// (script and IK), every operator step in all (`apply`, end-pose check,
    /// straight legs, motion planner, path re-check, effect losses), and the
    /// effects' predicate losses. See [`SearchStats::motion_checks_time_s`].
    pub task_planning_time_s: f64,
    pub propose_time_s: f64,
    pub apply_time_s: f64,
    pub step_time_s: f64,
    pub effect_time_s: f64,
    /// How far the search got, in [0, 1] (1 when solved): the largest
    /// `(j + c) / n` over its attempts, where an attempt at step j of an
    /// n-step skeleton had the j steps before it executed with their effects
    /// holding, and c is 1 when its own step succeeded, `½ / (1 + L)` when
    /// the step was motion-feasible but its effects' loss was L > 0, and 0
    /// when it failed otherwise. Subset selection's graded `L_S` reads it.
    pub progress: f64,
}

impl SearchStats {
    /// Search effort in this implementation's units: skeletons tried + θ
    /// candidates tried at any step (a solved plan of n steps costs at least
    /// 1 + n). The compute-comparable budget caps this.
    pub fn search_effort(&self) -> usize {
        self.skeletons + self.candidates
    }

    /// Search effort in the paper's words, "the number of plan skeletons and
    /// specializers searched over": skeletons tried + alternative
    /// specializers tried (candidates beyond each node's first). A plan found
    /// on the first skeleton with every first choice costs 1.
    pub fn paper_effort(&self) -> usize {
        self.skeletons + self.candidates.saturating_sub(self.nodes)
    }

    /// Time in the steps outside `apply`, the motion planner and the effect
    /// losses: the end-pose collision check, the straight departure and
    /// approach legs (IK and their check) and the found path's re-check.
    pub fn motion_checks_time_s(&self) -> f64 {
        (self.step_time_s - self.apply_time_s - self.motion_time_s - self.effect_time_s).max(0.0)
    }
}

/// One plan skeleton the search tried (`--explain`): its operator sequence,
/// the θ candidates each step got and how many of them failed there.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SkeletonTrial {
    /// `moveToGrasp(cyl_0)`, one per step.
    pub steps: Vec<String>,
    /// θ candidates tried at each step (over every visit of the step).
    pub candidates: Vec<usize>,
    /// Of those, the ones that failed at the step.
    pub failures: Vec<usize>,
    /// Steps that succeeded at least once: the search got as far as step
    /// `reached` (0-based; `steps.len()` when solved).
    pub reached: usize,
    pub solved: bool,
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
    /// The skeletons tried, in order (kept with `record_attempts`).
    pub skeletons: Vec<SkeletonTrial>,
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
    planner: &'s mut dyn MotionPlanner,
    strategy: &'s mut dyn ThetaStrategy,
    exec: StepExecutor<'a>,
    started: Instant,
    stats: SearchStats,
    attempts: Vec<Attempt>,
    new_fluents: Vec<(GroundAtom, String)>,
    obstructions: Obstructions,
    skeleton_index: usize,
    out_of_budget: Option<StopReason>,
    trials: Vec<SkeletonTrial>,
}

impl Run<'_, '_> {
    fn budget_exhausted(&mut self) -> bool {
        if self.out_of_budget.is_some() {
            return true;
        }
        let config = self.exec.config;
        if Instant::now() >= self.exec.deadline || self.exec.stop.is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed)) {
            self.out_of_budget = Some(StopReason::Timeout);
            return true;
        }
        if let Some(m) = config.max_motion_calls
            && self.stats.motion_calls >= m
        {
            self.out_of_budget = Some(StopReason::MotionBudget);
            return true;
        }
        if let Some(m) = config.max_effort
            && self.stats.search_effort() >= m
        {
            self.out_of_budget = Some(StopReason::EffortBudget);
            return true;
        }
        false
    }

    #[allow(clippy::too_many_arguments)]
    fn fail(&mut self, step: usize, op: &str, args: &[String], candidate: &str, reason: FailureReason, theta: &[f64], before: &WorldState, after: Option<&WorldState>) {
        if self.exec.config.record_attempts {
            let states = self.exec.config.record_attempt_states;
            if let Some(t) = self.trials.last_mut()
                && let Some(f) = t.failures.get_mut(step)
            {
                *f += 1;
            }
            // An effect's failure keeps the θ it asked for (`--explain`
            // shows it with the loss): five numbers, not a state.
            let keep_theta = states || matches!(reason, FailureReason::EffectLoss { .. });
            self.attempts.push(Attempt {
                skeleton: self.skeleton_index,
                step,
                operator: op.to_string(),
                args: args.to_vec(),
                candidate: candidate.to_string(),
                reason,
                theta: if keep_theta { theta.to_vec() } else { Vec::new() },
                before: states.then(|| Box::new(before.clone())),
                after: after.filter(|_| states).map(|w| Box::new(w.clone())),
            });
        }
    }

    /// Depth-first search over the candidates of steps `j..`.
    fn dfs(&mut self, sk: &Skeleton, j: usize, state: &StateView, steps: &mut Vec<PlanStep>, states: &mut Vec<WorldState>) -> Result<bool, ScriptError> {
        if j == sk.steps.len() {
            return Ok(true);
        }
        let domain = self.exec.domain;
        let st = &sk.steps[j];
        let op = &domain.operators[st.operator];
        let ctx = StepContext { domain, operator: st.operator, args: &st.args, step: j, state, memo: self.exec.memo };
        let t_propose = Instant::now();
        let proposed = self.strategy.candidates(&ctx);
        self.stats.propose_time_s += t_propose.elapsed().as_secs_f64();
        let cands = match proposed {
            Ok(c) => c,
            // Stopped at the deadline: the search ends as timed out.
            Err(e) if e.is_stop() => {
                self.fail(j, &op.name, &st.args, "(strategy)", FailureReason::Script { message: e.to_string() }, &[], &state.ws, None);
                return Ok(false);
            }
            // A script that is wrong (θ of the wrong length, a runtime
            // error): an error of the run, with its position.
            Err(e) => return Err(e),
        };
        if !cands.is_empty() {
            self.stats.nodes += 1;
        }
        let spec = StepSpec { index: j, operator: st.operator, args: &st.args, add: &st.add };
        for cand in cands {
            if self.budget_exhausted() {
                return Ok(false);
            }
            self.stats.candidates += 1;
            if let Some(c) = self.trials.last_mut().and_then(|t| t.candidates.get_mut(j)) {
                *c += 1;
            }
            let t_step = Instant::now();
            let done = self.exec.execute(Some(&mut *self.planner), StepMode::Search, spec, state, &cand.theta, &mut self.stats);
            self.stats.step_time_s += t_step.elapsed().as_secs_f64();
            let next = match done {
                Ok(e) => e,
                Err(f) => {
                    if let Some(e) = f.error.as_ref().filter(|e| !e.is_stop()) {
                        return Err(e.clone());
                    }
                    if let Some(target) = st.args.first() {
                        for &b in &f.blockers {
                            let blocker = &self.exec.problem.scene.objects[b].name;
                            if let Some(atom) = self.obstructions.add(domain, blocker, target) {
                                let why = match &f.reason {
                                    FailureReason::EndPoseCollision { .. } => format!("{} end pose of {target} collides with it", op.name),
                                    _ => format!("{} motion for {target} was blocked by it", op.name),
                                };
                                self.new_fluents.push((atom, why));
                            }
                        }
                    }
                    if let FailureReason::EffectLoss { loss, .. } = &f.reason {
                        let close = if loss.is_finite() { 0.5 / (1.0 + loss.max(0.0)) } else { 0.0 };
                        self.stats.progress = self.stats.progress.max((j as f64 + close) / sk.steps.len() as f64);
                    }
                    self.fail(j, &op.name, &st.args, &cand.label, f.reason, &cand.theta, &state.ws, f.next.as_ref().map(|n| &n.ws));
                    continue;
                }
            };
            if let Some(t) = self.trials.last_mut() {
                t.reached = t.reached.max(j + 1);
            }
            self.stats.progress = self.stats.progress.max((j + 1) as f64 / sk.steps.len() as f64);
            steps.push(PlanStep {
                operator: op.name.clone(),
                args: st.args.clone(),
                source: cand.source.clone(),
                label: cand.label.clone(),
                theta: cand.theta.clone(),
                q: next.next.ws.q.clone(),
                path: next.path,
            });
            states.push(next.next.ws.clone());
            if self.dfs(sk, j + 1, &next.next, steps, states)? {
                return Ok(true);
            }
            steps.pop();
            states.pop();
        }
        Ok(false)
    }
}

/// Stops script calls on this thread that still run well past `deadline`
/// (the operation limit does not bound time) while the guard lives: an
/// error naming the cause. The grace (a tenth of `timeout`, 1 to 30 s) lets
/// the caller itself stop at the deadline between steps, so a run that
/// merely times out is not an error. The search and PlanT both use it.
pub fn script_deadline(deadline: Instant, timeout: Duration) -> metatamp_script::DeadlineGuard {
    let grace = (timeout / 10).clamp(Duration::from_secs(1), Duration::from_secs(30));
    metatamp_script::DeadlineGuard::set(deadline_after(deadline, grace))
}

impl Searcher<'_> {
    /// Runs `Plan` on the problem.
    pub fn run(&mut self) -> Result<SearchOutcome, ScriptError> {
        self.run_with_memo(None)
    }

    /// Runs `Plan` on the problem with a step memo for it
    /// ([`crate::step::StepMemo`]: steps seeded from what they are, and
    /// outcomes other searches of the same problem already found reused).
    pub fn run_with_memo(&mut self, memo: Option<&crate::step::StepMemo>) -> Result<SearchOutcome, ScriptError> {
        let started = Instant::now();
        let deadline = deadline_after(started, self.config.timeout);
        let _scripts = script_deadline(deadline, self.config.timeout);
        let mut exec = StepExecutor::new(self.domain, self.problem, self.config, self.config.seed ^ 0x1357_9bdf, deadline)?;
        exec.stop = self.stop;
        exec.memo = memo;
        let t_task = Instant::now();
        let mut skeletons = Skeletons::new(self.domain, self.problem, memo.and_then(|m| m.skeletons()))?;
        let unachievable = skeletons.unachievable_goal()?;
        let task_planning_s = t_task.elapsed().as_secs_f64();
        if let Some(g) = unachievable {
            return Ok(SearchOutcome {
                stop: StopReason::SymbolicallyUnsolvable,
                plan: None,
                stats: SearchStats { time_s: started.elapsed().as_secs_f64(), task_planning_time_s: task_planning_s, ..SearchStats::default() },
                attempts: Vec::new(),
                infeasibility_fluents: Vec::new(),
                unachievable_goal: Some(g),
                skeletons: Vec::new(),
            });
        }
        let mut run = Run {
            planner: &mut *self.planner,
            strategy: &mut *self.strategy,
            exec,
            started,
            stats: SearchStats { task_planning_time_s: task_planning_s, ..SearchStats::default() },
            attempts: Vec::new(),
            new_fluents: Vec::new(),
            obstructions: Obstructions::default(),
            skeleton_index: 0,
            out_of_budget: None,
            trials: Vec::new(),
        };
        let mut fluents_log: Vec<(String, String)> = Vec::new();
        let mut last_restart_at = 0;
        let stop = loop {
            if run.budget_exhausted() {
                break run.out_of_budget.unwrap_or(StopReason::Timeout);
            }
            if run.stats.skeletons >= run.exec.config.max_skeletons {
                break StopReason::SkeletonLimit;
            }
            let t_task = Instant::now();
            let next = skeletons.next_skeleton();
            run.stats.task_planning_time_s += t_task.elapsed().as_secs_f64();
            let sk = match next? {
                Some(sk) => sk,
                // A stochastic strategy offers new θ on every pass: start the
                // skeletons over (with the infeasibility fluents found so far).
                None if run.strategy.is_stochastic() && run.stats.skeletons > last_restart_at => {
                    last_restart_at = run.stats.skeletons;
                    let t_task = Instant::now();
                    skeletons.restart(&run.obstructions.facts())?;
                    run.stats.task_planning_time_s += t_task.elapsed().as_secs_f64();
                    continue;
                }
                None => break StopReason::NoMoreSkeletons,
            };
            run.skeleton_index = run.stats.skeletons;
            run.stats.skeletons += 1;
            if run.exec.config.record_attempts {
                let n = sk.steps.len();
                let steps = sk.steps.iter().map(|st| format!("{}({})", self.domain.operators[st.operator].name, st.args.join(", "))).collect();
                run.trials.push(SkeletonTrial { steps, candidates: vec![0; n], failures: vec![0; n], reached: 0, solved: false });
            }
            let view = self.problem.view();
            let mut steps = Vec::new();
            let mut states = vec![self.problem.init.clone()];
            if run.dfs(&sk, 0, &view, &mut steps, &mut states)? {
                if let Some(t) = run.trials.last_mut() {
                    t.solved = true;
                }
                run.stats.time_s = run.started.elapsed().as_secs_f64();
                fluents_log.extend(run.new_fluents.drain(..).map(|(a, w)| (a.to_string(), w)));
                return Ok(SearchOutcome {
                    stop: StopReason::Solved,
                    plan: Some(SolvedPlan { steps, states }),
                    stats: run.stats,
                    attempts: run.attempts,
                    infeasibility_fluents: fluents_log,
                    unachievable_goal: None,
                    skeletons: run.trials,
                });
            }
            if !run.new_fluents.is_empty() {
                let facts: Vec<GroundAtom> = run.new_fluents.iter().map(|(a, _)| a.clone()).collect();
                fluents_log.extend(run.new_fluents.drain(..).map(|(a, w)| (a.to_string(), w)));
                let t_task = Instant::now();
                skeletons.add_init_facts(&facts)?;
                run.stats.task_planning_time_s += t_task.elapsed().as_secs_f64();
                run.stats.replans += 1;
            }
        };
        run.stats.time_s = run.started.elapsed().as_secs_f64();
        fluents_log.extend(run.new_fluents.drain(..).map(|(a, w)| (a.to_string(), w)));
        Ok(SearchOutcome { stop, plan: None, stats: run.stats, attempts: run.attempts, infeasibility_fluents: fluents_log, unachievable_goal: None, skeletons: run.trials })
    }
}

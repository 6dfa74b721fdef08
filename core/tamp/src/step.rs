//! One operator step, executed in one place for the search, PlanT and the
//! validator:
//!
//! ```text
//! θ inside the operator's bounds?
//! apply(world, ō, θ)                 script: IK to the pose, attach / release
//! end configuration collision-free?  native         ┐
//! straight departure / approach legs native         │ motion operators
//! motion plan c_{j-1} → c_j          planner plugin │ (Replay: the recorded
//! path re-checked at a finer step    native         ┘  path, re-checked)
//! every positive effect's L_p ≤ tol  script predicate losses (Search, Replay)
//! ```
//!
//! The three [`StepMode`]s differ only where the paper's algorithms differ:
//! the search (`Plan`) accepts a step only when its effects hold; `PlanT`
//! scores a plan whose motions exist whatever its effects' losses (that is
//! what `L_τ` measures), and skips the fine re-check (the paper's crude
//! feasibility check); the validator replays a recorded configuration and
//! path instead of solving.
//!
//! **Step memo** ([`StepMemo`], subset selection's searches): with a memo,
//! every step's randomness (the IK restarts, the motion planner) is seeded
//! from what the step is — the problem's seed, its index, operator,
//! arguments and positive effects, the state's bits and θ's bits
//! ([`StepKey`]) — so a step's outcome is a function of them, and a memo
//! that caches keeps each outcome for every later search of the same
//! problem with the same key. SS searches every combination of networks on
//! the same batch: the combinations that share the networks of a plan's
//! first steps repeat those steps exactly (at three objects 93 % of its step
//! executions repeat one already made). The memo also keeps what the
//! strategy computes from a state alone ([`StepMemo::remember`]: the
//! networks' features and bases, and each network's θ at the weights'
//! generation) and the skeleton generator's answers
//! ([`StepMemo::skeletons`], [`crate::skeleton::Skeletons`]). A cached outcome is replayed with the
//! counters it added (motion calls, validity checks, IK failures), so a
//! search with a caching memo returns what the same search with a seeding
//! one does, bit for bit (times aside). Outcomes the clock decided (a
//! motion stopped by the deadline or the stop flag) and script errors are
//! never cached.
//!
//! The one infeasibility policy ([`Obstructions`]) lives here too: a motion
//! failure caused by a movable object `b` still on the start table while
//! handling `o` (`b` in the colliding end configuration, or on the straight
//! line of a motion the planner could not find) yields `Obstructs(b, o)`,
//! unless that closes a cycle of obstructions.

use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use metatamp_plugin_api::{MotionPlanner, PlannerStatus, PlanningProblem, Termination};
use metatamp_script::ScriptError;
use metatamp_world::SeededRng;
use metatamp_world::collision::{BodyId, CollisionChecker};
use metatamp_world::geometry::Iso3;
use metatamp_world::motion::{ArmSpace, MotionCheck, validate_path};
use metatamp_world::robot::{IkOptions, Robot};
use metatamp_world::scene::WorldState;

use crate::atoms::GroundAtom;
use crate::domain::{Domain, OperatorDecl};
use crate::problem::Problem;
use crate::script_api::{MoveMode, StateView};
use crate::search::{FailureReason, SearchConfig, SearchStats};
use crate::skeleton::SkeletonMemo;

/// How a step is executed (module docs).
#[derive(Debug, Clone, Copy)]
pub enum StepMode<'r> {
    /// `Plan`: IK solved, motion planned and re-checked at
    /// `motion_resolution / recheck_refinement`, every positive effect's loss
    /// at most `effect_tolerance`.
    Search,
    /// `PlanT`: IK solved, motion planned (no fine re-check), effects not
    /// required.
    Score,
    /// The validator: the recorded configuration `q` must reach θ's pose
    /// (within `tolerance`), the recorded `path` must start and end where it
    /// must and is re-checked by `check`; effects as in `Search`.
    Replay { q: &'r [f64], path: Option<&'r [Vec<f64>]>, check: MotionCheck, tolerance: f64 },
}

/// One step of a plan skeleton, ground.
#[derive(Debug, Clone, Copy)]
pub struct StepSpec<'s> {
    /// Index `j` in the plan.
    pub index: usize,
    pub operator: usize,
    pub args: &'s [String],
    /// Positive effects (ground).
    pub add: &'s [GroundAtom],
}

/// A step that executed.
#[derive(Clone)]
pub struct Executed {
    /// The resulting world state `s_j`.
    pub next: StateView,
    /// The motion from the previous configuration (motion operators).
    pub path: Option<Vec<Vec<f64>>>,
    /// Effects whose loss was evaluated (Search, Replay).
    pub effects_checked: usize,
}

/// A step that did not execute, or whose effects do not hold.
#[derive(Clone)]
pub struct StepFailure {
    pub reason: FailureReason,
    /// The state `apply` produced, when it ran (its effects' losses are
    /// defined there even if the motion failed).
    pub next: Option<StateView>,
    /// Movable objects on the start table (not the manipulated one) that
    /// caused the failure: candidates for `Obstructs(b, o)`.
    pub blockers: Vec<usize>,
    /// The script error behind a `FailureReason::Script`, typed.
    pub error: Option<ScriptError>,
}

impl StepFailure {
    fn new(reason: FailureReason) -> Self {
        Self { reason, next: None, blockers: Vec::new(), error: None }
    }
    fn script(e: ScriptError, next: Option<StateView>) -> Self {
        Self { reason: FailureReason::Script { message: e.to_string() }, next, blockers: Vec::new(), error: Some(e) }
    }
}

/// Runs operator `a`'s `apply` at θ from `state` outside a run (the loss
/// check, `tests/loss_gradients.rs`): IK from the state's configuration with
/// `restarts` random restarts seeded by `seed`, no motion, no effect check.
/// `Ok(Err(why))`: `apply` returned false (the record's reason, "IK …" when
/// `move_to` could not reach θ).
pub fn apply_only(domain: &Domain, a: usize, state: &StateView, args: &[String], theta: &[f64], restarts: usize, seed: u64) -> Result<Result<StateView, String>, ScriptError> {
    use rand::SeedableRng;
    let mode = MoveMode::Solve { ik: IkOptions { max_restarts: restarts, ..IkOptions::default() }, rng: Arc::new(Mutex::new(SeededRng::seed_from_u64(seed))), self_check: None };
    let (ok, next, record) = domain.apply(a, state, args, theta, mode)?;
    Ok(if ok { Ok(next) } else { Err(record.failure.unwrap_or_else(|| format!("`{}` returned false", domain.operators[a].apply_fn))) })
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

/// Executes operator steps of one problem (module docs). Owns the collision
/// world and the IK randomness of the run it serves.
pub struct StepExecutor<'a> {
    pub domain: &'a Domain,
    pub problem: &'a Problem,
    pub config: &'a SearchConfig,
    pub checker: CollisionChecker,
    pub ik_rng: Arc<Mutex<SeededRng>>,
    /// The arm's self-collision test for IK (`config.ik.avoid_self_collision`):
    /// a copy of the collision world, since `apply` runs while `checker`
    /// holds another state.
    pub self_check: Option<Arc<Mutex<CollisionChecker>>>,
    pub deadline: Instant,
    pub stop: Option<&'a AtomicBool>,
    /// Seed each step from its key and, if the memo caches, reuse outcomes
    /// (module docs, "Step memo"): Search mode only. PlanT (`Score` mode)
    /// keeps only its draws' features in it ([`StepMemo::remember`]).
    pub memo: Option<&'a StepMemo>,
}

impl<'a> StepExecutor<'a> {
    pub fn new(domain: &'a Domain, problem: &'a Problem, config: &'a SearchConfig, ik_seed: u64, deadline: Instant) -> Result<Self, ScriptError> {
        use rand::SeedableRng;
        let checker = CollisionChecker::new(&problem.scene).map_err(|e| ScriptError::in_file(&domain.file, format!("cannot build the collision world: {e}")))?;
        let self_check = config.ik.avoid_self_collision.then(|| Arc::new(Mutex::new(checker.clone())));
        Ok(Self { domain, problem, config, checker, ik_rng: Arc::new(Mutex::new(SeededRng::seed_from_u64(ik_seed))), self_check, deadline, stop: None, memo: None })
    }

    /// Is object `o` resting on the table it started on in `ws`?
    fn on_start_table(&self, ws: &WorldState, o: usize) -> bool {
        self.problem.on_start_table(ws, o)
    }

    /// Executes `step` with θ from `state`. `planner` is needed for motion
    /// operators in Search and Score modes. With a memo (Search mode), the
    /// step is seeded from its key and, if the memo caches, an outcome
    /// already known is replayed (module docs, "Step memo").
    pub fn execute(
        &mut self,
        mut planner: Option<&mut dyn MotionPlanner>,
        mode: StepMode<'_>,
        step: StepSpec<'_>,
        state: &StateView,
        theta: &[f64],
        stats: &mut SearchStats,
    ) -> Result<Executed, StepFailure> {
        let Some(memo) = self.memo.filter(|_| matches!(mode, StepMode::Search)) else {
            return self.execute_now(planner, mode, step, state, theta, stats);
        };
        use rand::SeedableRng;
        let key = StepKey::new(step, state, theta);
        if let Some(known) = memo.get(&key) {
            known.counters.add_to(stats);
            return known.outcome;
        }
        let seed = key.seed(self.problem.seed);
        *self.ik_rng.lock().unwrap_or_else(|e| e.into_inner()) = SeededRng::seed_from_u64(seed);
        if let Some(p) = planner.as_mut() {
            p.set_seed(seed ^ 0x5eed);
        }
        let before = Counters::of(stats);
        let outcome = self.execute_now(planner, mode, step, state, theta, stats);
        let clock = Instant::now() >= self.deadline || self.stop.is_some_and(|f| f.load(Ordering::Relaxed));
        memo.put(key, &outcome, Counters::of(stats).minus(before), clock);
        outcome
    }

    fn execute_now(
        &mut self,
        planner: Option<&mut dyn MotionPlanner>,
        mode: StepMode<'_>,
        step: StepSpec<'_>,
        state: &StateView,
        theta: &[f64],
        stats: &mut SearchStats,
    ) -> Result<Executed, StepFailure> {
        let domain = self.domain;
        let op = &domain.operators[step.operator];
        if theta.len() != op.params.dim() {
            return Err(StepFailure::new(FailureReason::Apply { detail: format!("θ has {} values, the operator {}", theta.len(), op.params.dim()) }));
        }
        if let Some(i) = (0..theta.len()).find(|&i| !(op.params.lower[i] - 1e-9..=op.params.upper[i] + 1e-9).contains(&theta[i])) {
            let detail = format!("θ out of bounds: {} = {:.4} is outside [{}, {}]", op.params.names[i], theta[i], op.params.lower[i], op.params.upper[i]);
            return Err(StepFailure::new(FailureReason::Apply { detail }));
        }
        // 1. apply: the script changes the world (IK, attach, release).
        let move_mode = match mode {
            StepMode::Replay { q, tolerance, .. } => MoveMode::Replay { q: Some(q.to_vec()), tolerance },
            _ => MoveMode::Solve { ik: IkOptions { max_restarts: self.config.ik.max_restarts, ..IkOptions::default() }, rng: self.ik_rng.clone(), self_check: self.self_check.clone() },
        };
        let t_apply = Instant::now();
        let applied = domain.apply(step.operator, state, step.args, theta, move_mode);
        stats.apply_time_s += t_apply.elapsed().as_secs_f64();
        let (ok, next, record) = match applied {
            Ok(r) => r,
            Err(e) => return Err(StepFailure::script(e, None)),
        };
        if !ok {
            let why = record.failure.unwrap_or_else(|| format!("`{}` returned false", op.apply_fn));
            if why.starts_with("IK") {
                stats.ik_failures += 1;
            }
            let detail = if matches!(mode, StepMode::Replay { .. }) { format!("replay refused: {why}") } else { why };
            return Err(StepFailure::new(FailureReason::Apply { detail }));
        }
        // A failure after `apply` ran hands its state on (moved, not copied).
        let with_next = |reason: FailureReason, blockers: Vec<usize>, next: StateView| StepFailure { reason, next: Some(next), blockers, error: None };
        // 2. motion.
        let mut path = None;
        if op.motion {
            let world = motion_world(&state.ws, &next.ws);
            let manipulated = step.args.first().and_then(|a| self.problem.names.get(a).copied());
            match mode {
                StepMode::Replay { path: recorded, check, .. } => {
                    let Some(p) = recorded else {
                        return Err(with_next(FailureReason::Motion { status: "motion step without a path".into(), blamed: Vec::new() }, Vec::new(), next));
                    };
                    let close = |a: &[f64], b: &[f64]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
                    if p.first().is_none_or(|q| !close(q, &state.ws.q)) {
                        return Err(with_next(FailureReason::Motion { status: "the motion does not start at the previous configuration".into(), blamed: Vec::new() }, Vec::new(), next));
                    }
                    if p.last().is_none_or(|q| !close(q, &next.ws.q)) {
                        return Err(with_next(FailureReason::Motion { status: "the motion does not end at the step's configuration".into(), blamed: Vec::new() }, Vec::new(), next));
                    }
                    let mut mp = metatamp_plugin_api::Path::new(next.ws.q.len());
                    for q in p {
                        mp.push(q);
                    }
                    self.checker.set_state(&world);
                    if let Err(v) = validate_path(&mut self.checker, &mp, check) {
                        return Err(with_next(FailureReason::Motion { status: format!("motion not collision-free: {v}"), blamed: Vec::new() }, Vec::new(), next));
                    }
                    path = Some(p.to_vec());
                }
                StepMode::Search | StepMode::Score => {
                    let Some(target) = record.target_q.clone() else {
                        return Err(with_next(FailureReason::Apply { detail: format!("motion operator `{}` did not call move_to", op.name) }, Vec::new(), next));
                    };
                    let Some(planner) = planner else {
                        return Err(with_next(FailureReason::Apply { detail: "no motion planner was given for a motion step".into() }, Vec::new(), next));
                    };
                    let robot = self.problem.scene.robot.clone();
                    let planned = step_motion(planner, &mut self.checker, &robot, &self.ik_rng, self.config, op, step.index, &world, &state.ws.q, &target, self.deadline, self.stop);
                    let m = match planned {
                        Ok(m) => m,
                        Err(StepMotionError::EndPose(c)) => {
                            let blockers: Vec<usize> = [c.a, c.b]
                                .into_iter()
                                .filter_map(body_object)
                                .filter(|&o| Some(o) != manipulated && self.on_start_table(&state.ws, o))
                                .collect();
                            let (body_a, body_b) = (self.checker.body_name(c.a), self.checker.body_name(c.b));
                            // The state copy is for viewers: only taken when attempts are kept.
                            let world = self.config.record_attempts.then(|| Box::new(WorldState { q: target.clone(), ..world.clone() }));
                            let reason = FailureReason::EndPoseCollision { body_a, body_b, q: target, bodies: [c.a, c.b], world };
                            return Err(with_next(reason, blockers, next));
                        }
                        Err(StepMotionError::Leg(detail)) => return Err(with_next(FailureReason::Apply { detail }, Vec::new(), next)),
                    };
                    stats.validity_checks += m.checks;
                    stats.motion_calls += 1;
                    stats.motion_time_s += m.planner_time_s;
                    let StepMotion { q_from, q_to, outcome, .. } = m;
                    if !outcome.status.is_solved() {
                        let mut blockers = Vec::new();
                        if outcome.status == PlannerStatus::Infeasible || outcome.status == PlannerStatus::Timeout {
                            for o in self.straight_line_objects(&world, &q_from, &q_to, manipulated) {
                                if self.on_start_table(&state.ws, o) {
                                    blockers.push(o);
                                }
                            }
                        }
                        let blamed = blockers.iter().map(|&o| self.problem.scene.objects[o].name.clone()).collect();
                        return Err(with_next(FailureReason::Motion { status: outcome.status.to_string(), blamed }, blockers, next));
                    }
                    // Full path: start → (retreat) → free motion → (approach) → target.
                    let depart = if step.index > 0 { op.depart } else { 0.0 };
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
                    if matches!(mode, StepMode::Search) {
                        // Discrete checking can step over a thin contact:
                        // re-check at a finer resolution (the validator
                        // re-checks at a finer one still).
                        let fine = self.config.motion_check_at(self.config.motion_resolution / self.config.recheck_refinement);
                        self.checker.set_state(&world);
                        if let Err(v) = validate_path(&mut self.checker, &full, fine) {
                            let status = format!("path grazes an obstacle between checked states ({v})");
                            return Err(with_next(FailureReason::Motion { status, blamed: Vec::new() }, Vec::new(), next));
                        }
                    }
                    path = Some(full.states().map(|s| s.to_vec()).collect());
                }
            }
        }
        // 3. every positive effect's predicate loss is zero in the resulting state.
        let mut effects_checked = 0;
        if !matches!(mode, StepMode::Score) {
            for fluent in step.add {
                let t_loss = Instant::now();
                let loss = domain.effect_loss(&fluent.predicate, &fluent.args, &next, theta);
                stats.effect_time_s += t_loss.elapsed().as_secs_f64();
                match loss {
                    Ok(Some(l)) if l > self.config.effect_tolerance => {
                        return Err(with_next(FailureReason::EffectLoss { fluent: fluent.to_string(), loss: l }, Vec::new(), next));
                    }
                    Ok(Some(_)) => effects_checked += 1,
                    Ok(None) => {}
                    Err(e) => return Err(StepFailure::script(e, Some(next))),
                }
            }
        }
        Ok(Executed { next, path, effects_checked })
    }

    /// Movable objects (not held, not the manipulated one) that the straight
    /// line between two configurations passes through.
    fn straight_line_objects(&mut self, world: &WorldState, a: &[f64], b: &[f64], manipulated: Option<usize>) -> Vec<usize> {
        self.checker.set_state(world);
        let n = ((metatamp_plugin_api::distance(a, b) / self.config.motion_resolution).ceil() as usize).max(1);
        let mut q = vec![0.0; a.len()];
        let mut hit = Vec::new();
        for i in 0..=n {
            metatamp_plugin_api::interpolate(a, b, i as f64 / n as f64, &mut q);
            if let Some(c) = self.checker.first_collision(&q) {
                for o in [c.a, c.b].into_iter().filter_map(body_object) {
                    if Some(o) != manipulated && !hit.contains(&o) && world.held.map(|h| h.object) != Some(o) {
                        hit.push(o);
                    }
                }
            }
        }
        hit
    }
}

/// What determines a step's outcome (module docs, "Step memo"), for one
/// problem: the step's index, operator, arguments and positive effects, the
/// state's bits and θ's bits.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct StepKey {
    index: usize,
    operator: usize,
    args: Vec<String>,
    add: Vec<GroundAtom>,
    /// The state (configuration, object poses, what is held and how, the
    /// grasp θ, the last release) and θ, as bits.
    bits: Vec<u64>,
}

impl StepKey {
    pub fn new(step: StepSpec<'_>, state: &StateView, theta: &[f64]) -> Self {
        let mut bits = state_bits(state, 1 + theta.len());
        bits.push(theta.len() as u64);
        bits.extend(theta.iter().map(|x| x.to_bits()));
        Self { index: step.index, operator: step.operator, args: step.args.to_vec(), add: step.add.to_vec(), bits }
    }

    /// The step's seed for a problem seeded `problem`: a fixed mix of the
    /// key (SplitMix64 steps), the same on every machine and build.
    pub fn seed(&self, problem: u64) -> u64 {
        fn mix(h: u64, v: u64) -> u64 {
            let mut z = (h ^ v).wrapping_add(0x9e37_79b9_7f4a_7c15);
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }
        fn text(mut h: u64, s: &str) -> u64 {
            for_each_word(s.as_bytes(), |w| h = mix(h, w));
            mix(h, s.len() as u64)
        }
        let mut h = mix(mix(mix(0x5_7e9_5eed, problem), self.index as u64), self.operator as u64);
        for a in &self.args {
            h = text(h, a);
        }
        for atom in &self.add {
            h = text(h, &atom.predicate);
            for a in &atom.args {
                h = text(h, a);
            }
        }
        self.bits.iter().fold(h, |h, &b| mix(h, b))
    }
}

/// A state as bits: the configuration, the object poses, what is held and
/// how, the grasp θ and the last release (`extra`: room to reserve).
fn state_bits(state: &StateView, extra: usize) -> Vec<u64> {
    let ws = &state.ws;
    let mut bits: Vec<u64> = Vec::with_capacity(ws.q.len() + 7 * ws.object_poses.len() + 24 + extra);
    let iso = |bits: &mut Vec<u64>, p: &Iso3| {
        bits.extend(p.translation.vector.iter().map(|x| x.to_bits()));
        bits.extend(p.rotation.coords.iter().map(|x| x.to_bits()));
    };
    bits.extend(ws.q.iter().map(|x| x.to_bits()));
    for p in &ws.object_poses {
        iso(&mut bits, p);
    }
    match ws.held {
        Some(h) => {
            bits.push(h.object as u64);
            iso(&mut bits, &h.grasp);
        }
        None => bits.push(u64::MAX),
    }
    match state.grasp_theta {
        Some(t) => bits.extend(t.iter().map(|x| x.to_bits())),
        None => bits.push(u64::MAX),
    }
    match state.released {
        Some(r) => {
            bits.push(r.object as u64);
            bits.extend(r.offset.iter().chain(&r.grasp_theta).map(|x| x.to_bits()));
        }
        None => bits.push(u64::MAX),
    }
    bits
}

/// `bytes` as little-endian 64-bit words, the last one zero-padded (the
/// step keys' seed and the memo's hash both fold them).
fn for_each_word(bytes: &[u8], mut f: impl FnMut(u64)) {
    for c in bytes.chunks(8) {
        let mut w = [0u8; 8];
        w[..c.len()].copy_from_slice(c);
        f(u64::from_le_bytes(w));
    }
}

/// The memo's maps: keyed by exact bits and names, looked up for every step
/// of every `L_S` search, so hashed with a multiply-rotate hash (FxHash's
/// scheme) rather than SipHash (about a seventh of SS's time at five
/// objects). Only lookups depend on it, never an order.
pub type MemoMap<K, V> = HashMap<K, V, std::hash::BuildHasherDefault<MemoHasher>>;

/// The hasher of [`MemoMap`].
#[derive(Default, Clone, Copy)]
pub struct MemoHasher(u64);

impl std::hash::Hasher for MemoHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for_each_word(bytes, |w| self.write_u64(w));
    }
    fn write_u8(&mut self, v: u8) {
        self.write_u64(u64::from(v));
    }
    fn write_u32(&mut self, v: u32) {
        self.write_u64(u64::from(v));
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// A value a strategy computes from the state alone (and, for θ, the
/// weights), kept by [`StepMemo::remember`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Remembered {
    /// The domain's `features(state, args, step)`.
    Features,
    /// Operator `operator`'s `learned.base` entry `index`.
    Base { operator: usize, index: usize },
    /// θ of network `net` of operator `operator` at weights `generation`
    /// (`SpecializerSet::weights_generation`).
    Theta { operator: usize, net: usize, generation: u64 },
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct ValueKey {
    what: Remembered,
    args: Vec<String>,
    step: usize,
    bits: Vec<u64>,
}

/// The counters a step adds to [`SearchStats`] (times are not replayed).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Counters {
    motion_calls: u64,
    validity_checks: u64,
    ik_failures: usize,
}

impl Counters {
    fn of(s: &SearchStats) -> Self {
        Self { motion_calls: s.motion_calls, validity_checks: s.validity_checks, ik_failures: s.ik_failures }
    }
    fn minus(self, o: Self) -> Self {
        Self { motion_calls: self.motion_calls - o.motion_calls, validity_checks: self.validity_checks - o.validity_checks, ik_failures: self.ik_failures - o.ik_failures }
    }
    fn add_to(self, s: &mut SearchStats) {
        s.motion_calls += self.motion_calls;
        s.validity_checks += self.validity_checks;
        s.ik_failures += self.ik_failures;
    }
}

#[derive(Clone)]
struct Known {
    outcome: Result<Executed, StepFailure>,
    counters: Counters,
}

/// Step outcomes of one problem (module docs, "Step memo"), shared by the
/// searches that use it (thread-safe). [`StepMemo::seeding`] only seeds each
/// step from its key; [`StepMemo::caching`] also keeps the outcomes.
pub struct StepMemo {
    cache: bool,
    known: Mutex<MemoMap<StepKey, Known>>,
    values: Mutex<MemoMap<ValueKey, Vec<f64>>>,
    skeletons: Mutex<SkeletonMemo>,
    hits: AtomicU64,
    misses: AtomicU64,
}

impl StepMemo {
    /// Seeds every step from its key and keeps every outcome.
    pub fn caching() -> Self {
        Self { cache: true, known: Mutex::new(MemoMap::default()), values: Mutex::new(MemoMap::default()), skeletons: Mutex::new(SkeletonMemo::default()), hits: AtomicU64::new(0), misses: AtomicU64::new(0) }
    }
    /// Seeds every step from its key; keeps nothing (what a caching memo
    /// must reproduce).
    pub fn seeding() -> Self {
        Self { cache: false, ..Self::caching() }
    }
    /// The skeleton generator's answers for this problem (a caching memo):
    /// the searches sharing the memo ask the generator the same questions.
    pub fn skeletons(&self) -> Option<&Mutex<SkeletonMemo>> {
        self.cache.then_some(&self.skeletons)
    }

    /// Steps replayed from the memo.
    pub fn hits(&self) -> u64 {
        self.hits.load(Ordering::Relaxed)
    }
    /// Steps executed.
    pub fn misses(&self) -> u64 {
        self.misses.load(Ordering::Relaxed)
    }
    /// `compute()`'s value for `what` at this state, arguments and step: kept
    /// the first time (a caching memo), returned after. The value must be a
    /// function of them (a domain's features and bases are: scripts have no
    /// other input). Errors are not kept.
    pub fn remember(&self, what: Remembered, args: &[String], step: usize, state: &StateView, compute: &mut dyn FnMut() -> Result<Vec<f64>, ScriptError>) -> Result<Vec<f64>, ScriptError> {
        if !self.cache {
            return compute();
        }
        let key = ValueKey { what, args: args.to_vec(), step, bits: state_bits(state, 0) };
        if let Some(v) = self.values.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
            return Ok(v.clone());
        }
        let v = compute()?;
        self.values.lock().unwrap_or_else(|e| e.into_inner()).insert(key, v.clone());
        Ok(v)
    }

    fn get(&self, key: &StepKey) -> Option<Known> {
        let known = if self.cache { self.known.lock().unwrap_or_else(|e| e.into_inner()).get(key).cloned() } else { None };
        let counter = if known.is_some() { &self.hits } else { &self.misses };
        counter.fetch_add(1, Ordering::Relaxed);
        known
    }
    /// Keeps `outcome` unless the clock may have decided it (`clock`: the
    /// deadline passed or the stop flag was raised by the step's end; a
    /// motion that timed out or was stopped) or it is a script error.
    fn put(&self, key: StepKey, outcome: &Result<Executed, StepFailure>, counters: Counters, clock: bool) {
        let timed = |status: &str| status == PlannerStatus::Timeout.as_str() || status == PlannerStatus::Stopped.as_str();
        let keep = self.cache
            && !clock
            && match outcome {
                Ok(_) => true,
                Err(f) => f.error.is_none() && !matches!(&f.reason, FailureReason::Motion { status, .. } if timed(status)) && !matches!(f.reason, FailureReason::Script { .. }),
            };
        if keep {
            self.known.lock().unwrap_or_else(|e| e.into_inner()).insert(key, Known { outcome: outcome.clone(), counters });
        }
    }
}

/// The infeasibility fluents of one run (module docs): the one policy for
/// the search and PlanT.
#[derive(Debug, Default)]
pub struct Obstructions {
    known: HashSet<GroundAtom>,
}

impl Obstructions {
    /// The domain's infeasibility fluent `P(blocker, target)`
    /// ([`Domain::infeasibility`]) if it declares one, the fact is new and it
    /// closes no cycle (a ↦ b ↦ … ↦ a makes the task unsolvable
    /// symbolically; the geometric search has to find another way).
    pub fn add(&mut self, domain: &Domain, blocker: &str, target: &str) -> Option<GroundAtom> {
        let predicate = domain.infeasibility.as_deref()?;
        if blocker == target || self.chain(target, blocker) {
            return None;
        }
        let atom = GroundAtom { predicate: predicate.into(), args: vec![blocker.to_string(), target.to_string()] };
        self.known.insert(atom.clone()).then_some(atom)
    }

    /// Every fluent added so far.
    pub fn facts(&self) -> Vec<GroundAtom> {
        let mut v: Vec<GroundAtom> = self.known.iter().cloned().collect();
        v.sort_by_key(|a| a.to_string());
        v
    }

    /// Is there a chain Obstructs(from, x1), …, Obstructs(xk, to)?
    fn chain(&self, from: &str, to: &str) -> bool {
        let mut stack = vec![from.to_string()];
        let mut seen = HashSet::new();
        while let Some(x) = stack.pop() {
            if x == to {
                return true;
            }
            if !seen.insert(x.clone()) {
                continue;
            }
            for f in &self.known {
                if f.args.first() == Some(&x)
                    && let Some(y) = f.args.get(1)
                {
                    stack.push(y.clone());
                }
            }
        }
        false
    }
}

/// The motion of one step, planned: the end configuration checked, the
/// straight departure/approach legs found, and the free motion between them
/// asked of the planner.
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
/// world, see [`motion_world`]).
#[allow(clippy::too_many_arguments)]
fn step_motion(
    planner: &mut dyn MotionPlanner,
    checker: &mut CollisionChecker,
    robot: &Robot,
    ik_rng: &Mutex<SeededRng>,
    cfg: &SearchConfig,
    op: &OperatorDecl,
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
    let fine = cfg.motion_check_at(cfg.motion_resolution / cfg.recheck_refinement);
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
        let mut space = ArmSpace::new(checker).with_resolution(cfg.motion_resolution).with_motion_check(cfg.motion_check_at(cfg.motion_resolution));
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Motion);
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
/// resolution in `world`. `offset == 0` returns `q`.
fn straight_leg(robot: &Robot, checker: &mut CollisionChecker, world: &WorldState, q: &[f64], offset: f64, fine: MotionCheck, ik_rng: &Mutex<SeededRng>) -> Result<Vec<f64>, String> {
    if offset == 0.0 {
        return Ok(q.to_vec());
    }
    let pose = robot.ee_pose(q) * Iso3::translation(0.0, 0.0, offset);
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
    validate_path(checker, &leg, fine).map_err(|v| format!("the straight leg collides: {v}"))?;
    Ok(q2)
}

/// The scene object a collision body is, if it is one (resting or held).
fn body_object(id: BodyId) -> Option<usize> {
    match id {
        BodyId::Object(o) | BodyId::Held(o) => Some(o),
        _ => None,
    }
}

//! Motion-planner extension point, in four rooms: the Rust-side interface
//! both sides use (this file: the space, its bounds and validity checker,
//! queries, statuses, paths, termination, the planner trait), the C structs
//! that cross the library boundary (`ffi.rs`), the plugin side's exporter
//! (`export.rs`: the vtable functions and [`export_planner!`](crate::export_planner))
//! and the host side's adapter (`host.rs`: [`PluginPlanner`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

mod export;
mod ffi;
mod host;

pub use export::*;
pub use ffi::*;
pub use host::*;

/// A box of joint-space bounds, `lower[i] <= q[i] <= upper[i]`, borrowed from
/// whoever owns them (the robot's limits, the C struct of a solve). The one
/// value a space gives for its topology, as OMPL's `RealVectorBounds`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds<'a> {
    pub lower: &'a [f64],
    pub upper: &'a [f64],
}

impl<'a> Bounds<'a> {
    /// Bounds of equal length (checked in debug builds).
    pub fn new(lower: &'a [f64], upper: &'a [f64]) -> Self {
        debug_assert_eq!(lower.len(), upper.len(), "bounds of different lengths");
        Self { lower, upper }
    }
    pub fn dimension(&self) -> usize {
        self.lower.len()
    }
    /// Is `q` of the bounds' dimension and inside them (closed)?
    pub fn contains(&self, q: &[f64]) -> bool {
        q.len() == self.lower.len() && q.iter().zip(self.lower).zip(self.upper).all(|((x, l), h)| l <= x && x <= h)
    }
    /// `lower + u (upper − lower)` per joint, for `u` in [0, 1) from `unit`:
    /// a uniform sample of the box.
    pub fn sample(&self, mut unit: impl FnMut() -> f64, out: &mut [f64]) {
        for ((o, l), h) in out.iter_mut().zip(self.lower).zip(self.upper) {
            *o = l + unit() * (h - l);
        }
    }
}

/// Is one configuration valid? OMPL's `StateValidityChecker`: the part of a
/// space its author writes. Closures `FnMut(&[f64]) -> bool` are checkers.
pub trait StateValidityChecker {
    fn is_valid(&mut self, q: &[f64]) -> bool;
}

impl<F: FnMut(&[f64]) -> bool> StateValidityChecker for F {
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self(q)
    }
}

/// A space from its parts, as OMPL's `SpaceInformation` with a validity
/// checker set: owned bounds, the discrete motion validator's resolution and
/// a [`StateValidityChecker`]. A state is valid when it is inside the bounds
/// and the checker accepts it; motions are checked by the provided
/// [`discrete_check_motion`]. A space with a stronger motion validator
/// (exact segment tests, certified motion) implements [`SpaceInformation`]
/// itself.
#[derive(Debug, Clone)]
pub struct SimpleSpace<C> {
    lower: Vec<f64>,
    upper: Vec<f64>,
    resolution: f64,
    pub checker: C,
}

impl<C: StateValidityChecker> SimpleSpace<C> {
    pub fn new(lower: &[f64], upper: &[f64], resolution: f64, checker: C) -> Self {
        assert_eq!(lower.len(), upper.len(), "bounds of different lengths");
        Self { lower: lower.to_vec(), upper: upper.to_vec(), resolution, checker }
    }
}

impl<C: StateValidityChecker> SpaceInformation for SimpleSpace<C> {
    fn bounds(&self) -> Bounds<'_> {
        Bounds::new(&self.lower, &self.upper)
    }
    fn resolution(&self) -> f64 {
        self.resolution
    }
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.bounds().contains(q) && self.checker.is_valid(q)
    }
}

/// Topology of the configuration space plus validity checking, as OMPL's
/// `SpaceInformation`. Distance and interpolation are Euclidean in joint space
/// (the defaults); they are computed natively on whichever side needs them and
/// never cross the boundary. An implementer states its [`Bounds`], its
/// resolution and `is_valid`, and gets the rest provided (or builds a
/// [`SimpleSpace`] from a [`StateValidityChecker`]).
pub trait SpaceInformation {
    /// The joint-space box.
    fn bounds(&self) -> Bounds<'_>;
    /// The number of joints: the bounds' length.
    fn dimension(&self) -> usize {
        self.bounds().dimension()
    }
    fn lower(&self) -> &[f64] {
        self.bounds().lower
    }
    fn upper(&self) -> &[f64] {
        self.bounds().upper
    }
    /// Longest joint-space distance between two consecutive states that
    /// [`check_motion`](Self::check_motion) checks along a straight motion.
    fn resolution(&self) -> f64;
    /// Is this single configuration valid (within bounds, collision-free)?
    fn is_valid(&mut self, q: &[f64]) -> bool;
    /// Is the straight-line motion `a -> b` valid, checked at [`resolution`](Self::resolution)?
    /// `a` is assumed valid already (as in OMPL's `DiscreteMotionValidator`).
    /// Provided: [`discrete_check_motion`] at the space's resolution; a space
    /// with a stronger validator (exact segment tests, certified motion)
    /// overrides it.
    fn check_motion(&mut self, a: &[f64], b: &[f64]) -> bool {
        let (dim, resolution) = (self.dimension(), self.resolution());
        let mut stack = [0.0f64; 16];
        let mut heap = Vec::new();
        let scratch = if dim <= stack.len() {
            &mut stack[..dim]
        } else {
            heap.resize(dim, 0.0);
            &mut heap[..]
        };
        discrete_check_motion(self, a, b, resolution, scratch)
    }
    /// Why `q` cannot be a query's start or goal, in words, or `None` when
    /// it can. By default a state [`is_valid`](Self::is_valid) refuses. A
    /// space whose motion validator is stricter than its state check (the
    /// certified check refuses any state within its tolerance of contact)
    /// says so here, so that no planner is asked for a motion that no
    /// motion it can check reaches. The host's adapter ([`PluginPlanner`])
    /// checks both ends once, here, before any planner runs.
    fn end_violation(&mut self, q: &[f64]) -> Option<String> {
        (!self.is_valid(q)).then(|| "out of bounds or in collision".to_string())
    }

    /// True once a callback into the core has failed (a caught panic). A
    /// planner need not ask: [`TerminationClock::check`] stops the solve with
    /// `Crash`, and the exporter turns whatever the planner then returns into
    /// `Crash`. Only the plugin-side [`FfiSpace`] can fail this way; a native
    /// space never does.
    fn aborted(&self) -> bool {
        false
    }

    fn distance(&self, a: &[f64], b: &[f64]) -> f64 {
        distance(a, b)
    }
    fn interpolate(&self, a: &[f64], b: &[f64], t: f64, out: &mut [f64]) {
        interpolate(a, b, t, out)
    }
}

/// Number of equal steps along a motion of joint-space length `d` that keep
/// each at most `resolution` long (at least one).
#[inline]
pub fn discrete_steps(d: f64, resolution: f64) -> usize {
    ((d / resolution).ceil() as usize).max(1)
}

/// OMPL's `DiscreteMotionValidator`, provided once for every space: the
/// motion `a → b` is valid when its end state and every interior state
/// `i/n` (`n` steps of at most `resolution`) pass `si.is_valid`. The end is
/// checked first (most refused motions end in a collision), then the interior
/// by [`discrete_check_interior`]. `a` is assumed valid. `scratch` has the
/// space's dimension; nothing is allocated. False for ends of the wrong
/// length or a non-finite distance.
pub fn discrete_check_motion<S: SpaceInformation + ?Sized>(si: &mut S, a: &[f64], b: &[f64], resolution: f64, scratch: &mut [f64]) -> bool {
    if a.len() != scratch.len() || b.len() != scratch.len() {
        return false;
    }
    let d = si.distance(a, b);
    if !d.is_finite() || resolution.is_nan() || resolution <= 0.0 {
        return false;
    }
    si.is_valid(b) && discrete_check_interior(si, a, b, discrete_steps(d, resolution), scratch)
}

/// The interior states `i/n` of `a → b` (`0 < i < n`) by bisection levels,
/// odd multiples of the largest power of two first, so that a collision in
/// the middle of a motion is found after a few states; false at the first
/// invalid one. `scratch` has the ends' length.
pub fn discrete_check_interior<S: SpaceInformation + ?Sized>(si: &mut S, a: &[f64], b: &[f64], n: usize, scratch: &mut [f64]) -> bool {
    let mut stride = n.next_power_of_two();
    while stride >= 1 {
        let mut i = stride;
        while i < n {
            si.interpolate(a, b, i as f64 / n as f64, scratch);
            if !si.is_valid(scratch) {
                return false;
            }
            i += 2 * stride;
        }
        stride /= 2;
    }
    true
}

/// Euclidean joint-space distance.
#[inline]
pub fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// Linear interpolation `a + t (b - a)` into `out`.
#[inline]
pub fn interpolate(a: &[f64], b: &[f64], t: f64, out: &mut [f64]) {
    for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
        *o = x + t * (y - x);
    }
}

/// One query: connect `start` to `goal`.
#[derive(Debug, Clone, Copy)]
pub struct PlanningProblem<'a> {
    pub start: &'a [f64],
    pub goal: &'a [f64],
}

/// Why a solve stopped, after OMPL's `PlannerStatus`.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlannerStatus {
    /// A path that reaches the goal exactly. The only success.
    Exact = 0,
    /// A path that ends near the goal (OMPL's timeout result). Never a solution.
    Approximate = 1,
    /// The time limit passed.
    Timeout = 2,
    /// The restart/iteration allotment was exhausted: judged infeasible (the
    /// paper's crude infeasibility test). The path is the straight line.
    Infeasible = 3,
    InvalidStart = 4,
    InvalidGoal = 5,
    /// The planner failed internally (a caught panic or exception).
    Crash = 6,
    /// The external stop flag was raised.
    Stopped = 7,
}

impl PlannerStatus {
    pub fn from_u32(v: u32) -> Self {
        match v {
            0 => Self::Exact,
            1 => Self::Approximate,
            2 => Self::Timeout,
            3 => Self::Infeasible,
            4 => Self::InvalidStart,
            5 => Self::InvalidGoal,
            7 => Self::Stopped,
            _ => Self::Crash,
        }
    }
    pub fn is_solved(self) -> bool {
        self == Self::Exact
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::Approximate => "approximate",
            Self::Timeout => "timeout",
            Self::Infeasible => "infeasible",
            Self::InvalidStart => "invalid start",
            Self::InvalidGoal => "invalid goal",
            Self::Crash => "crash",
            Self::Stopped => "stopped",
        }
    }
}

impl std::fmt::Display for PlannerStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A sequence of configurations stored flat (`dim` values per state).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Path {
    pub dim: usize,
    pub data: Vec<f64>,
}

impl Path {
    pub fn new(dim: usize) -> Self {
        Self { dim, data: Vec::new() }
    }
    pub fn push(&mut self, q: &[f64]) {
        debug_assert_eq!(q.len(), self.dim);
        self.data.extend_from_slice(q);
    }
    pub fn len(&self) -> usize {
        if self.dim == 0 { 0 } else { self.data.len() / self.dim }
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn state(&self, i: usize) -> &[f64] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
    pub fn states(&self) -> impl Iterator<Item = &[f64]> {
        self.data.chunks_exact(self.dim.max(1))
    }
    /// Sum of joint-space segment lengths.
    pub fn length(&self) -> f64 {
        (1..self.len()).map(|i| distance(self.state(i - 1), self.state(i))).sum()
    }
}

/// When to stop, composed as in OMPL: the first of these that fires ends the solve.
#[derive(Debug, Clone, Copy, Default)]
pub struct Termination<'s> {
    pub time_limit: Option<Duration>,
    /// Random restarts allowed (the paper's computation allotment).
    pub max_restarts: Option<u64>,
    /// Tree-extension iterations allowed per restart.
    pub max_iterations: Option<u64>,
    /// An external stop flag (Ctrl-C, a sibling search that finished).
    pub stop: Option<&'s AtomicBool>,
}

impl<'s> Termination<'s> {
    pub fn with_time(limit: Duration) -> Self {
        Self { time_limit: Some(limit), ..Self::default() }
    }
    /// Starts the clock.
    pub fn start(&self) -> TerminationClock<'s> {
        TerminationClock { term: *self, started: Instant::now() }
    }
    pub fn with_stop(mut self, stop: &'s AtomicBool) -> Self {
        self.stop = Some(stop);
        self
    }
}

/// A started [`Termination`]: planners poll [`TerminationClock::check`].
pub struct TerminationClock<'s> {
    term: Termination<'s>,
    started: Instant,
}

impl TerminationClock<'_> {
    /// `Some(status)` when the solve must stop now: `Crash` once a callback
    /// of `si` has failed (so a planner polls one thing, not the space and
    /// the clock), `Stopped`, `Timeout`, or `Infeasible` when the restart
    /// allotment is used. Time and the stop flag are checked on every call;
    /// allotments against the counts given.
    pub fn check(&self, si: &dyn SpaceInformation, iterations_this_restart: u64, restarts: u64) -> Option<PlannerStatus> {
        if si.aborted() {
            return Some(PlannerStatus::Crash);
        }
        if let Some(stop) = self.term.stop {
            if stop.load(Ordering::Relaxed) {
                return Some(PlannerStatus::Stopped);
            }
        }
        if let Some(limit) = self.term.time_limit {
            if self.started.elapsed() >= limit {
                return Some(PlannerStatus::Timeout);
            }
        }
        if let Some(max) = self.term.max_restarts {
            if restarts > max {
                return Some(PlannerStatus::Infeasible);
            }
        }
        let _ = iterations_this_restart;
        None
    }
    /// Has this restart used its iteration allotment?
    pub fn restart_exhausted(&self, iterations_this_restart: u64) -> bool {
        self.term.max_iterations.is_some_and(|m| iterations_this_restart >= m)
    }
    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }
}

/// What a solve returns.
#[derive(Debug, Clone)]
pub struct SolveOutcome {
    pub status: PlannerStatus,
    /// For `Exact`: a valid path from start to goal. For `Infeasible`: the
    /// straight line start→goal (the paper's convention; never a solution).
    /// Possibly empty otherwise.
    pub path: Path,
    pub iterations: u64,
    pub restarts: u64,
    /// Set when the planner crashed: what happened.
    pub message: Option<String>,
}

impl SolveOutcome {
    pub fn failed(status: PlannerStatus, dim: usize) -> Self {
        Self { status, path: Path::new(dim), iterations: 0, restarts: 0, message: None }
    }
}

/// Why a query cannot be planned at all, checked once for every planner
/// before it runs (OMPL's `PlannerInputStates` likewise checks the start and
/// goal states a planner is given): ends of the wrong length (`Crash`), or a
/// start or goal the space's [`end_violation`](SpaceInformation::end_violation)
/// refuses (`InvalidStart`, `InvalidGoal`, with the space's words). A
/// panicking checker is a `Crash` here as it is inside a planner.
pub fn check_query(si: &mut dyn SpaceInformation, problem: &PlanningProblem<'_>) -> Option<SolveOutcome> {
    let dim = si.dimension();
    let fail = |status, message: String| {
        let mut o = SolveOutcome::failed(status, dim);
        o.message = Some(message);
        Some(o)
    };
    if problem.start.len() != dim || problem.goal.len() != dim {
        return fail(PlannerStatus::Crash, format!("start/goal have {}/{} values but the space has dimension {dim}", problem.start.len(), problem.goal.len()));
    }
    for (end, q, status) in [("start", problem.start, PlannerStatus::InvalidStart), ("goal", problem.goal, PlannerStatus::InvalidGoal)] {
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| si.end_violation(q))) {
            Ok(None) => {}
            Ok(Some(why)) => return fail(status, format!("the {end} is not valid: {why}")),
            Err(p) => return fail(PlannerStatus::Crash, format!("the validity checker panicked: {}", panic_message(&*p))),
        }
    }
    None
}

/// A motion planner. One instance is used from one thread at a time.
pub trait MotionPlanner: Send {
    /// Plan one query whose ends [`check_query`] accepted: the start and goal
    /// have the space's dimension and are valid ends, so a planner does not
    /// check them again. Must not report `Exact` unless every edge of the path
    /// passed `si.check_motion`. Poll `term`'s clock
    /// ([`TerminationClock::check`]) to stop on time, on the stop flag and
    /// on a failed callback.
    fn plan(
        &mut self,
        si: &mut dyn SpaceInformation,
        problem: &PlanningProblem<'_>,
        term: &Termination<'_>,
    ) -> SolveOutcome;
    /// Solve one query: [`check_query`], then [`plan`](Self::plan). Callers
    /// call this; planners implement `plan` and leave this as it is.
    fn solve(
        &mut self,
        si: &mut dyn SpaceInformation,
        problem: &PlanningProblem<'_>,
        term: &Termination<'_>,
    ) -> SolveOutcome {
        match check_query(si, problem) {
            Some(refused) => refused,
            None => self.plan(si, problem, term),
        }
    }
    /// Forget any state kept between solves (roadmaps, trees).
    fn clear(&mut self) {}
    /// Reseed the planner's random number generator.
    fn set_seed(&mut self, seed: u64);
    /// A new planner of the same kind, variant and parameters, for another
    /// thread (`None`: this planner cannot be duplicated, and callers that
    /// would run queries side by side run them one after another instead).
    /// Callers seed the copy with [`set_seed`](Self::set_seed) before use.
    fn duplicate(&self) -> Option<Box<dyn MotionPlanner>> {
        None
    }
}

/// `key=value` pairs given to a planner at creation (`range=0.3,shortcut=true`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlannerParams(pub Vec<(String, String)>);

impl PlannerParams {
    /// Parses `k=v,k=v` (also `;`-separated). Empty string gives no params.
    pub fn parse(s: &str) -> Result<Self, String> {
        let mut out = Vec::new();
        for item in s.split([',', ';']).map(str::trim).filter(|i| !i.is_empty()) {
            let (k, v) = item
                .split_once('=')
                .ok_or_else(|| format!("planner parameter `{item}` is not of the form name=value"))?;
            out.push((k.trim().to_string(), v.trim().to_string()));
        }
        Ok(Self(out))
    }
    pub fn to_param_string(&self) -> String {
        self.0.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(",")
    }
    pub fn get(&self, key: &str) -> Option<&str> {
        self.0.iter().rev().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
    /// Checks every key against `known` (name, doc); the error lists them.
    pub fn check_known(&self, planner: &str, known: &[(&str, &str)]) -> Result<(), String> {
        for (k, _) in &self.0 {
            if !known.iter().any(|(n, _)| n == k) {
                let list: Vec<String> = known.iter().map(|(n, d)| format!("  {n}: {d}")).collect();
                return Err(format!(
                    "unknown parameter `{k}` for planner `{planner}`; it takes:\n{}",
                    if list.is_empty() { "  (no parameters)".to_string() } else { list.join("\n") }
                ));
            }
        }
        Ok(())
    }
    pub fn parse_f64(&self, planner: &str, key: &str, default: f64) -> Result<f64, String> {
        match self.get(key) {
            None => Ok(default),
            Some(v) => v
                .parse::<f64>()
                .map_err(|_| format!("parameter `{key}` of planner `{planner}` must be a number, got `{v}`")),
        }
    }
    pub fn parse_bool(&self, planner: &str, key: &str, default: bool) -> Result<bool, String> {
        match self.get(key) {
            None => Ok(default),
            Some("true" | "1" | "yes" | "on") => Ok(true),
            Some("false" | "0" | "no" | "off") => Ok(false),
            Some(v) => Err(format!("parameter `{key}` of planner `{planner}` must be true or false, got `{v}`")),
        }
    }
}

/// Implemented by a planner plugin crate; [`export_planner!`] turns it into the
/// C vtable.
pub trait PlannerPlugin {
    /// Static JSON describing the variants and their parameters:
    /// `{"variants":[{"name":"RRTConnect","params":[{"name":"range","doc":"..."}]}]}`.
    fn describe() -> &'static str;
    /// Builds the planner `variant` (the part after `plugin:` in `--planner`;
    /// empty for the plugin's default).
    fn create(variant: &str, params: &PlannerParams, seed: u64) -> Result<Box<dyn MotionPlanner>, String>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_contain_their_box_and_sample_inside_it() {
        let b = Bounds::new(&[-1.0, 0.0], &[1.0, 2.0]);
        assert_eq!(b.dimension(), 2);
        assert!(b.contains(&[-1.0, 2.0]) && b.contains(&[0.0, 1.0]));
        assert!(!b.contains(&[1.0 + 1e-12, 1.0]) && !b.contains(&[0.0]) && !b.contains(&[0.0, f64::NAN]));
        let mut u = [0.0, 0.999_999, 0.5].into_iter().cycle();
        let mut q = [0.0; 2];
        for _ in 0..6 {
            b.sample(|| u.next().unwrap(), &mut q);
            assert!(b.contains(&q), "{q:?}");
        }
    }

    /// A planner that checks nothing and reports the straight line.
    struct Straight;
    impl MotionPlanner for Straight {
        fn plan(&mut self, si: &mut dyn SpaceInformation, p: &PlanningProblem<'_>, _: &Termination<'_>) -> SolveOutcome {
            let mut o = SolveOutcome::failed(PlannerStatus::Exact, si.dimension());
            o.path.push(p.start);
            o.path.push(p.goal);
            o
        }
        fn set_seed(&mut self, _: u64) {}
    }

    #[test]
    fn solve_checks_the_query_once_for_every_planner() {
        let mut si = SimpleSpace::new(&[0.0, 0.0], &[1.0, 1.0], 0.01, |q: &[f64]| q[0] < 0.9);
        let term = Termination::default();
        let run = |si: &mut SimpleSpace<_>, s: &[f64], g: &[f64]| Straight.solve(si, &PlanningProblem { start: s, goal: g }, &term);
        assert_eq!(run(&mut si, &[0.1, 0.1], &[0.2, 0.2]).status, PlannerStatus::Exact);
        let o = run(&mut si, &[0.95, 0.1], &[0.2, 0.2]);
        assert_eq!(o.status, PlannerStatus::InvalidStart);
        assert!(o.message.as_deref().unwrap().contains("the start is not valid"), "{o:?}");
        assert_eq!(run(&mut si, &[0.1, 0.1], &[0.2, 1.5]).status, PlannerStatus::InvalidGoal, "out of bounds");
        let o = run(&mut si, &[0.1], &[0.2, 0.2]);
        assert_eq!(o.status, PlannerStatus::Crash);
        assert!(o.message.as_deref().unwrap().contains("dimension 2"), "{o:?}");
        let mut panicking = SimpleSpace::new(&[0.0], &[1.0], 0.01, |_: &[f64]| -> bool { panic!("checker down") });
        let o = Straight.solve(&mut panicking, &PlanningProblem { start: &[0.1], goal: &[0.2] }, &term);
        assert_eq!(o.status, PlannerStatus::Crash);
        assert!(o.message.as_deref().unwrap().contains("checker down"), "{o:?}");
    }

    #[test]
    fn the_clock_stops_a_solve_whose_callback_failed() {
        struct Failed;
        impl SpaceInformation for Failed {
            fn bounds(&self) -> Bounds<'_> {
                Bounds::new(&[0.0], &[1.0])
            }
            fn resolution(&self) -> f64 {
                0.1
            }
            fn is_valid(&mut self, _: &[f64]) -> bool {
                false
            }
            fn aborted(&self) -> bool {
                true
            }
        }
        let clock = Termination::default().start();
        assert_eq!(clock.check(&Failed, 0, 0), Some(PlannerStatus::Crash));
        let free = SimpleSpace::new(&[0.0], &[1.0], 0.1, |_: &[f64]| true);
        assert_eq!(clock.check(&free, 0, 0), None);
    }
}

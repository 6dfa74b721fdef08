//! Motion-planner extension point: the Rust traits both sides use, the C structs
//! that cross the library boundary, and the adapters between them.

use std::ffi::{c_char, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

// ---------------------------------------------------------------------------
// Rust-side interface (used by the core and by plugin implementations)
// ---------------------------------------------------------------------------

/// Topology of the configuration space plus validity checking, as OMPL's
/// `SpaceInformation`. Distance and interpolation are Euclidean in joint space
/// (the defaults); they are computed natively on whichever side needs them and
/// never cross the boundary.
pub trait SpaceInformation {
    /// The number of joints: by default the bounds' length.
    fn dimension(&self) -> usize {
        self.lower().len()
    }
    fn lower(&self) -> &[f64];
    fn upper(&self) -> &[f64];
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

    /// True once a callback into the core has failed (a caught panic): the
    /// planner should stop and return. Only the plugin-side [`FfiSpace`] can
    /// fail this way; a native space never does.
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
    /// `Some(status)` when the solve must stop now. Time and the stop flag are
    /// checked on every call; allotments against the counts given.
    pub fn check(&self, iterations_this_restart: u64, restarts: u64) -> Option<PlannerStatus> {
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

/// A motion planner. One instance is used from one thread at a time.
pub trait MotionPlanner: Send {
    /// Solve one query. Must not report `Exact` unless every edge of the path
    /// passed `si.check_motion`.
    fn solve(
        &mut self,
        si: &mut dyn SpaceInformation,
        problem: &PlanningProblem<'_>,
        term: &Termination<'_>,
    ) -> SolveOutcome;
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

// ---------------------------------------------------------------------------
// C boundary
// ---------------------------------------------------------------------------

/// Callback results: valid, invalid, or the callback failed (a caught panic on
/// the core side; the plugin treats it as invalid and stops).
pub const CB_INVALID: u8 = 0;
pub const CB_VALID: u8 = 1;
pub const CB_ERROR: u8 = 2;

#[repr(C)]
pub struct SpaceInformationFfi {
    pub dim: u32,
    pub lower: *const f64,
    pub upper: *const f64,
    pub resolution: f64,
    pub ctx: *mut c_void,
    pub is_valid: unsafe extern "C" fn(ctx: *mut c_void, q: *const f64) -> u8,
    pub check_motion: unsafe extern "C" fn(ctx: *mut c_void, a: *const f64, b: *const f64) -> u8,
}

#[repr(C)]
pub struct TerminationFfi {
    /// Seconds; `<= 0` or non-finite means no limit.
    pub time_limit_s: f64,
    /// `u64::MAX` means no limit.
    pub max_restarts: u64,
    pub max_iterations: u64,
    /// Null or an `AtomicBool` that outlives the call.
    pub stop_flag: *const AtomicBool,
}

#[repr(C)]
pub struct PathSinkFfi {
    pub ctx: *mut c_void,
    pub push: unsafe extern "C" fn(ctx: *mut c_void, q: *const f64),
}

#[repr(C)]
#[derive(Default)]
pub struct SolveStatsFfi {
    pub iterations: u64,
    pub restarts: u64,
}

/// Error text written by the plugin (truncated to `cap`).
#[repr(C)]
pub struct ErrorBufFfi {
    pub ptr: *mut u8,
    pub cap: usize,
    pub len: usize,
}

impl ErrorBufFfi {
    /// # Safety
    /// `self.ptr` must point to `cap` writable bytes.
    pub unsafe fn write(&mut self, msg: &str) {
        let n = msg.len().min(self.cap);
        unsafe { std::ptr::copy_nonoverlapping(msg.as_ptr(), self.ptr, n) };
        self.len = n;
    }
}

#[repr(C)]
pub struct PlannerVTable {
    /// Returns null on error (message in `err`).
    pub create: unsafe extern "C" fn(
        variant: *const c_char,
        params: *const c_char,
        seed: u64,
        err: *mut ErrorBufFfi,
    ) -> *mut c_void,
    pub destroy: unsafe extern "C" fn(handle: *mut c_void),
    pub set_seed: unsafe extern "C" fn(handle: *mut c_void, seed: u64),
    pub clear: unsafe extern "C" fn(handle: *mut c_void),
    /// Returns a [`PlannerStatus`] as `u32`; pushes the path into `sink`;
    /// on `Crash` writes the reason into `err`.
    pub solve: unsafe extern "C" fn(
        handle: *mut c_void,
        si: *const SpaceInformationFfi,
        start: *const f64,
        goal: *const f64,
        term: *const TerminationFfi,
        sink: *const PathSinkFfi,
        stats: *mut SolveStatsFfi,
        err: *mut ErrorBufFfi,
    ) -> u32,
    /// Static JSON, see [`PlannerPlugin::describe`].
    pub describe: unsafe extern "C" fn() -> *const c_char,
}

/// The message of a caught panic payload (`&str` or `String`).
pub fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

// ----- plugin side -----

/// Plugin-side view of the core's space: implements [`SpaceInformation`] over
/// the C callbacks.
pub struct FfiSpace<'a> {
    si: &'a SpaceInformationFfi,
    lower: &'a [f64],
    upper: &'a [f64],
    /// Set when a core callback failed; the planner should stop.
    pub callback_failed: bool,
}

impl<'a> FfiSpace<'a> {
    /// # Safety
    /// `si` must be a valid struct whose pointers live for `'a`.
    pub unsafe fn new(si: &'a SpaceInformationFfi) -> Self {
        let n = si.dim as usize;
        unsafe {
            Self {
                si,
                lower: std::slice::from_raw_parts(si.lower, n),
                upper: std::slice::from_raw_parts(si.upper, n),
                callback_failed: false,
            }
        }
    }
}

impl SpaceInformation for FfiSpace<'_> {
    fn dimension(&self) -> usize {
        self.si.dim as usize
    }
    fn lower(&self) -> &[f64] {
        self.lower
    }
    fn upper(&self) -> &[f64] {
        self.upper
    }
    fn resolution(&self) -> f64 {
        self.si.resolution
    }
    fn aborted(&self) -> bool {
        self.callback_failed
    }
    fn is_valid(&mut self, q: &[f64]) -> bool {
        if self.callback_failed {
            return false;
        }
        match unsafe { (self.si.is_valid)(self.si.ctx, q.as_ptr()) } {
            CB_VALID => true,
            CB_INVALID => false,
            _ => {
                self.callback_failed = true;
                false
            }
        }
    }
    fn check_motion(&mut self, a: &[f64], b: &[f64]) -> bool {
        if self.callback_failed {
            return false;
        }
        match unsafe { (self.si.check_motion)(self.si.ctx, a.as_ptr(), b.as_ptr()) } {
            CB_VALID => true,
            CB_INVALID => false,
            _ => {
                self.callback_failed = true;
                false
            }
        }
    }
}

fn termination_from_ffi(t: &TerminationFfi) -> Termination<'_> {
    Termination {
        time_limit: (t.time_limit_s.is_finite() && t.time_limit_s > 0.0)
            .then(|| Duration::from_secs_f64(t.time_limit_s)),
        max_restarts: (t.max_restarts != u64::MAX).then_some(t.max_restarts),
        max_iterations: (t.max_iterations != u64::MAX).then_some(t.max_iterations),
        // SAFETY: the core keeps the flag alive for the whole solve call.
        stop: if t.stop_flag.is_null() { None } else { Some(unsafe { &*t.stop_flag }) },
    }
}

/// Core-side encoding of a [`Termination`].
pub fn termination_to_ffi(t: &Termination<'_>) -> TerminationFfi {
    TerminationFfi {
        time_limit_s: t.time_limit.map_or(0.0, |d| d.as_secs_f64()),
        max_restarts: t.max_restarts.unwrap_or(u64::MAX),
        max_iterations: t.max_iterations.unwrap_or(u64::MAX),
        stop_flag: t.stop.map_or(std::ptr::null(), |f| f as *const AtomicBool),
    }
}

type BoxedPlanner = Box<dyn MotionPlanner>;

#[doc(hidden)]
pub unsafe extern "C" fn ffi_create<P: PlannerPlugin>(
    variant: *const c_char,
    params: *const c_char,
    seed: u64,
    err: *mut ErrorBufFfi,
) -> *mut c_void {
    let r = catch_unwind(|| {
        let variant = unsafe { crate::cstr(variant) }.unwrap_or("");
        let params = unsafe { crate::cstr(params) }.unwrap_or("");
        let params = PlannerParams::parse(params)?;
        P::create(variant, &params, seed)
    });
    let msg = match r {
        Ok(Ok(p)) => return Box::into_raw(Box::new(p)) as *mut c_void,
        Ok(Err(e)) => e,
        Err(p) => format!("planner plugin panicked while creating the planner: {}", panic_message(&*p)),
    };
    if !err.is_null() {
        unsafe { (*err).write(&msg) };
    }
    std::ptr::null_mut()
}

#[doc(hidden)]
pub unsafe extern "C" fn ffi_destroy(handle: *mut c_void) {
    if !handle.is_null() {
        let _ = catch_unwind(|| drop(unsafe { Box::from_raw(handle as *mut BoxedPlanner) }));
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn ffi_set_seed(handle: *mut c_void, seed: u64) {
    let p = unsafe { &mut *(handle as *mut BoxedPlanner) };
    let _ = catch_unwind(AssertUnwindSafe(|| p.set_seed(seed)));
}

#[doc(hidden)]
pub unsafe extern "C" fn ffi_clear(handle: *mut c_void) {
    let p = unsafe { &mut *(handle as *mut BoxedPlanner) };
    let _ = catch_unwind(AssertUnwindSafe(|| p.clear()));
}

#[doc(hidden)]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn ffi_solve(
    handle: *mut c_void,
    si: *const SpaceInformationFfi,
    start: *const f64,
    goal: *const f64,
    term: *const TerminationFfi,
    sink: *const PathSinkFfi,
    stats: *mut SolveStatsFfi,
    err: *mut ErrorBufFfi,
) -> u32 {
    let r = catch_unwind(AssertUnwindSafe(|| unsafe {
        let p = &mut *(handle as *mut BoxedPlanner);
        let si = &*si;
        let n = si.dim as usize;
        let mut space = FfiSpace::new(si);
        let termination = termination_from_ffi(&*term);
        let problem = PlanningProblem {
            start: std::slice::from_raw_parts(start, n),
            goal: std::slice::from_raw_parts(goal, n),
        };
        let mut out = p.solve(&mut space, &problem, &termination);
        if space.callback_failed && out.status == PlannerStatus::Exact {
            out.status = PlannerStatus::Crash;
            out.message = Some("a validity callback failed during planning".into());
        }
        let sink = &*sink;
        for q in out.path.states() {
            (sink.push)(sink.ctx, q.as_ptr());
        }
        (*stats).iterations = out.iterations;
        (*stats).restarts = out.restarts;
        if let Some(m) = &out.message {
            if !err.is_null() {
                (*err).write(m);
            }
        }
        out.status as u32
    }));
    match r {
        Ok(s) => s,
        Err(p) => {
            if !err.is_null() {
                unsafe { (*err).write(&format!("planner panicked: {}", panic_message(&*p))) };
            }
            PlannerStatus::Crash as u32
        }
    }
}


/// Exports a [`PlannerPlugin`] implementation as a metatamp plugin:
/// `export_planner!(MyPlugin, name = "rrt-connect", description = "...");`
#[macro_export]
macro_rules! export_planner {
    ($ty:ty, name = $name:expr, description = $desc:expr $(,)?) => {
        unsafe extern "C" fn __metatamp_describe() -> *const ::std::ffi::c_char {
            static DESCRIBE: ::std::sync::OnceLock<::std::ffi::CString> = ::std::sync::OnceLock::new();
            // A panicking `describe` must not unwind into the loader: it
            // describes the planner as an empty document instead.
            DESCRIBE
                .get_or_init(|| {
                    ::std::panic::catch_unwind(|| <$ty as $crate::PlannerPlugin>::describe())
                        .ok()
                        .and_then(|d| ::std::ffi::CString::new(d).ok())
                        .unwrap_or_default()
                })
                .as_ptr()
        }
        static __METATAMP_PLANNER_VTABLE: $crate::PlannerVTable = $crate::PlannerVTable {
            create: $crate::planner::ffi_create::<$ty>,
            destroy: $crate::planner::ffi_destroy,
            set_seed: $crate::planner::ffi_set_seed,
            clear: $crate::planner::ffi_clear,
            solve: $crate::planner::ffi_solve,
            describe: __metatamp_describe,
        };
        static __METATAMP_DECLARATION: $crate::PluginDeclaration = $crate::PluginDeclaration {
            abi_version: $crate::ABI_VERSION,
            kind: $crate::PluginKind::MotionPlanner as u32,
            api_version: $crate::PLANNER_API_VERSION,
            rustc_version: $crate::RUSTC_VERSION_C.as_ptr() as *const ::std::ffi::c_char,
            name: concat!($name, "\0").as_ptr() as *const ::std::ffi::c_char,
            crate_version: concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const ::std::ffi::c_char,
            description: concat!($desc, "\0").as_ptr() as *const ::std::ffi::c_char,
            vtable: &__METATAMP_PLANNER_VTABLE as *const $crate::PlannerVTable as *const ::std::ffi::c_void,
        };
        /// The plugin declaration, read by the metatamp loader before anything else.
        #[unsafe(no_mangle)]
        pub extern "C" fn metatamp_plugin_declaration() -> *const $crate::PluginDeclaration {
            &__METATAMP_DECLARATION
        }
    };
}

// ----- core side -----

/// A planner living in a loaded plugin, seen as a [`MotionPlanner`].
///
/// Holds `keep_alive` (the library handle, type-erased) so that the code the
/// vtable points into stays mapped for as long as the planner exists.
pub struct PluginPlanner {
    vtable: &'static PlannerVTable,
    handle: *mut c_void,
    dim_hint: usize,
    _keep_alive: Arc<dyn std::any::Any + Send + Sync>,
    /// What it was created with, for [`MotionPlanner::duplicate`].
    variant: String,
    params: PlannerParams,
    seed: u64,
}

// SAFETY: a planner handle is used from one thread at a time (`&mut self`), and
// plugin planners are required to be `Send` (the trait bound on the plugin side).
unsafe impl Send for PluginPlanner {}

struct CallbackCtx<'a> {
    si: &'a mut dyn SpaceInformation,
    panic: Option<String>,
}

unsafe extern "C" fn cb_is_valid(ctx: *mut c_void, q: *const f64) -> u8 {
    let ctx = unsafe { &mut *(ctx as *mut CallbackCtx<'_>) };
    if ctx.panic.is_some() {
        return CB_ERROR;
    }
    let n = ctx.si.dimension();
    let q = unsafe { std::slice::from_raw_parts(q, n) };
    match catch_unwind(AssertUnwindSafe(|| ctx.si.is_valid(q))) {
        Ok(true) => CB_VALID,
        Ok(false) => CB_INVALID,
        Err(p) => {
            ctx.panic = Some(panic_message(&*p));
            CB_ERROR
        }
    }
}

unsafe extern "C" fn cb_check_motion(ctx: *mut c_void, a: *const f64, b: *const f64) -> u8 {
    let ctx = unsafe { &mut *(ctx as *mut CallbackCtx<'_>) };
    if ctx.panic.is_some() {
        return CB_ERROR;
    }
    let n = ctx.si.dimension();
    let (a, b) = unsafe { (std::slice::from_raw_parts(a, n), std::slice::from_raw_parts(b, n)) };
    match catch_unwind(AssertUnwindSafe(|| ctx.si.check_motion(a, b))) {
        Ok(true) => CB_VALID,
        Ok(false) => CB_INVALID,
        Err(p) => {
            ctx.panic = Some(panic_message(&*p));
            CB_ERROR
        }
    }
}

unsafe extern "C" fn sink_push(ctx: *mut c_void, q: *const f64) {
    let path = unsafe { &mut *(ctx as *mut Path) };
    let q = unsafe { std::slice::from_raw_parts(q, path.dim) };
    // Growing the path is the only thing here that could panic; a point
    // that cannot be stored is dropped rather than unwinding into C.
    let _ = catch_unwind(AssertUnwindSafe(|| path.data.extend_from_slice(q)));
}

impl PluginPlanner {
    /// Creates a planner through a plugin's vtable.
    ///
    /// # Safety
    /// `vtable` must come from a declaration the loader has checked, and
    /// `keep_alive` must keep its library loaded.
    pub unsafe fn create(
        vtable: &'static PlannerVTable,
        keep_alive: Arc<dyn std::any::Any + Send + Sync>,
        variant: &str,
        params: &PlannerParams,
        seed: u64,
    ) -> Result<Self, String> {
        let variant_c = std::ffi::CString::new(variant).map_err(|_| "planner name contains NUL".to_string())?;
        let params_c =
            std::ffi::CString::new(params.to_param_string()).map_err(|_| "planner parameter contains NUL".to_string())?;
        let mut buf = vec![0u8; 4096];
        let mut err = ErrorBufFfi { ptr: buf.as_mut_ptr(), cap: buf.len(), len: 0 };
        let handle = unsafe { (vtable.create)(variant_c.as_ptr(), params_c.as_ptr(), seed, &mut err) };
        if handle.is_null() {
            buf.truncate(err.len);
            return Err(String::from_utf8_lossy(&buf).into_owned());
        }
        Ok(Self { vtable, handle, dim_hint: 0, _keep_alive: keep_alive, variant: variant.to_string(), params: params.clone(), seed })
    }

    /// The plugin's static description JSON (variants and parameters).
    pub fn describe(vtable: &'static PlannerVTable) -> String {
        unsafe { crate::cstr((vtable.describe)()) }.unwrap_or("{}").to_string()
    }
}

impl Drop for PluginPlanner {
    fn drop(&mut self) {
        unsafe { (self.vtable.destroy)(self.handle) };
    }
}

impl MotionPlanner for PluginPlanner {
    fn solve(
        &mut self,
        si: &mut dyn SpaceInformation,
        problem: &PlanningProblem<'_>,
        term: &Termination<'_>,
    ) -> SolveOutcome {
        let dim = si.dimension();
        self.dim_hint = dim;
        if problem.start.len() != dim || problem.goal.len() != dim {
            let mut o = SolveOutcome::failed(PlannerStatus::Crash, dim);
            o.message = Some(format!(
                "start/goal have {}/{} values but the space has dimension {dim}",
                problem.start.len(),
                problem.goal.len()
            ));
            return o;
        }
        // Start and goal are checked here, once for every planner, by the
        // space's own end check (OMPL's `SpaceInformation` checks them before
        // `solve` likewise); planners may still check them themselves.
        // A panicking checker is a crash here as it is inside the planner.
        for (end, q, status) in [("start", problem.start, PlannerStatus::InvalidStart), ("goal", problem.goal, PlannerStatus::InvalidGoal)] {
            let (status, message) = match catch_unwind(AssertUnwindSafe(|| si.end_violation(q))) {
                Ok(None) => continue,
                Ok(Some(why)) => (status, format!("the {end} is not valid: {why}")),
                Err(p) => (PlannerStatus::Crash, format!("the validity checker panicked: {}", panic_message(&*p))),
            };
            let mut o = SolveOutcome::failed(status, dim);
            o.message = Some(message);
            return o;
        }
        let lower = si.lower().to_vec();
        let upper = si.upper().to_vec();
        let resolution = si.resolution();
        let mut ctx = CallbackCtx { si, panic: None };
        let ffi_si = SpaceInformationFfi {
            dim: dim as u32,
            lower: lower.as_ptr(),
            upper: upper.as_ptr(),
            resolution,
            ctx: &mut ctx as *mut CallbackCtx<'_> as *mut c_void,
            is_valid: cb_is_valid,
            check_motion: cb_check_motion,
        };
        let term_ffi = termination_to_ffi(term);
        let mut path = Path::new(dim);
        let sink = PathSinkFfi { ctx: &mut path as *mut Path as *mut c_void, push: sink_push };
        let mut stats = SolveStatsFfi::default();
        let mut buf = vec![0u8; 4096];
        let mut err = ErrorBufFfi { ptr: buf.as_mut_ptr(), cap: buf.len(), len: 0 };
        let status = unsafe {
            (self.vtable.solve)(
                self.handle,
                &ffi_si,
                problem.start.as_ptr(),
                problem.goal.as_ptr(),
                &term_ffi,
                &sink,
                &mut stats,
                &mut err,
            )
        };
        buf.truncate(err.len);
        let mut status = PlannerStatus::from_u32(status);
        let mut message = (!buf.is_empty()).then(|| String::from_utf8_lossy(&buf).into_owned());
        if let Some(p) = ctx.panic.take() {
            status = PlannerStatus::Crash;
            message = Some(format!("the validity checker panicked: {p}"));
        }
        SolveOutcome { status, path, iterations: stats.iterations, restarts: stats.restarts, message }
    }

    fn clear(&mut self) {
        unsafe { (self.vtable.clear)(self.handle) };
    }

    fn set_seed(&mut self, seed: u64) {
        unsafe { (self.vtable.set_seed)(self.handle, seed) };
    }
    fn duplicate(&self) -> Option<Box<dyn MotionPlanner>> {
        // SAFETY: the vtable passed the loader's checks when `self` was
        // created, and the clone of `_keep_alive` keeps its library loaded.
        let copy = unsafe { PluginPlanner::create(self.vtable, self._keep_alive.clone(), &self.variant, &self.params, self.seed) };
        copy.ok().map(|p| Box::new(p) as Box<dyn MotionPlanner>)
    }
}

//! [`OmplPlanner`]: one OMPL planner behind the [`MotionPlanner`] trait.
//!
//! A solve is a sequence of attempts (restarts). Each attempt clears the OMPL
//! planner and runs it under OMPL's time condition OR a condition that polls
//! the stop flag, a failed core callback and the per-attempt iteration
//! allotment. Outcome, in this order: a failed callback -> `Crash`; the stop
//! flag -> `Stopped`; an exact path -> `Exact` (after re-checking every edge
//! with `check_motion`); the restart allotment used up -> `Infeasible` with the
//! straight line; the time limit passed -> `Timeout`. OMPL's APPROXIMATE
//! result (RRTConnect's timeout answer) is never a solution: it only ends the
//! attempt.

use std::ffi::{CString, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::ptr::NonNull;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use metatamp_plugin_api::{
    CB_ERROR, CB_INVALID, CB_VALID, MotionPlanner, Path, PlannerParams, PlannerStatus, PlanningProblem,
    SolveOutcome, SpaceInformation, Termination, distance, panic_message,
};

use crate::ffi::{self, AttemptStatus, ErrBuf, MtAttempt, MtCallbacks, MtSpace};
use crate::params::{PLUGIN_PARAMS, PluginParams, is_plugin_param};
use crate::{OmplError, resolve_variant};

/// An OMPL planner (one variant, its parameters, its seed).
pub struct OmplPlanner {
    raw: NonNull<ffi::MtPlanner>,
    variant: &'static str,
    params: PluginParams,
}

// SAFETY: the shim object is only touched through `&mut self` (one thread at a
// time) and holds no thread-affine state; OMPL's helper threads (PRM) live
// only inside one `solve` call.
unsafe impl Send for OmplPlanner {}

impl Drop for OmplPlanner {
    fn drop(&mut self) {
        // SAFETY: `raw` came from `mt_planner_create` and is dropped once.
        unsafe { ffi::mt_planner_destroy(self.raw.as_ptr()) };
    }
}

impl OmplPlanner {
    /// Builds `variant` (empty: RRTConnect) with `params`: plugin-level keys
    /// (see [`PLUGIN_PARAMS`]) and the OMPL planner's own parameters.
    pub fn new(variant: &str, params: &PlannerParams, seed: u64) -> Result<Self, OmplError> {
        ffi::ensure_init();
        let variant = resolve_variant(variant)?;
        let planner_name = format!("ompl:{variant}");
        let plugin_params = PluginParams::from_params(&planner_name, params)?;

        let c_variant = CString::new(variant).map_err(|_| OmplError::UnknownVariant { variant: variant.into() })?;
        let mut err = ErrBuf::new();
        // SAFETY: valid C string and error buffer for the call.
        let raw = unsafe {
            ffi::mt_planner_create(c_variant.as_ptr(), seed, plugin_params.optimize as u8, err.ptr(), ffi::ERR_CAP)
        };
        let raw = NonNull::new(raw).ok_or_else(|| OmplError::Internal { planner: planner_name.clone(), message: err.text() })?;
        let planner = Self { raw, variant, params: plugin_params };

        for (k, v) in params.0.iter().filter(|(k, _)| !is_plugin_param(k)) {
            let bad = |what: &str| OmplError::BadValue {
                planner: planner_name.clone(),
                message: format!("parameter `{k}` of planner `{planner_name}` {what}"),
            };
            let (Ok(ck), Ok(cv)) = (CString::new(k.as_str()), CString::new(v.as_str())) else {
                return Err(bad("contains a NUL byte"));
            };
            let mut err = ErrBuf::new();
            // SAFETY: `raw` is live; strings and buffer valid for the call.
            let rc = unsafe { ffi::mt_planner_set_param(raw.as_ptr(), ck.as_ptr(), cv.as_ptr(), err.ptr(), ffi::ERR_CAP) };
            match rc {
                0 => {}
                1 => {
                    return Err(OmplError::UnknownParam {
                        planner: planner_name.clone(),
                        param: k.clone(),
                        known: known_params_text(variant),
                    });
                }
                _ => {
                    return Err(OmplError::BadValue {
                        planner: planner_name.clone(),
                        message: format!("planner `{planner_name}`: {}", err.text()),
                    });
                }
            }
        }
        Ok(planner)
    }

    /// The OMPL planner's name (`"RRTConnect"`).
    pub fn variant(&self) -> &'static str {
        self.variant
    }

    /// The plugin-level parameters in force.
    pub fn plugin_params(&self) -> &PluginParams {
        &self.params
    }
}

/// "  name: doc" lines for the OMPL and plugin parameters of `variant`.
fn known_params_text(variant: &str) -> String {
    let mut lines: Vec<String> = match ffi::variant_params(variant) {
        Ok(ps) => ps.into_iter().map(|p| format!("  {}: {}", p.name, p.doc())).collect(),
        Err(e) => vec![format!("  (could not list OMPL's parameters: {e})")],
    };
    lines.extend(PLUGIN_PARAMS.iter().map(|(n, d)| format!("  {n}: {d}")));
    lines.join("\n")
}

/// What the core callbacks see: the space, and a caught panic if any.
struct CallbackCtx<'a> {
    si: &'a mut dyn SpaceInformation,
    dim: usize,
    panic: Option<String>,
}

impl CallbackCtx<'_> {
    /// `is_valid` with panics caught (a panic latches: later calls fail).
    fn is_valid(&mut self, q: &[f64]) -> u8 {
        if self.panic.is_some() || self.si.aborted() {
            return CB_ERROR;
        }
        match catch_unwind(AssertUnwindSafe(|| self.si.is_valid(q))) {
            Ok(_) if self.si.aborted() => CB_ERROR,
            Ok(true) => CB_VALID,
            Ok(false) => CB_INVALID,
            Err(p) => {
                self.panic = Some(panic_message(&*p));
                CB_ERROR
            }
        }
    }

    fn check_motion(&mut self, a: &[f64], b: &[f64]) -> u8 {
        if self.panic.is_some() || self.si.aborted() {
            return CB_ERROR;
        }
        match catch_unwind(AssertUnwindSafe(|| self.si.check_motion(a, b))) {
            Ok(_) if self.si.aborted() => CB_ERROR,
            Ok(true) => CB_VALID,
            Ok(false) => CB_INVALID,
            Err(p) => {
                self.panic = Some(panic_message(&*p));
                CB_ERROR
            }
        }
    }
}


unsafe extern "C" fn cb_is_valid(ctx: *mut c_void, q: *const f64) -> u8 {
    // SAFETY: `ctx` is the `CallbackCtx` of the running solve (the shim
    // serialises calls); `q` holds `dim` values.
    let ctx = unsafe { &mut *(ctx as *mut CallbackCtx<'_>) };
    let q = unsafe { std::slice::from_raw_parts(q, ctx.dim) };
    ctx.is_valid(q)
}

unsafe extern "C" fn cb_check_motion(ctx: *mut c_void, a: *const f64, b: *const f64) -> u8 {
    // SAFETY: as in `cb_is_valid`.
    let ctx = unsafe { &mut *(ctx as *mut CallbackCtx<'_>) };
    let (a, b) = unsafe { (std::slice::from_raw_parts(a, ctx.dim), std::slice::from_raw_parts(b, ctx.dim)) };
    ctx.check_motion(a, b)
}

unsafe extern "C" fn path_push(ctx: *mut c_void, q: *const f64) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: `ctx` is the `Path` of the running attempt; `q` holds `dim` values.
        let path = unsafe { &mut *(ctx as *mut Path) };
        let q = unsafe { std::slice::from_raw_parts(q, path.dim) };
        path.data.extend_from_slice(q);
    }));
}

fn outcome(status: PlannerStatus, path: Path, iterations: u64, restarts: u64, message: Option<String>) -> SolveOutcome {
    SolveOutcome { status, path, iterations, restarts, message }
}

impl MotionPlanner for OmplPlanner {
    /// The ends are valid and of the space's dimension: the host checked
    /// them before calling (`check_query`), and OMPL is never given an
    /// invalid start (it would only log and skip it).
    fn plan(
        &mut self,
        si: &mut dyn SpaceInformation,
        problem: &PlanningProblem<'_>,
        term: &Termination<'_>,
    ) -> SolveOutcome {
        let clock = Instant::now();
        let dim = si.dimension();
        let crash = |msg: String| outcome(PlannerStatus::Crash, Path::new(dim), 0, 0, Some(msg));
        if problem.start.len() != dim || problem.goal.len() != dim || si.lower().len() != dim || si.upper().len() != dim
        {
            return crash(format!(
                "ompl:{}: start/goal/bounds have {}/{}/{}/{} values but the space has dimension {dim}",
                self.variant,
                problem.start.len(),
                problem.goal.len(),
                si.lower().len(),
                si.upper().len()
            ));
        }
        if dim == 0 || u32::try_from(dim).is_err() {
            return crash(format!("ompl:{}: unsupported space dimension {dim}", self.variant));
        }
        let lower = si.lower().to_vec();
        let upper = si.upper().to_vec();
        let resolution = si.resolution();
        let mut ctx = CallbackCtx { si, dim, panic: None };
        let crashed = |ctx: &CallbackCtx<'_>, iterations, restarts| {
            let msg = match &ctx.panic {
                Some(p) => format!("the validity checker panicked: {p}"),
                None => "a validity callback failed during planning".to_string(),
            };
            outcome(PlannerStatus::Crash, Path::new(dim), iterations, restarts, Some(msg))
        };

        // The effective allotments (termination first, plugin defaults second).
        let max_restarts = term.max_restarts.or(self.params.restarts);
        let max_iterations = term.max_iterations.or(self.params.attempt_iterations);
        let time_limit = term.time_limit.or_else(|| {
            (max_restarts.is_none() && term.stop.is_none()).then(|| Duration::from_secs_f64(self.params.default_time))
        });
        let stop_flag: *const u8 = term.stop.map_or(std::ptr::null(), |f: &AtomicBool| f.as_ptr() as *const u8);
        let stopped = || term.stop.is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed));

        let space = MtSpace { dim: dim as u32, lower: lower.as_ptr(), upper: upper.as_ptr(), resolution };
        let mut iterations = 0u64;
        let mut restarts = 0u64;
        loop {
            if stopped() {
                return outcome(PlannerStatus::Stopped, Path::new(dim), iterations, restarts, None);
            }
            if max_restarts.is_some_and(|m| restarts > m) {
                let mut line = Path::new(dim);
                line.push(problem.start);
                line.push(problem.goal);
                return outcome(PlannerStatus::Infeasible, line, iterations, restarts, None);
            }
            let remaining = match time_limit {
                Some(limit) => match limit.checked_sub(clock.elapsed()) {
                    Some(r) if !r.is_zero() => Some(r.as_secs_f64()),
                    _ => return outcome(PlannerStatus::Timeout, Path::new(dim), iterations, restarts, None),
                },
                None => None,
            };
            // Split the remaining time evenly over the remaining attempts, so
            // that the restart allotment, not the clock, decides infeasibility.
            let share = match (remaining, max_restarts) {
                (Some(r), Some(m)) => Some(r / (m - restarts + 1) as f64),
                (r, _) => r,
            };
            let attempt_time = match (share, self.params.attempt_time) {
                (Some(s), Some(a)) => Some(s.min(a)),
                (s, a) => s.or(a),
            };
            let simplify_time = remaining.map_or(self.params.simplify_time, |r| r.min(self.params.simplify_time));
            let attempt = MtAttempt {
                time_s: attempt_time.unwrap_or(0.0),
                max_iterations: max_iterations.unwrap_or(0),
                simplify: self.params.simplify as u8,
                simplify_time_s: simplify_time,
            };
            let callbacks = MtCallbacks {
                ctx: &mut ctx as *mut CallbackCtx<'_> as *mut c_void,
                is_valid: Some(cb_is_valid),
                check_motion: Some(cb_check_motion),
                stop_flag,
            };
            let mut path = Path::new(dim);
            let mut err = ErrBuf::new();
            // SAFETY: every pointer is valid for the call: `ctx`, `path`,
            // `lower`/`upper` and the stop flag outlive it; the shim drops the
            // callbacks before returning.
            let r = unsafe {
                ffi::mt_planner_solve(
                    self.raw.as_ptr(),
                    &space,
                    &callbacks,
                    problem.start.as_ptr(),
                    problem.goal.as_ptr(),
                    &attempt,
                    path_push,
                    &mut path as *mut Path as *mut c_void,
                    err.ptr(),
                    ffi::ERR_CAP,
                )
            };
            iterations += r.iterations;
            match AttemptStatus::from_code(r.status) {
                AttemptStatus::Exact => {
                    return match finish_path(&mut ctx, path, problem) {
                        Ok(path) => outcome(PlannerStatus::Exact, path, iterations, restarts, None),
                        Err(None) => crashed(&ctx, iterations, restarts),
                        Err(Some(msg)) => outcome(
                            PlannerStatus::Crash,
                            Path::new(dim),
                            iterations,
                            restarts,
                            Some(format!("ompl:{}: {msg}; this is a bug in metatamp-ompl", self.variant)),
                        ),
                    };
                }
                AttemptStatus::Approximate | AttemptStatus::NoSolution => restarts += 1,
                AttemptStatus::Stopped => {
                    return outcome(PlannerStatus::Stopped, Path::new(dim), iterations, restarts, None);
                }
                AttemptStatus::InvalidStart => {
                    return outcome(PlannerStatus::InvalidStart, Path::new(dim), iterations, restarts, None);
                }
                AttemptStatus::InvalidGoal => {
                    return outcome(PlannerStatus::InvalidGoal, Path::new(dim), iterations, restarts, None);
                }
                AttemptStatus::CallbackFailed => return crashed(&ctx, iterations, restarts),
                AttemptStatus::Crash => {
                    return outcome(
                        PlannerStatus::Crash,
                        Path::new(dim),
                        iterations,
                        restarts,
                        Some(format!("ompl:{}: {}", self.variant, err.text())),
                    );
                }
            }
        }
    }

    fn clear(&mut self) {
        // SAFETY: `raw` is live.
        unsafe { ffi::mt_planner_clear(self.raw.as_ptr()) };
    }

    fn set_seed(&mut self, seed: u64) {
        // SAFETY: `raw` is live.
        unsafe { ffi::mt_planner_set_seed(self.raw.as_ptr(), seed) };
    }
}

/// Pins the path's ends to the query and re-checks every edge with the core's
/// `check_motion` (OMPL's planners already did; this keeps the `Exact`
/// guarantee independent of OMPL internals). `Err(None)`: a callback failed.
fn finish_path(ctx: &mut CallbackCtx<'_>, mut path: Path, problem: &PlanningProblem<'_>) -> Result<Path, Option<String>> {
    const END_TOLERANCE: f64 = 1e-9;
    let dim = path.dim;
    if path.len() < 2 || distance(path.state(0), problem.start) > END_TOLERANCE {
        return Err(Some(format!("OMPL returned an exact path of {} states that does not begin at the start", path.len())));
    }
    path.data[..dim].copy_from_slice(problem.start);
    let last = path.len() - 1;
    if distance(path.state(last), problem.goal) <= END_TOLERANCE {
        path.data[last * dim..].copy_from_slice(problem.goal);
    } else {
        // Ends inside OMPL's goal tolerance: close the gap (checked below).
        path.push(problem.goal);
    }
    for i in 1..path.len() {
        let (a, b) = (path.state(i - 1), path.state(i));
        // Roadmap planners (PRM) check an undirected edge once, in the
        // direction it was added, and may traverse it the other way. Both
        // directions validate the whole segment (`check_motion(x, y)` checks
        // all of it but `x`, and both ends are valid states), so either will
        // do; the native planner's goal-tree edges are traversed reversed too.
        let verdict = match ctx.check_motion(a, b) {
            CB_INVALID => ctx.check_motion(b, a),
            v => v,
        };
        match verdict {
            CB_VALID => {}
            CB_INVALID => {
                return Err(Some(format!(
                    "OMPL returned an exact path whose edge {i} fails the core's check_motion in both directions"
                )));
            }
            _ => return Err(None),
        }
    }
    Ok(path)
}

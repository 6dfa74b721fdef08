//! Declarations of the C shim (`shim/ompl_shim.cpp`), the one-time OMPL
//! initialisation, and the bridge from OMPL's console to the `log` crate.
//! Everything here is compiled only when build.rs found OMPL.

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::OnceLock;

#[repr(C)]
pub struct MtPlanner {
    _opaque: [u8; 0],
}

pub type IsValidFn = unsafe extern "C" fn(ctx: *mut c_void, q: *const f64) -> u8;
pub type CheckMotionFn = unsafe extern "C" fn(ctx: *mut c_void, a: *const f64, b: *const f64) -> u8;
pub type LogFn = unsafe extern "C" fn(level: c_int, msg: *const c_char, file: *const c_char, line: c_int);
pub type StrSink = unsafe extern "C" fn(ctx: *mut c_void, s: *const c_char);
pub type PathSink = unsafe extern "C" fn(ctx: *mut c_void, q: *const f64);

#[repr(C)]
pub struct MtCallbacks {
    pub ctx: *mut c_void,
    pub is_valid: Option<IsValidFn>,
    pub check_motion: Option<CheckMotionFn>,
    /// Null or the byte of an `AtomicBool` that outlives the solve.
    pub stop_flag: *const u8,
}

#[repr(C)]
pub struct MtSpace {
    pub dim: u32,
    pub lower: *const f64,
    pub upper: *const f64,
    pub resolution: f64,
}

#[repr(C)]
pub struct MtAttempt {
    /// `<= 0`: no time limit for this attempt.
    pub time_s: f64,
    /// 0: no limit.
    pub max_iterations: u64,
    pub simplify: u8,
    pub simplify_time_s: f64,
}

#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct MtAttemptResult {
    pub status: u32,
    pub iterations: u64,
}

/// Outcome of one attempt, as the shim's `MT_*` codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttemptStatus {
    Exact,
    Approximate,
    NoSolution,
    InvalidStart,
    InvalidGoal,
    Crash,
    Stopped,
    CallbackFailed,
}

impl AttemptStatus {
    pub fn from_code(c: u32) -> Self {
        match c {
            0 => Self::Exact,
            1 => Self::Approximate,
            2 => Self::NoSolution,
            3 => Self::InvalidStart,
            4 => Self::InvalidGoal,
            6 => Self::Stopped,
            7 => Self::CallbackFailed,
            _ => Self::Crash,
        }
    }
}

unsafe extern "C" {
    fn mt_ompl_init(log: LogFn, ompl_level: c_int, global_seed: u32);
    fn mt_ompl_debug_use_console_handler();
    pub fn mt_ompl_version() -> u32;
    fn mt_ompl_variant_names(sink: StrSink, ctx: *mut c_void);
    fn mt_ompl_variant_params(
        variant: *const c_char,
        sink: StrSink,
        ctx: *mut c_void,
        err: *mut c_char,
        cap: usize,
    ) -> c_int;
    pub fn mt_planner_create(
        variant: *const c_char,
        seed: u64,
        optimize: u8,
        err: *mut c_char,
        cap: usize,
    ) -> *mut MtPlanner;
    pub fn mt_planner_destroy(p: *mut MtPlanner);
    pub fn mt_planner_set_param(
        p: *mut MtPlanner,
        name: *const c_char,
        value: *const c_char,
        err: *mut c_char,
        cap: usize,
    ) -> c_int;
    pub fn mt_planner_set_seed(p: *mut MtPlanner, seed: u64);
    pub fn mt_planner_clear(p: *mut MtPlanner);
    #[allow(clippy::too_many_arguments)]
    pub fn mt_planner_solve(
        p: *mut MtPlanner,
        space: *const MtSpace,
        cb: *const MtCallbacks,
        start: *const f64,
        goal: *const f64,
        attempt: *const MtAttempt,
        path_sink: PathSink,
        path_ctx: *mut c_void,
        err: *mut c_char,
        cap: usize,
    ) -> MtAttemptResult;
}

/// Capacity of the error buffers handed to the shim.
pub const ERR_CAP: usize = 1024;

/// A zeroed buffer for shim error messages, and its text once written.
pub struct ErrBuf(pub [u8; ERR_CAP]);

impl ErrBuf {
    pub fn new() -> Self {
        Self([0; ERR_CAP])
    }
    pub fn ptr(&mut self) -> *mut c_char {
        self.0.as_mut_ptr() as *mut c_char
    }
    pub fn text(&self) -> String {
        let end = self.0.iter().position(|&b| b == 0).unwrap_or(ERR_CAP);
        String::from_utf8_lossy(&self.0[..end]).into_owned()
    }
}

// OMPL's `ompl::msg::LogLevel`.
const OMPL_LOG_DEBUG: c_int = 0;
const OMPL_LOG_INFO: c_int = 1;
const OMPL_LOG_WARN: c_int = 2;
const OMPL_LOG_ERROR: c_int = 3;

/// OMPL's process-wide seed. Every RNG that shapes a path is reseeded per
/// planner instance (see the shim), so this only fixes the RNGs OMPL keeps
/// private; `METATAMP_OMPL_GLOBAL_SEED` overrides it.
const DEFAULT_GLOBAL_SEED: u32 = 1;

/// Installs the log bridge and seeds OMPL, once per process, before any OMPL
/// object exists. Every entry point that reaches OMPL calls this first.
pub fn ensure_init() {
    static INIT: OnceLock<()> = OnceLock::new();
    INIT.get_or_init(|| {
        let seed = std::env::var("METATAMP_OMPL_GLOBAL_SEED")
            .ok()
            .and_then(|s| s.trim().parse::<u32>().ok())
            .unwrap_or(DEFAULT_GLOBAL_SEED);
        // OMPL formats a message only at or above its level: DEBUG only when
        // someone will read it.
        let level = if log::log_enabled!(target: "ompl", log::Level::Trace) || stderr_threshold() <= OMPL_LOG_DEBUG {
            OMPL_LOG_DEBUG
        } else {
            OMPL_LOG_INFO
        };
        // SAFETY: `ompl_log` is a valid callback for the whole process.
        unsafe { mt_ompl_init(ompl_log, level, seed) };
    });
}

/// Where OMPL messages go when this copy of the `log` crate has no logger
/// (the usual case inside the cdylib, whose `log` statics are its own):
/// stderr, at or above `METATAMP_OMPL_LOG` (off|error|warn|info|debug;
/// default warn). Never stdout.
fn stderr_threshold() -> c_int {
    static T: OnceLock<c_int> = OnceLock::new();
    *T.get_or_init(|| match std::env::var("METATAMP_OMPL_LOG").as_deref().map(str::trim) {
        Ok("off" | "none") => c_int::MAX,
        Ok("error") => OMPL_LOG_ERROR,
        Ok("info") => OMPL_LOG_INFO,
        Ok("debug" | "trace") => OMPL_LOG_DEBUG,
        _ => OMPL_LOG_WARN,
    })
}

/// OMPL's levels seen through `log`: OMPL's INFO is per-solve chatter
/// ("Created 42 states"), so it becomes `debug`; OMPL's DEBUG becomes `trace`.
fn rust_level(ompl_level: c_int) -> log::Level {
    match ompl_level {
        ..=OMPL_LOG_DEBUG => log::Level::Trace,
        OMPL_LOG_INFO => log::Level::Debug,
        OMPL_LOG_WARN => log::Level::Warn,
        _ => log::Level::Error,
    }
}

unsafe extern "C" fn ompl_log(level: c_int, msg: *const c_char, file: *const c_char, line: c_int) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the shim passes NUL-terminated strings valid for this call.
        let text = unsafe { CStr::from_ptr(msg) }.to_string_lossy();
        let file = unsafe { CStr::from_ptr(file) }.to_string_lossy();
        let lvl = rust_level(level);
        if log::max_level() != log::LevelFilter::Off {
            log::log!(target: "ompl", lvl, "{} ({}:{})", text.trim_end(), file, line);
        } else if level >= stderr_threshold() {
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "[ompl {lvl}] {}", text.trim_end());
        }
    }));
}

/// Test hook: gives OMPL back its own console handler (which prints to
/// stdout), so that a test can show its stdout check would catch it.
#[doc(hidden)]
pub fn debug_use_ompl_console_handler() {
    ensure_init();
    // SAFETY: no arguments; the shim catches everything.
    unsafe { mt_ompl_debug_use_console_handler() };
}

unsafe extern "C" fn push_string(ctx: *mut c_void, s: *const c_char) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: `ctx` is the `Vec<String>` passed by the caller below; `s`
        // a NUL-terminated string valid for this call.
        let out = unsafe { &mut *(ctx as *mut Vec<String>) };
        out.push(unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned());
    }));
}

/// The variant names the shim knows, in its order (RRTConnect first).
pub fn variant_names() -> Vec<String> {
    ensure_init();
    let mut out: Vec<String> = Vec::new();
    // SAFETY: `out` outlives the call; `push_string` matches the sink type.
    unsafe { mt_ompl_variant_names(push_string, &mut out as *mut Vec<String> as *mut c_void) };
    out
}

/// One OMPL parameter of a planner: name, default value, OMPL's range hint.
#[derive(Debug, Clone)]
pub struct OmplParam {
    pub name: String,
    pub default: String,
    pub range: String,
}

impl OmplParam {
    /// One line for errors and describe().
    pub fn doc(&self) -> String {
        let default = match (self.name.as_str(), self.default.as_str()) {
            // OMPL's convention: 0 asks the planner to choose at setup.
            ("range", "0") => "0: OMPL picks a fifth of the space's extent".to_string(),
            (_, d) => d.to_string(),
        };
        if self.range.is_empty() {
            format!("OMPL parameter (default {default})")
        } else {
            format!("OMPL parameter (default {default}; suggested range {})", self.range)
        }
    }
}

/// The OMPL parameters of `variant` (from its ParamSet).
pub fn variant_params(variant: &str) -> Result<Vec<OmplParam>, String> {
    ensure_init();
    let c = CString::new(variant).map_err(|_| "planner name contains NUL".to_string())?;
    let mut lines: Vec<String> = Vec::new();
    let mut err = ErrBuf::new();
    // SAFETY: all pointers are valid for the call; `lines` outlives it.
    let rc = unsafe {
        mt_ompl_variant_params(
            c.as_ptr(),
            push_string,
            &mut lines as *mut Vec<String> as *mut c_void,
            err.ptr(),
            ERR_CAP,
        )
    };
    if rc != 0 {
        return Err(err.text());
    }
    Ok(lines
        .iter()
        .map(|l| {
            let mut it = l.splitn(3, '\t');
            OmplParam {
                name: it.next().unwrap_or_default().to_string(),
                default: it.next().unwrap_or_default().to_string(),
                range: it.next().unwrap_or_default().to_string(),
            }
        })
        .collect())
}

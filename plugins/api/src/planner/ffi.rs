//! The C structs of the planner boundary and the encoding of a
//! [`Termination`] in them. Nothing here runs a planner.

use std::ffi::{c_char, c_void};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use super::Termination;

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

/// Plugin-side decoding of a [`TerminationFfi`].
pub(crate) fn termination_from_ffi(t: &TerminationFfi) -> Termination<'_> {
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

//! The C structs of the learner extension point.

use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};

use super::*;
use crate::{ErrorBufFfi, panic_message};

// ---------------------------------------------------------------------------
// C ABI
// ---------------------------------------------------------------------------

/// Status of every fallible call in this module.
pub const LEARN_OK: u32 = 0;
/// The call failed; the reason is in the error buffer.
pub const LEARN_ERROR: u32 = 1;
/// The callee panicked; the panic message is in the error buffer.
pub const LEARN_PANIC: u32 = 2;

/// `clock` across the boundary: `u64::MAX` is `t = ∞`.
pub const CLOCK_INFINITY: u64 = u64::MAX;

/// `max_failures` of `zero_one_loss` across the boundary: `u64::MAX` is none.
pub const NO_FAILURE_BOUND: u64 = u64::MAX;

pub(crate) type Ctx = *mut c_void;
pub(crate) type E = *mut ErrorBufFfi;

/// The core's services as callbacks with an opaque context (valid for one
/// `learn` call). Status-returning calls use [`LEARN_OK`] and friends.
#[repr(C)]
pub struct LearnerServicesFfi {
    pub ctx: Ctx,
    pub num_operators: unsafe extern "C" fn(ctx: Ctx) -> u64,
    pub num_networks: unsafe extern "C" fn(ctx: Ctx, a: u64) -> u64,
    pub rng_u64: unsafe extern "C" fn(ctx: Ctx) -> u64,
    pub rng_below: unsafe extern "C" fn(ctx: Ctx, n: u64) -> u64,
    pub sample_problem: unsafe extern "C" fn(ctx: Ctx, split: u32, out: *mut u64, err: E) -> u32,
    /// `*found` is set to 1 and `*out` filled when PlanT returned a plan.
    pub plan_t:
        unsafe extern "C" fn(ctx: Ctx, problem: u64, clock: u64, seed: u64, found: *mut u32, out: *mut PlanInfo, err: E) -> u32,
    pub accumulate_gradient: unsafe extern "C" fn(ctx: Ctx, plan: u64, err: E) -> u32,
    pub step_optimizer: unsafe extern "C" fn(ctx: Ctx, steps: *mut u64, err: E) -> u32,
    /// `mask` holds `len` bytes, nonzero meaning active.
    pub set_active: unsafe extern "C" fn(ctx: Ctx, a: u64, mask: *const u8, len: u64, err: E) -> u32,
    /// `max_failures`: [`NO_FAILURE_BOUND`] for none.
    pub zero_one_loss: unsafe extern "C" fn(ctx: Ctx, problems: *const u64, n: u64, max_failures: u64, out: *mut f64, err: E) -> u32,
}

/// The learner vtable a plugin exports.
#[repr(C)]
pub struct LearnerVTable {
    /// A new learner; null on error (message in `err`).
    pub create: unsafe extern "C" fn(err: E) -> *mut c_void,
    pub destroy: unsafe extern "C" fn(handle: *mut c_void),
    pub learn: unsafe extern "C" fn(
        handle: *mut c_void,
        services: *const LearnerServicesFfi,
        request: *const LearnRequest,
        stats: *mut LearnStats,
        err: E,
    ) -> u32,
}

/// Room for an error message crossing the boundary (on the stack).
pub(crate) const ERR_CAP: usize = 4096;

pub(crate) fn us(v: u64) -> usize {
    usize::try_from(v).unwrap_or(usize::MAX)
}

pub(crate) fn write_err(err: E, msg: &str) {
    if !err.is_null() {
        // SAFETY: a non-null `err` comes from the caller and is valid for the call.
        unsafe { (*err).write(msg) };
    }
}

/// Calls `f` with a stack error buffer, catching panics; a non-OK status
/// becomes an error carrying the callee's message.
pub(crate) fn call(what: &str, f: impl FnOnce(E) -> u32) -> Result<(), LearnerError> {
    let mut buf = [0u8; ERR_CAP];
    let mut err = ErrorBufFfi { ptr: buf.as_mut_ptr(), cap: buf.len(), len: 0 };
    let status = catch_unwind(AssertUnwindSafe(|| f(&mut err)));
    let len = err.len.min(ERR_CAP);
    let text = String::from_utf8_lossy(&buf[..len]).into_owned();
    match status {
        Ok(LEARN_OK) => Ok(()),
        Ok(_) if !text.is_empty() => Err(LearnerError::new(text)),
        Ok(_) => Err(LearnerError::new(format!("{what} failed without a message"))),
        Err(p) => Err(LearnerError::new(format!("{what} panicked: {}", panic_message(&*p)))),
    }
}


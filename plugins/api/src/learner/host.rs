//! The host side: the planning services as C callbacks, and the adapter from a
//! loaded learner's vtable back to [`LearnRule`].

use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

use super::*;
use crate::panic_message;
use super::ffi::*;

// ----- core side: the services as callbacks -----

/// The context behind [`LearnerServicesFfi::ctx`]: a thin pointer to the
/// core's `&mut dyn LearnerServices`.
type ServicesRef<'a> = &'a mut dyn LearnerServices;

/// # Safety
/// `ctx` must be the context [`services_ffi`] built, for the duration of the call.
unsafe fn services<'a>(ctx: Ctx) -> &'a mut ServicesRef<'a> {
    unsafe { &mut *(ctx as *mut ServicesRef<'a>) }
}

/// Runs a service, catching panics (a panic in the core must not unwind into
/// the plugin); writes the error into `err`.
fn serve(ctx: Ctx, err: E, f: impl FnOnce(&mut dyn LearnerServices) -> Result<(), LearnerError>) -> u32 {
    if ctx.is_null() {
        write_err(err, "learner services: null context");
        return LEARN_ERROR;
    }
    // SAFETY: the plugin hands back the context the core gave it.
    let s = unsafe { services(ctx) };
    match catch_unwind(AssertUnwindSafe(|| f(&mut **s))) {
        Ok(Ok(())) => LEARN_OK,
        Ok(Err(e)) => {
            write_err(err, &e.message);
            LEARN_ERROR
        }
        Err(p) => {
            write_err(err, &format!("the core panicked in a learner service: {}", panic_message(&*p)));
            LEARN_PANIC
        }
    }
}

/// A value-returning service that cannot fail: a panic gives `fallback`.
fn serve_value(ctx: Ctx, fallback: u64, f: impl FnOnce(&mut dyn LearnerServices) -> u64) -> u64 {
    if ctx.is_null() {
        return fallback;
    }
    // SAFETY: as in `serve`.
    let s = unsafe { services(ctx) };
    catch_unwind(AssertUnwindSafe(|| f(&mut **s))).unwrap_or(fallback)
}

unsafe extern "C" fn svc_num_operators(ctx: Ctx) -> u64 {
    serve_value(ctx, 0, |s| s.num_operators() as u64)
}
unsafe extern "C" fn svc_num_networks(ctx: Ctx, a: u64) -> u64 {
    serve_value(ctx, 0, |s| s.num_networks(us(a)) as u64)
}
unsafe extern "C" fn svc_rng_u64(ctx: Ctx) -> u64 {
    serve_value(ctx, 0, |s| s.rng_u64())
}
unsafe extern "C" fn svc_rng_below(ctx: Ctx, n: u64) -> u64 {
    serve_value(ctx, 0, |s| s.rng_below(n))
}
unsafe extern "C" fn svc_sample_problem(ctx: Ctx, split: u32, out: *mut u64, err: E) -> u32 {
    serve(ctx, err, |s| {
        let split = ProblemSplit::from_u32(split).ok_or_else(|| LearnerError::new(format!("sample_problem: unknown split {split} (0 train, 1 test)")))?;
        let id = s.sample_problem(split)?;
        if out.is_null() {
            return Err(LearnerError::new("sample_problem: null output pointer"));
        }
        // SAFETY: non-null, points to the caller's u64.
        unsafe { *out = id };
        Ok(())
    })
}
unsafe extern "C" fn svc_plan_t(ctx: Ctx, problem: u64, clock: u64, seed: u64, found: *mut u32, out: *mut PlanInfo, err: E) -> u32 {
    serve(ctx, err, |s| {
        if found.is_null() || out.is_null() {
            return Err(LearnerError::new("plan_t: null output pointer"));
        }
        let clock = (clock != CLOCK_INFINITY).then_some(clock);
        let r = s.plan_t(problem, clock, seed)?;
        // SAFETY: both pointers are non-null and point to the caller's values.
        unsafe {
            *found = u32::from(r.is_some());
            if let Some(info) = r {
                *out = info;
            }
        }
        Ok(())
    })
}
unsafe extern "C" fn svc_accumulate_gradient(ctx: Ctx, plan: u64, err: E) -> u32 {
    serve(ctx, err, |s| s.accumulate_gradient(plan))
}
unsafe extern "C" fn svc_step_optimizer(ctx: Ctx, steps: *mut u64, err: E) -> u32 {
    serve(ctx, err, |s| {
        let n = s.step_optimizer()?;
        if !steps.is_null() {
            // SAFETY: non-null, the caller's u64.
            unsafe { *steps = n };
        }
        Ok(())
    })
}
unsafe extern "C" fn svc_set_active(ctx: Ctx, a: u64, mask: *const u8, len: u64, err: E) -> u32 {
    serve(ctx, err, |s| {
        // SAFETY: the plugin passes `len` readable bytes (or null for none).
        let bytes = if mask.is_null() || len == 0 { &[][..] } else { unsafe { std::slice::from_raw_parts(mask, us(len)) } };
        let m: Vec<bool> = bytes.iter().map(|&b| b != 0).collect();
        s.set_active(us(a), &m)
    })
}
unsafe extern "C" fn svc_zero_one_loss(ctx: Ctx, problems: *const u64, n: u64, max_failures: u64, out: *mut f64, err: E) -> u32 {
    serve(ctx, err, |s| {
        // SAFETY: the plugin passes `n` readable ids (or null for none).
        let ids = if problems.is_null() || n == 0 { &[][..] } else { unsafe { std::slice::from_raw_parts(problems, us(n)) } };
        let l = s.zero_one_loss(ids, (max_failures != NO_FAILURE_BOUND).then_some(max_failures))?;
        if out.is_null() {
            return Err(LearnerError::new("zero_one_loss: null output pointer"));
        }
        // SAFETY: non-null, the caller's f64.
        unsafe { *out = l };
        Ok(())
    })
}

/// The callbacks for `services`; `slot` must outlive every use of the result.
fn services_ffi(slot: &mut ServicesRef<'_>) -> LearnerServicesFfi {
    LearnerServicesFfi {
        ctx: slot as *mut ServicesRef<'_> as Ctx,
        num_operators: svc_num_operators,
        num_networks: svc_num_networks,
        rng_u64: svc_rng_u64,
        rng_below: svc_rng_below,
        sample_problem: svc_sample_problem,
        plan_t: svc_plan_t,
        accumulate_gradient: svc_accumulate_gradient,
        step_optimizer: svc_step_optimizer,
        set_active: svc_set_active,
        zero_one_loss: svc_zero_one_loss,
    }
}

/// A learner living in a loaded plugin, seen as a [`LearnRule`]. Holds
/// `keep_alive` (the library handle, type-erased) so that the vtable's code
/// stays mapped while the learner exists.
pub struct PluginLearner {
    name: String,
    vtable: &'static LearnerVTable,
    handle: *mut c_void,
    _keep_alive: Arc<dyn std::any::Any + Send + Sync>,
}

// SAFETY: the handle is used from one thread at a time (`&mut self`); the
// plugin-side type is `Send` (`LearnRule: Send`).
unsafe impl Send for PluginLearner {}

impl PluginLearner {
    /// Creates a learner through a plugin's vtable.
    ///
    /// # Safety
    /// `vtable` must come from a declaration the loader has checked, and
    /// `keep_alive` must keep its library loaded.
    pub unsafe fn create(
        name: &str,
        vtable: &'static LearnerVTable,
        keep_alive: Arc<dyn std::any::Any + Send + Sync>,
    ) -> Result<Self, LearnerError> {
        let mut handle: *mut c_void = std::ptr::null_mut();
        call(&format!("creating learner `{name}`"), |err| {
            handle = unsafe { (vtable.create)(err) };
            if handle.is_null() { LEARN_ERROR } else { LEARN_OK }
        })?;
        Ok(Self { name: name.to_string(), vtable, handle, _keep_alive: keep_alive })
    }
}

impl Drop for PluginLearner {
    fn drop(&mut self) {
        // SAFETY: the handle came from this vtable's `create` and is dropped once.
        unsafe { (self.vtable.destroy)(self.handle) };
    }
}

impl LearnRule for PluginLearner {
    fn name(&self) -> &str {
        &self.name
    }

    fn learn(&mut self, services: &mut dyn LearnerServices, request: &LearnRequest) -> Result<LearnStats, LearnerError> {
        let mut slot: ServicesRef<'_> = services;
        let ffi = services_ffi(&mut slot);
        let mut stats = LearnStats::default();
        let what = format!("learner `{}`", self.name);
        call(&what, |err| unsafe { (self.vtable.learn)(self.handle, &ffi, request, &mut stats, err) })?;
        Ok(stats)
    }
}


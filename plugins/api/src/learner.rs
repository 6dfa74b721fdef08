//! Learner extension point: the paper's single-task `Learn` (AD-Learn, subset
//! selection) as a plugin.
//!
//! The split follows the paper's "Algorithms" section: the *planning
//! services* — drawing problems from a task's distribution `D`, `PlanT`,
//! `L_τ` and its gradient with the per-network batches of 32, the search
//! behind the single-task loss `L_S` — need the domain script, the TAMP
//! search, the motion planner and the specializer networks, so they stay in
//! the core, which implements [`LearnerServices`]. A learner implements only
//! the *rule* on top of them ([`LearnRule`]): AD's loop over PlanT samples and
//! gradient steps, SS's search over subsets. Problems and plans stay in the
//! core; the learner sees them as ids and numbers.
//!
//! Determinism: the learner draws its randomness from the core's seeded RNG
//! ([`LearnerServices::rng_u64`], [`LearnerServices::rng_below`]), so the same
//! seed gives the same result whether the rule runs in process (the plugin
//! crate as an rlib) or through the library boundary.
//!
//! Across the boundary the two traits become [`LearnerVTable`] (exported by
//! the plugin with [`export_learner!`](crate::export_learner)) and [`LearnerServicesFfi`] (callbacks
//! into the core with an opaque context); every fallible call returns a
//! status code with an error buffer, and panics are caught on both sides.

use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

use crate::ErrorBufFfi;
use crate::planner::panic_message;

// ---------------------------------------------------------------------------
// Rust-side interface
// ---------------------------------------------------------------------------

/// Which half of a task's problem distribution to draw from (the paper's
/// `D^train` / `D^test`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProblemSplit {
    Train = 0,
    Test = 1,
}

impl ProblemSplit {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Train),
            1 => Some(Self::Test),
            _ => None,
        }
    }
}

/// A problem drawn by [`LearnerServices::sample_problem`], valid for the
/// rest of the `learn` call.
pub type ProblemId = u64;
/// A plan returned by [`LearnerServices::plan_t`], valid for the rest of the
/// `learn` call.
pub type PlanId = u64;

/// What `PlanT` returned (the plan itself stays in the core).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanInfo {
    pub plan: PlanId,
    /// Every step executed: the plan is motion-feasible. Otherwise it is the
    /// longest executed prefix, whose `L_τ` still carries gradient.
    pub complete: bool,
    /// Steps in the (possibly partial) plan.
    pub steps: u64,
    /// `L_τ(W; I, G, π)`.
    pub loss: f64,
    /// Feasible plans PlanT scored before sampling this one.
    pub scored: u64,
    /// Networks PlanT re-initialised ("randomly initialize more specializers").
    pub reinitialized: u64,
}

/// What the core asks of one `Learn` call. Every learner gets the same
/// request, with every field filled, and uses the fields its rule needs (AD
/// the iterations and clock, SS the problems and subset size; a new rule
/// any of them).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LearnRequest {
    /// Gradient iterations the call may take (one PlanT sample each): at
    /// deployment, enough that every network sees its batches of training
    /// data; in MetaLearn's inner loop, `--inner-iters`.
    pub iterations: u64,
    /// PlanT's temperature clock `t` at the first iteration (so that
    /// annealing continues across calls).
    pub clock: u64,
    /// Problems in one batch for a batch loss such as `L_S`.
    pub problems: u64,
    /// Networks to keep active per operator, for a rule that selects
    /// (the paper's `k`: 1).
    pub subset_size: u64,
}

/// What one `Learn` call did. Fields a rule does not use stay at their
/// [`Default`] (0, or NaN for the losses).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnStats {
    /// AD-Learn iterations run.
    pub iterations: u64,
    /// PlanT returned a motion-feasible plan.
    pub feasible: u64,
    /// PlanT returned only a prefix.
    pub partial: u64,
    /// PlanT returned nothing (iteration skipped).
    pub skipped: u64,
    /// Mean `L_τ` of the sampled plans (NaN: none).
    pub mean_loss: f64,
    /// Optimiser steps taken through the gradient buffers.
    pub adam_steps: u64,
    /// Networks PlanT re-initialised.
    pub reinitialized: u64,
    /// SS: subset combinations evaluated.
    pub combinations: u64,
    /// SS: `L_S` of the chosen subset (NaN: none chosen).
    pub subset_loss: f64,
    /// SS: combinations that tied at the least `L_S` (1: the best subset
    /// was unique).
    pub ties: u64,
    /// SS: combinations that failed more problems than the best one before
    /// them, so they could neither win nor tie: the core's `zero_one_loss`
    /// stops evaluating such a combination at its first failure past the bound.
    pub pruned: u64,
}

impl Default for LearnStats {
    fn default() -> Self {
        Self {
            iterations: 0,
            feasible: 0,
            partial: 0,
            skipped: 0,
            mean_loss: f64::NAN,
            adam_steps: 0,
            reinitialized: 0,
            combinations: 0,
            subset_loss: f64::NAN,
            ties: 0,
            pruned: 0,
        }
    }
}

/// Why a learner or a service failed. The message says what and where; the
/// core keeps the typed error behind a failed service and reports that.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LearnerError {
    pub message: String,
}

impl LearnerError {
    pub fn new(message: impl Into<String>) -> Self {
        Self { message: message.into() }
    }
}

impl std::fmt::Display for LearnerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for LearnerError {}

/// The planning services the core offers a learner (see the module docs).
pub trait LearnerServices {
    /// Operators of the domain (`a` ranges over `0..num_operators()`).
    fn num_operators(&self) -> usize;
    /// Specializer networks of operator `a` (0 for an unknown operator).
    fn num_networks(&self, a: usize) -> usize;
    /// A uniform 64-bit draw from the core's seeded RNG.
    fn rng_u64(&mut self) -> u64;
    /// A uniform draw from `0..n` (`n >= 1`; 0 is treated as 1) from the
    /// core's seeded RNG.
    fn rng_below(&mut self, n: u64) -> u64;
    /// Draws `(I, G)` from the task's distribution.
    fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError>;
    /// `PlanT(A, I, G, Σ(W), t, n_plans)` with temperature clock `t`
    /// (`None`: the paper's `t = ∞`, the least-loss plan) and the plan
    /// sampler seeded by `seed`. `None` when no step of any drawn plan could
    /// be executed.
    fn plan_t(&mut self, problem: ProblemId, clock: Option<u64>, seed: u64) -> Result<Option<PlanInfo>, LearnerError>;
    /// Adds the plan's `∇_W L_τ` step samples to the per-network gradient
    /// buffers and takes an optimiser step on every network whose buffer is
    /// full (the batch size is the core's setting). Consumes the plan.
    fn accumulate_gradient(&mut self, plan: PlanId) -> Result<(), LearnerError>;
    /// Steps every non-empty buffer; returns the optimiser steps taken
    /// through the buffers during this `learn` call.
    fn step_optimizer(&mut self) -> Result<u64, LearnerError>;
    /// Restricts operator `a` to the networks where `mask` is true (at least one).
    fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError>;
    /// The single-task 0-1 loss `L_S` with the current masks: the fraction of
    /// `problems` the TAMP search fails to solve under the core's budget.
    /// With `max_failures = Some(m)` the problems are searched in order and
    /// the evaluation stops as soon as more than `m` have failed; the value
    /// returned is then that count over `problems.len()`, which is above
    /// `m / problems.len()` (a lower bound on the full `L_S`).
    fn zero_one_loss(&mut self, problems: &[ProblemId], max_failures: Option<u64>) -> Result<f64, LearnerError>;
}

/// A single-task learner `Learn(A, D, Σ(W))`: the rule, on top of the core's
/// services. In process it is the plugin crate's type; across the library
/// boundary, [`PluginLearner`].
pub trait LearnRule: Send {
    /// The learner's name (`ad`, `ss`, `greedy_ss`, or a third party's), as
    /// given to `--learner` and recorded in checkpoints: lowercase letters,
    /// digits and `_`.
    fn name(&self) -> &str;
    fn learn(&mut self, services: &mut dyn LearnerServices, request: &LearnRequest) -> Result<LearnStats, LearnerError>;
}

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

type Ctx = *mut c_void;
type E = *mut ErrorBufFfi;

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
const ERR_CAP: usize = 4096;

fn us(v: u64) -> usize {
    usize::try_from(v).unwrap_or(usize::MAX)
}

fn write_err(err: E, msg: &str) {
    if !err.is_null() {
        // SAFETY: a non-null `err` comes from the caller and is valid for the call.
        unsafe { (*err).write(msg) };
    }
}

/// Calls `f` with a stack error buffer, catching panics; a non-OK status
/// becomes an error carrying the callee's message.
fn call(what: &str, f: impl FnOnce(E) -> u32) -> Result<(), LearnerError> {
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

// ----- plugin side -----

/// Plugin-side view of the core's services: implements [`LearnerServices`]
/// over the C callbacks.
pub struct FfiServices<'a> {
    ffi: &'a LearnerServicesFfi,
}

impl<'a> FfiServices<'a> {
    /// # Safety
    /// `ffi` must be the callbacks the core passed to `learn`, used only
    /// during that call.
    pub unsafe fn new(ffi: &'a LearnerServicesFfi) -> Self {
        Self { ffi }
    }
}

impl LearnerServices for FfiServices<'_> {
    fn num_operators(&self) -> usize {
        us(unsafe { (self.ffi.num_operators)(self.ffi.ctx) })
    }
    fn num_networks(&self, a: usize) -> usize {
        us(unsafe { (self.ffi.num_networks)(self.ffi.ctx, a as u64) })
    }
    fn rng_u64(&mut self) -> u64 {
        unsafe { (self.ffi.rng_u64)(self.ffi.ctx) }
    }
    fn rng_below(&mut self, n: u64) -> u64 {
        unsafe { (self.ffi.rng_below)(self.ffi.ctx, n) }
    }
    fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError> {
        let mut id = 0u64;
        call("service sample_problem", |err| unsafe { (self.ffi.sample_problem)(self.ffi.ctx, split as u32, &mut id, err) })?;
        Ok(id)
    }
    fn plan_t(&mut self, problem: ProblemId, clock: Option<u64>, seed: u64) -> Result<Option<PlanInfo>, LearnerError> {
        let mut found = 0u32;
        let mut info = PlanInfo { plan: 0, complete: false, steps: 0, loss: f64::NAN, scored: 0, reinitialized: 0 };
        let clock = clock.unwrap_or(CLOCK_INFINITY);
        call("service plan_t", |err| unsafe { (self.ffi.plan_t)(self.ffi.ctx, problem, clock, seed, &mut found, &mut info, err) })?;
        Ok((found != 0).then_some(info))
    }
    fn accumulate_gradient(&mut self, plan: PlanId) -> Result<(), LearnerError> {
        call("service accumulate_gradient", |err| unsafe { (self.ffi.accumulate_gradient)(self.ffi.ctx, plan, err) })
    }
    fn step_optimizer(&mut self) -> Result<u64, LearnerError> {
        let mut steps = 0u64;
        call("service step_optimizer", |err| unsafe { (self.ffi.step_optimizer)(self.ffi.ctx, &mut steps, err) })?;
        Ok(steps)
    }
    fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError> {
        // Masks are a handful of networks: a small stack copy as bytes.
        let mut small = [0u8; 64];
        let long: Vec<u8>;
        let bytes: &[u8] = if mask.len() <= small.len() {
            for (d, &m) in small.iter_mut().zip(mask) {
                *d = u8::from(m);
            }
            &small[..mask.len()]
        } else {
            long = mask.iter().map(|&m| u8::from(m)).collect();
            &long
        };
        call("service set_active", |err| unsafe { (self.ffi.set_active)(self.ffi.ctx, a as u64, bytes.as_ptr(), bytes.len() as u64, err) })
    }
    fn zero_one_loss(&mut self, problems: &[ProblemId], max_failures: Option<u64>) -> Result<f64, LearnerError> {
        let mut l = f64::NAN;
        let bound = max_failures.unwrap_or(NO_FAILURE_BOUND);
        call("service zero_one_loss", |err| unsafe {
            (self.ffi.zero_one_loss)(self.ffi.ctx, problems.as_ptr(), problems.len() as u64, bound, &mut l, err)
        })?;
        Ok(l)
    }
}

type BoxedRule = Box<dyn LearnRule>;

#[doc(hidden)]
pub unsafe extern "C" fn learner_ffi_create<T: LearnRule + Default + 'static>(err: E) -> *mut c_void {
    match catch_unwind(|| Box::new(Box::new(T::default()) as BoxedRule)) {
        Ok(b) => Box::into_raw(b) as *mut c_void,
        Err(p) => {
            write_err(err, &format!("learner panicked while being created: {}", panic_message(&*p)));
            std::ptr::null_mut()
        }
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn learner_ffi_destroy(handle: *mut c_void) {
    if !handle.is_null() {
        let _ = catch_unwind(|| drop(unsafe { Box::from_raw(handle as *mut BoxedRule) }));
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn learner_ffi_learn(
    handle: *mut c_void,
    services: *const LearnerServicesFfi,
    request: *const LearnRequest,
    stats: *mut LearnStats,
    err: E,
) -> u32 {
    if handle.is_null() || services.is_null() || request.is_null() || stats.is_null() {
        write_err(err, "learn: null handle, services, request or stats pointer");
        return LEARN_ERROR;
    }
    // SAFETY: all four are non-null and valid for the call (the core's adapter).
    let (rule, ffi, request) = unsafe { (&mut *(handle as *mut BoxedRule), &*services, *request) };
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: `ffi` is the core's callbacks for this call.
        let mut s = unsafe { FfiServices::new(ffi) };
        rule.learn(&mut s, &request)
    }));
    match r {
        Ok(Ok(st)) => {
            // SAFETY: non-null, the core's stats.
            unsafe { *stats = st };
            LEARN_OK
        }
        Ok(Err(e)) => {
            write_err(err, &e.message);
            LEARN_ERROR
        }
        Err(p) => {
            write_err(err, &format!("learner panicked: {}", panic_message(&*p)));
            LEARN_PANIC
        }
    }
}

/// Exports a [`LearnRule`] (which must also be `Default`) as a metatamp
/// learner plugin:
/// `export_learner!(AdLearn, name = "ad", description = "...");`
#[macro_export]
macro_rules! export_learner {
    ($ty:ty, name = $name:expr, description = $desc:expr $(,)?) => {
        static __METATAMP_LEARNER_VTABLE: $crate::LearnerVTable = $crate::LearnerVTable {
            create: $crate::learner::learner_ffi_create::<$ty>,
            destroy: $crate::learner::learner_ffi_destroy,
            learn: $crate::learner::learner_ffi_learn,
        };
        static __METATAMP_DECLARATION: $crate::PluginDeclaration = $crate::PluginDeclaration {
            abi_version: $crate::ABI_VERSION,
            kind: $crate::PluginKind::Learner as u32,
            api_version: $crate::LEARNER_API_VERSION,
            rustc_version: $crate::RUSTC_VERSION_C.as_ptr() as *const ::std::ffi::c_char,
            name: concat!($name, "\0").as_ptr() as *const ::std::ffi::c_char,
            crate_version: concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const ::std::ffi::c_char,
            description: concat!($desc, "\0").as_ptr() as *const ::std::ffi::c_char,
            vtable: &__METATAMP_LEARNER_VTABLE as *const $crate::LearnerVTable as *const ::std::ffi::c_void,
        };
        /// The plugin declaration, read by the metatamp loader before anything else.
        #[unsafe(no_mangle)]
        pub extern "C" fn metatamp_plugin_declaration() -> *const $crate::PluginDeclaration {
            &__METATAMP_DECLARATION
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Services over a fixed script of answers, counting calls.
    struct Fake {
        rng: u64,
        active: Vec<Vec<bool>>,
        accumulated: Vec<PlanId>,
        fail_plan_t: bool,
    }

    impl LearnerServices for Fake {
        fn num_operators(&self) -> usize {
            2
        }
        fn num_networks(&self, a: usize) -> usize {
            [3, 1].get(a).copied().unwrap_or(0)
        }
        fn rng_u64(&mut self) -> u64 {
            self.rng += 1;
            self.rng
        }
        fn rng_below(&mut self, n: u64) -> u64 {
            self.rng_u64() % n.max(1)
        }
        fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError> {
            Ok(10 + split as u64)
        }
        fn plan_t(&mut self, problem: ProblemId, clock: Option<u64>, seed: u64) -> Result<Option<PlanInfo>, LearnerError> {
            if self.fail_plan_t {
                return Err(LearnerError::new("script error at tabletop.rhai:3:7"));
            }
            Ok(clock.map(|t| PlanInfo { plan: problem * 100 + t, complete: seed.is_multiple_of(2), steps: 4, loss: 0.5, scored: 2, reinitialized: 0 }))
        }
        fn accumulate_gradient(&mut self, plan: PlanId) -> Result<(), LearnerError> {
            self.accumulated.push(plan);
            Ok(())
        }
        fn step_optimizer(&mut self) -> Result<u64, LearnerError> {
            Ok(self.accumulated.len() as u64)
        }
        fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError> {
            if !mask.iter().any(|m| *m) {
                return Err(LearnerError::new("empty mask"));
            }
            self.active[a] = mask.to_vec();
            Ok(())
        }
        fn zero_one_loss(&mut self, problems: &[ProblemId], _: Option<u64>) -> Result<f64, LearnerError> {
            Ok(if self.active[0][1] { 0.0 } else { problems.len() as f64 })
        }
    }

    /// A rule exercising every service; panics on request.
    #[derive(Default)]
    struct Probe;

    impl LearnRule for Probe {
        fn name(&self) -> &str {
            "probe"
        }
        fn learn(&mut self, s: &mut dyn LearnerServices, r: &LearnRequest) -> Result<LearnStats, LearnerError> {
            if r.iterations == 99 {
                panic!("rule exploded");
            }
            let mut st = LearnStats::default();
            for k in 0..r.iterations {
                let p = s.sample_problem(ProblemSplit::Test)?;
                let seed = s.rng_u64();
                let clock = if k == 0 { None } else { Some(r.clock + k) };
                match s.plan_t(p, clock, seed)? {
                    None => st.skipped += 1,
                    Some(pi) => {
                        st.feasible += u64::from(pi.complete);
                        st.partial += u64::from(!pi.complete);
                        s.accumulate_gradient(pi.plan)?;
                    }
                }
            }
            st.adam_steps = s.step_optimizer()?;
            s.set_active(0, &[false, true, false])?;
            st.subset_loss = s.zero_one_loss(&[1, 2, 3], None)?;
            st.combinations = (s.num_operators() * 10 + s.num_networks(0)) as u64 + s.rng_below(1);
            Ok(st)
        }
    }

    static PROBE: LearnerVTable = LearnerVTable {
        create: learner_ffi_create::<Probe>,
        destroy: learner_ffi_destroy,
        learn: learner_ffi_learn,
    };

    fn fake() -> Fake {
        Fake { rng: 0, active: vec![vec![true; 3], vec![true]], accumulated: Vec::new(), fail_plan_t: false }
    }

    #[test]
    fn the_plugin_adapter_gives_what_the_rule_gives_in_process() {
        let req = LearnRequest { iterations: 3, clock: 7, problems: 0, subset_size: 1 };
        let mut direct = fake();
        let a = Probe.learn(&mut direct, &req).unwrap();
        let keep: Arc<dyn std::any::Any + Send + Sync> = Arc::new(());
        // SAFETY: a static vtable in this binary.
        let mut l = unsafe { PluginLearner::create("probe", &PROBE, keep) }.unwrap();
        let mut through = fake();
        let b = l.learn(&mut through, &req).unwrap();
        assert_eq!((a.feasible, a.partial, a.skipped, a.adam_steps, a.combinations), (b.feasible, b.partial, b.skipped, b.adam_steps, b.combinations));
        assert_eq!(a.subset_loss, 0.0);
        assert_eq!(b.subset_loss, 0.0);
        assert_eq!(direct.accumulated, through.accumulated);
        assert_eq!(through.accumulated, vec![11 * 100 + 8, 11 * 100 + 9]);
        assert_eq!(through.active[0], vec![false, true, false]);
        assert_eq!(b.skipped, 1, "t = ∞ must cross as None");
        assert_eq!(b.combinations, 23);
    }

    #[test]
    fn errors_and_panics_cross_the_boundary_as_errors() {
        let keep: Arc<dyn std::any::Any + Send + Sync> = Arc::new(());
        // SAFETY: a static vtable in this binary.
        let mut l = unsafe { PluginLearner::create("probe", &PROBE, keep) }.unwrap();
        let mut f = fake();
        f.fail_plan_t = true;
        let req = LearnRequest { iterations: 1, clock: 0, problems: 0, subset_size: 1 };
        let e = l.learn(&mut f, &req).unwrap_err();
        assert_eq!(e.message, "script error at tabletop.rhai:3:7");
        let e = l.learn(&mut fake(), &LearnRequest { iterations: 99, ..req }).unwrap_err();
        assert!(e.message.contains("learner panicked") && e.message.contains("rule exploded"), "{e}");
        // The learner is still usable after a caught panic.
        assert!(l.learn(&mut fake(), &LearnRequest { iterations: 0, ..req }).is_ok());
    }
}

//! The plugin side: the vtable functions `export_learner!` fills in.

use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};

use super::*;
use crate::panic_message;
use super::ffi::*;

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


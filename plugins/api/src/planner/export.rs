//! The plugin side of the planner boundary: [`FfiSpace`] (the host's space
//! seen through the C callbacks) and the vtable functions that
//! [`export_planner!`](crate::export_planner) fills in.

use std::ffi::{c_char, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

use super::ffi::*;
use super::{MotionPlanner, PlannerParams, PlannerPlugin, PlannerStatus, PlanningProblem, SpaceInformation};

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
    fn bounds(&self) -> super::Bounds<'_> {
        super::Bounds::new(self.lower, self.upper)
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
        // The host's `solve` checked the ends (`check_query`) before calling
        // through the vtable: the planner plans.
        let mut out = p.plan(&mut space, &problem, &termination);
        // A failed callback folds into the outcome here, once for every
        // planner: whatever the planner returned, the solve crashed.
        if space.callback_failed {
            out.status = PlannerStatus::Crash;
            out.path.data.clear();
            out.message.get_or_insert_with(|| "a validity callback failed during planning".into());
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


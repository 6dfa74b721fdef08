//! The host side of the planner boundary: [`PluginPlanner`], a planner in a
//! loaded plugin seen as a [`MotionPlanner`], and the callbacks through which
//! the plugin reaches the host's space.

use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

use super::ffi::*;
use super::{MotionPlanner, Path, check_query, PlannerParams, PlannerStatus, PlanningProblem, SolveOutcome, SpaceInformation, Termination};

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
    /// The plugin's solve through the vtable. The provided
    /// [`MotionPlanner::solve`] has checked the query's ends here, on the
    /// host side, once for every planner; the plugin side calls its
    /// planner's `plan` directly.
    fn plan(
        &mut self,
        si: &mut dyn SpaceInformation,
        problem: &PlanningProblem<'_>,
        term: &Termination<'_>,
    ) -> SolveOutcome {
        let dim = si.dimension();
        self.dim_hint = dim;
        // The plugin reads `dim` values from each end: never fewer (a caller
        // of `plan` that skipped `check_query`).
        if problem.start.len() != dim || problem.goal.len() != dim {
            return check_query(si, problem).unwrap_or_else(|| SolveOutcome::failed(PlannerStatus::Crash, dim));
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

//! The boundary between the metatamp core and its dynamically loaded plugins.
//!
//! Design (after OMPL's planner abstraction: `SpaceInformation`,
//! `StateValidityChecker`, `MotionValidator`, `PlannerTerminationCondition`):
//! - A planner sees a [`SpaceInformation`]: the configuration space (bounds,
//!   distance, interpolation), a state validity checker and a motion validator
//!   with a stated checking resolution. It never sees the world.
//! - [`MotionPlanner::solve`] (a planner implements `plan`) takes a [`PlanningProblem`] and a [`Termination`]
//!   (time limit OR restart allotment OR iteration allotment OR an external stop
//!   flag) and returns a [`PlannerStatus`] plus a path.
//! - Across the dynamic-library boundary everything is `extern "C"` and
//!   `#[repr(C)]`: a plugin exports `metatamp_plugin_declaration`, checked by the
//!   loader before anything else, and a kind-specific vtable. Panics are caught
//!   on both sides of every call ([`export_planner!`] and [`PluginPlanner`]).
//!
//! The Rust traits are the same on both sides; [`PluginPlanner`] (core side) and
//! [`FfiSpace`] (plugin side) translate them to and from the C structs.
//!
//! The other kinds: specializer backends ([`specializer`]: the networks) and
//! learners ([`learner`]: the single-task learning rule, calling back into the
//! core's planning services through [`LearnerServicesFfi`]).

pub mod planner;
pub use planner::*;
pub mod specializer;
pub use specializer::*;
pub mod learner;
pub use learner::*;
pub mod setup;

use std::ffi::{CStr, c_char};

/// Layout version of [`PluginDeclaration`] itself and of the C calling
/// conventions. Bumped on any change to a `#[repr(C)]` struct in this crate.
pub const ABI_VERSION: u32 = 1;

/// Version of the motion-planner vtable semantics.
pub const PLANNER_API_VERSION: u32 = 1;

/// Version of the specializer-backend vtable semantics.
pub const SPECIALIZER_API_VERSION: u32 = 1;

/// Version of the learner vtable and services semantics (4: the services
/// named for what they do, `accumulate_gradient`, `step_optimizer`,
/// `zero_one_loss`, and every `LearnRequest` field filled for every rule).
pub const LEARNER_API_VERSION: u32 = 4;

/// The compiler that built this copy of the crate (recorded by build.rs).
pub const RUSTC_VERSION: &str = env!("METATAMP_RUSTC_VERSION");

/// Name of the symbol every plugin exports.
pub const DECLARATION_SYMBOL: &[u8] = b"metatamp_plugin_declaration\0";

/// What a plugin provides.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PluginKind {
    MotionPlanner = 1,
    Learner = 2,
    SpecializerBackend = 3,
}

impl PluginKind {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::MotionPlanner),
            2 => Some(Self::Learner),
            3 => Some(Self::SpecializerBackend),
            _ => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Self::MotionPlanner => "motion-planner",
            Self::Learner => "learner",
            Self::SpecializerBackend => "specializer-backend",
        }
    }
}

/// Exported (through `metatamp_plugin_declaration`) by every plugin.
/// `abi_version` is the first field and must stay so forever: the loader reads
/// it before trusting any other field.
#[repr(C)]
pub struct PluginDeclaration {
    pub abi_version: u32,
    /// One of [`PluginKind`] as `u32`.
    pub kind: u32,
    /// Version of the kind-specific API (e.g. [`PLANNER_API_VERSION`]).
    pub api_version: u32,
    /// NUL-terminated UTF-8 strings with static lifetime.
    pub rustc_version: *const c_char,
    pub name: *const c_char,
    pub crate_version: *const c_char,
    pub description: *const c_char,
    /// Kind-specific vtable (for a motion planner: `*const PlannerVTable`).
    pub vtable: *const std::ffi::c_void,
}

// SAFETY: all pointers in a declaration point to immutable static data.
unsafe impl Sync for PluginDeclaration {}

/// Reads a static C string from a declaration; `None` for null or non-UTF-8.
///
/// # Safety
/// `p` must be null or point to a NUL-terminated string that outlives `'a`.
pub unsafe fn cstr<'a>(p: *const c_char) -> Option<&'a str> {
    if p.is_null() {
        return None;
    }
    unsafe { CStr::from_ptr(p) }.to_str().ok()
}

/// Builds a `*const c_char` from a string literal at compile time.
#[macro_export]
macro_rules! c_str {
    ($s:expr) => {
        concat!($s, "\0").as_ptr() as *const ::std::ffi::c_char
    };
}

/// A NUL-terminated copy of the compiler version, for declarations.
#[doc(hidden)]
pub const RUSTC_VERSION_C: &str = concat!(env!("METATAMP_RUSTC_VERSION"), "\0");

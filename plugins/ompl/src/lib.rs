//! OMPL (the Open Motion Planning Library, Kavraki lab) as a metatamp
//! motion-planner plugin: `--planner ompl:RRTConnect` (variant after the colon,
//! RRTConnect by default; parameters as `range=0.3,simplify=true`).
//!
//! Design:
//! - OMPL has no C API, so a small C++ shim (`shim/ompl_shim.cpp`, compiled by
//!   build.rs with `cc`) wraps it behind `extern "C"` functions (src/ffi.rs).
//!   No C++ exception and no Rust panic crosses that line: the shim catches
//!   everything, the callbacks into the core catch panics (-> `Crash`).
//! - The planner sees the core's [`SpaceInformation`](metatamp_plugin_api::SpaceInformation)
//!   only: OMPL's validity checker and motion validator call the core's
//!   `is_valid` / `check_motion`, so OMPL's paths meet the same standard as the
//!   native planner's. Exact paths are re-checked edge by edge before they are
//!   reported (an edge passes if `check_motion` accepts it in either
//!   direction: roadmap edges are checked once and traversed either way).
//! - A solve is a sequence of attempts (restarts): the paper's crude
//!   infeasibility test. `Infeasible` (with the straight line) when the
//!   restart allotment is used up, `Timeout` when the time limit passes with
//!   attempts left, `Stopped` on the stop flag. OMPL's APPROXIMATE (RRT's
//!   answer on timeout) only ends an attempt; it is never a solution.
//! - Parameters: the OMPL planner's own ParamSet (`range`, `goal_bias`, ...;
//!   listed per variant in describe() and in the error for an unknown key)
//!   plus the plugin's [`PLUGIN_PARAMS`] (`simplify`, `restarts`,
//!   `attempt_time`, ...).
//! - Reproducibility: same seed, same path, also with other planners built in
//!   the same process in between, for every variant except
//!   [`NOT_REPRODUCIBLE`] (PRM, PRMstar: a helper thread decides when to
//!   stop). OMPL seeds all its RNGs from one process-wide generator that can
//!   officially be seeded once; the shim reseeds each planner's RNGs from its
//!   own seed (see the shim's header for how). Across threads this holds as
//!   long as the planners live in one copy of the plugin.
//! - Logging: OMPL's console goes to the `log` crate (target `ompl`; OMPL's
//!   INFO as `debug`, its DEBUG as `trace`), never to stdout. Inside the
//!   cdylib the `log` crate is the plugin's own copy, normally without a
//!   logger; then OMPL warnings and errors go to stderr, at the level in
//!   `METATAMP_OMPL_LOG` (off|error|warn|info|debug, default warn).
//! - Without OMPL at build time the crate still builds; the plugin loads and
//!   every `create` explains how to install OMPL. `describe()` says which
//!   (`"built_with_ompl"`), so CI can check the real one was built; CI sets
//!   `METATAMP_REQUIRE_OMPL=1` to turn a missing OMPL into a build error and
//!   the OMPL tests' skips into failures.
//!
//! Architecture invariant: only src/ffi.rs declares the shim's functions and
//! only src/planner.rs calls the solve path; the shim is the only C++.

use metatamp_plugin_api::{MotionPlanner, PlannerParams, PlannerPlugin, export_planner};

mod params;
pub use params::{PLUGIN_PARAMS, PluginParams};

#[cfg(metatamp_ompl)]
mod ffi;
#[cfg(metatamp_ompl)]
mod planner;
#[cfg(metatamp_ompl)]
pub use planner::OmplPlanner;

/// Whether build.rs found OMPL and compiled the shim against it.
pub const BUILT_WITH_OMPL: bool = cfg!(metatamp_ompl);

/// What build.rs recorded: the OMPL version used, or why the fallback was built.
pub const BUILD_NOTE: &str = env!("METATAMP_OMPL_BUILD_NOTE");

/// The variant used for `--planner ompl` with no variant.
pub const DEFAULT_VARIANT: &str = "RRTConnect";

/// The planners this plugin offers, in the order the shim lists them.
pub const VARIANTS: &[&str] = &[
    "RRTConnect",
    "RRT",
    "RRTstar",
    "BiTRRT",
    "TRRT",
    "LazyRRT",
    "PRM",
    "PRMstar",
    "LazyPRM",
    "LazyPRMstar",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
    "EST",
    "BiEST",
    "ProjEST",
    "SBL",
    "STRIDE",
];

/// Variants whose paths are not a function of the seed alone, and why. Every
/// other variant gives the same path for the same seed and query, also with
/// other planners built in the same process in between.
pub const NOT_REPRODUCIBLE: &[(&str, &str)] = &[
    ("PRM", "OMPL's PRM looks for a solution from a helper thread, so where it stops growing its roadmap depends on timing"),
    ("PRMstar", "as PRM (a helper thread decides when the roadmap is good enough)"),
];

/// Whether `variant` gives the same path for the same seed (see [`NOT_REPRODUCIBLE`]).
pub fn is_reproducible(variant: &str) -> bool {
    !NOT_REPRODUCIBLE.iter().any(|(v, _)| *v == variant)
}

/// The error every `create` returns in a build without OMPL.
pub const NOT_BUILT_MESSAGE: &str = "metatamp-ompl was built without OMPL (libompl-dev not found at build time). \
Install it with `apt-get install -y libompl-dev` and rebuild with `cargo build -p metatamp-ompl`.";

/// Why a planner could not be created.
#[derive(Debug, thiserror::Error)]
pub enum OmplError {
    #[error("{NOT_BUILT_MESSAGE} (build script: {note})")]
    NotBuilt { note: &'static str },
    #[error(
        "unknown OMPL planner `{variant}`{hint}; metatamp-ompl offers: {list} (choose one with `--planner ompl:<variant>`)",
        hint = case_hint(variant),
        list = variant_list()
    )]
    UnknownVariant { variant: String },
    #[error("unknown parameter `{param}` for planner `{planner}`; it takes:\n{known}")]
    UnknownParam { planner: String, param: String, known: String },
    #[error("{message}")]
    BadValue { planner: String, message: String },
    #[error("OMPL failed while creating planner `{planner}`: {message}")]
    Internal { planner: String, message: String },
}

fn variant_list() -> String {
    VARIANTS
        .iter()
        .map(|v| if *v == DEFAULT_VARIANT { format!("{v} (default)") } else { v.to_string() })
        .collect::<Vec<_>>()
        .join(", ")
}

fn case_hint(variant: &str) -> String {
    VARIANTS
        .iter()
        .find(|v| v.eq_ignore_ascii_case(variant))
        .map(|v| format!(" (did you mean `{v}`? names are case-sensitive)"))
        .unwrap_or_default()
}

/// The variant name for `--planner ompl:<variant>`; empty means the default.
pub fn resolve_variant(variant: &str) -> Result<&'static str, OmplError> {
    let v = variant.trim();
    if v.is_empty() {
        return Ok(DEFAULT_VARIANT);
    }
    VARIANTS.iter().copied().find(|k| *k == v).ok_or_else(|| OmplError::UnknownVariant { variant: v.to_string() })
}

/// The OMPL version the shim was compiled against (`"1.5.2"`), if any.
pub fn ompl_version() -> Option<String> {
    #[cfg(metatamp_ompl)]
    {
        // SAFETY: a pure function of the compiled-in headers.
        let v = unsafe { ffi::mt_ompl_version() };
        Some(format!("{}.{}.{}", v / 1_000_000, (v / 1000) % 1000, v % 1000))
    }
    #[cfg(not(metatamp_ompl))]
    {
        None
    }
}

/// The variant names the compiled shim offers, in its order (empty without
/// OMPL). Tests check it equals [`VARIANTS`].
pub fn shim_variants() -> Vec<String> {
    #[cfg(metatamp_ompl)]
    {
        ffi::variant_names()
    }
    #[cfg(not(metatamp_ompl))]
    {
        Vec::new()
    }
}

/// Test hook: gives OMPL its own console handler back (prints to stdout).
#[doc(hidden)]
pub fn debug_use_ompl_console_handler() {
    #[cfg(metatamp_ompl)]
    ffi::debug_use_ompl_console_handler();
}

/// The JSON returned by `describe()`, built once.
pub fn describe_json() -> &'static str {
    static JSON: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    JSON.get_or_init(build_describe)
}

fn build_describe() -> String {
    use serde_json::{Value, json};
    let plugin_params: Vec<Value> = PLUGIN_PARAMS
        .iter()
        .map(|(n, d)| json!({"name": n, "doc": d, "kind": "plugin"}))
        .collect();
    let variants: Vec<Value> = VARIANTS
        .iter()
        .map(|v| {
            let mut params: Vec<Value> = ompl_param_docs(v)
                .into_iter()
                .map(|(n, d, default)| json!({"name": n, "doc": d, "default": default, "kind": "ompl"}))
                .collect();
            params.extend(plugin_params.iter().cloned());
            let why_not = NOT_REPRODUCIBLE.iter().find(|(n, _)| n == v).map(|(_, why)| *why);
            json!({
                "name": v,
                "default": *v == DEFAULT_VARIANT,
                "reproducible": why_not.is_none(),
                "not_reproducible_because": why_not,
                "params": params,
            })
        })
        .collect();
    let doc = json!({
        "plugin": "ompl",
        "built_with_ompl": BUILT_WITH_OMPL,
        "ompl_version": ompl_version(),
        "build_note": BUILD_NOTE,
        "default_variant": DEFAULT_VARIANT,
        "variants": variants,
        "plugin_params": plugin_params,
        "error": if BUILT_WITH_OMPL { Value::Null } else { Value::String(NOT_BUILT_MESSAGE.into()) },
    });
    doc.to_string()
}

/// `(name, doc, default)` of the OMPL parameters of `variant`; empty without OMPL.
fn ompl_param_docs(variant: &str) -> Vec<(String, String, String)> {
    #[cfg(metatamp_ompl)]
    {
        ffi::variant_params(variant)
            .unwrap_or_default()
            .into_iter()
            .map(|p| {
                let doc = p.doc();
                (p.name, doc, p.default)
            })
            .collect()
    }
    #[cfg(not(metatamp_ompl))]
    {
        let _ = variant;
        Vec::new()
    }
}

/// The plugin type behind `export_planner!`.
pub struct OmplPlugin;

impl PlannerPlugin for OmplPlugin {
    fn describe() -> &'static str {
        describe_json()
    }

    fn create(variant: &str, params: &PlannerParams, seed: u64) -> Result<Box<dyn MotionPlanner>, String> {
        create_planner(variant, params, seed).map_err(|e| e.to_string())
    }
}

/// Builds a planner (the typed-error form of [`PlannerPlugin::create`]).
pub fn create_planner(variant: &str, params: &PlannerParams, seed: u64) -> Result<Box<dyn MotionPlanner>, OmplError> {
    #[cfg(metatamp_ompl)]
    {
        Ok(Box::new(OmplPlanner::new(variant, params, seed)?))
    }
    #[cfg(not(metatamp_ompl))]
    {
        let _ = (variant, params, seed);
        Err(OmplError::NotBuilt { note: BUILD_NOTE })
    }
}

export_planner!(
    OmplPlugin,
    name = "ompl",
    description = "OMPL planners (RRTConnect, RRT, RRTstar, BiTRRT, PRM, LazyPRM, KPIECE1, ...) behind the core's validity checker"
);

//! metatamp-script: the foundations for user-written domain scripts (rhai).
//!
//! Domains — object types, predicates, operators, predicate losses, samplers — are
//! written by users, so this crate makes running them safe and debuggable:
//! - [`sandboxed_engine`]: rhai with no `eval`, imports only from the domain's own
//!   folder, explicit [`Limits`] and external cancellation, `print`/`debug` to `log`;
//! - [`ScriptError`]: every failure as `file:line:col: message` at its root cause,
//!   with the chain of call sites;
//! - [`Dual`] / [`DVec3`] and the geometry queries: forward-mode dual numbers so a
//!   predicate loss written in script has an exact gradient in θ, which
//!   [`eval_loss`] returns (the paper's specializers are trained on these losses).
//!
//! Architecture invariant: scripts describe, native code computes — the geometry
//! helpers are native so a loss costs a handful of script calls, not hundreds.

mod dual;
mod engine;
mod error;
pub mod geometry;
mod loss;

pub use dual::{DVec3, Dual, MAX_DUAL_DIM, TooManyParameters, register_dual_api, seed_duals};
pub use engine::{Limits, RootedModuleResolver, compile_file, compile_str, sandboxed_engine};
pub use error::{ScriptError, host_error};
pub use geometry::register_geometry_api;
pub use loss::eval_loss;
/// Re-exported so users of this crate name the same rhai version.
pub use rhai;

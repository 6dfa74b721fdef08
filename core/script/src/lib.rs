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
//! ```
//! use metatamp_script::{Limits, compile_str, eval_loss, sandboxed_engine};
//!
//! let engine = sandboxed_engine(&Limits::default(), None);
//! let src = "fn near(theta, target, r) {
//!     square(hinge(distance(vec3(theta[0], theta[1], theta[2]), target) - r))
//! }";
//! let ast = compile_str(&engine, src, "domains/demo.rhai")?;
//! let target = metatamp_script::rhai::Dynamic::from_array(vec![1.0.into(), 0.0.into(), 0.0.into()]);
//! let (loss, grad) = eval_loss(&engine, &ast, "near", (target, 0.5), &[0.0, 0.0, 0.0])?;
//! assert_eq!(loss, 0.25);
//! assert_eq!(grad, vec![-1.0, 0.0, 0.0]);
//! # Ok::<(), metatamp_script::ScriptError>(())
//! ```
//!
//! Architecture invariant: scripts describe, native code computes — the geometry
//! helpers are native so a loss costs a handful of script calls, not hundreds.

mod dual;
mod engine;
mod error;
pub mod geometry;
mod loss;

pub use dual::{DVec3, Dual, MAX_DUAL_DIM, TooManyParameters, register_dual_api, seed_duals};
pub use engine::{DeadlineGuard, Limits, RootedModuleResolver, compile_file, compile_str, sandboxed_engine};
pub use error::{ScriptError, host_error};
pub use geometry::register_geometry_api;
pub use loss::{eval_loss, fn_position};
/// Re-exported so users of this crate name the same rhai version.
pub use rhai;

//! metatamp-tamp: domains written as rhai scripts, and the TAMP search that
//! solves their problems with specializers, in the structure of the paper's
//! `Plan` algorithm.
//!
//! - [`domain`]: loading and checking a domain script (`file:line:col` errors).
//! - [`atoms`]: the fluent strings scripts write.
//! - [`script_api`]: what scripts see of the world (State, World, Rng, poses).
//! - [`problem`]: problem instances drawn from a task.
//! - [`skeleton`]: the bridge to the FF task planner (plan skeletons).
//! - [`search`]: the TAMP search, the baselines' θ strategies, search effort.
//! - [`step`]: the one operator-step executor (search, PlanT, validator) and
//!   the infeasibility policy.
//! - [`validate`]: the independent plan validator.
//! - [`eval`]: seeded parallel evaluation (solve %, search effort, times).
//! - [`loss_check`]: sampling the predicate losses where plans go (a positive
//!   loss with no slope in θ), for `metatamp check` and `meta-train`.

pub mod atoms;
pub mod domain;
pub mod eval;
pub mod learn;
pub mod loss_check;
pub mod problem;
pub mod script_api;
pub mod search;
pub mod skeleton;
pub mod step;
pub mod validate;

pub use domain::{Domain, TaskRole};
pub use problem::{Problem, generate};
pub use search::{Handcrafted, RandomSampler, SearchConfig, SearchOutcome, Searcher, ThetaStrategy};
pub use validate::{ValidationReport, validate_plan};

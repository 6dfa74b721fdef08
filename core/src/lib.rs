//! metatamp: task and motion planning (TAMP) with meta-learned specializers.
//!
//! This crate is the engine's top: it loads plugins, runs the TAMP search, the
//! learning loop and the experiment harness, and holds the `metatamp` CLI. The
//! kinematic world lives in `metatamp-world`, the task planner in
//! `metatamp-symbolic`, the scripting layer in `metatamp-script`. See
//! `ARCHITECTURE.md` at the workspace root for the bird's-eye view.

pub mod bench;
pub mod experiment;
pub mod conformance;
pub mod learner;
pub mod plot;
pub mod plugin;
pub mod slurm;
pub mod specializer;
pub mod training;
pub mod units;

pub use metatamp_plugin_api as plugin_api;
pub use metatamp_symbolic as symbolic;
pub use metatamp_world as world;

//! metatamp: task and motion planning (TAMP) with meta-learned specializers.
//!
//! This crate is the **app**, the top layer: the `metatamp` CLI (`main.rs`,
//! `cli/`) and what it drives. It loads plugins (`plugin`, the only place a
//! library is opened), runs training and experiments (`training`,
//! `experiment`, `units`, `slurm`), measures (`bench`) and draws the output
//! (`plot`, the plan viewer `view`). It plans nothing itself: the TAMP search,
//! PlanT, the learners' services and the validator are `metatamp-tamp`'s; the
//! kinematic world is `metatamp-world`, the task planner `metatamp-symbolic`,
//! the scripting layer `metatamp-script`, and the bottom layer every crate and
//! plugin builds on is `metatamp-plugin-api`. Its end-to-end tests, which run
//! the binary as a user does, are the workspace's top-level `tests/`. See
//! `ARCHITECTURE.md` at the workspace root for the bird's-eye view and the
//! layers.

pub mod bench;
pub mod experiment;
pub mod learner;
pub mod plot;
pub mod plugin;
pub mod slurm;
pub mod specializer;
pub mod training;
pub mod units;
pub mod view;

pub use metatamp_plugin_api as plugin_api;
pub use metatamp_symbolic as symbolic;
pub use metatamp_world as world;

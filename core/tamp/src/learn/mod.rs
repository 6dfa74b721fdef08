//! Learning specializers: the paper's "Learning Specializers", "Meta-Learning
//! Specializers" and "Algorithms" sections, in process.
//!
//! - [`specializers`]: `Σ(W)`, the learned specializer networks of every
//!   operator (θ = base + scale ⊙ y), and the [`LearnedStrategy`] the TAMP
//!   search uses.
//! - [`trajectory`]: executing a plan skeleton with a fixed specializer
//!   choice per step, and the trajectory loss `L_τ` with its exact gradient.
//! - [`plan_t`]: `PlanT`, the annealed plan sampler.
//! - [`ad`]: the core's half of `AD-Learn`: task data, per-network gradient batches.
//! - [`subset`]: the core's half of subset selection: the search-based `L_S`.
//! - [`services`]: those planning services as the learner plugins see them;
//!   the learning rules (`ad_learn`, `subset_select`) are the plugins
//!   `plugins/learner-ad` and `plugins/learner-ss`.
//! - [`meta`]: `MetaLearn` (first-order, MAML-like) and deployment (`adapt`).
//! - [`checkpoint`]: versioned, atomically written training state.
//!
//! Networks live behind [`metatamp_plugin_api::specializer::SpecializerBackend`]
//! (native today): this module computes exact predicate-loss gradients with
//! respect to θ (dual numbers in the script) and hands `∂L/∂y` to the backend.

pub mod ad;
pub mod checkpoint;
pub mod meta;
pub mod plan_t;
pub mod services;
pub mod specializers;
pub mod subset;
pub mod trajectory;

pub use ad::{AdConfig, GradBuffer, TaskData};
pub use checkpoint::{Checkpoint, CheckpointError};
pub use meta::{AdaptConfig, AdaptReport, Learner, MetaConfig, MetaState, adapt, meta_learn_iteration};
pub use metatamp_plugin_api::learner::{LearnRequest, LearnRule, LearnStats, LearnerError, LearnerServices};
pub use services::CoreServices;
pub use plan_t::{PlanTConfig, SampledPlan, plan_t, temperature};
pub use specializers::{LearnedStrategy, SharedSpecializers, SpecializerSet};
pub use subset::{SubsetConfig, zero_one_loss};
pub use trajectory::{PlanTrace, StepGrad, TraceStep, TrajectoryLoss, execute_assignment, trajectory_loss};

use metatamp_plugin_api::MotionPlanner;
use metatamp_plugin_api::specializer::BackendError;
use metatamp_script::ScriptError;

/// Why learning failed.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    #[error(transparent)]
    Script(#[from] ScriptError),
    #[error("specializer backend `{backend}`: {context}: {source}")]
    Backend { backend: String, context: String, source: BackendError },
    #[error("{0}")]
    Setup(String),
    /// The learner plugin gave up for a reason of its own (a failing
    /// service's error is reported as that error instead).
    #[error("learner `{learner}`: {message}")]
    Learner { learner: String, message: String },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
}

/// A deterministic 64-bit mix (splitmix64) to derive independent seeds from
/// a seed and counters, so every stochastic part is reproducible.
pub fn mix_seed(seed: u64, a: u64, b: u64) -> u64 {
    let mut z = seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Runs `work` on up to `workers` threads side by side: this one with `set`
/// and `planner`, each other with its own copy of the set and a
/// [`MotionPlanner::duplicate`] of the planner (fewer threads when the
/// planner cannot be duplicated). `work` takes its jobs from a shared
/// counter, so what it computes must not depend on which thread ran a job
/// (`L_S`'s searches).
pub(crate) fn on_copies(set: &mut SpecializerSet, planner: &mut dyn MotionPlanner, workers: usize, work: &(dyn Fn(&mut SpecializerSet, &mut dyn MotionPlanner) + Sync)) -> Result<(), LearnError> {
    let mut extra: Vec<(SpecializerSet, Box<dyn MotionPlanner>)> = Vec::new();
    for _ in 1..workers {
        let Some(p) = planner.duplicate() else { break };
        extra.push((set.try_clone()?, p));
    }
    std::thread::scope(|scope| {
        for (s, p) in extra.iter_mut() {
            scope.spawn(move || work(s, p.as_mut()));
        }
        work(set, planner);
    });
    Ok(())
}

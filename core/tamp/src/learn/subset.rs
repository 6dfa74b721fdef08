//! The core's half of subset selection (SS): the single-task 0-1 loss
//! `L_S(∪_a ρ_a; D)` — the fraction of a batch of problems the real TAMP
//! search, restricted to the active networks, fails to solve under
//! `SubsetConfig::search`'s (small) budget. The rule (for each operator the
//! size-`k` subset least in `L_S`, exhaustive over combinations as in the
//! paper, seeded tie-breaking) is the learner plugin `plugins/learner-ss`
//! (`subset_select`), which reaches `L_S` through
//! [`super::services::CoreServices`].

use metatamp_plugin_api::MotionPlanner;

use super::specializers::{LearnedStrategy, SpecializerSet};
use super::LearnError;
use crate::domain::Domain;
use crate::problem::Problem;
use crate::search::{SearchConfig, Searcher};

#[derive(Debug, Clone)]
pub struct SubsetConfig {
    /// Subset size per operator (the paper: 1).
    pub k: usize,
    /// Search limits for evaluating one combination on one problem.
    pub search: SearchConfig,
}

impl Default for SubsetConfig {
    fn default() -> Self {
        Self {
            k: 1,
            search: SearchConfig { timeout: std::time::Duration::from_secs(3), max_effort: Some(60), record_attempts: false, ..SearchConfig::default() },
        }
    }
}

/// Fraction of `problems` the search fails with the set's current masks.
pub fn zero_one_loss(domain: &Domain, problems: &[Problem], set: &mut SpecializerSet, search: &SearchConfig, planner: &mut dyn MotionPlanner) -> Result<f64, LearnError> {
    let mut failed = 0;
    for p in problems {
        planner.set_seed(p.seed ^ 0x5eed);
        let cfg = SearchConfig { seed: p.seed, ..search.clone() };
        let mut strategy = LearnedStrategy { set: &mut *set };
        let mut s = Searcher { domain, problem: p, planner: &mut *planner, strategy: &mut strategy, config: &cfg, stop: None };
        if !s.run()?.solved() {
            failed += 1;
        }
    }
    Ok(failed as f64 / problems.len().max(1) as f64)
}

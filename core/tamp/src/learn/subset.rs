//! The core's half of subset selection (SS): the single-task 0-1 loss
//! `L_S(∪_a ρ_a; D)` — the fraction of a batch of problems the real TAMP
//! search, restricted to the active networks, fails to solve under
//! `SubsetConfig::search`'s (small) budget. The rule (for each operator the
//! size-`k` subset least in `L_S`, exhaustive over combinations as in the
//! paper, seeded tie-breaking) is the learner plugin `plugins/learner-ss`
//! (`subset_select`), which reaches `L_S` through
//! [`super::services::CoreServices`].

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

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
/// With `max_failures = Some(m)` it stops once more than `m` problems have
/// failed and returns that count's fraction (see
/// [`metatamp_plugin_api::LearnerServices::zero_one_loss`]).
///
/// Each problem's search is seeded by the problem alone (planner, IK and
/// search seeds), so the problems are searched side by side on rayon's
/// threads (each with its own copy of the set and a [`MotionPlanner::duplicate`]
/// of `planner`; one after another when the planner cannot be duplicated),
/// and the loss is the same whatever the thread count. Under a bound, a
/// combination past it may count a few more failures than the sequential
/// order would before stopping; either way its loss is above the bound.
pub fn zero_one_loss(
    domain: &Domain,
    problems: &[Problem],
    set: &mut SpecializerSet,
    search: &SearchConfig,
    planner: &mut dyn MotionPlanner,
    max_failures: Option<u64>,
) -> Result<f64, LearnError> {
    let n = problems.len();
    let workers = rayon::current_num_threads().min(n).max(1);
    let mut extra: Vec<(SpecializerSet, Box<dyn MotionPlanner>)> = Vec::new();
    for _ in 1..workers {
        let Some(p) = planner.duplicate() else { break };
        extra.push((set.try_clone()?, p));
    }
    let failed = AtomicU64::new(0);
    let next = AtomicUsize::new(0);
    let first_error: Mutex<Option<LearnError>> = Mutex::new(None);
    // Takes problems in order until none are left, the bound is passed or a
    // worker failed.
    let work = |set: &mut SpecializerSet, planner: &mut dyn MotionPlanner| loop {
        if max_failures.is_some_and(|m| failed.load(Ordering::SeqCst) > m) || first_error.lock().unwrap_or_else(|e| e.into_inner()).is_some() {
            return;
        }
        let i = next.fetch_add(1, Ordering::SeqCst);
        let Some(p) = problems.get(i) else { return };
        match solves(domain, p, set, search, planner) {
            Ok(true) => {}
            Ok(false) => {
                failed.fetch_add(1, Ordering::SeqCst);
            }
            Err(e) => {
                first_error.lock().unwrap_or_else(|e| e.into_inner()).get_or_insert(e);
                return;
            }
        }
    };
    std::thread::scope(|scope| {
        for (s, p) in extra.iter_mut() {
            let work = &work;
            scope.spawn(move || work(s, p.as_mut()));
        }
        work(set, planner);
    });
    if let Some(e) = first_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    Ok(failed.into_inner() as f64 / n.max(1) as f64)
}

/// Does the search, restricted to the set's active networks, solve `p`?
fn solves(domain: &Domain, p: &Problem, set: &mut SpecializerSet, search: &SearchConfig, planner: &mut dyn MotionPlanner) -> Result<bool, LearnError> {
    planner.set_seed(p.seed ^ 0x5eed);
    let cfg = SearchConfig { seed: p.seed, ..search.clone() };
    let mut strategy = LearnedStrategy { set };
    let mut s = Searcher { domain, problem: p, planner, strategy: &mut strategy, config: &cfg, stop: None };
    Ok(s.run()?.solved())
}

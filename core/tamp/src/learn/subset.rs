//! The core's half of subset selection (SS): the single-task 0-1 loss
//! `L_S(∪_a ρ_a; D)` — the fraction of a batch of problems the real TAMP
//! search, restricted to the active networks, fails to solve under
//! `SubsetConfig::search`'s (small) budget — or, with `SubsetConfig::graded`
//! (an extension, off by default), that fraction with a tie-break below one
//! problem: `(F − ½ · mean over the F failed problems of progress) / n`,
//! still in [0, 1], where progress is how far the failed search got: the
//! fraction of a skeleton's steps it executed with their effects holding,
//! plus a part of a step for a motion-feasible step whose effects' loss was
//! small (`SearchStats::progress`). A
//! subset that solves more problems is always lower; among subsets that
//! solve as many, the one whose failed searches got further is lower. The
//! paper's `L_S` is the 0-1 count, and when nothing solves anything every
//! subset ties on it. The rule (for each operator the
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
use crate::step::StepMemo;

#[derive(Debug, Clone)]
pub struct SubsetConfig {
    /// Subset size per operator (the paper: 1).
    pub k: usize,
    /// Search limits for evaluating one combination on one problem.
    pub search: SearchConfig,
    /// The graded tie-break above (false: the paper's 0-1 `L_S`).
    pub graded: bool,
    /// Remember step outcomes across the combinations of one selection
    /// ([`crate::step::StepMemo`]; true, the default): each step is seeded
    /// from what it is, and a step another combination already executed on
    /// the same problem is replayed. False: each problem's search is seeded
    /// once, by the problem, and executes every step.
    pub memo: bool,
}

impl Default for SubsetConfig {
    fn default() -> Self {
        Self {
            k: 1,
            search: SearchConfig { timeout: std::time::Duration::from_secs(3), max_effort: Some(60), record_attempts: false, ..SearchConfig::default() },
            graded: false,
            memo: true,
        }
    }
}

/// Fraction of `problems` the search fails with the set's current masks
/// (with `graded`, plus the tie-break of the module doc).
/// With `max_failures = Some(m)` it stops once more than `m` problems have
/// failed and returns that count's fraction (see
/// [`metatamp_plugin_api::LearnerServices::zero_one_loss`]).
///
/// With `memos` (one [`StepMemo`] per problem, kept by the caller across the
/// combinations of a selection) every step is seeded from its key and known
/// outcomes are reused (module docs of [`crate::step`], "Step memo").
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
    graded: bool,
    planner: &mut dyn MotionPlanner,
    max_failures: Option<u64>,
    memos: Option<&[&StepMemo]>,
) -> Result<f64, LearnError> {
    let n = problems.len();
    if let Some(m) = memos
        && m.len() != n
    {
        return Err(LearnError::Setup(format!("subset loss: {} step memos for {n} problems", m.len())));
    }
    let workers = rayon::current_num_threads().min(n).max(1);
    let failed = AtomicU64::new(0);
    // Per problem, how far its failed search got (summed in problem order,
    // so the loss does not depend on which thread searched what).
    // (only when graded: the 0-1 loss needs none of it)
    let progress: Vec<Mutex<Option<f64>>> = if graded { (0..n).map(|_| Mutex::new(None)).collect() } else { Vec::new() };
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
        match solves(domain, p, set, search, planner, memos.map(|m| m[i])) {
            Ok(None) => {}
            Ok(Some(got)) => {
                if let Some(slot) = progress.get(i) {
                    *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(got);
                }
                failed.fetch_add(1, Ordering::SeqCst);
            }
            Err(e) => {
                first_error.lock().unwrap_or_else(|e| e.into_inner()).get_or_insert(e);
                return;
            }
        }
    };
    super::on_copies(set, planner, workers, &work)?;
    if let Some(e) = first_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let failed = failed.into_inner();
    let pruned = max_failures.is_some_and(|m| failed > m);
    let tie_break = if failed > 0 && !pruned && !progress.is_empty() {
        let got: f64 = progress.into_iter().filter_map(|g| g.into_inner().unwrap_or_else(|e| e.into_inner())).map(|got| got.clamp(0.0, 1.0)).sum();
        -0.5 * got / failed as f64
    } else {
        0.0
    };
    Ok((failed as f64 + tie_break) / n.max(1) as f64)
}

/// Searches `p` restricted to the set's active networks: `None` when it is
/// solved, else how far the search got (`SearchStats::progress`).
fn solves(domain: &Domain, p: &Problem, set: &mut SpecializerSet, search: &SearchConfig, planner: &mut dyn MotionPlanner, memo: Option<&StepMemo>) -> Result<Option<f64>, LearnError> {
    planner.set_seed(p.seed ^ 0x5eed);
    let cfg = SearchConfig { seed: p.seed, ..search.clone() };
    let mut strategy = LearnedStrategy { set };
    let mut s = Searcher { domain, problem: p, planner, strategy: &mut strategy, config: &cfg, stop: None };
    let out = s.run_with_memo(memo)?;
    Ok((!out.solved()).then_some(out.stats.progress))
}

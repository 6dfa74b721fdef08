//! Subset selection (SS): for each operator `a`, the size-`k` subset `ρ_a` of
//! its networks such that the single-task 0-1 loss `L_S(∪_a ρ_a; D)` (the
//! fraction of problems the search fails to solve) is least. The weights are
//! not changed; the result is the set's `active` mask.
//!
//! As in the paper's experiments the search is exhaustive over every
//! combination of subsets across operators (with `k = 1` and the tabletop's
//! 3·3·3·1 networks: 27 combinations), each evaluated by the real TAMP search
//! restricted to the subset under `SubsetConfig::search`'s (small) budget.
//! Ties — common before training, when every combination fails — are broken
//! uniformly at random with the seeded RNG, so meta-training spreads its
//! updates over the networks instead of always training the first.

use rand::RngExt;

use metatamp_plugin_api::MotionPlanner;
use metatamp_world::SeededRng;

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

/// What subset selection found.
#[derive(Debug, Clone)]
pub struct SubsetReport {
    pub masks: Vec<Vec<bool>>,
    /// `L_S` of the chosen subset on the batch.
    pub loss: f64,
    pub combinations: usize,
}

/// All size-`k` subsets of `0..n` as masks (all of them if `k >= n`).
fn subsets(n: usize, k: usize) -> Vec<Vec<bool>> {
    if k >= n {
        return vec![vec![true; n]];
    }
    let mut out = Vec::new();
    let mut idx: Vec<usize> = (0..k).collect();
    loop {
        let mut m = vec![false; n];
        for &i in &idx {
            m[i] = true;
        }
        out.push(m);
        // Next combination in lexicographic order.
        let mut i = k;
        while i > 0 && idx[i - 1] == n - k + i - 1 {
            i -= 1;
        }
        if i == 0 {
            return out;
        }
        idx[i - 1] += 1;
        for j in i..k {
            idx[j] = idx[j - 1] + 1;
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

/// SS on a batch of problems; sets and returns the chosen masks.
pub fn subset_select(
    domain: &Domain,
    problems: &[Problem],
    set: &mut SpecializerSet,
    cfg: &SubsetConfig,
    planner: &mut dyn MotionPlanner,
    rng: &mut SeededRng,
) -> Result<SubsetReport, LearnError> {
    let per_op: Vec<Vec<Vec<bool>>> = (0..set.num_operators()).map(|a| subsets(set.count(a), cfg.k.max(1))).collect();
    let total: usize = per_op.iter().map(|v| v.len()).product();
    let mut best_loss = f64::INFINITY;
    let mut best: Vec<usize> = Vec::new();
    let mut ties = 0usize;
    for c in 0..total {
        // Mixed-radix decoding of the combination index.
        let mut r = c;
        let choice: Vec<usize> = per_op
            .iter()
            .map(|v| {
                let x = r % v.len();
                r /= v.len();
                x
            })
            .collect();
        for (a, &x) in choice.iter().enumerate() {
            set.set_active(a, &per_op[a][x])?;
        }
        let l = zero_one_loss(domain, problems, set, &cfg.search, planner)?;
        // Reservoir sampling over ties: uniform among the least-loss combinations.
        if l < best_loss {
            best_loss = l;
            best = choice;
            ties = 1;
        } else if l == best_loss {
            ties += 1;
            if rng.random_range(0..ties) == 0 {
                best = choice;
            }
        }
    }
    for (a, &x) in best.iter().enumerate() {
        set.set_active(a, &per_op[a][x])?;
    }
    Ok(SubsetReport { masks: set.masks().to_vec(), loss: best_loss, combinations: total })
}

#[cfg(test)]
mod tests {
    use super::subsets;

    #[test]
    fn subsets_enumerates_combinations() {
        assert_eq!(subsets(3, 1), vec![vec![true, false, false], vec![false, true, false], vec![false, false, true]]);
        assert_eq!(subsets(4, 2).len(), 6);
        assert_eq!(subsets(2, 5), vec![vec![true, true]]);
    }
}

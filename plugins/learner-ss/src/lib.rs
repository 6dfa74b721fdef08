//! Subset selection (SS) as a learner plugin: for each operator `a`, the
//! size-`k` subset `ρ_a` of its networks such that the single-task 0-1 loss
//! `L_S(∪_a ρ_a; D)` (the fraction of a batch of problems the search fails
//! to solve) is least. The weights are not changed; the result is the
//! networks left active.
//!
//! As in the paper's experiments the search is exhaustive over every
//! combination of subsets across operators (with `k = 1` and the tabletop's
//! 3·3·3·1 networks: 27 combinations); the core evaluates each with the real
//! TAMP search restricted to the subset ([`LearnerServices::zero_one_loss`]).
//! Ties — common before training, when every combination fails — are broken
//! uniformly at random with the core's seeded RNG (reservoir sampling), so
//! meta-training spreads its updates over the networks instead of always
//! training the first.

use metatamp_plugin_api::{LearnRequest, LearnRule, LearnStats, LearnerError, LearnerServices, ProblemSplit, export_learner};

/// Plugin name, as given to `--learner`.
pub const PLUGIN_NAME: &str = "ss";

/// Combinations beyond which the exhaustive search is refused (the paper's
/// tabletop has 27; a mistyped domain with many networks would run for days).
pub const MAX_COMBINATIONS: u64 = 1 << 16;

/// All size-`k` subsets of `0..n` as masks, in lexicographic order (all of
/// `0..n` if `k >= n`).
pub fn subsets(n: usize, k: usize) -> Vec<Vec<bool>> {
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

/// SS on a batch of `n_problems` training problems with subsets of size `k`;
/// leaves the chosen subsets active.
pub fn subset_select(s: &mut dyn LearnerServices, n_problems: u64, k: u64) -> Result<LearnStats, LearnerError> {
    let k = usize::try_from(k.max(1)).unwrap_or(usize::MAX);
    let problems = (0..n_problems.max(1)).map(|_| s.sample_problem(ProblemSplit::Train)).collect::<Result<Vec<_>, _>>()?;
    let per_op: Vec<Vec<Vec<bool>>> = (0..s.num_operators()).map(|a| subsets(s.num_networks(a), k)).collect();
    if let Some(a) = per_op.iter().position(|v| v.first().is_none_or(|m| m.is_empty())) {
        return Err(LearnerError::new(format!("subset selection: operator {a} has no specializer networks")));
    }
    let total = per_op.iter().try_fold(1u64, |acc, v| acc.checked_mul(v.len() as u64)).filter(|t| *t <= MAX_COMBINATIONS).ok_or_else(|| {
        LearnerError::new(format!(
            "subset selection: more than {MAX_COMBINATIONS} combinations of size-{k} subsets ({} networks per operator); use fewer networks or a larger k",
            per_op.iter().map(|v| v.first().map_or(0, Vec::len).to_string()).collect::<Vec<_>>().join("·")
        ))
    })?;
    let mut best_loss = f64::INFINITY;
    let mut best: Vec<usize> = vec![0; per_op.len()];
    let mut ties = 0u64;
    let mut pruned = 0u64;
    let mut choice = vec![0usize; per_op.len()];
    for c in 0..total {
        // Mixed-radix decoding of the combination index.
        let mut r = c;
        for (x, v) in choice.iter_mut().zip(&per_op) {
            *x = (r % v.len() as u64) as usize;
            r /= v.len() as u64;
        }
        for (a, &x) in choice.iter().enumerate() {
            s.set_active(a, &per_op[a][x])?;
        }
        // Branch and bound: a combination that has failed more problems than
        // the best so far can neither win nor tie, so its evaluation stops
        // there. The choice and the tie draws are those of the full search.
        let n = problems.len() as f64;
        let bound = best_loss.is_finite().then(|| (best_loss * n).round() as u64);
        let l = s.zero_one_loss(&problems, bound)?;
        if bound.is_some_and(|m| l * n > m as f64 + 0.5) {
            pruned += 1;
        }
        // Reservoir sampling over ties: uniform among the least-loss combinations.
        if l < best_loss {
            best_loss = l;
            best.clone_from(&choice);
            ties = 1;
        } else if l == best_loss {
            ties += 1;
            if s.rng_below(ties) == 0 {
                best.clone_from(&choice);
            }
        }
    }
    for (a, &x) in best.iter().enumerate() {
        s.set_active(a, &per_op[a][x])?;
    }
    Ok(LearnStats { combinations: total, subset_loss: best_loss, ties, pruned, ..LearnStats::default() })
}

/// The SS learner: stateless, each call is one subset selection.
#[derive(Debug, Default, Clone, Copy)]
pub struct SubsetLearn;

impl LearnRule for SubsetLearn {
    fn name(&self) -> &str {
        PLUGIN_NAME
    }
    fn learn(&mut self, services: &mut dyn LearnerServices, request: &LearnRequest) -> Result<LearnStats, LearnerError> {
        subset_select(services, request.problems, request.subset_size)
    }
}

export_learner!(SubsetLearn, name = "ss", description = "Subset selection: per operator, the size-k subset of specializers least in single-task loss L_S, exhaustive (Chitnis et al. 2019)");

#[cfg(test)]
mod tests {
    use metatamp_plugin_api::{PlanId, PlanInfo, ProblemId};

    use super::*;

    /// Operators with 3, 2 and 1 networks; `L_S` is 0 only when operator 0
    /// uses `good` and operator 1 network 1, else 1 (so most combinations tie).
    struct Toy {
        good: Option<usize>,
        active: Vec<Vec<bool>>,
        draws: u64,
        evaluated: usize,
    }

    impl Toy {
        fn new(good: Option<usize>, draws: u64) -> Self {
            Self { good, active: vec![vec![true; 3], vec![true; 2], vec![true]], draws, evaluated: 0 }
        }
    }

    impl LearnerServices for Toy {
        fn num_operators(&self) -> usize {
            3
        }
        fn num_networks(&self, a: usize) -> usize {
            [3, 2, 1][a]
        }
        fn rng_u64(&mut self) -> u64 {
            unreachable!("SS draws ties with rng_below")
        }
        fn rng_below(&mut self, n: u64) -> u64 {
            self.draws = self.draws.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.draws >> 33) % n
        }
        fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError> {
            assert_eq!(split, ProblemSplit::Train);
            Ok(0)
        }
        fn plan_t(&mut self, _: ProblemId, _: Option<u64>, _: u64) -> Result<Option<PlanInfo>, LearnerError> {
            panic!("SS does not sample plans")
        }
        fn accumulate_gradient(&mut self, _: PlanId) -> Result<(), LearnerError> {
            panic!("SS takes no gradient steps")
        }
        fn step_optimizer(&mut self) -> Result<u64, LearnerError> {
            panic!("SS takes no gradient steps")
        }
        fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError> {
            assert_eq!(mask.len(), self.num_networks(a));
            self.active[a] = mask.to_vec();
            Ok(())
        }
        fn zero_one_loss(&mut self, problems: &[ProblemId], _: Option<u64>) -> Result<f64, LearnerError> {
            assert_eq!(problems.len(), 2);
            self.evaluated += 1;
            let best = self.good.is_some_and(|g| self.active[0][g]) && self.active[1][1];
            Ok(if best { 0.0 } else { 1.0 })
        }
    }

    fn chosen(t: &Toy) -> Vec<usize> {
        t.active.iter().map(|m| m.iter().position(|x| *x).unwrap()).collect()
    }

    #[test]
    fn the_least_loss_combination_is_chosen_after_trying_all() {
        let req = LearnRequest { iterations: 0, clock: 0, problems: 2, subset_size: 1 };
        let mut t = Toy::new(Some(2), 1);
        let st = SubsetLearn.learn(&mut t, &req).unwrap();
        assert_eq!((st.combinations, t.evaluated, st.subset_loss), (6, 6, 0.0));
        assert_eq!(chosen(&t), vec![2, 1, 0]);
        assert!(t.active.iter().all(|m| m.iter().filter(|x| **x).count() == 1));
    }

    #[test]
    fn ties_are_broken_by_the_seeded_draws() {
        let req = LearnRequest { iterations: 0, clock: 0, problems: 2, subset_size: 1 };
        let pick = |draws| {
            let mut t = Toy::new(None, draws);
            SubsetLearn.learn(&mut t, &req).unwrap();
            chosen(&t)
        };
        assert_eq!(pick(3), pick(3));
        let all: std::collections::BTreeSet<Vec<usize>> = (0..20).map(pick).collect();
        assert!(all.len() >= 3, "20 seeds chose only {all:?}");
    }

    /// Operators with 3, 3 and 2 networks; each combination fails a fixed
    /// number of 8 problems (ties included). The service honours the bound as
    /// the core does; the choice, `L_S`, the ties and the tie draws equal
    /// those of a service that evaluates every problem.
    struct Table {
        bound: bool,
        active: Vec<Vec<bool>>,
        draws: u64,
        problems_searched: u64,
    }

    impl LearnerServices for Table {
        fn num_operators(&self) -> usize {
            3
        }
        fn num_networks(&self, a: usize) -> usize {
            [3, 3, 2][a]
        }
        fn rng_u64(&mut self) -> u64 {
            unreachable!()
        }
        fn rng_below(&mut self, n: u64) -> u64 {
            self.draws = self.draws.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.draws >> 33) % n
        }
        fn sample_problem(&mut self, _: ProblemSplit) -> Result<ProblemId, LearnerError> {
            Ok(0)
        }
        fn plan_t(&mut self, _: ProblemId, _: Option<u64>, _: u64) -> Result<Option<PlanInfo>, LearnerError> {
            unreachable!()
        }
        fn accumulate_gradient(&mut self, _: PlanId) -> Result<(), LearnerError> {
            unreachable!()
        }
        fn step_optimizer(&mut self) -> Result<u64, LearnerError> {
            unreachable!()
        }
        fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError> {
            self.active[a] = mask.to_vec();
            Ok(())
        }
        fn zero_one_loss(&mut self, problems: &[ProblemId], max_failures: Option<u64>) -> Result<f64, LearnerError> {
            let c = chosen_of(&self.active);
            let fails = (c[0] * 7 + c[1] * 3 + c[2] * 5) % 4;
            // Problem i fails when i < fails (failures come first: the worst case for pruning).
            let mut failed = 0;
            for i in 0..problems.len() as u64 {
                if self.bound && max_failures.is_some_and(|m| failed > m) {
                    break;
                }
                self.problems_searched += 1;
                failed += u64::from(i < fails);
            }
            Ok(failed as f64 / problems.len() as f64)
        }
    }

    fn chosen_of(active: &[Vec<bool>]) -> [u64; 3] {
        let p = |m: &Vec<bool>| m.iter().position(|x| *x).unwrap() as u64;
        [p(&active[0]), p(&active[1]), p(&active[2])]
    }

    #[test]
    fn stopping_hopeless_combinations_early_changes_no_choice() {
        let req = LearnRequest { iterations: 0, clock: 0, problems: 8, subset_size: 1 };
        for draws in 0..20 {
            let run = |bound| {
                let mut t = Table { bound, active: vec![vec![true; 3], vec![true; 3], vec![true; 2]], draws, problems_searched: 0 };
                let st = SubsetLearn.learn(&mut t, &req).unwrap();
                (chosen_of(&t.active), st.subset_loss, st.ties, t.draws, st.pruned, t.problems_searched)
            };
            let (full, bounded) = (run(false), run(true));
            assert_eq!((full.0, full.1, full.2, full.3), (bounded.0, bounded.1, bounded.2, bounded.3), "seed {draws}");
            assert!(bounded.4 > 0 && bounded.5 < full.5, "seed {draws}: pruned {} searched {} of {}", bounded.4, bounded.5, full.5);
        }
    }

    #[test]
    fn subsets_enumerates_combinations() {
        assert_eq!(subsets(3, 1), vec![vec![true, false, false], vec![false, true, false], vec![false, false, true]]);
        assert_eq!(subsets(4, 2).len(), 6);
        assert_eq!(subsets(2, 5), vec![vec![true, true]]);
    }
}

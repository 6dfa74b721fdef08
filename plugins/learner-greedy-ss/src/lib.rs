//! Greedy subset selection (`greedy_ss`): a third learner, written only
//! against the plugin API (`metatamp-plugin-api`), with no change to the
//! core. It chooses the same thing as SS, for each operator `a` a size-`k`
//! subset `ρ_a` of its networks with small single-task 0-1 loss
//! `L_S(∪_a ρ_a; D)`, but by coordinate descent instead of exhaustively
//! (the paper: "there are many strategies for finding such a set"):
//!
//! ```text
//! ρ_a ← one network drawn at random, for every a
//! for a in operators (one pass):
//!     ρ_a ← ∅
//!     repeat k times: add to ρ_a the network n ∉ ρ_a that minimises L_S(ρ_a ∪ {n}, ρ_others)
//! ```
//!
//! With `k = 1` and the tabletop's 3·3·3·1 networks that is 3 + 3 + 3 = 9
//! evaluations of `L_S` (an operator with at most `k` networks keeps them
//! all and costs none) where SS makes 27; it may miss a combination whose
//! parts only help together. Ties are broken uniformly with the core's seeded
//! RNG (reservoir sampling), and a candidate stops being evaluated once it
//! has failed more problems than the best candidate of its decision (the
//! core's bound on `zero_one_loss`).
//!
//! The weights are not changed; in MetaLearn the core's outer step trains the
//! chosen networks, as with SS.

use metatamp_plugin_api::{LearnRequest, LearnRule, LearnStats, LearnerError, LearnerServices, ProblemSplit, export_learner};

/// Plugin name, as given to `--learner`.
pub const PLUGIN_NAME: &str = "greedy_ss";

/// Greedy selection on a batch of `n_problems` training problems, `k`
/// networks per operator; leaves the chosen subsets active.
///
/// `LearnStats`: `combinations` counts the `L_S` evaluations, `subset_loss`
/// is `L_S` of the final choice, `ties` the candidates tied at the last
/// decision (1: unique), `pruned` the candidates stopped by the bound.
pub fn greedy_select(s: &mut dyn LearnerServices, n_problems: u64, k: u64) -> Result<LearnStats, LearnerError> {
    let k = usize::try_from(k.max(1)).unwrap_or(usize::MAX);
    let problems = (0..n_problems.max(1)).map(|_| s.sample_problem(ProblemSplit::Train)).collect::<Result<Vec<_>, _>>()?;
    let n = problems.len() as f64;
    let sizes: Vec<usize> = (0..s.num_operators()).map(|a| s.num_networks(a)).collect();
    if let Some(a) = sizes.iter().position(|&c| c == 0) {
        return Err(LearnerError::new(format!("greedy subset selection: operator {a} has no specializer networks")));
    }
    // Every operator starts at one network drawn at random.
    let mut masks: Vec<Vec<bool>> = sizes.iter().map(|&c| vec![false; c]).collect();
    for (a, m) in masks.iter_mut().enumerate() {
        m[s.rng_below(sizes[a] as u64) as usize] = true;
        s.set_active(a, m)?;
    }
    let mut stats = LearnStats { ties: 1, ..LearnStats::default() };
    let mut current = f64::NAN; // L_S of the current masks, once measured
    for a in 0..sizes.len() {
        if sizes[a] <= k {
            masks[a] = vec![true; sizes[a]];
            s.set_active(a, &masks[a])?;
            continue;
        }
        let mut chosen = vec![false; sizes[a]];
        for _ in 0..k {
            let mut best: Option<(f64, usize)> = None;
            let mut ties = 0u64;
            for cand in (0..sizes[a]).filter(|&c| !chosen[c]) {
                let mut m = chosen.clone();
                m[cand] = true;
                s.set_active(a, &m)?;
                let bound = best.map(|(l, _)| (l * n).round() as u64);
                let l = s.zero_one_loss(&problems, bound)?;
                stats.combinations += 1;
                if bound.is_some_and(|b| l * n > b as f64 + 0.5) {
                    stats.pruned += 1;
                }
                match best {
                    Some((bl, _)) if l > bl => {}
                    Some((bl, _)) if l == bl => {
                        ties += 1;
                        if s.rng_below(ties) == 0 {
                            best = Some((l, cand));
                        }
                    }
                    _ => {
                        best = Some((l, cand));
                        ties = 1;
                    }
                }
            }
            let (l, c) = best.expect("sizes[a] > k leaves a candidate");
            chosen[c] = true;
            current = l;
            stats.ties = ties;
        }
        masks[a] = chosen;
        s.set_active(a, &masks[a])?;
    }
    if current.is_nan() {
        // Every operator kept all its networks: measure the one choice there is.
        current = s.zero_one_loss(&problems, None)?;
        stats.combinations += 1;
    }
    stats.subset_loss = current;
    Ok(stats)
}

/// The greedy SS learner: stateless, each call is one selection.
#[derive(Debug, Default, Clone, Copy)]
pub struct GreedySubsetLearn;

impl LearnRule for GreedySubsetLearn {
    fn name(&self) -> &str {
        PLUGIN_NAME
    }
    fn learn(&mut self, services: &mut dyn LearnerServices, request: &LearnRequest) -> Result<LearnStats, LearnerError> {
        greedy_select(services, request.problems, request.subset_size)
    }
}

export_learner!(
    GreedySubsetLearn,
    name = "greedy_ss",
    description = "Greedy subset selection: per operator in turn, the k specializers least in L_S with the others fixed (coordinate descent; SS tries every combination)"
);

#[cfg(test)]
mod tests {
    use metatamp_plugin_api::{PlanId, PlanInfo, ProblemId};

    use super::*;

    /// Operators with 3, 3, 3 and 1 networks over 8 problems; problem `i`
    /// fails unless the active networks score at least `i`, where a network's
    /// score is fixed per operator (`good[a][n]`), so the loss is separable
    /// and the best combination is the per-operator best. Counts the problems
    /// searched, honouring the bound as the core does.
    struct Separable {
        good: [[u64; 3]; 4],
        active: Vec<Vec<bool>>,
        draws: u64,
        evaluations: u64,
        searched: u64,
        bound: bool,
    }

    impl Separable {
        fn new(good: [[u64; 3]; 4], draws: u64, bound: bool) -> Self {
            Self { good, active: vec![vec![true; 3], vec![true; 3], vec![true; 3], vec![true]], draws, evaluations: 0, searched: 0, bound }
        }
        fn chosen(&self) -> Vec<Vec<usize>> {
            self.active.iter().map(|m| m.iter().enumerate().filter(|(_, b)| **b).map(|(i, _)| i).collect()).collect()
        }
    }

    impl LearnerServices for Separable {
        fn num_operators(&self) -> usize {
            4
        }
        fn num_networks(&self, a: usize) -> usize {
            [3, 3, 3, 1].get(a).copied().unwrap_or(0)
        }
        fn rng_u64(&mut self) -> u64 {
            unreachable!("greedy SS draws with rng_below")
        }
        fn rng_below(&mut self, n: u64) -> u64 {
            self.draws = self.draws.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.draws >> 33) % n.max(1)
        }
        fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError> {
            assert_eq!(split, ProblemSplit::Train);
            Ok(0)
        }
        fn plan_t(&mut self, _: ProblemId, _: Option<u64>, _: u64) -> Result<Option<PlanInfo>, LearnerError> {
            panic!("greedy SS does not sample plans")
        }
        fn accumulate_gradient(&mut self, _: PlanId) -> Result<(), LearnerError> {
            panic!("greedy SS takes no gradient steps")
        }
        fn step_optimizer(&mut self) -> Result<u64, LearnerError> {
            panic!("greedy SS takes no gradient steps")
        }
        fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError> {
            assert_eq!(mask.len(), self.num_networks(a));
            assert!(mask.iter().any(|b| *b), "operator {a} left with no network");
            self.active[a] = mask.to_vec();
            Ok(())
        }
        fn zero_one_loss(&mut self, problems: &[ProblemId], max_failures: Option<u64>) -> Result<f64, LearnerError> {
            self.evaluations += 1;
            // Each operator contributes its best active network's score.
            let score: u64 = self.active.iter().enumerate().take(3).map(|(a, m)| (0..3).filter(|&n| m[n]).map(|n| self.good[a][n]).max().unwrap()).sum();
            let mut failed = 0;
            for i in 0..problems.len() as u64 {
                if self.bound && max_failures.is_some_and(|m| failed > m) {
                    break;
                }
                self.searched += 1;
                failed += u64::from(score < i);
            }
            Ok(failed as f64 / problems.len() as f64)
        }
    }

    fn req(k: u64) -> LearnRequest {
        LearnRequest { iterations: 0, clock: 0, problems: 8, subset_size: k }
    }

    #[test]
    fn a_separable_loss_gets_the_best_combination_in_nine_evaluations() {
        let good = [[0, 2, 1], [1, 0, 2], [2, 1, 0], [0, 0, 0]];
        for draws in 0..10 {
            let mut t = Separable::new(good, draws, true);
            let st = GreedySubsetLearn.learn(&mut t, &req(1)).unwrap();
            assert_eq!(t.chosen(), vec![vec![1], vec![2], vec![0], vec![0]], "seed {draws}");
            assert_eq!((st.combinations, t.evaluations), (9, 9), "SS would make 27");
            // score 6 fails problem 7 only
            assert_eq!(st.subset_loss, 1.0 / 8.0);
            assert_eq!(st.ties, 1);
        }
    }

    #[test]
    fn the_bound_saves_searches_and_changes_no_choice() {
        let good = [[2, 0, 1], [0, 1, 2], [1, 2, 0], [0, 0, 0]];
        for draws in 0..10 {
            let run = |bound| {
                let mut t = Separable::new(good, draws, bound);
                let st = GreedySubsetLearn.learn(&mut t, &req(1)).unwrap();
                (t.chosen(), st.subset_loss, st.ties, t.draws, st.pruned, t.searched)
            };
            let (full, bounded) = (run(false), run(true));
            assert_eq!((&full.0, full.1, full.2, full.3), (&bounded.0, bounded.1, bounded.2, bounded.3), "seed {draws}");
            assert!(bounded.4 > 0 && bounded.5 < full.5, "seed {draws}: pruned {} searched {} of {}", bounded.4, bounded.5, full.5);
        }
    }

    #[test]
    fn ties_are_broken_by_the_seeded_draws_and_k_two_keeps_two() {
        let flat = [[0; 3]; 4];
        let pick = |draws| {
            let mut t = Separable::new(flat, draws, true);
            GreedySubsetLearn.learn(&mut t, &req(1)).unwrap();
            t.chosen()
        };
        assert_eq!(pick(3), pick(3));
        let all: std::collections::BTreeSet<_> = (0..20).map(pick).collect();
        assert!(all.len() >= 3, "20 seeds chose only {all:?}");
        let mut t = Separable::new([[0, 2, 1], [1, 0, 2], [2, 1, 0], [0, 0, 0]], 1, true);
        let st = GreedySubsetLearn.learn(&mut t, &req(2)).unwrap();
        // Each operator keeps its best network plus one of the two that tie
        // for the second place (a network's score counts once, the best).
        let c = t.chosen();
        for (a, best) in [1, 2, 0].into_iter().enumerate() {
            assert!(c[a].len() == 2 && c[a].contains(&best), "operator {a}: {c:?}");
        }
        assert_eq!(c[3], vec![0]);
        assert_eq!(st.combinations, 3 * (3 + 2));
    }

    #[test]
    fn an_operator_without_networks_is_an_error() {
        struct Empty;
        impl LearnerServices for Empty {
            fn num_operators(&self) -> usize {
                1
            }
            fn num_networks(&self, _: usize) -> usize {
                0
            }
            fn rng_u64(&mut self) -> u64 {
                0
            }
            fn rng_below(&mut self, _: u64) -> u64 {
                0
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
            fn set_active(&mut self, _: usize, _: &[bool]) -> Result<(), LearnerError> {
                unreachable!()
            }
            fn zero_one_loss(&mut self, _: &[ProblemId], _: Option<u64>) -> Result<f64, LearnerError> {
                unreachable!()
            }
        }
        let e = GreedySubsetLearn.learn(&mut Empty, &req(1)).unwrap_err();
        assert!(e.message.contains("operator 0 has no specializer networks"), "{}", e.message);
    }
}

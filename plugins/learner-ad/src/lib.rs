//! `AD-Learn(A, D, Σ(W), n_iters, n_plans)`, the paper's alternating descent,
//! as a learner plugin:
//!
//! ```text
//! for t = 1..n_iters:
//!     (I, G) ~ D;  π ← PlanT(A, I, G, Σ(W), t, n_plans);  W ← W − α ∇_W L_τ(W; I, G, π)
//! ```
//!
//! Only the rule lives here; the core does the planning ([`LearnerServices`]).
//! Batches (the paper: 32) are the core's: every step of the sampled plan is
//! one sample `(features, ∂L_τ/∂y)` for the network that chose it, each
//! network has its own buffer and takes one Adam step on the mean gradient
//! when its buffer is full, so every sample in a buffer was computed at the
//! current weights. The buffers are flushed (a last, smaller step) at the end
//! of each call, so a short inner loop of MetaLearn still moves the weights.
//!
//! Temperature: iteration `k` runs PlanT at clock `t = request.clock + k`,
//! so annealing (`T(t) = T0 / (1 + t/τ)` in the core) continues across calls.

use metatamp_plugin_api::{LearnRequest, LearnRule, LearnStats, LearnerError, LearnerServices, ProblemSplit, export_learner};

/// Plugin name, as given to `--learner`.
pub const PLUGIN_NAME: &str = "ad";

/// `AD-Learn` for `n_iters` iterations from temperature clock `t0`.
pub fn ad_learn(s: &mut dyn LearnerServices, n_iters: u64, t0: u64) -> Result<LearnStats, LearnerError> {
    let mut stats = LearnStats { mean_loss: f64::NAN, ..LearnStats::default() };
    let mut total = 0.0;
    for k in 0..n_iters {
        let problem = s.sample_problem(ProblemSplit::Train)?;
        let seed = s.rng_u64();
        stats.iterations += 1;
        let Some(pi) = s.plan_t(problem, Some(t0 + k), seed)? else {
            stats.skipped += 1;
            continue;
        };
        stats.reinitialized += pi.reinitialized;
        if pi.complete {
            stats.feasible += 1;
        } else {
            stats.partial += 1;
        }
        total += pi.loss;
        s.accumulate_gradient(pi.plan)?;
    }
    stats.adam_steps = s.step_optimizer()?;
    let used = stats.feasible + stats.partial;
    if used > 0 {
        stats.mean_loss = total / used as f64;
    }
    Ok(stats)
}

/// The AD learner: stateless, each call is one `AD-Learn`.
#[derive(Debug, Default, Clone, Copy)]
pub struct AdLearn;

impl LearnRule for AdLearn {
    fn name(&self) -> &str {
        PLUGIN_NAME
    }
    fn learn(&mut self, services: &mut dyn LearnerServices, request: &LearnRequest) -> Result<LearnStats, LearnerError> {
        ad_learn(services, request.iterations, request.clock)
    }
}

export_learner!(AdLearn, name = "ad", description = "AD-Learn: alternating descent on the trajectory loss of PlanT samples (Chitnis et al. 2019)");

#[cfg(test)]
mod tests {
    use metatamp_plugin_api::{PlanId, PlanInfo, ProblemId};

    use super::*;

    /// Services that record what the rule asked for; PlanT fails on odd
    /// problems and returns a partial plan on every third one.
    #[derive(Default)]
    struct Record {
        problems: u64,
        clocks: Vec<Option<u64>>,
        accumulated: Vec<PlanId>,
        flushes: usize,
    }

    impl LearnerServices for Record {
        fn num_operators(&self) -> usize {
            1
        }
        fn num_networks(&self, _: usize) -> usize {
            1
        }
        fn rng_u64(&mut self) -> u64 {
            42
        }
        fn rng_below(&mut self, _: u64) -> u64 {
            0
        }
        fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError> {
            assert_eq!(split, ProblemSplit::Train, "AD-Learn draws from D^train");
            self.problems += 1;
            Ok(self.problems - 1)
        }
        fn plan_t(&mut self, problem: ProblemId, clock: Option<u64>, seed: u64) -> Result<Option<PlanInfo>, LearnerError> {
            assert_eq!(seed, 42);
            self.clocks.push(clock);
            Ok(problem.is_multiple_of(2).then_some(PlanInfo { plan: 100 + problem, complete: !problem.is_multiple_of(3), steps: 4, loss: problem as f64, scored: 1, reinitialized: 1 }))
        }
        fn accumulate_gradient(&mut self, plan: PlanId) -> Result<(), LearnerError> {
            assert_eq!(self.flushes, 0, "accumulated after the flush");
            self.accumulated.push(plan);
            Ok(())
        }
        fn step_optimizer(&mut self) -> Result<u64, LearnerError> {
            self.flushes += 1;
            Ok(7)
        }
        fn set_active(&mut self, _: usize, _: &[bool]) -> Result<(), LearnerError> {
            panic!("AD-Learn does not select subsets")
        }
        fn zero_one_loss(&mut self, _: &[ProblemId], _: Option<u64>) -> Result<f64, LearnerError> {
            panic!("AD-Learn does not measure L_S")
        }
    }

    #[test]
    fn each_iteration_samples_plans_at_the_next_clock_and_steps_on_its_gradient() {
        let mut s = Record::default();
        let st = AdLearn.learn(&mut s, &LearnRequest { iterations: 5, clock: 10, problems: 0, subset_size: 1 }).unwrap();
        assert_eq!(s.clocks, (10..15).map(Some).collect::<Vec<_>>());
        // Problems 0, 2, 4 have plans (0 partial); 1, 3 are skipped.
        assert_eq!(s.accumulated, vec![100, 102, 104]);
        assert_eq!((st.iterations, st.feasible, st.partial, st.skipped, st.reinitialized), (5, 2, 1, 2, 3));
        assert_eq!(st.mean_loss, 2.0);
        assert_eq!((s.flushes, st.adam_steps), (1, 7));
        let none = AdLearn.learn(&mut Record::default(), &LearnRequest { iterations: 0, clock: 0, problems: 0, subset_size: 1 }).unwrap();
        assert!(none.mean_loss.is_nan() && none.iterations == 0);
    }
}

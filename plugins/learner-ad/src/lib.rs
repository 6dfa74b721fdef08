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
        s.ad_accumulate(pi.plan)?;
    }
    stats.adam_steps = s.ad_flush()?;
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

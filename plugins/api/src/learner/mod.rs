//! Learner extension point: the paper's single-task `Learn` (AD-Learn, subset
//! selection) as a plugin.
//!
//! The split follows the paper's "Algorithms" section: the *planning
//! services* — drawing problems from a task's distribution `D`, `PlanT`,
//! `L_τ` and its gradient with the per-network batches of 32, the search
//! behind the single-task loss `L_S` — need the domain script, the TAMP
//! search, the motion planner and the specializer networks, so they stay in
//! the core, which implements [`LearnerServices`]. A learner implements only
//! the *rule* on top of them ([`LearnRule`]): AD's loop over PlanT samples and
//! gradient steps, SS's search over subsets. Problems and plans stay in the
//! core; the learner sees them as ids and numbers.
//!
//! Determinism: the learner draws its randomness from the core's seeded RNG
//! ([`LearnerServices::rng_u64`], [`LearnerServices::rng_below`]), so the same
//! seed gives the same result whether the rule runs in process (the plugin
//! crate as an rlib) or through the library boundary.
//!
//! Across the boundary the two traits become [`LearnerVTable`] (exported by
//! the plugin with [`export_learner!`](crate::export_learner)) and [`LearnerServicesFfi`] (callbacks
//! into the core with an opaque context); every fallible call returns a
//! status code with an error buffer, and panics are caught on both sides.
//!
//! The module has four rooms: the Rust interface (this file), the C structs
//! (`ffi.rs`), the host side's services as callbacks and the adapter
//! (`host.rs`), and the plugin side's exporter (`export.rs`).

mod export;
mod ffi;
mod host;

pub use export::*;
pub use ffi::*;
pub use host::*;

// ---------------------------------------------------------------------------
// Rust-side interface
// ---------------------------------------------------------------------------

/// Which half of a task's problem distribution to draw from (the paper's
/// `D^train` / `D^test`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProblemSplit {
    Train = 0,
    Test = 1,
}

impl ProblemSplit {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Train),
            1 => Some(Self::Test),
            _ => None,
        }
    }
}

/// A problem drawn by [`LearnerServices::sample_problem`], valid for the
/// rest of the `learn` call.
pub type ProblemId = u64;
/// A plan returned by [`LearnerServices::plan_t`], valid for the rest of the
/// `learn` call.
pub type PlanId = u64;

/// What `PlanT` returned (the plan itself stays in the core).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanInfo {
    pub plan: PlanId,
    /// Every step executed: the plan is motion-feasible. Otherwise it is the
    /// longest executed prefix, whose `L_τ` still carries gradient.
    pub complete: bool,
    /// Steps in the (possibly partial) plan.
    pub steps: u64,
    /// `L_τ(W; I, G, π)`.
    pub loss: f64,
    /// Feasible plans PlanT scored before sampling this one.
    pub scored: u64,
    /// Networks PlanT re-initialised ("randomly initialize more specializers").
    pub reinitialized: u64,
}

/// What the core asks of one `Learn` call. Every learner gets the same
/// request, with every field filled, and uses the fields its rule needs (AD
/// the iterations and clock, SS the problems and subset size; a new rule
/// any of them).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LearnRequest {
    /// Gradient iterations the call may take (one PlanT sample each): at
    /// deployment, enough that every network sees its batches of training
    /// data; in MetaLearn's inner loop, `--inner-iters`.
    pub iterations: u64,
    /// PlanT's temperature clock `t` at the first iteration (so that
    /// annealing continues across calls).
    pub clock: u64,
    /// Problems in one batch for a batch loss such as `L_S`.
    pub problems: u64,
    /// Networks to keep active per operator, for a rule that selects
    /// (the paper's `k`: 1).
    pub subset_size: u64,
}

/// What one `Learn` call did. Fields a rule does not use stay at their
/// [`Default`] (0, or NaN for the losses).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnStats {
    /// AD-Learn iterations run.
    pub iterations: u64,
    /// PlanT returned a motion-feasible plan.
    pub feasible: u64,
    /// PlanT returned only a prefix.
    pub partial: u64,
    /// PlanT returned nothing (iteration skipped).
    pub skipped: u64,
    /// Mean `L_τ` of the sampled plans (NaN: none).
    pub mean_loss: f64,
    /// Optimiser steps taken through the gradient buffers.
    pub adam_steps: u64,
    /// Networks PlanT re-initialised.
    pub reinitialized: u64,
    /// SS: subset combinations evaluated.
    pub combinations: u64,
    /// SS: `L_S` of the chosen subset (NaN: none chosen).
    pub subset_loss: f64,
    /// SS: combinations that tied at the least `L_S` (1: the best subset
    /// was unique).
    pub ties: u64,
    /// SS: combinations that failed more problems than the best one before
    /// them, so they could neither win nor tie: the core's `zero_one_loss`
    /// stops evaluating such a combination at its first failure past the bound.
    pub pruned: u64,
}

impl Default for LearnStats {
    fn default() -> Self {
        Self {
            iterations: 0,
            feasible: 0,
            partial: 0,
            skipped: 0,
            mean_loss: f64::NAN,
            adam_steps: 0,
            reinitialized: 0,
            combinations: 0,
            subset_loss: f64::NAN,
            ties: 0,
            pruned: 0,
        }
    }
}

/// Why a learner or a service failed. The message says what and where; the
/// core keeps the typed error behind a failed service and reports that.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LearnerError {
    pub message: String,
}

impl LearnerError {
    pub fn new(message: impl Into<String>) -> Self {
        Self { message: message.into() }
    }
}

impl std::fmt::Display for LearnerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for LearnerError {}

/// The planning services the core offers a learner (see the module docs).
pub trait LearnerServices {
    /// Operators of the domain (`a` ranges over `0..num_operators()`).
    fn num_operators(&self) -> usize;
    /// Specializer networks of operator `a` (0 for an unknown operator).
    fn num_networks(&self, a: usize) -> usize;
    /// A uniform 64-bit draw from the core's seeded RNG.
    fn rng_u64(&mut self) -> u64;
    /// A uniform draw from `0..n` (`n >= 1`; 0 is treated as 1) from the
    /// core's seeded RNG.
    fn rng_below(&mut self, n: u64) -> u64;
    /// Draws `(I, G)` from the task's distribution.
    fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError>;
    /// `PlanT(A, I, G, Σ(W), t, n_plans)` with temperature clock `t`
    /// (`None`: the paper's `t = ∞`, the least-loss plan) and the plan
    /// sampler seeded by `seed`. `None` when no step of any drawn plan could
    /// be executed.
    fn plan_t(&mut self, problem: ProblemId, clock: Option<u64>, seed: u64) -> Result<Option<PlanInfo>, LearnerError>;
    /// Adds the plan's `∇_W L_τ` step samples to the per-network gradient
    /// buffers and takes an optimiser step on every network whose buffer is
    /// full (the batch size is the core's setting). Consumes the plan.
    fn accumulate_gradient(&mut self, plan: PlanId) -> Result<(), LearnerError>;
    /// Steps every non-empty buffer; returns the optimiser steps taken
    /// through the buffers during this `learn` call.
    fn step_optimizer(&mut self) -> Result<u64, LearnerError>;
    /// Restricts operator `a` to the networks where `mask` is true (at least one).
    fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError>;
    /// The single-task 0-1 loss `L_S` with the current masks: the fraction of
    /// `problems` the TAMP search fails to solve under the core's budget.
    /// With `max_failures = Some(m)` the problems are searched in order and
    /// the evaluation stops as soon as more than `m` have failed; the value
    /// returned is then that count over `problems.len()`, which is above
    /// `m / problems.len()` (a lower bound on the full `L_S`).
    fn zero_one_loss(&mut self, problems: &[ProblemId], max_failures: Option<u64>) -> Result<f64, LearnerError>;
}

/// A single-task learner `Learn(A, D, Σ(W))`: the rule, on top of the core's
/// services. In process it is the plugin crate's type; across the library
/// boundary, [`PluginLearner`].
pub trait LearnRule: Send {
    /// The learner's name (`ad`, `ss`, `greedy_ss`, or a third party's), as
    /// given to `--learner` and recorded in checkpoints: lowercase letters,
    /// digits and `_`.
    fn name(&self) -> &str;
    fn learn(&mut self, services: &mut dyn LearnerServices, request: &LearnRequest) -> Result<LearnStats, LearnerError>;
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// Services over a fixed script of answers, counting calls.
    struct Fake {
        rng: u64,
        active: Vec<Vec<bool>>,
        accumulated: Vec<PlanId>,
        fail_plan_t: bool,
    }

    impl LearnerServices for Fake {
        fn num_operators(&self) -> usize {
            2
        }
        fn num_networks(&self, a: usize) -> usize {
            [3, 1].get(a).copied().unwrap_or(0)
        }
        fn rng_u64(&mut self) -> u64 {
            self.rng += 1;
            self.rng
        }
        fn rng_below(&mut self, n: u64) -> u64 {
            self.rng_u64() % n.max(1)
        }
        fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError> {
            Ok(10 + split as u64)
        }
        fn plan_t(&mut self, problem: ProblemId, clock: Option<u64>, seed: u64) -> Result<Option<PlanInfo>, LearnerError> {
            if self.fail_plan_t {
                return Err(LearnerError::new("script error at tabletop.rhai:3:7"));
            }
            Ok(clock.map(|t| PlanInfo { plan: problem * 100 + t, complete: seed.is_multiple_of(2), steps: 4, loss: 0.5, scored: 2, reinitialized: 0 }))
        }
        fn accumulate_gradient(&mut self, plan: PlanId) -> Result<(), LearnerError> {
            self.accumulated.push(plan);
            Ok(())
        }
        fn step_optimizer(&mut self) -> Result<u64, LearnerError> {
            Ok(self.accumulated.len() as u64)
        }
        fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError> {
            if !mask.iter().any(|m| *m) {
                return Err(LearnerError::new("empty mask"));
            }
            self.active[a] = mask.to_vec();
            Ok(())
        }
        fn zero_one_loss(&mut self, problems: &[ProblemId], _: Option<u64>) -> Result<f64, LearnerError> {
            Ok(if self.active[0][1] { 0.0 } else { problems.len() as f64 })
        }
    }

    /// A rule exercising every service; panics on request.
    #[derive(Default)]
    struct Probe;

    impl LearnRule for Probe {
        fn name(&self) -> &str {
            "probe"
        }
        fn learn(&mut self, s: &mut dyn LearnerServices, r: &LearnRequest) -> Result<LearnStats, LearnerError> {
            if r.iterations == 99 {
                panic!("rule exploded");
            }
            let mut st = LearnStats::default();
            for k in 0..r.iterations {
                let p = s.sample_problem(ProblemSplit::Test)?;
                let seed = s.rng_u64();
                let clock = if k == 0 { None } else { Some(r.clock + k) };
                match s.plan_t(p, clock, seed)? {
                    None => st.skipped += 1,
                    Some(pi) => {
                        st.feasible += u64::from(pi.complete);
                        st.partial += u64::from(!pi.complete);
                        s.accumulate_gradient(pi.plan)?;
                    }
                }
            }
            st.adam_steps = s.step_optimizer()?;
            s.set_active(0, &[false, true, false])?;
            st.subset_loss = s.zero_one_loss(&[1, 2, 3], None)?;
            st.combinations = (s.num_operators() * 10 + s.num_networks(0)) as u64 + s.rng_below(1);
            Ok(st)
        }
    }

    static PROBE: LearnerVTable = LearnerVTable {
        create: learner_ffi_create::<Probe>,
        destroy: learner_ffi_destroy,
        learn: learner_ffi_learn,
    };

    fn fake() -> Fake {
        Fake { rng: 0, active: vec![vec![true; 3], vec![true]], accumulated: Vec::new(), fail_plan_t: false }
    }

    #[test]
    fn the_plugin_adapter_gives_what_the_rule_gives_in_process() {
        let req = LearnRequest { iterations: 3, clock: 7, problems: 0, subset_size: 1 };
        let mut direct = fake();
        let a = Probe.learn(&mut direct, &req).unwrap();
        let keep: Arc<dyn std::any::Any + Send + Sync> = Arc::new(());
        // SAFETY: a static vtable in this binary.
        let mut l = unsafe { PluginLearner::create("probe", &PROBE, keep) }.unwrap();
        let mut through = fake();
        let b = l.learn(&mut through, &req).unwrap();
        assert_eq!((a.feasible, a.partial, a.skipped, a.adam_steps, a.combinations), (b.feasible, b.partial, b.skipped, b.adam_steps, b.combinations));
        assert_eq!(a.subset_loss, 0.0);
        assert_eq!(b.subset_loss, 0.0);
        assert_eq!(direct.accumulated, through.accumulated);
        assert_eq!(through.accumulated, vec![11 * 100 + 8, 11 * 100 + 9]);
        assert_eq!(through.active[0], vec![false, true, false]);
        assert_eq!(b.skipped, 1, "t = ∞ must cross as None");
        assert_eq!(b.combinations, 23);
    }

    #[test]
    fn errors_and_panics_cross_the_boundary_as_errors() {
        let keep: Arc<dyn std::any::Any + Send + Sync> = Arc::new(());
        // SAFETY: a static vtable in this binary.
        let mut l = unsafe { PluginLearner::create("probe", &PROBE, keep) }.unwrap();
        let mut f = fake();
        f.fail_plan_t = true;
        let req = LearnRequest { iterations: 1, clock: 0, problems: 0, subset_size: 1 };
        let e = l.learn(&mut f, &req).unwrap_err();
        assert_eq!(e.message, "script error at tabletop.rhai:3:7");
        let e = l.learn(&mut fake(), &LearnRequest { iterations: 99, ..req }).unwrap_err();
        assert!(e.message.contains("learner panicked") && e.message.contains("rule exploded"), "{e}");
        // The learner is still usable after a caught panic.
        assert!(l.learn(&mut fake(), &LearnRequest { iterations: 0, ..req }).is_ok());
    }
}


//! The planning services a learner plugin builds its rule on
//! ([`metatamp_plugin_api::LearnerServices`]): problems drawn from a task's
//! distribution, `PlanT`, `L_τ`'s gradient through the per-network batches
//! ([`GradBuffer`]), and the search-based single-task loss `L_S`.
//!
//! One [`CoreServices`] serves one `Learn` call on one set `Σ(W)`. Problems
//! and plans live here and cross to the learner as ids. Every random choice
//! — the learner's included — comes from the one seeded RNG it borrows, in
//! the order the learner asks, so the same seed gives the same weights
//! whether the rule runs in process or as a plugin.
//!
//! A service that fails keeps its typed [`LearnError`] (a script error with
//! its position, a backend error) and hands the learner only its message;
//! [`CoreServices::run`] returns the typed error when the learner gives up
//! because of it.

use rand::{RngExt, SeedableRng};

use metatamp_plugin_api::MotionPlanner;
use metatamp_plugin_api::learner::{LearnRequest, LearnRule, LearnStats, LearnerError, LearnerServices, PlanId, PlanInfo, ProblemId, ProblemSplit};
use metatamp_world::SeededRng;

use super::ad::{AdConfig, GradBuffer, TaskData};
use super::plan_t::{SampledPlan, plan_t};
use super::specializers::SpecializerSet;
use super::subset::{SubsetConfig, zero_one_loss};
use super::LearnError;
use crate::domain::Domain;
use crate::problem::Problem;
use crate::step::StepMemo;

/// [`LearnerServices`] over a domain, one task's data and a specializer set.
pub struct CoreServices<'a> {
    domain: &'a Domain,
    train: TaskData,
    test: TaskData,
    set: &'a mut SpecializerSet,
    planner: &'a mut dyn MotionPlanner,
    rng: &'a mut SeededRng,
    ad: &'a AdConfig,
    subset: &'a SubsetConfig,
    problems: Vec<Problem>,
    /// Per problem, its step memo for `L_S`'s searches (`SubsetConfig::memo`):
    /// one selection's combinations share it.
    memos: Vec<StepMemo>,
    /// `None` once accumulated.
    plans: Vec<Option<SampledPlan>>,
    buffer: GradBuffer,
    /// The first typed error behind a failed service.
    failure: Option<LearnError>,
}

impl<'a> CoreServices<'a> {
    /// Services for learning on `tasks` (problems of `n_objects` objects:
    /// the set's) with PlanT, batch and Adam settings from `ad` and the
    /// `L_S` search budget from `subset`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        domain: &'a Domain,
        tasks: &[String],
        set: &'a mut SpecializerSet,
        ad: &'a AdConfig,
        subset: &'a SubsetConfig,
        planner: &'a mut dyn MotionPlanner,
        rng: &'a mut SeededRng,
    ) -> Self {
        let n_objects = set.n_objects;
        Self {
            domain,
            train: TaskData { tasks: tasks.to_vec(), n_objects, test: false },
            test: TaskData { tasks: tasks.to_vec(), n_objects, test: true },
            set,
            planner,
            rng,
            ad,
            subset,
            problems: Vec::new(),
            memos: Vec::new(),
            plans: Vec::new(),
            buffer: GradBuffer::new(),
            failure: None,
        }
    }

    /// Runs `rule` on these services. An error the learner returns because a
    /// service failed is that service's typed error.
    pub fn run(mut self, rule: &mut dyn LearnRule, request: &LearnRequest) -> Result<LearnStats, LearnError> {
        match rule.learn(&mut self, request) {
            Ok(stats) => Ok(stats),
            Err(e) => Err(self.failure.take().unwrap_or_else(|| LearnError::Learner { learner: rule.name().to_string(), message: e.message })),
        }
    }

    /// Remembers `e` (the first one wins: later failures follow from it) and
    /// gives the learner its message.
    fn fail(&mut self, e: LearnError) -> LearnerError {
        let msg = LearnerError::new(e.to_string());
        self.failure.get_or_insert(e);
        msg
    }

    fn problem(&self, id: ProblemId) -> Result<&Problem, LearnerError> {
        self.problems.get(usize::try_from(id).unwrap_or(usize::MAX)).ok_or_else(|| {
            LearnerError::new(format!("unknown problem id {id}: this call has drawn {} problems (ids 0..{})", self.problems.len(), self.problems.len()))
        })
    }
}

impl LearnerServices for CoreServices<'_> {
    fn num_operators(&self) -> usize {
        self.set.num_operators()
    }

    fn num_networks(&self, a: usize) -> usize {
        if a < self.set.num_operators() { self.set.count(a) } else { 0 }
    }

    fn rng_u64(&mut self) -> u64 {
        self.rng.random::<u64>()
    }

    fn rng_below(&mut self, n: u64) -> u64 {
        // As `usize`, the type the in-process learners drew ties with, so
        // that the plugins reproduce their choices exactly.
        let n = usize::try_from(n.max(1)).unwrap_or(usize::MAX);
        self.rng.random_range(0..n) as u64
    }

    fn sample_problem(&mut self, split: ProblemSplit) -> Result<ProblemId, LearnerError> {
        let data = match split {
            ProblemSplit::Train => &self.train,
            ProblemSplit::Test => &self.test,
        };
        match data.sample(self.domain, self.rng) {
            Ok(p) => {
                self.problems.push(p);
                self.memos.push(StepMemo::caching());
                Ok(self.problems.len() as u64 - 1)
            }
            Err(e) => Err(self.fail(e)),
        }
    }

    fn plan_t(&mut self, problem: ProblemId, clock: Option<u64>, seed: u64) -> Result<Option<PlanInfo>, LearnerError> {
        let p = self.problem(problem)?.clone();
        let mut prng = SeededRng::seed_from_u64(seed);
        match plan_t(self.domain, &p, self.set, clock, &self.ad.plan_t, self.planner, &mut prng) {
            Ok(None) => Ok(None),
            Ok(Some(pi)) => {
                let info = PlanInfo {
                    plan: self.plans.len() as PlanId,
                    complete: pi.complete,
                    steps: pi.trace.steps.len() as u64,
                    loss: pi.loss.value,
                    scored: pi.scored as u64,
                    reinitialized: pi.reinitialized as u64,
                };
                self.plans.push(Some(pi));
                Ok(Some(info))
            }
            Err(e) => Err(self.fail(e)),
        }
    }

    fn accumulate_gradient(&mut self, plan: PlanId) -> Result<(), LearnerError> {
        let n = self.plans.len();
        let slot = self.plans.get_mut(usize::try_from(plan).unwrap_or(usize::MAX)).ok_or_else(|| LearnerError::new(format!("unknown plan id {plan}: this call has made {n} plans")))?;
        let pi = slot.take().ok_or_else(|| LearnerError::new(format!("plan {plan} was already accumulated")))?;
        match self.buffer.push(self.set, pi.loss.grads, self.ad.batch, &self.ad.adam) {
            Ok(()) => Ok(()),
            Err(e) => Err(self.fail(e)),
        }
    }

    fn step_optimizer(&mut self) -> Result<u64, LearnerError> {
        match self.buffer.flush(self.set, &self.ad.adam) {
            Ok(()) => Ok(self.buffer.steps as u64),
            Err(e) => Err(self.fail(e)),
        }
    }

    fn set_active(&mut self, a: usize, mask: &[bool]) -> Result<(), LearnerError> {
        if a >= self.set.num_operators() {
            return Err(LearnerError::new(format!("set_active: operator {a} does not exist (the domain has {})", self.set.num_operators())));
        }
        self.set.set_active(a, mask).map_err(|e| LearnerError::new(e.to_string()))
    }

    fn zero_one_loss(&mut self, problems: &[ProblemId], max_failures: Option<u64>) -> Result<f64, LearnerError> {
        let batch = problems.iter().map(|&id| self.problem(id).cloned()).collect::<Result<Vec<_>, _>>()?;
        // Ids are valid here (`problem` checked them), so are the memos'.
        let memos: Vec<&StepMemo> = problems.iter().map(|&id| &self.memos[id as usize]).collect();
        let memos = self.subset.memo.then_some(memos.as_slice());
        match zero_one_loss(self.domain, &batch, self.set, &self.subset.search, self.subset.graded, self.planner, max_failures, memos) {
            Ok(l) => Ok(l),
            Err(e) => Err(self.fail(e)),
        }
    }
}

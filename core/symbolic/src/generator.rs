//! `SymbolicPlan` as a generator of successive distinct plans (paper, Alg. `Plan` and
//! `PlanT`), with replanning after the TAMP layer adds infeasibility fluents to the
//! initial state (Srivastava et al. 2014).
//!
//! How successive plans are produced:
//! 1. The first plan of a problem comes from FF ([`ff_plan`]): enforced hill-climbing
//!    with helpful actions, falling back to complete greedy best-first search. This is
//!    fast and, if it proves the problem unsolvable, the generator says so.
//! 2. Later plans come from a [`PlanEnumerator`]: a best-first search over paths
//!    ordered by `g + w·h_FF`, in which every goal node is a distinct action sequence.
//!    Paths that reach one of their states later than the shortest known path are
//!    dropped (no detours, see [`EnumerationConfig::prune_dominated`]), so the plans
//!    are the short ones first, differing in object order, choice of objects, and so
//!    on. Plans equal to one already returned (FF's plan reappears there) are skipped.
//!    Equally short plans come deepest-first, so they differ near their end; set
//!    [`EnumerationConfig::diversify_first_step`] to rotate their first step instead
//!    (for `PlanT`, whose n_plans candidates are worth spreading out).
//!    Each call expands at most [`EnumerationConfig::max_expansions_per_call`] nodes;
//!    if that runs out first the call returns `None` with status
//!    [`GeneratorStatus::CallBudget`] and the next call resumes. In domains where
//!    h_FF is exact (pick-and-place) the next plan costs a few expansions; where it is
//!    not and few short plans exist (blocksworld towers), finding that there is no
//!    further plan can cost the whole budget.
//! 3. Returned plans are remembered as (operator, arguments) sequences, which survive
//!    re-grounding: after [`PlanGenerator::add_init_facts`] the search restarts on the
//!    new initial state (FF first again) but never hands out a plan twice. Call
//!    [`PlanGenerator::restart`] to forget them.

use std::collections::HashSet;
use std::fmt;
use std::time::Instant;

use crate::error::SymbolicError;
use crate::ground::{ActionId, GroundTask, first_unachievable_goal, ground};
use crate::heuristic::FfHeuristic;
use crate::model::{StripsDomain, GroundAtom, StripsProblem};
use crate::search::{
    EnumerationConfig, EnumerationEnd, FfConfig, PlanEnumerator, FfOutcome, FfStats,
    ff_plan,
};

/// One step of a plan: the ground action and what it means in the lifted model.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct GroundStep {
    /// Id in the [`GroundTask`] the plan was made for (see [`Plan::grounding`]).
    pub action: ActionId,
    /// Index into `StripsDomain::operators`.
    pub operator: usize,
    pub operator_name: String,
    /// Indices into `StripsProblem::objects`, one per operator parameter.
    pub args: Vec<u32>,
    pub arg_names: Vec<String>,
}

impl fmt::Display for GroundStep {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}({})", self.operator_name, self.arg_names.join(", "))
    }
}

/// A plan skeleton: ground actions without continuous parameters.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Plan {
    pub steps: Vec<GroundStep>,
    /// Which grounding of the generator the action ids refer to (it increases each
    /// time the generator re-grounds).
    pub grounding: u64,
}

impl Plan {
    fn from_actions(task: &GroundTask, actions: &[ActionId], grounding: u64) -> Self {
        let steps = actions
            .iter()
            .map(|&a| {
                let ga = task.action(a);
                GroundStep {
                    action: a,
                    operator: ga.operator,
                    operator_name: task.operator_name(ga.operator).to_owned(),
                    args: ga.args.clone(),
                    arg_names: ga
                        .args
                        .iter()
                        .map(|&o| task.object_name(o).to_owned())
                        .collect(),
                }
            })
            .collect();
        Self { steps, grounding }
    }
    pub fn len(&self) -> usize {
        self.steps.len()
    }
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }
    pub fn action_ids(&self) -> Vec<ActionId> {
        self.steps.iter().map(|s| s.action).collect()
    }
    /// Identity of the plan independent of grounding: `[op, args..., op, args...]`.
    fn key(&self) -> Vec<u32> {
        let mut k = Vec::new();
        for s in &self.steps {
            k.push(s.operator as u32);
            k.extend_from_slice(&s.args);
        }
        k
    }
}

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.steps.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            write!(f, "{s}")?;
        }
        Ok(())
    }
}

/// Options of [`PlanGenerator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GeneratorConfig {
    /// Produce the first plan of each problem with FF (else start enumerating at once).
    pub first_plan_by_ff: bool,
    pub ff: FfConfig,
    pub enumeration: EnumerationConfig,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        Self {
            first_plan_by_ff: true,
            ff: FfConfig::default(),
            enumeration: EnumerationConfig::default(),
        }
    }
}

/// Where the generator stands after a call.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GeneratorStatus {
    /// More plans may follow.
    Ready,
    /// No plan exists for the current initial state and goal. `unachievable_goal`
    /// names a goal fluent that is unreachable even in the relaxation, when one is.
    Unsolvable { unachievable_goal: Option<String> },
    /// Every plan allowed by the enumeration has been returned.
    Exhausted,
    /// The enumeration's node limit was reached.
    NodeLimit,
    /// The last call used up its expansion budget
    /// ([`EnumerationConfig::max_expansions_per_call`]) before finding a new plan;
    /// calling [`PlanGenerator::next_plan`] again continues the search.
    CallBudget,
    /// FF's expansion limit was reached and enumeration also ended.
    LimitReached,
}

/// Yields successive distinct plans for a domain and problem.
#[derive(Debug, Clone)]
pub struct PlanGenerator {
    domain: StripsDomain,
    problem: StripsProblem,
    task: GroundTask,
    grounding: u64,
    heuristic: FfHeuristic,
    config: GeneratorConfig,
    ff_done: bool,
    ff_hit_limit: bool,
    enumerator: Option<PlanEnumerator>,
    returned: HashSet<Vec<u32>>,
    found_since_change: usize,
    status: GeneratorStatus,
    last_stats: FfStats,
    total_stats: FfStats,
}

impl PlanGenerator {
    /// Type-checks and grounds the problem.
    pub fn new(
        domain: StripsDomain,
        problem: StripsProblem,
        config: GeneratorConfig,
    ) -> Result<Self, SymbolicError> {
        let task = ground(&domain, &problem)?;
        let heuristic = FfHeuristic::new(&task);
        Ok(Self {
            domain,
            problem,
            task,
            grounding: 0,
            heuristic,
            config,
            ff_done: false,
            ff_hit_limit: false,
            enumerator: None,
            returned: HashSet::new(),
            found_since_change: 0,
            status: GeneratorStatus::Ready,
            last_stats: FfStats::default(),
            total_stats: FfStats::default(),
        })
    }

    pub fn task(&self) -> &GroundTask {
        &self.task
    }
    pub fn domain(&self) -> &StripsDomain {
        &self.domain
    }
    pub fn problem(&self) -> &StripsProblem {
        &self.problem
    }
    pub fn status(&self) -> &GeneratorStatus {
        &self.status
    }
    /// Effort of the last [`Self::next_plan`] call.
    pub fn last_stats(&self) -> &FfStats {
        &self.last_stats
    }
    /// Effort of all calls since construction.
    pub fn total_stats(&self) -> &FfStats {
        &self.total_stats
    }
    /// Number of distinct plans handed out so far.
    pub fn plans_returned(&self) -> usize {
        self.returned.len()
    }
    /// Counter identifying the current grounding (see [`Plan::grounding`]).
    pub fn grounding(&self) -> u64 {
        self.grounding
    }
    /// See [`first_unachievable_goal`].
    pub fn first_unachievable_goal(&self) -> Option<String> {
        first_unachievable_goal(&self.task)
    }

    /// The next plan not returned before, or `None` when there is none (see
    /// [`Self::status`] for why).
    pub fn next_plan(&mut self) -> Option<Plan> {
        let start = Instant::now();
        let mut stats = FfStats::default();
        let plan = self.next_plan_inner(&mut stats);
        stats.elapsed = start.elapsed();
        self.last_stats = stats;
        self.total_stats.accumulate(&stats);
        plan
    }

    fn unsolvable(&self) -> GeneratorStatus {
        GeneratorStatus::Unsolvable {
            unachievable_goal: first_unachievable_goal(&self.task),
        }
    }

    fn next_plan_inner(&mut self, stats: &mut FfStats) -> Option<Plan> {
        match self.status {
            GeneratorStatus::Ready | GeneratorStatus::CallBudget => {
                self.status = GeneratorStatus::Ready
            }
            _ => return None,
        }
        if !self.task.unreachable_goals().is_empty() {
            self.status = self.unsolvable();
            return None;
        }
        if self.config.first_plan_by_ff && !self.ff_done {
            self.ff_done = true;
            let (outcome, st) = ff_plan(&self.task, &mut self.heuristic, &self.config.ff);
            stats.accumulate(&st);
            match outcome {
                FfOutcome::Plan(actions) => {
                    self.found_since_change += 1;
                    if let Some(p) = self.accept(&actions) {
                        return Some(p);
                    }
                }
                FfOutcome::Unsolvable => {
                    self.status = self.unsolvable();
                    return None;
                }
                FfOutcome::LimitReached => self.ff_hit_limit = true,
            }
        }
        let enumerator = self
            .enumerator
            .get_or_insert_with(|| PlanEnumerator::new(&self.task, self.config.enumeration));
        loop {
            match enumerator.next_plan(&self.task, &mut self.heuristic, stats) {
                Ok(actions) => {
                    self.found_since_change += 1;
                    let plan = Plan::from_actions(&self.task, &actions, self.grounding);
                    if self.returned.insert(plan.key()) {
                        return Some(plan);
                    }
                }
                Err(EnumerationEnd::Exhausted) => {
                    // The enumeration keeps a shortest path to every reachable state,
                    // so finding nothing at all proves unsolvability.
                    self.status = if self.found_since_change == 0 {
                        self.unsolvable()
                    } else if self.ff_hit_limit {
                        GeneratorStatus::LimitReached
                    } else {
                        GeneratorStatus::Exhausted
                    };
                    return None;
                }
                Err(EnumerationEnd::NodeLimit) => {
                    self.status = GeneratorStatus::NodeLimit;
                    return None;
                }
                Err(EnumerationEnd::CallBudget) => {
                    self.status = GeneratorStatus::CallBudget;
                    return None;
                }
            }
        }
    }

    fn accept(&mut self, actions: &[ActionId]) -> Option<Plan> {
        let plan = Plan::from_actions(&self.task, actions, self.grounding);
        self.returned.insert(plan.key()).then_some(plan)
    }

    fn reset_search(&mut self) {
        self.ff_done = false;
        self.ff_hit_limit = false;
        self.enumerator = None;
        self.found_since_change = 0;
        self.status = GeneratorStatus::Ready;
    }

    /// Forgets the plans returned so far and restarts the search.
    pub fn restart(&mut self) {
        self.returned.clear();
        self.reset_search();
    }

    /// Adds facts (e.g. infeasibility fluents such as `obstructs(o1, o2)`) to the
    /// initial state and restarts the search on it. Facts already reachable are added
    /// without re-grounding (the reachable set cannot change); any other fact causes a
    /// re-ground, which also type-checks it. On error nothing changes.
    pub fn add_init_facts(&mut self, facts: &[GroundAtom]) -> Result<(), SymbolicError> {
        let mut problem = self.problem.clone();
        let mut fresh = Vec::new();
        for f in facts {
            if !problem.init.contains(f) {
                problem.init.push(f.clone());
                fresh.push(f);
            }
        }
        if fresh.is_empty() {
            return Ok(());
        }
        let interned: Option<Vec<_>> = fresh.iter().map(|f| self.task.fact_id(f)).collect();
        match interned {
            Some(ids) => self.task.add_interned_init(&ids),
            None => self.reground(&problem)?,
        }
        self.problem = problem;
        self.reset_search();
        Ok(())
    }

    /// Removes facts from the initial state (absent ones are ignored) and restarts the
    /// search. Always re-grounds, since reachability may shrink.
    pub fn remove_init_facts(&mut self, facts: &[GroundAtom]) -> Result<(), SymbolicError> {
        let mut problem = self.problem.clone();
        let before = problem.init.len();
        problem.init.retain(|f| !facts.contains(f));
        if problem.init.len() == before {
            return Ok(());
        }
        self.reground(&problem)?;
        self.problem = problem;
        self.reset_search();
        Ok(())
    }

    /// Replaces the whole initial state (e.g. with the state reached after a plan
    /// prefix, see [`Self::state_after`]) and restarts the search; re-grounds.
    pub fn set_init(&mut self, init: Vec<GroundAtom>) -> Result<(), SymbolicError> {
        let problem = StripsProblem {
            init,
            ..self.problem.clone()
        };
        self.reground(&problem)?;
        self.problem = problem;
        self.reset_search();
        Ok(())
    }

    /// The planning state after the first `steps` steps of `plan`, as facts. `None`
    /// if the plan was made for another grounding or a step is not applicable.
    pub fn state_after(&self, plan: &Plan, steps: usize) -> Option<Vec<GroundAtom>> {
        if plan.grounding != self.grounding || steps > plan.len() {
            return None;
        }
        let actions: Vec<ActionId> = plan.steps[..steps].iter().map(|s| s.action).collect();
        let state = self.task.simulate(&actions).ok()?;
        Some(self.task.decode_state(&state))
    }

    fn reground(&mut self, problem: &StripsProblem) -> Result<(), SymbolicError> {
        self.task = ground(&self.domain, problem)?;
        self.grounding += 1;
        Ok(())
    }
}

/// `for plan in generator { ... }` reads like the paper's `for π in SymbolicPlan(...)`.
/// The iterator ends when [`PlanGenerator::next_plan`] returns `None`; check
/// [`PlanGenerator::status`] afterwards (by `&mut` iteration) to learn why.
impl Iterator for PlanGenerator {
    type Item = Plan;
    fn next(&mut self) -> Option<Plan> {
        self.next_plan()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{tabletop_domain, tabletop_problem};

    #[test]
    fn generator_is_an_iterator_and_thread_safe() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<PlanGenerator>();
        let mut g = PlanGenerator::new(
            tabletop_domain(),
            tabletop_problem(3),
            GeneratorConfig::default(),
        )
        .unwrap();
        let plans: Vec<Plan> = g.by_ref().collect();
        assert_eq!(plans.len(), 6);
        assert_eq!(*g.status(), GeneratorStatus::Exhausted);
        assert!(g.total_stats().expanded >= plans[0].len() as u64);
    }
}

//! Evaluation: a seeded set of problems solved in parallel, every solved plan
//! checked by the independent validator, summarised as the paper reports it
//! (solve %, search effort, times).
//!
//! Problem `i` of an evaluation uses task `tasks[i % tasks.len()]` and seed
//! `seed * 1_000_003 + i`, so the same seed gives the same problems whatever
//! the strategy or planner; the planner and the random strategy get seeds
//! derived from the problem's.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use metatamp_plugin_api::MotionPlanner;

use crate::domain::Domain;
use crate::problem::{Problem, ProblemId, generate};
use crate::search::{Handcrafted, RandomSampler, SearchConfig, SearchOutcome, Searcher, StopReason, ThetaStrategy};
use crate::validate::{ValidationReport, validate_plan};

/// Which continuous-parameter strategy to evaluate.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "name", rename_all = "snake_case")]
pub enum StrategySpec {
    Random { samples_per_step: usize },
    Handcrafted,
    /// Learned specializers (each problem searches with its own copy).
    Learned {
        #[serde(skip)]
        set: crate::learn::SharedSpecializers,
    },
}

impl StrategySpec {
    pub fn build(&self, seed: u64) -> Box<dyn ThetaStrategy> {
        match self {
            StrategySpec::Random { samples_per_step } => Box::new(RandomSampler::new(*samples_per_step, seed)),
            StrategySpec::Handcrafted => Box::new(Handcrafted),
            StrategySpec::Learned { set } => set.strategy(),
        }
    }
    pub fn label(&self) -> &'static str {
        match self {
            StrategySpec::Random { .. } => "random",
            StrategySpec::Handcrafted => "handcrafted",
            StrategySpec::Learned { .. } => "learned",
        }
    }
}

/// The validator replays a plan's motions at this fraction of the search's
/// motion resolution (the default [`EvalConfig::validation_refinement`]).
pub const VALIDATION_REFINEMENT: f64 = 0.125;

#[derive(Debug, Clone, Serialize)]
pub struct EvalConfig {
    pub tasks: Vec<String>,
    pub n_objects: usize,
    pub problems: usize,
    pub seed: u64,
    pub search: SearchConfig,
    /// Validator resolution as a fraction of the search's motion resolution.
    pub validation_refinement: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ProblemResult {
    pub problem: ProblemId,
    pub solved: bool,
    /// Solved and accepted by the validator.
    pub valid: bool,
    pub stop: Option<StopReason>,
    pub time_s: f64,
    pub search_effort: usize,
    /// Skeletons + alternative specializers searched over (the paper's words,
    /// [`crate::search::SearchStats::paper_effort`]).
    pub paper_effort: usize,
    pub skeletons: usize,
    pub motion_calls: u64,
    pub plan_steps: usize,
    /// What the solved plan did ([`Strategies`]).
    pub strategies: Option<Strategies>,
    pub error: Option<String>,
    pub validation_errors: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub strategy: String,
    pub planner: String,
    pub n_objects: usize,
    pub tasks: Vec<String>,
    pub problems: usize,
    /// Solved with a plan the validator accepted.
    pub solved: usize,
    pub solve_rate: f64,
    /// Mean over all problems of skeletons + θ candidates tried.
    pub search_effort: f64,
    /// Mean over all problems of skeletons + alternative specializers
    /// searched over (the paper's measure).
    pub paper_effort: f64,
    /// Solved plans whose first placement is in the back half of the goal
    /// table, and how many solved plans placed anything.
    pub first_place_back: (usize, usize),
    /// Side grasps (approach within 0.3 rad of horizontal) whose hand came
    /// from the side away from the object's nearest neighbour, and all side
    /// grasps, over the solved plans.
    pub side_grasps_away: (usize, usize),
    pub median_time_s: f64,
    pub p90_time_s: f64,
    pub mean_motion_calls: f64,
    /// Solved by the search but refused by the validator (should be 0).
    pub validator_rejections: usize,
    pub wall_time_s: f64,
    pub timeout_s: f64,
    pub max_motion_calls: Option<u64>,
    /// The run was stopped (`evaluate`'s `stop`): `problems` counts only the
    /// problems that finished before it; those cut short are left out.
    pub interrupted: bool,
    pub results: Vec<ProblemResult>,
}

impl EvalReport {
    /// The report over `results` of one evaluation that began at `started`.
    pub fn summarize(strategy: String, planner: &str, cfg: &EvalConfig, results: Vec<ProblemResult>, started: Instant) -> EvalReport {
        let n = results.len().max(1) as f64;
        let solved = results.iter().filter(|r| r.valid).count();
        let mut times: Vec<f64> = results.iter().map(|r| r.time_s).collect();
        EvalReport {
            strategy,
            planner: planner.to_string(),
            n_objects: cfg.n_objects,
            tasks: cfg.tasks.clone(),
            problems: results.len(),
            solved,
            solve_rate: solved as f64 / n,
            search_effort: results.iter().map(|r| r.search_effort as f64).sum::<f64>() / n,
            paper_effort: results.iter().map(|r| r.paper_effort as f64).sum::<f64>() / n,
            first_place_back: results.iter().filter(|r| r.valid).filter_map(|r| r.strategies.as_ref()?.first_place_back).fold((0, 0), |(b, t), x| (b + usize::from(x), t + 1)),
            side_grasps_away: results.iter().filter(|r| r.valid).filter_map(|r| r.strategies.as_ref()).fold((0, 0), |(a, t), x| (a + x.side_grasps_away, t + x.side_grasps)),
            median_time_s: quantile(&mut times, 0.5),
            p90_time_s: quantile(&mut times, 0.9),
            mean_motion_calls: results.iter().map(|r| r.motion_calls as f64).sum::<f64>() / n,
            validator_rejections: results.iter().filter(|r| r.solved && !r.valid).count(),
            wall_time_s: started.elapsed().as_secs_f64(),
            timeout_s: cfg.search.timeout.as_secs_f64(),
            max_motion_calls: cfg.search.max_motion_calls,
            interrupted: false,
            results,
        }
    }
}

/// The general strategies the paper says learned specializers discover, read
/// off one solved plan: where the first object was placed (back half of the
/// goal table, [`Problem::goal_table`](crate::Problem::goal_table): local
/// +x, away from the robot), and for each side grasp
/// whether the hand came from the side away from the object's nearest
/// neighbour on its table.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Strategies {
    /// `None`: the plan placed nothing on the goal table.
    pub first_place_back: Option<bool>,
    pub side_grasps: usize,
    pub side_grasps_away: usize,
}

impl Strategies {
    pub fn of(problem: &crate::Problem, plan: &crate::search::SolvedPlan) -> Self {
        use crate::script_api::{objects_on, theta_from_pose};
        let scene = &problem.scene;
        let goal = problem.goal_table.map(|i| &scene.tables[i]);
        let mut out = Strategies { first_place_back: None, side_grasps: 0, side_grasps_away: 0 };
        for w in plan.states.windows(2) {
            let (before, after) = (&w[0], &w[1]);
            if out.first_place_back.is_none()
                && let Some(t) = goal
                && let Some(o) = objects_on(scene, after, &t.name).find(|o| !objects_on(scene, before, &t.name).any(|b| b == *o))
            {
                let local = t.pose.inverse_transform_point(&after.object_poses[o].translation.vector.into());
                out.first_place_back = Some(local.x > 0.0);
            }
            if let (None, Some(h)) = (before.held, after.held) {
                // The hand's pose at the grasp is the configuration before the lift.
                let th = theta_from_pose(&scene.robot.ee_pose(&before.q));
                if th[4].abs() > 0.3 {
                    continue;
                }
                let p = before.object_poses[h.object].translation.vector;
                let nearest = (0..scene.objects.len())
                    .filter(|&i| i != h.object && (before.object_poses[i].translation.vector.z - p.z).abs() < 0.02)
                    .map(|i| before.object_poses[i].translation.vector - p)
                    .min_by(|a, b| a.xy().norm().total_cmp(&b.xy().norm()));
                if let Some(n) = nearest {
                    out.side_grasps += 1;
                    // The hand sits at −approach from the object.
                    let hand_side = -(th[3].cos() * n.x + th[3].sin() * n.y);
                    out.side_grasps_away += usize::from(hand_side < 0.0);
                }
            }
        }
        out
    }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

/// A search's outcome and the independent validator's verdict on its plan.
pub struct Solved {
    pub outcome: SearchOutcome,
    /// The validator's report on the plan (`None` when there is no plan).
    pub report: Option<ValidationReport>,
}

impl Solved {
    /// The plan passed the validator (false when there is no plan): the
    /// only sense in which anything here is "solved".
    pub fn valid(&self) -> bool {
        self.report.as_ref().is_some_and(|r| r.valid)
    }

    /// Why the validator refused the plan (empty when it passed or there is none).
    pub fn validation_errors(&self) -> &[String] {
        self.report.as_ref().map_or(&[], |r| r.errors.as_slice())
    }
}

/// The one "search, then validate" path (`plan`, evaluations, experiment
/// pages): the planner and the strategy are seeded from `search.seed` (the
/// problem's seed), and a found plan is replayed by the validator at
/// `validation_refinement` × the search's motion resolution. So `metatamp
/// plan --seed S` finds what an evaluation finds on the problem of seed S.
pub fn solve_and_validate(
    domain: &Domain,
    problem: &Problem,
    strategy: &StrategySpec,
    planner: &mut dyn MotionPlanner,
    search: &SearchConfig,
    validation_refinement: f64,
    stop: Option<&AtomicBool>,
) -> Result<Solved, String> {
    planner.set_seed(search.seed ^ 0x5eed);
    let mut strat = strategy.build(search.seed ^ 0xabcd);
    let mut s = Searcher { domain, problem, planner, strategy: strat.as_mut(), config: search, stop };
    let outcome = s.run().map_err(|e| e.to_string())?;
    let report = outcome.plan.as_ref().map(|plan| {
        validate_plan(domain, problem, plan, crate::validate::validator_check(search, search.motion_resolution * validation_refinement), search.effect_tolerance)
    });
    Ok(Solved { outcome, report })
}

/// The task of problem `index` of an evaluation (module docs).
pub fn problem_task(cfg: &EvalConfig, index: usize) -> &str {
    &cfg.tasks[index % cfg.tasks.len()]
}

/// Solves one problem: generate, search, validate.
pub fn run_one(
    domain: &Domain,
    cfg: &EvalConfig,
    strategy: &StrategySpec,
    planner: &mut dyn MotionPlanner,
    index: usize,
    stop: Option<&AtomicBool>,
) -> (ProblemResult, Option<SearchOutcome>) {
    let task = &cfg.tasks[index % cfg.tasks.len()];
    let seed = cfg.seed.wrapping_mul(1_000_003).wrapping_add(index as u64);
    let id = ProblemId { task: task.clone(), n_objects: cfg.n_objects, seed };
    let fail = |e: String| ProblemResult {
        problem: id.clone(),
        solved: false,
        valid: false,
        stop: None,
        time_s: 0.0,
        search_effort: 0,
        paper_effort: 0,
        skeletons: 0,
        motion_calls: 0,
        plan_steps: 0,
        strategies: None,
        error: Some(e),
        validation_errors: Vec::new(),
    };
    let problem = match generate(domain, task, cfg.n_objects, seed) {
        Ok(p) => p,
        Err(e) => return (fail(e.to_string()), None),
    };
    let search = SearchConfig { seed, ..cfg.search.clone() };
    let solved = match solve_and_validate(domain, &problem, strategy, planner, &search, cfg.validation_refinement, stop) {
        Ok(s) => s,
        Err(e) => return (fail(e), None),
    };
    let (valid, verrs) = (solved.valid(), solved.validation_errors().to_vec());
    let out = solved.outcome;
    let res = ProblemResult {
        problem: id,
        solved: out.solved(),
        valid,
        stop: Some(out.stop),
        time_s: out.stats.time_s,
        search_effort: out.stats.search_effort(),
        paper_effort: out.stats.paper_effort(),
        skeletons: out.stats.skeletons,
        motion_calls: out.stats.motion_calls,
        plan_steps: out.plan.as_ref().map_or(0, |p| p.steps.len()),
        strategies: out.plan.as_ref().filter(|_| valid).map(|p| Strategies::of(&problem, p)),
        error: None,
        validation_errors: verrs,
    };
    (res, Some(out))
}

/// What an evaluation tells its observer, from the worker threads: a
/// problem starts, a problem ends (progress bars that show the running
/// problems and estimate the time left per problem).
#[derive(Debug, Clone, Copy)]
pub enum EvalEvent<'a> {
    /// Problem `index` (0-based, of task `task`) starts.
    Started { index: usize, task: &'a str },
    /// Problem `index` ended: `done` problems have, `solved` of them valid.
    Finished { index: usize, done: usize, solved: usize, valid: bool },
}

/// Evaluates a strategy on `cfg.problems` problems in parallel (rayon's pool).
/// `make_planner(i)` builds a planner for one worker; `progress(done, solved)`
/// is called after each problem.
pub fn evaluate(
    domain: &Domain,
    cfg: &EvalConfig,
    strategy: &StrategySpec,
    planner_name: &str,
    make_planner: &(dyn Fn() -> Result<Box<dyn MotionPlanner>, String> + Sync),
    progress: &(dyn Fn(usize, usize) + Sync),
    stop: Option<&AtomicBool>,
) -> Result<EvalReport, String> {
    let observe = |e: EvalEvent<'_>| {
        if let EvalEvent::Finished { done, solved, .. } = e {
            progress(done, solved);
        }
    };
    evaluate_observed(domain, cfg, strategy, planner_name, make_planner, &observe, stop)
}

/// [`evaluate`], telling `observe` when each problem starts and ends.
pub fn evaluate_observed(
    domain: &Domain,
    cfg: &EvalConfig,
    strategy: &StrategySpec,
    planner_name: &str,
    make_planner: &(dyn Fn() -> Result<Box<dyn MotionPlanner>, String> + Sync),
    observe: &(dyn Fn(EvalEvent<'_>) + Sync),
    stop: Option<&AtomicBool>,
) -> Result<EvalReport, String> {
    let started = Instant::now();
    let done = AtomicUsize::new(0);
    let solved = AtomicUsize::new(0);
    // One planner per worker thread, created lazily and reused.
    let pool: Mutex<Vec<Box<dyn MotionPlanner>>> = Mutex::new(Vec::new());
    let first_error: Mutex<Option<String>> = Mutex::new(None);
    let results: Vec<ProblemResult> = (0..cfg.problems)
        .into_par_iter()
        .filter_map(|i| {
            // Stopped: no new problem starts.
            if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return None;
            }
            let planner = pool.lock().expect("planner pool").pop();
            let mut planner = match planner {
                Some(p) => p,
                None => match make_planner() {
                    Ok(p) => p,
                    Err(e) => {
                        first_error.lock().expect("error slot").get_or_insert(e);
                        return None;
                    }
                },
            };
            observe(EvalEvent::Started { index: i, task: problem_task(cfg, i) });
            let (r, _) = run_one(domain, cfg, strategy, planner.as_mut(), i, stop);
            pool.lock().expect("planner pool").push(planner);
            // A problem cut short by the stop is not a result.
            if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return None;
            }
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            let s = solved.fetch_add(usize::from(r.valid), Ordering::Relaxed) + usize::from(r.valid);
            observe(EvalEvent::Finished { index: i, done: d, solved: s, valid: r.valid });
            Some(r)
        })
        .collect();
    if let Some(e) = first_error.into_inner().expect("error slot") {
        return Err(e);
    }
    let mut report = EvalReport::summarize(strategy.label().to_string(), planner_name, cfg, results, started);
    report.interrupted = stop.is_some_and(|s| s.load(Ordering::Relaxed));
    Ok(report)
}

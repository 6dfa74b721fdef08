//! Meta-training and deployment as a library: the driver behind
//! `metatamp run` experiment scripts (and, later, `metatamp meta-train`).
//!
//! The learning rules live in `metatamp_tamp::learn`; this module strings
//! them together the way an experiment needs them: build `Σ(W)`, run
//! MetaLearn for a number of iterations with a periodic final-task
//! evaluation (the learning curve), and *deploy*: for each final task adapt a
//! copy of the specializers (AD: batches of the task's training data; SS: the
//! subset on one batch), then plan with it on that task's test problems.
//!
//! Evaluations here use exactly the problems `metatamp_tamp::eval::evaluate`
//! draws for the same tasks, count and seed (problem `i` is task
//! `tasks[i % len]`, seed `seed * 1_000_003 + i`), so learned rows and
//! baseline rows of a table are measured on the same instances.
//!
//! Nothing here prints: progress goes to callbacks, so a CLI or a script
//! decides how to show it.

use metatamp_tamp::search::MotionCheckKind;
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use metatamp_plugin_api::learner::LearnRule;
use metatamp_plugin_api::specializer::AdamConfig;
use metatamp_plugin_api::{MotionPlanner, PlannerParams};
use metatamp_tamp::eval::{EvalConfig, EvalEvent, EvalReport, ProblemResult, StrategySpec, problem_task, run_one};
use metatamp_tamp::learn::ad::AdConfig;
use metatamp_tamp::learn::meta::{AdaptConfig, AdaptReport, Learner, MetaConfig, MetaIterStats, MetaState, adapt, meta_learn_iteration};
use metatamp_tamp::learn::plan_t::PlanTConfig;
use metatamp_tamp::learn::specializers::{SharedSpecializers, SpecializerSet};
use metatamp_tamp::learn::subset::SubsetConfig;
use metatamp_tamp::learn::LearnError;
use metatamp_tamp::search::SearchConfig;
use metatamp_tamp::{Domain, TaskRole};

/// Why training or a deployment evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainingError {
    #[error(transparent)]
    Learn(#[from] LearnError),
    #[error("cannot open {what}: {message}")]
    Plugin { what: String, message: String },
    #[error("{0}")]
    Setup(String),
    #[error("evaluation failed: {0}")]
    Eval(String),
}

/// Opens the learning rule (a learner plugin) a [`Learner`] names; called
/// once per training run and once per adapted task (in parallel).
pub type OpenRule<'a> = &'a (dyn Fn(&Learner) -> Result<Box<dyn LearnRule>, String> + Sync);

fn rule(open: OpenRule<'_>, learner: &Learner) -> Result<Box<dyn LearnRule>, TrainingError> {
    open(learner).map_err(|message| TrainingError::Plugin { what: format!("learner `{}`", learner.name()), message })
}

/// The learners' settings shared by meta-training and deployment (the CLI's
/// `LearnArgs` without clap; same defaults).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LearnSettings {
    /// Motion planner plugin.
    pub planner: String,
    /// Plans PlanT draws per call (`n_plans`).
    pub n_plans: usize,
    /// Skeletons PlanT takes from the FF generator.
    pub n_skeletons: usize,
    /// PlanT's temperature `T(t) = T0 / (1 + t/τ)`.
    pub t0: f64,
    pub tau: f64,
    /// PlanT's per-plan time limit, seconds.
    pub plan_timeout: f64,
    /// Samples per network per Adam step (the paper: 32; default [`DEFAULT_BATCH`]).
    pub batch: usize,
    /// Adam learning rate, decaying 10% every 1000 steps (the paper's 1e-2,
    /// [`DEFAULT_LR`]).
    pub lr: f64,
    /// PlanT's failure lessons (`PlanTConfig::failure_weight`; 0, the
    /// default: the paper's PlanT).
    pub failure_weight: f64,
    /// PlanT with no feasible plan returns the longest executed prefix
    /// (true) or nothing (false, the default, as the paper; see
    /// `PlanTConfig::partial_plans`).
    pub partial_plans: bool,
    /// PlanT chooses each step's network by its effects' loss
    /// (`PlanTConfig::per_step`; false, the default: uniform assignments).
    #[serde(default)]
    pub per_step: bool,
    /// SS: problems per subset-selection batch.
    pub ss_batch: usize,
    /// SS: search time limit per problem and combination, seconds.
    pub ss_timeout: f64,
    /// SS: search-effort cap per problem and combination, × objects.
    pub ss_effort_per_object: usize,
    /// SS: `L_S` with the graded tie-break (`SubsetConfig::graded`; false,
    /// the default: the paper's 0-1 count).
    #[serde(default)]
    pub ss_graded: bool,
    /// SS: share step outcomes across a selection's combinations
    /// (`SubsetConfig::memo`; true, the default). A unit record without it
    /// predates the option and searched without it (false).
    #[serde(default)]
    pub ss_step_memo: bool,
    /// How motions are checked while learning and in the curve evaluations
    /// (default certified; `SearchConfig::motion_check`).
    #[serde(default = "certified")]
    pub motion_check: MotionCheckKind,
    /// `MetaConfig::inner_keep_optimizer` (default
    /// `learn::meta::KEEP_OPTIMIZER`). A unit record without it predates
    /// the option and was trained with fresh moments (false).
    #[serde(default)]
    pub inner_keep_optimizer: bool,
}

fn certified() -> MotionCheckKind {
    MotionCheckKind::Certified
}

pub use metatamp_tamp::learn::ad::{DEFAULT_BATCH, DEFAULT_LR, DEFAULT_SS_BATCH};

/// The learners' defaults, from the library's own (`PlanTConfig`,
/// `SubsetConfig`, `learn::ad`, `learn::meta`): the one place the CLI's
/// `meta-train` / `adapt` options and the experiment API's `meta_train`
/// take theirs from.
impl Default for LearnSettings {
    fn default() -> Self {
        let pt = PlanTConfig::default();
        let ss = metatamp_tamp::learn::subset::SubsetConfig::default();
        Self {
            planner: DEFAULT_PLANNER.into(),
            n_plans: pt.n_plans,
            n_skeletons: pt.n_skeletons,
            t0: pt.t0,
            tau: pt.tau,
            plan_timeout: pt.exec.timeout.as_secs_f64(),
            batch: DEFAULT_BATCH,
            lr: DEFAULT_LR,
            failure_weight: pt.failure_weight,
            partial_plans: pt.partial_plans,
            per_step: pt.per_step,
            ss_batch: DEFAULT_SS_BATCH,
            ss_timeout: ss.search.timeout.as_secs_f64(),
            ss_effort_per_object: 5,
            ss_graded: ss.graded,
            ss_step_memo: ss.memo,
            motion_check: MotionCheckKind::Certified,
            inner_keep_optimizer: metatamp_tamp::learn::meta::KEEP_OPTIMIZER,
        }
    }
}

/// The motion planner plugin everything uses unless told otherwise.
pub const DEFAULT_PLANNER: &str = "rrt-connect";

impl LearnSettings {
    pub fn ad(&self) -> Result<AdConfig, TrainingError> {
        let plan_timeout = metatamp_tamp::search::time_limit(self.plan_timeout, "plan_timeout").map_err(TrainingError::Setup)?;
        if self.n_plans == 0 || self.batch == 0 {
            return Err(TrainingError::Setup("n_plans and batch must be at least 1".into()));
        }
        // T(t) = T0 / (1 + t/τ): a temperature is positive, and τ = 0 divides by zero.
        if !(self.t0 > 0.0 && self.t0.is_finite()) {
            return Err(TrainingError::Setup(format!("t0 (PlanT's initial temperature) must be a positive number, got {}", metatamp_tamp::search::show_number(self.t0))));
        }
        if !(self.tau > 0.0 && self.tau.is_finite()) {
            return Err(TrainingError::Setup(format!("tau (PlanT's temperature time constant, iterations) must be a positive number, got {}", metatamp_tamp::search::show_number(self.tau))));
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(TrainingError::Setup(format!("lr (the Adam learning rate) must be a positive number, got {}", metatamp_tamp::search::show_number(self.lr))));
        }
        if !(self.failure_weight >= 0.0 && self.failure_weight.is_finite()) {
            return Err(TrainingError::Setup(format!("failure_weight must be a number >= 0, got {}", self.failure_weight)));
        }
        let d = PlanTConfig::default();
        Ok(AdConfig {
            plan_t: PlanTConfig {
                n_plans: self.n_plans,
                n_skeletons: self.n_skeletons.max(1),
                t0: self.t0,
                tau: self.tau,
                failure_weight: self.failure_weight,
                partial_plans: self.partial_plans,
                per_step: self.per_step,
                exec: SearchConfig { timeout: plan_timeout, motion_check: self.motion_check, ..d.exec.clone() },
                ..d
            },
            adam: AdamConfig { lr: self.lr, ..AdamConfig::default() },
            batch: self.batch,
        })
    }

    pub fn subset(&self, objects: usize) -> Result<SubsetConfig, TrainingError> {
        let ss_timeout = metatamp_tamp::search::time_limit(self.ss_timeout, "ss_timeout").map_err(TrainingError::Setup)?;
        Ok(SubsetConfig {
            k: 1,
            search: SearchConfig { timeout: ss_timeout, max_effort: Some(self.ss_effort_per_object.max(1) * objects), record_attempts: false, motion_check: self.motion_check, ..SearchConfig::default() },
            graded: self.ss_graded,
            memo: self.ss_step_memo,
        })
    }

    fn open_planner(&self, seed: u64, plugin_dirs: &[PathBuf]) -> Result<Box<dyn MotionPlanner>, TrainingError> {
        open_planner(&self.planner, &PlannerParams::default(), seed, plugin_dirs)
    }
}

fn open_planner(name: &str, params: &PlannerParams, seed: u64, plugin_dirs: &[PathBuf]) -> Result<Box<dyn MotionPlanner>, TrainingError> {
    crate::plugin::open_planner(name, params, seed, plugin_dirs).map_err(|e| TrainingError::Plugin { what: format!("motion planner `{name}`"), message: e.to_string() })
}

/// A freshly (randomly) initialised `Σ(W)` for `objects` objects: the
/// networks' input width comes from the domain's features on a probe problem
/// of the first training task.
pub fn init_specializers(domain: &Domain, backend: &str, hidden: &[usize], objects: usize, seed: u64, plugin_dirs: &[PathBuf]) -> Result<SpecializerSet, TrainingError> {
    let task = domain.tasks_of(TaskRole::Train).next().ok_or_else(|| TrainingError::Setup(format!("{}: the domain declares no training tasks", domain.file)))?;
    let probe = metatamp_tamp::generate(domain, &task.name, objects, 0).map_err(|e| TrainingError::Setup(e.to_string()))?;
    let b = crate::specializer::open_backend(backend, plugin_dirs).map_err(|e| TrainingError::Plugin { what: format!("specializer backend `{backend}`"), message: e.to_string() })?;
    Ok(SpecializerSet::new(domain, &probe, b, backend, hidden, seed)?)
}

/// How specializers are deployed on a final task.
#[derive(Debug, Clone)]
pub struct Deployment {
    pub learner: Learner,
    /// AD: batches of the final task's training data (the paper: 10). For
    /// both learners 0 means no deployment learning at all (plan with `W`
    /// as it is, every specializer active): the start of a final-task curve.
    pub batches: usize,
    pub learn: LearnSettings,
    pub seed: u64,
}

impl Deployment {
    fn config(&self, objects: usize) -> Result<AdaptConfig, TrainingError> {
        Ok(AdaptConfig { learner: self.learner.clone(), batches: self.batches, batch_samples: metatamp_tamp::learn::meta::BATCH_SAMPLES, ss_batch: self.learn.ss_batch.max(1), ad: self.learn.ad()?, subset: self.learn.subset(objects)?, seed: self.seed, keep_optimizer: metatamp_tamp::learn::meta::KEEP_OPTIMIZER })
    }
}

/// `set` adapted to `task` (a copy; `set` is unchanged).
pub fn adapt_copy(domain: &Domain, task: &str, set: &SpecializerSet, deploy: &Deployment, open: OpenRule<'_>, plugin_dirs: &[PathBuf]) -> Result<(SpecializerSet, Option<AdaptReport>), TrainingError> {
    domain.task(task).map_err(TrainingError::Setup)?;
    let mut copy = set.try_clone()?;
    if deploy.batches == 0 {
        copy.activate_all();
        return Ok((copy, None));
    }
    let cfg = deploy.config(copy.n_objects)?;
    let mut planner = deploy.learn.open_planner(deploy.seed, plugin_dirs)?;
    let mut r = rule(open, &deploy.learner)?;
    let r = adapt(domain, task, &mut copy, &cfg, r.as_mut(), planner.as_mut())?;
    Ok((copy, Some(r)))
}

/// A deployment evaluation: the merged report over all final tasks and the
/// solve rate of each.
#[derive(Debug, Clone)]
pub struct AdaptedEval {
    pub report: EvalReport,
    pub per_task: Vec<(String, f64)>,
    /// Wall time of the adaptations (run in parallel over the tasks).
    pub adapt_time_s: f64,
}

/// Solves problems `0..cfg.problems` of `cfg` in parallel, problem `i` with
/// `strategies[i % strategies.len()]` (one strategy per task of `cfg.tasks`,
/// in order): the same problems `evaluate` would draw.
pub fn evaluate_per_task(
    domain: &Domain,
    cfg: &EvalConfig,
    strategies: &[StrategySpec],
    planner: &str,
    params: &PlannerParams,
    plugin_dirs: &[PathBuf],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<EvalReport, TrainingError> {
    evaluate_per_task_observed(domain, cfg, strategies, planner, params, plugin_dirs, &finished_only(progress))
}

/// An [`EvalEvent`] observer that passes each finished problem's
/// `(done, solved)` on to a plain progress callback.
fn finished_only<'p>(progress: &'p (dyn Fn(usize, usize) + Sync)) -> impl Fn(EvalEvent<'_>) + Sync + 'p {
    move |e| {
        if let EvalEvent::Finished { done, solved, .. } = e {
            progress(done, solved);
        }
    }
}

/// [`evaluate_per_task`], telling `observe` when each problem starts and ends.
pub fn evaluate_per_task_observed(
    domain: &Domain,
    cfg: &EvalConfig,
    strategies: &[StrategySpec],
    planner: &str,
    params: &PlannerParams,
    plugin_dirs: &[PathBuf],
    observe: &(dyn Fn(EvalEvent<'_>) + Sync),
) -> Result<EvalReport, TrainingError> {
    if strategies.len() != cfg.tasks.len() || cfg.tasks.is_empty() {
        return Err(TrainingError::Setup(format!("{} strategies for {} tasks (need one per task, at least one task)", strategies.len(), cfg.tasks.len())));
    }
    // Fail fast on a wrong planner before starting the workers.
    open_planner(planner, params, cfg.seed, plugin_dirs)?;
    let started = Instant::now();
    let done = AtomicUsize::new(0);
    let solved = AtomicUsize::new(0);
    let pool: Mutex<Vec<Box<dyn MotionPlanner>>> = Mutex::new(Vec::new());
    let results: Vec<Result<ProblemResult, TrainingError>> = (0..cfg.problems)
        .into_par_iter()
        .map(|i| {
            // A poisoned pool only means another worker panicked; its planners are still whole.
            let reused = pool.lock().unwrap_or_else(|p| p.into_inner()).pop();
            let mut p = match reused {
                Some(p) => p,
                None => open_planner(planner, params, cfg.seed, plugin_dirs)?,
            };
            observe(EvalEvent::Started { index: i, task: problem_task(cfg, i) });
            let (r, _) = run_one(domain, cfg, &strategies[i % strategies.len()], p.as_mut(), i, None);
            pool.lock().unwrap_or_else(|p| p.into_inner()).push(p);
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            let s = solved.fetch_add(usize::from(r.valid), Ordering::Relaxed) + usize::from(r.valid);
            observe(EvalEvent::Finished { index: i, done: d, solved: s, valid: r.valid });
            Ok(r)
        })
        .collect();
    let results = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(EvalReport::summarize(strategies[0].label().to_string(), planner, cfg, results, started))
}

/// One copy of `set` per task of `tasks`, adapted to it (in parallel over
/// the tasks; `deploy = None` or 0 batches: unchanged, every network
/// active), and the wall time that took.
pub fn adapt_for_tasks(
    domain: &Domain,
    set: &SpecializerSet,
    deploy: Option<&Deployment>,
    open: OpenRule<'_>,
    tasks: &[String],
    plugin_dirs: &[PathBuf],
) -> Result<(Vec<SpecializerSet>, f64), TrainingError> {
    adapt_for_tasks_observed(domain, set, deploy, open, tasks, plugin_dirs, &|_| {})
}

/// [`adapt_for_tasks`], telling `adapted(done)` as each copy is adapted.
pub fn adapt_for_tasks_observed(
    domain: &Domain,
    set: &SpecializerSet,
    deploy: Option<&Deployment>,
    open: OpenRule<'_>,
    tasks: &[String],
    plugin_dirs: &[PathBuf],
    adapted: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<SpecializerSet>, f64), TrainingError> {
    let t0 = Instant::now();
    let mut copies = Vec::with_capacity(tasks.len());
    for task in tasks {
        domain.task(task).map_err(TrainingError::Setup)?;
        copies.push(set.try_clone()?);
    }
    if let Some(d) = deploy.filter(|d| d.batches > 0) {
        let acfg = d.config(set.n_objects)?;
        let done = AtomicUsize::new(0);
        copies.par_iter_mut().zip(tasks.par_iter()).try_for_each(|(copy, task)| -> Result<(), TrainingError> {
            let mut p = d.learn.open_planner(d.seed, plugin_dirs)?;
            let mut r = rule(open, &d.learner)?;
            adapt(domain, task, copy, &acfg, r.as_mut(), p.as_mut())?;
            adapted(done.fetch_add(1, Ordering::Relaxed) + 1);
            Ok(())
        })?;
    } else {
        copies.iter_mut().for_each(SpecializerSet::activate_all);
    }
    Ok((copies, t0.elapsed().as_secs_f64()))
}

/// Plans with `adapted[k]` (see [`adapt_for_tasks`]) on the problems of
/// task `cfg.tasks[k]`.
pub fn evaluate_with(
    domain: &Domain,
    adapted: &[SpecializerSet],
    cfg: &EvalConfig,
    planner: &str,
    params: &PlannerParams,
    plugin_dirs: &[PathBuf],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(EvalReport, Vec<(String, f64)>), TrainingError> {
    evaluate_with_observed(domain, adapted, cfg, planner, params, plugin_dirs, &finished_only(progress))
}

/// [`evaluate_with`], telling `observe` when each problem starts and ends.
pub fn evaluate_with_observed(
    domain: &Domain,
    adapted: &[SpecializerSet],
    cfg: &EvalConfig,
    planner: &str,
    params: &PlannerParams,
    plugin_dirs: &[PathBuf],
    observe: &(dyn Fn(EvalEvent<'_>) + Sync),
) -> Result<(EvalReport, Vec<(String, f64)>), TrainingError> {
    let strategies = adapted.iter().map(|c| Ok(StrategySpec::Learned { set: SharedSpecializers::new(c.try_clone()?) })).collect::<Result<Vec<_>, TrainingError>>()?;
    let report = evaluate_per_task_observed(domain, cfg, &strategies, planner, params, plugin_dirs, observe)?;
    let per_task = cfg
        .tasks
        .iter()
        .map(|t| {
            let mine: Vec<&ProblemResult> = report.results.iter().filter(|r| &r.problem.task == t).collect();
            (t.clone(), mine.iter().filter(|r| r.valid).count() as f64 / mine.len().max(1) as f64)
        })
        .collect();
    Ok((report, per_task))
}

/// The paper's deployment protocol: for each task of `cfg.tasks` adapt a
/// copy of `set`, then plan with each task's copy on that task's problems of
/// `cfg`. `deploy = None` plans with `set` unchanged.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_adapted(
    domain: &Domain,
    set: &SpecializerSet,
    deploy: Option<&Deployment>,
    open: OpenRule<'_>,
    cfg: &EvalConfig,
    planner: &str,
    params: &PlannerParams,
    plugin_dirs: &[PathBuf],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<AdaptedEval, TrainingError> {
    let (adapted, adapt_time_s) = adapt_for_tasks(domain, set, deploy, open, &cfg.tasks, plugin_dirs)?;
    let (report, per_task) = evaluate_with(domain, &adapted, cfg, planner, params, plugin_dirs, progress)?;
    Ok(AdaptedEval { report, per_task, adapt_time_s })
}

/// Meta-training settings (the CLI's `meta-train` options).
#[derive(Debug, Clone)]
pub struct TrainSettings {
    pub learner: Learner,
    pub objects: usize,
    /// MetaLearn iterations in total (counting those of a resumed state).
    pub iters: u64,
    /// Evaluate on the final tasks every this many iterations (0: only at the end).
    pub eval_every: u64,
    /// Problems per final task in each evaluation.
    pub eval_problems: usize,
    /// Evaluation search time limit per problem, seconds.
    pub eval_timeout: f64,
    /// Evaluation search-effort cap, × objects (0: none).
    pub eval_effort_per_object: usize,
    /// Deployment batches in the curve's evaluations (see [`Deployment`]).
    pub adapt_batches: usize,
    pub seed: u64,
    /// The training tasks MetaLearn samples from (`None`: all the domain's).
    pub train_tasks: Option<Vec<String>>,
    pub inner_iters: usize,
    pub n_grad_est: usize,
    pub learn: LearnSettings,
}

/// `meta-train`'s defaults (the CLI's options and the experiment API's
/// `meta_train` options both start here): the AD learner, 3 objects, 100
/// iterations, evaluations of 4 problems per final task (10 s, effort ≤ 15
/// per object, 10 deployment batches) only at the end, MetaLearn's own inner
/// iterations and `n_gradEst`, and [`LearnSettings::default`].
impl Default for TrainSettings {
    fn default() -> Self {
        Self {
            learner: Learner::ad(),
            objects: 3,
            iters: 100,
            eval_every: 0,
            eval_problems: 4,
            eval_timeout: 10.0,
            eval_effort_per_object: 15,
            adapt_batches: 10,
            seed: 0,
            train_tasks: None,
            inner_iters: metatamp_tamp::learn::meta::DEFAULT_INNER_ITERS,
            n_grad_est: metatamp_tamp::learn::meta::DEFAULT_N_GRAD_EST,
            learn: LearnSettings::default(),
        }
    }
}

/// One point of the learning curve.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CurvePoint {
    pub iteration: u64,
    pub wall_s: f64,
    /// Running mean (EMA 0.9) of L_τ of the test plans (NaN before any;
    /// JSON writes NaN as null, which reads back as NaN).
    #[serde(deserialize_with = "f64_or_nan")]
    pub train_loss: f64,
    /// Solve rate over the final tasks after deployment.
    pub solve_rate: f64,
    pub per_task: Vec<(String, f64)>,
    /// Since the previous point: the share of MetaLearn's test PlanT calls
    /// that returned a plan, and that returned one whose L_τ has a nonzero
    /// gradient.
    #[serde(default)]
    pub plan_share: f64,
    #[serde(default)]
    pub grad_share: f64,
    /// Problems in the evaluation (for binomial errors).
    #[serde(default)]
    pub problems: usize,
}

fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl CurvePoint {
    /// The binomial standard error of `solve_rate`.
    pub fn solve_se(&self) -> f64 {
        (self.solve_rate * (1.0 - self.solve_rate) / self.problems.max(1) as f64).sqrt()
    }
}

/// What the observer of [`meta_train`] is told.
pub enum TrainEvent<'a> {
    /// After each MetaLearn iteration.
    Iteration { state: &'a MetaState, stats: &'a MetaIterStats, loss_ema: f64 },
    /// A curve evaluation starts.
    Evaluating { iteration: u64 },
    /// A curve evaluation ended; its point is the curve's last.
    Evaluated { state: &'a MetaState, curve: &'a [CurvePoint] },
}

/// How a [`meta_train`] run went.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    pub iterations: u64,
    /// Wall time of MetaLearn alone (curve evaluations excluded).
    pub train_time_s: f64,
    pub eval_time_s: f64,
    pub wall_time_s: f64,
    /// Stopped by `stop` before `iters`.
    pub interrupted: bool,
}

impl TrainSettings {
    pub fn meta_config(&self, domain: &Domain) -> Result<MetaConfig, TrainingError> {
        if self.objects == 0 {
            return Err(TrainingError::Setup("objects must be at least 1".into()));
        }
        let mut cfg = MetaConfig::new(domain, self.learner.clone(), self.objects, self.seed);
        if let Some(tasks) = &self.train_tasks {
            if tasks.is_empty() {
                return Err(TrainingError::Setup("train_tasks is empty: name at least one training task".into()));
            }
            for t in tasks {
                domain.task(t).map_err(TrainingError::Setup)?;
            }
            cfg.train_tasks = tasks.clone();
        }
        if self.inner_iters == 0 || self.n_grad_est == 0 {
            return Err(TrainingError::Setup(format!("inner_iters and n_grad_est must be at least 1, got {} and {}", self.inner_iters, self.n_grad_est)));
        }
        cfg.inner_iters = self.inner_iters;
        cfg.n_grad_est = self.n_grad_est;
        cfg.ss_batch = self.learn.ss_batch.max(1);
        cfg.ad = self.learn.ad()?;
        cfg.subset = self.learn.subset(self.objects)?;
        cfg.outer_adam = cfg.ad.adam;
        cfg.inner_keep_optimizer = self.learn.inner_keep_optimizer;
        Ok(cfg)
    }

    /// The curve evaluations' configuration: `eval_problems` per final task.
    pub fn eval_config(&self, domain: &Domain) -> Result<EvalConfig, TrainingError> {
        let eval_timeout = metatamp_tamp::search::time_limit(self.eval_timeout, "eval_timeout").map_err(TrainingError::Setup)?;
        let tasks: Vec<String> = domain.tasks_of(TaskRole::Eval).map(|t| t.name.clone()).collect();
        Ok(EvalConfig {
            problems: self.eval_problems.max(1) * tasks.len(),
            tasks,
            n_objects: self.objects,
            seed: self.seed,
            search: SearchConfig {
                timeout: eval_timeout,
                max_effort: (self.eval_effort_per_object > 0).then(|| self.eval_effort_per_object * self.objects),
                record_attempts: false,
                seed: self.seed,
                motion_check: self.learn.motion_check,
                ..SearchConfig::default()
            },
            validation_refinement: metatamp_tamp::eval::VALIDATION_REFINEMENT,
        })
    }

    pub fn deployment(&self) -> Deployment {
        Deployment { learner: self.learner.clone(), batches: self.adapt_batches, learn: self.learn.clone(), seed: self.seed }
    }
}

/// MetaLearn from `state` up to `s.iters` iterations, evaluating on the
/// final tasks every `s.eval_every` iterations and at the end (points are
/// appended to `curve`; a fresh run with `eval_every > 0` also evaluates at
/// iteration 0, before training). `observe` sees every iteration (to show progress or
/// write checkpoints); an error from it ends the run. `stop` ends the run
/// after the current iteration.
#[allow(clippy::too_many_arguments)]
pub fn meta_train(
    domain: &Domain,
    s: &TrainSettings,
    state: &mut MetaState,
    curve: &mut Vec<CurvePoint>,
    open: OpenRule<'_>,
    plugin_dirs: &[PathBuf],
    stop: Option<&AtomicBool>,
    observe: &mut dyn FnMut(TrainEvent<'_>) -> Result<(), TrainingError>,
) -> Result<TrainSummary, TrainingError> {
    meta_train_observed(domain, s, state, curve, open, plugin_dirs, stop, observe, &|_| {})
}

/// Inside a curve evaluation of [`meta_train_observed`] (from the worker
/// threads): the deployment adaptation starts, the problems start, and each
/// problem's start and end.
#[derive(Debug, Clone, Copy)]
pub enum EvalProgress<'a> {
    /// Adapting a copy of the set to each of `tasks` final tasks (in parallel).
    Adapting { iteration: u64, tasks: usize },
    /// `done` of the `tasks` copies are adapted.
    Adapted { done: usize, tasks: usize },
    /// Solving `problems` problems with the adapted copies.
    Solving { iteration: u64, problems: usize },
    Problem(EvalEvent<'a>),
}

/// [`meta_train`], telling `progress` what each curve evaluation is doing.
#[allow(clippy::too_many_arguments)]
pub fn meta_train_observed(
    domain: &Domain,
    s: &TrainSettings,
    state: &mut MetaState,
    curve: &mut Vec<CurvePoint>,
    open: OpenRule<'_>,
    plugin_dirs: &[PathBuf],
    stop: Option<&AtomicBool>,
    observe: &mut dyn FnMut(TrainEvent<'_>) -> Result<(), TrainingError>,
    progress: &(dyn Fn(EvalProgress<'_>) + Sync),
) -> Result<TrainSummary, TrainingError> {
    let cfg = s.meta_config(domain)?;
    let eval_cfg = s.eval_config(domain)?;
    let deploy = s.deployment();
    let mut planner = s.learn.open_planner(s.seed, plugin_dirs)?;
    let mut learner = rule(open, &s.learner)?;
    let start = state.iteration;
    let started = Instant::now();
    // A resumed run's curve goes on from its last point's wall time.
    let wall_before = curve.last().map_or(0.0, |p| p.wall_s);
    let mut eval_s = 0.0;
    let mut loss_ema = curve.last().map_or(f64::NAN, |p| p.train_loss);
    let mut interrupted = false;
    // Test PlanT calls since the last point: (calls, with a plan, with a gradient).
    let mut calls = (0usize, 0usize, 0usize);
    let evaluate_now = |state: &MetaState, curve: &mut Vec<CurvePoint>, loss_ema: f64, calls: &mut (usize, usize, usize), eval_s: &mut f64, observe: &mut dyn FnMut(TrainEvent<'_>) -> Result<(), TrainingError>| -> Result<(), TrainingError> {
        observe(TrainEvent::Evaluating { iteration: state.iteration })?;
        let t = Instant::now();
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Evaluation);
        progress(EvalProgress::Adapting { iteration: state.iteration, tasks: eval_cfg.tasks.len() });
        let (adapted, adapt_time_s) = adapt_for_tasks_observed(domain, &state.set, Some(&deploy), open, &eval_cfg.tasks, plugin_dirs, &|done| progress(EvalProgress::Adapted { done, tasks: eval_cfg.tasks.len() }))?;
        progress(EvalProgress::Solving { iteration: state.iteration, problems: eval_cfg.problems });
        let (report, per_task) = evaluate_with_observed(domain, &adapted, &eval_cfg, &s.learn.planner, &PlannerParams::default(), plugin_dirs, &|e| progress(EvalProgress::Problem(e)))?;
        let r = AdaptedEval { report, per_task, adapt_time_s };
        *eval_s += t.elapsed().as_secs_f64();
        let share = |k: usize| k as f64 / calls.0.max(1) as f64;
        let point = CurvePoint {
            iteration: state.iteration,
            wall_s: wall_before + started.elapsed().as_secs_f64(),
            train_loss: loss_ema,
            solve_rate: r.report.solve_rate,
            per_task: r.per_task,
            plan_share: share(calls.1),
            grad_share: share(calls.2),
            problems: r.report.problems,
        };
        *calls = (0, 0, 0);
        curve.push(point);
        observe(TrainEvent::Evaluated { state, curve })?;
        Ok(())
    };
    // A periodic curve starts before training (the paper's curves start at 0).
    if s.eval_every > 0 && state.iteration == 0 && state.iteration < s.iters && curve.is_empty() {
        evaluate_now(state, curve, loss_ema, &mut calls, &mut eval_s, observe)?;
    }
    while state.iteration < s.iters {
        if stop.is_some_and(|f| f.load(Ordering::SeqCst)) {
            interrupted = true;
            break;
        }
        let st = meta_learn_iteration(domain, &cfg, state, learner.as_mut(), planner.as_mut())?;
        calls.0 += cfg.n_grad_est.max(1);
        calls.1 += st.test_plans;
        calls.2 += st.test_with_gradient;
        if st.test_loss.is_finite() {
            loss_ema = if loss_ema.is_finite() { 0.9 * loss_ema + 0.1 * st.test_loss } else { st.test_loss };
        }
        observe(TrainEvent::Iteration { state, stats: &st, loss_ema })?;
        if (s.eval_every > 0 && state.iteration.is_multiple_of(s.eval_every)) || state.iteration == s.iters {
            evaluate_now(state, curve, loss_ema, &mut calls, &mut eval_s, observe)?;
        }
    }
    let wall = started.elapsed().as_secs_f64();
    Ok(TrainSummary { iterations: state.iteration - start, train_time_s: wall - eval_s, eval_time_s: eval_s, wall_time_s: wall, interrupted })
}

/// The first evaluated iteration whose solve rate reached `threshold`
/// (e.g. 0.5 for the paper's "iterations to 50 %").
pub fn iterations_to(curve: &[CurvePoint], threshold: f64) -> Option<u64> {
    curve.iter().find(|p| p.solve_rate >= threshold).map(|p| p.iteration)
}

/// The curve as CSV (`iteration,wall_s,train_loss,solve_rate,solve_se,plan_share,grad_share`).
pub fn curve_csv(curve: &[CurvePoint]) -> String {
    let mut csv = String::from("iteration,wall_s,train_loss,solve_rate,solve_se,plan_share,grad_share\n");
    for p in curve {
        csv.push_str(&format!("{},{:.1},{:.6},{:.4},{:.4},{:.3},{:.3}\n", p.iteration, p.wall_s, p.train_loss, p.solve_rate, p.solve_se(), p.plan_share, p.grad_share));
    }
    csv
}

#[cfg(test)]
mod curve_tests {
    use super::*;

    /// A curve whose first point has no loss yet (iteration 0) reads back:
    /// JSON writes NaN as null, and a resumed run must keep its points.
    #[test]
    fn a_curve_with_nan_losses_round_trips() {
        let p = CurvePoint { iteration: 0, wall_s: 1.0, train_loss: f64::NAN, solve_rate: 0.5, per_task: vec![("t".into(), 0.5)], plan_share: 0.0, grad_share: 0.0, problems: 4 };
        let text = serde_json::to_string(&vec![p.clone(), CurvePoint { iteration: 10, train_loss: 2.0, ..p }]).unwrap();
        let back: Vec<CurvePoint> = serde_json::from_str(&text).unwrap();
        assert_eq!(back.len(), 2);
        assert!(back[0].train_loss.is_nan() && back[1].train_loss == 2.0);
        assert!((back[0].solve_se() - 0.25).abs() < 1e-12);
    }
}

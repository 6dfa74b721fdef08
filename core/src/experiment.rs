//! The scripting frontend for experiments: `metatamp run SCRIPT`.
//!
//! An experiment is a short rhai script (see `scripts/`) that loads a domain,
//! runs evaluations, meta-training and adaptation, and writes tables, JSON and
//! plots under an output folder. The
//! script describes *what* to run; every evaluation runs natively, in
//! parallel, with a progress bar.
//!
//! Script API (one place for all of it, see [`register`]):
//! - `profile()` → `"quick"` or `"full"`; `out_dir()` → the output folder;
//!   `seed()` → the base seed (`--seed`).
//! - `load_domain(path)` → a `Domain` (errors carry `file:line:col`).
//! - `tasks(domain, "eval"|"train")` → task names.
//! - `evaluate(domain, #{ strategy, objects, problems, timeout, max_effort,
//!   seed, planner, planner_params, tasks, samples_per_step })` → a map with
//!   `solve_rate, solved, problems, search_effort, paper_effort,
//!   first_place_back, side_grasps_away (shares, () when none), median_time_s, p90_time_s,
//!   mean_motion_calls, wall_time_s, validator_rejections`, `stop_reasons`
//!   (why the searches ended, counted) and `times` (each problem's time, or
//!   -1 when unsolved, for anytime curves).
//! - `write_text(name, text)`, `write_json(name, value)`: files under the
//!   output folder (names may not leave it).
//! - `table_md(headers, rows)` → a Markdown table (floats with one decimal);
//!   `fmt(x, decimals)` → a number as text.
//! - `evaluate(domain, #{ strategy: "learned", specializers: S, .. })` plans
//!   with learned specializers `S` as they are (no deployment learning);
//!   `objects` defaults to, and must equal, the count `S` was built for.
//!
//! Learning (the paper's MetaLearn with AD or SS, `crate::training`):
//! - `meta_train(domain, #{ learner: "ad"|"ss", objects, iters, eval_every,
//!   eval_problems, eval_timeout, eval_effort_per_object, adapt_batches, seed,
//!   train_tasks, backend, hidden, inner_iters, n_grad_est, label, checkpoint,
//!   <learner options> })` → `#{ curve: [[iteration, solve %], ..],
//!   loss_curve, final_solve_rate (0–1), final_per_task, iters_to_50 (first
//!   evaluated iteration with ≥ 50 %, or -1), train_time_s (MetaLearn alone),
//!   eval_time_s, wall_time_s, checkpoint (path or ()), specializers, label,
//!   learner, objects, iters }`. `eval_problems` is per final task; with
//!   `eval_every > 0` the curve starts at iteration 0 (before training); the curve
//!   evaluates with deployment (`adapt_batches`) under `eval_timeout` and an
//!   effort cap of `eval_effort_per_object` × objects (0: none).
//!   `checkpoint` is a file name under the output folder (the run's summary
//!   goes beside it as `NAME.run.json`); with `reuse: true` a finished run
//!   with the same settings, domain and seed is loaded instead of trained
//!   again (`reused` says which), so a long script can be restarted.
//! - `init_specializers(domain, #{ objects, backend, hidden, seed, learner })`
//!   → randomly initialised `Specializers`.
//! - `adapt(domain, S, #{ task, learner, batches, seed, <learner options> })`
//!   → a new `Specializers` adapted to `task` (`S` is unchanged). `batches`:
//!   AD's batches of the task's training data (default 10); 0 = no learning.
//!   `learner` defaults to the one `S` was trained with.
//! - `adapt_and_evaluate(domain, S, #{ learner, batches, objects, problems,
//!   timeout, max_effort, seed, tasks, planner_params, label, budgets,
//!   <learner options> })`: the paper's deployment protocol — one adapted copy
//!   per task, each planning on its task's problems (the very problems
//!   `evaluate` draws for the same tasks/count/seed). Returns `evaluate`'s map
//!   plus `per_task` and `adapt_time_s`; with `budgets: [#{ timeout,
//!   max_effort, label }, ..]` an array of such maps from one adaptation.
//! - `load_specializers(domain, path)`, `save_specializers(domain, S, name)`:
//!   checkpoints (`metatamp adapt` / `eval --strategy learned` read them).
//! - `Specializers` values have `objects`, `learner` and `iteration`.
//! - Learner options (as `metatamp meta-train`): `planner, n_plans,
//!   n_skeletons, t0, tau, plan_timeout, batch, lr, failure_weight, partial_plans, per_step, ss_batch, ss_timeout,
//!   ss_effort_per_object, ss_graded, motion_check, inner_keep_optimizer`.
//!
//! Every option map is checked: an unknown name or a wrong type is an error
//! at the call's `file:line:col`.
//!
//! Output:
//! - `plan_view(domain, #{ task, objects, seed, strategy, timeout, max_effort,
//!   planner, attempts }, "name.html")` → solves one problem and writes the
//!   self-contained 3-D plan viewer page; returns `#{ solved, bytes, steps }`.
//! - `plot_curve(name, title, x_label, y_label, #{ series: [[x, y], ...] })`,
//!   `plot_budget(name, title, x_label, #{ series: [[budget, solve %], ...] })`,
//!   `plot_budget_log(..)` (the same on a log10 budget axis),
//!   `plot_percent(name, title, x_label, y_label, #{ series })` (a curve with
//!   a 0–100 % y axis; a point may be `[x, y, lo, hi]`, an interval, and a
//!   series `#{ points, style: "band"|"bars", dashed, width }`; an array of
//!   `[name, points]` pairs keeps the legend in its order),
//!   `plot_box(name, title, y_label, keys, [[label, [values per key]], ..])`
//!   (box plots, one category per group, a box per key),
//!   `plot_histogram(name, title, x_label, values, bins)`: SVG + PNG plots.
//! - `wilson(solved, n)` → `[lo, hi]`, the 95 % Wilson score interval in %;
//!   `box_stats(values)` → `#{ n, q1, median, q3, low, high, mean, outliers }`
//!   (the numbers `plot_box` draws, `()` for no values);
//!   `read_json(path)`, `read_csv(path)` (an array of maps, one per row):
//!   earlier results, to draw figures from committed data.
//! - `machine()` → a one-line description of this machine; `now()` → a UTC
//!   timestamp; `elapsed()` → seconds since the script started.

use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rhai::{Array, Dynamic, Engine, EvalAltResult, FLOAT, INT, Map, NativeCallContext};

use metatamp_plugin_api::PlannerParams;
use metatamp_plugin_api::learner::LearnRule;
use metatamp_script::{Limits, ScriptError, host_error, sandboxed_engine};
use metatamp_tamp::eval::{EvalConfig, EvalReport, StrategySpec, evaluate};
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::meta::{Learner, MetaState};
use metatamp_tamp::learn::specializers::{SharedSpecializers, SpecializerSet};
use metatamp_tamp::search::SearchConfig;
use metatamp_tamp::{Domain, TaskRole};

use crate::units::Executor;
use crate::training::{CurvePoint, Deployment, LearnSettings, TrainEvent, TrainSettings, adapt_copy, adapt_for_tasks, evaluate_with, init_specializers, iterations_to, meta_train};

type HostResult<T> = Result<T, Box<EvalAltResult>>;

/// Where and how an experiment runs.
#[derive(Debug, Clone)]
pub struct ExperimentContext {
    pub profile: String,
    pub out_dir: PathBuf,
    pub plugin_dirs: Vec<PathBuf>,
    pub seed: u64,
    pub quiet: bool,
    /// Where the heavy calls run (`crate::units`): here, or as units.
    pub executor: Executor,
    /// `run --arg KEY=VALUE`: what the script reads with `arg(KEY)`.
    pub args: ScriptArgs,
}

/// The script's arguments (`metatamp run SCRIPT --arg KEY=VALUE ...`), and
/// which of them the script read, so that a misspelt key is reported.
#[derive(Debug, Clone, Default)]
pub struct ScriptArgs {
    values: std::collections::BTreeMap<String, String>,
    read: Arc<std::sync::Mutex<std::collections::BTreeSet<String>>>,
}

impl ScriptArgs {
    /// From `KEY=VALUE` words; a word without `=`, an empty key or a key
    /// given twice is an error.
    pub fn parse<S: AsRef<str>>(words: &[S]) -> Result<Self, String> {
        let mut values = std::collections::BTreeMap::new();
        for w in words {
            let w = w.as_ref();
            let Some((k, v)) = w.split_once('=') else { return Err(format!("--arg `{w}`: expected KEY=VALUE")) };
            let k = k.trim();
            if k.is_empty() {
                return Err(format!("--arg `{w}`: the key is empty (expected KEY=VALUE)"));
            }
            if values.insert(k.to_string(), v.to_string()).is_some() {
                return Err(format!("--arg {k}: given twice"));
            }
        }
        Ok(Self { values, read: Arc::default() })
    }

    fn get(&self, k: &str) -> Option<&str> {
        self.read.lock().unwrap_or_else(|e| e.into_inner()).insert(k.to_string());
        self.values.get(k).map(String::as_str)
    }

    /// The keys given that the script never read (each is worth a warning:
    /// likely misspelt).
    pub fn unread(&self) -> Vec<String> {
        let read = self.read.lock().unwrap_or_else(|e| e.into_inner());
        self.values.keys().filter(|k| !read.contains(*k)).cloned().collect()
    }
}

/// `arg(KEY, default)`: the value given, parsed as the default's type
/// (string, integer, float or bool), or the default.
fn script_arg(ctx: &NativeCallContext, args: &ScriptArgs, k: &str, default: Dynamic) -> HostResult<Dynamic> {
    let Some(v) = args.get(k) else { return Ok(default) };
    let bad = |what: &str| host_error(ctx, format!("--arg {k}={v}: expected {what} (the script's default is {default})"));
    if default.is_int() {
        v.trim().parse::<INT>().map(Dynamic::from_int).map_err(|_| bad("an integer"))
    } else if default.is_float() {
        v.trim().parse::<FLOAT>().ok().filter(|x| x.is_finite()).map(Dynamic::from_float).ok_or_else(|| bad("a finite number"))
    } else if default.is_bool() {
        v.trim().parse::<bool>().map(Dynamic::from_bool).map_err(|_| bad("true or false"))
    } else if default.is_string() {
        Ok(Dynamic::from(v.to_string()))
    } else {
        Err(host_error(ctx, format!("arg(\"{k}\", default): the default must be a string, integer, float or bool, got {}", default.type_name())))
    }
}

/// The script's handle on a loaded domain.
#[derive(Clone)]
pub struct DomainHandle(pub Arc<Domain>);

fn opt_f(ctx: &NativeCallContext, m: &Map, k: &str, default: f64) -> HostResult<f64> {
    match m.get(k) {
        None => Ok(default),
        Some(v) => v
            .as_float()
            .ok()
            .or_else(|| v.as_int().ok().map(|i| i as f64))
            .ok_or_else(|| host_error(ctx, format!("`{k}` must be a number, got {}", v.type_name()))),
    }
}

fn opt_b(ctx: &NativeCallContext, m: &Map, k: &str, default: bool) -> HostResult<bool> {
    match m.get(k) {
        None => Ok(default),
        Some(v) => v.as_bool().map_err(|_| host_error(ctx, format!("`{k}` must be true or false, got {}", v.type_name()))),
    }
}

fn opt_i(ctx: &NativeCallContext, m: &Map, k: &str, default: i64) -> HostResult<i64> {
    match m.get(k) {
        None => Ok(default),
        Some(v) => v.as_int().map_err(|_| host_error(ctx, format!("`{k}` must be an integer, got {}", v.type_name()))),
    }
}

fn opt_s(ctx: &NativeCallContext, m: &Map, k: &str, default: &str) -> HostResult<String> {
    match m.get(k) {
        None => Ok(default.to_string()),
        Some(v) => v
            .clone()
            .into_immutable_string()
            .map(|s| s.to_string())
            .map_err(|t| host_error(ctx, format!("`{k}` must be a string, got {t}"))),
    }
}

/// A path under the output folder; refuses absolute paths and `..`.
fn out_path(ctx: &NativeCallContext, exp: &ExperimentContext, name: &str) -> HostResult<PathBuf> {
    let p = Path::new(name);
    if p.is_absolute() || p.components().any(|c| matches!(c, Component::ParentDir)) || name.is_empty() {
        return Err(host_error(ctx, format!("output name `{name}` must be a relative path inside the output folder")));
    }
    let full = exp.out_dir.join(p);
    if let Some(parent) = full.parent() {
        std::fs::create_dir_all(parent).map_err(|e| host_error(ctx, format!("cannot create {}: {e}", parent.display())))?;
    }
    Ok(full)
}

fn run_evaluate(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, m: &Map) -> HostResult<Map> {
    check_options(ctx, "evaluate", m, &["strategy", "specializers", "objects", "problems", "timeout", "max_effort", "seed", "planner", "planner_params", "tasks", "samples_per_step", "label"])?;
    let domain = d.0.clone();
    let mut default_objects = 3;
    let strategy = match opt_s(ctx, m, "strategy", "handcrafted")?.as_str() {
        "random" => StrategySpec::Random { samples_per_step: opt_i(ctx, m, "samples_per_step", 3)?.max(1) as usize },
        "handcrafted" => StrategySpec::Handcrafted,
        "learned" => {
            let h = opt_specializers(ctx, m, "evaluate")?
                .ok_or_else(|| host_error(ctx, "evaluate: strategy \"learned\" needs `specializers` (from meta_train(..).specializers, adapt, init_specializers or load_specializers)"))?;
            default_objects = h.objects as i64;
            StrategySpec::Learned { set: h.set.clone() }
        }
        other => return Err(host_error(ctx, format!("evaluate: unknown strategy `{other}` (random, handcrafted, learned)"))),
    };
    if m.contains_key("specializers") && !matches!(strategy, StrategySpec::Learned { .. }) {
        return Err(host_error(ctx, "evaluate: `specializers` is only used with strategy \"learned\""));
    }
    let spec = eval_spec(ctx, exp, &domain, m, "evaluate", default_objects)?;
    if matches!(strategy, StrategySpec::Learned { .. }) && spec.cfg.n_objects as i64 != default_objects {
        return Err(host_error(ctx, format!("evaluate: the specializers were built for {default_objects} objects, not {} (`objects`)", spec.cfg.n_objects)));
    }
    let EvalSpec { cfg, planner, params, timeout, max_effort } = spec;
    let objects = cfg.n_objects as INT;
    let seed = cfg.seed;
    let label = opt_s(ctx, m, "label", strategy.label())?;
    let dirs = exp.plugin_dirs.clone();
    // Fail fast on a wrong planner before starting the workers.
    crate::plugin::open_planner(&planner, &params, seed, &dirs).map_err(|e| host_error(ctx, e.to_string()))?;
    let make = || crate::plugin::open_planner(&planner, &params, seed, &dirs).map_err(|e| e.to_string());
    let bar = if exp.quiet { ProgressBar::hidden() } else { ProgressBar::new(cfg.problems as u64) };
    bar.set_style(
        ProgressStyle::with_template("{prefix:32} [{bar:30}] {pos}/{len} solved {msg} ({elapsed}, eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("{label} {objects} obj"));
    let progress = |done: usize, solved: usize| {
        bar.set_position(done as u64);
        bar.set_message(solved.to_string());
    };
    let report = evaluate(&domain, &cfg, &strategy, &planner, &make, &progress, None).map_err(|e| host_error(ctx, e))?;
    bar.finish_and_clear();
    Ok(report_map(&label, objects, timeout, max_effort, &report))
}

/// An evaluation report as the script sees it.
fn report_map(label: &str, objects: INT, timeout: f64, max_effort: Option<usize>, report: &EvalReport) -> Map {
    let mut out = Map::new();
    let f = |v: f64| Dynamic::from_float(v);
    out.insert("label".into(), Dynamic::from(label.to_string()));
    out.insert("strategy".into(), Dynamic::from(report.strategy.clone()));
    out.insert("objects".into(), Dynamic::from_int(objects));
    out.insert("solve_rate".into(), f(report.solve_rate));
    out.insert("solved".into(), Dynamic::from_int(report.solved as INT));
    out.insert("problems".into(), Dynamic::from_int(report.problems as INT));
    out.insert("search_effort".into(), f(report.search_effort));
    out.insert("paper_effort".into(), f(report.paper_effort));
    let share = |(a, b): (usize, usize)| if b > 0 { f(a as f64 / b as f64) } else { Dynamic::UNIT };
    out.insert("first_place_back".into(), share(report.first_place_back));
    out.insert("first_place_back_n".into(), Dynamic::from_int(report.first_place_back.1 as INT));
    out.insert("side_grasps_away".into(), share(report.side_grasps_away));
    out.insert("side_grasps_n".into(), Dynamic::from_int(report.side_grasps_away.1 as INT));
    out.insert("median_time_s".into(), f(report.median_time_s));
    out.insert("p90_time_s".into(), f(report.p90_time_s));
    out.insert("mean_motion_calls".into(), f(report.mean_motion_calls));
    out.insert("wall_time_s".into(), f(report.wall_time_s));
    out.insert("timeout_s".into(), f(timeout));
    out.insert("max_effort".into(), max_effort.map_or(Dynamic::UNIT, |e| Dynamic::from_int(e as INT)));
    out.insert("validator_rejections".into(), Dynamic::from_int(report.validator_rejections as INT));
    let times: Array = report.results.iter().map(|r| f(if r.valid { r.time_s } else { -1.0 })).collect();
    out.insert("times".into(), Dynamic::from_array(times));
    // Why each search ended, counted (e.g. #{ Solved: 7, NoMoreSkeletons: 5 }).
    let mut stops = Map::new();
    for r in &report.results {
        let k = match (&r.stop, &r.error) {
            (_, Some(_)) => "Error".to_string(),
            (Some(s), None) => format!("{s:?}"),
            (None, None) => "Unknown".to_string(),
        };
        let n = stops.get(k.as_str()).and_then(|v| v.as_int().ok()).unwrap_or(0);
        stops.insert(k.into(), Dynamic::from_int(n + 1));
    }
    out.insert("stop_reasons".into(), Dynamic::from_map(stops));
    out
}

/// Refuses options a function does not know (typos would otherwise be
/// silently ignored and an experiment would run with defaults).
fn check_options(ctx: &NativeCallContext, func: &str, m: &Map, known: &[&str]) -> HostResult<()> {
    for k in m.keys() {
        if !known.contains(&k.as_str()) {
            return Err(host_error(ctx, format!("{func}: unknown option `{k}` (options: {})", known.join(", "))));
        }
    }
    Ok(())
}

fn opt_strings(ctx: &NativeCallContext, m: &Map, k: &str) -> HostResult<Option<Vec<String>>> {
    let Some(v) = m.get(k) else { return Ok(None) };
    let a = v.clone().try_cast::<Array>().ok_or_else(|| host_error(ctx, format!("`{k}` must be an array of strings, got {}", v.type_name())))?;
    a.into_iter()
        .map(|t| t.into_immutable_string().map(|s| s.to_string()).map_err(|t| host_error(ctx, format!("`{k}` must contain strings, found {t}"))))
        .collect::<HostResult<Vec<_>>>()
        .map(Some)
}

fn opt_usize(ctx: &NativeCallContext, m: &Map, k: &str, default: usize, min: usize) -> HostResult<usize> {
    let v = opt_i(ctx, m, k, default as i64)?;
    if v < min as i64 {
        return Err(host_error(ctx, format!("`{k}` must be at least {min}, got {v}")));
    }
    Ok(v as usize)
}

fn opt_specializers(ctx: &NativeCallContext, m: &Map, func: &str) -> HostResult<Option<SpecializersHandle>> {
    match m.get("specializers") {
        None => Ok(None),
        Some(v) => v
            .clone()
            .try_cast::<SpecializersHandle>()
            .map(Some)
            .ok_or_else(|| host_error(ctx, format!("{func}: `specializers` must be a Specializers value (e.g. meta_train(..).specializers), got {}", v.type_name()))),
    }
}

/// Learned specializers held by a script: `Σ(W)` plus what it was made for.
#[derive(Clone)]
pub struct SpecializersHandle {
    pub set: SharedSpecializers,
    /// The learner it was (meta-)trained with: the default for `adapt`.
    pub learner: Learner,
    pub objects: usize,
    /// MetaLearn iterations behind it.
    pub iteration: u64,
    /// A stand-in for a unit's result that does not exist yet
    /// (`crate::units`, collecting passes only).
    pub pending: bool,
}

impl SpecializersHandle {
    pub fn new(set: SpecializerSet, learner: Learner, iteration: u64) -> Self {
        let objects = set.n_objects;
        Self { set: SharedSpecializers::new(set), learner, objects, iteration, pending: false }
    }
    /// A copy of the set (the handle's stays untouched).
    fn copy(&self, ctx: &NativeCallContext) -> HostResult<SpecializerSet> {
        let g = self.set.0.lock().map_err(|_| host_error(ctx, "the specializer set's lock is poisoned (a thread panicked)"))?;
        g.try_clone().map_err(|e| host_error(ctx, e.to_string()))
    }
}

/// The options of the learners (see [`LearnSettings`]), shared by
/// `meta_train`, `adapt` and `adapt_and_evaluate`.
const LEARN_OPTIONS: [&str; 17] = ["planner", "n_plans", "n_skeletons", "t0", "tau", "plan_timeout", "batch", "lr", "failure_weight", "partial_plans", "per_step", "ss_batch", "ss_timeout", "ss_effort_per_object", "ss_graded", "motion_check", "inner_keep_optimizer"];

/// The `hidden` option: layer widths, each an integer ≥ 1 (default the
/// paper's, `PAPER_HIDDEN`).
fn opt_hidden(ctx: &NativeCallContext, m: &Map) -> HostResult<Vec<usize>> {
    match m.get("hidden") {
        None => Ok(metatamp_tamp::learn::specializers::PAPER_HIDDEN.to_vec()),
        Some(v) => v
            .clone()
            .try_cast::<Array>()
            .ok_or_else(|| host_error(ctx, format!("`hidden` must be an array of layer widths, got {}", v.type_name())))?
            .into_iter()
            .map(|w| w.as_int().ok().filter(|w| *w >= 1).map(|w| w as usize).ok_or_else(|| host_error(ctx, "`hidden`: each layer width must be an integer ≥ 1")))
            .collect(),
    }
}

fn learn_settings(ctx: &NativeCallContext, m: &Map) -> HostResult<LearnSettings> {
    let d = LearnSettings::default();
    Ok(LearnSettings {
        planner: opt_s(ctx, m, "planner", &d.planner)?,
        n_plans: opt_usize(ctx, m, "n_plans", d.n_plans, 1)?,
        n_skeletons: opt_usize(ctx, m, "n_skeletons", d.n_skeletons, 1)?,
        t0: opt_f(ctx, m, "t0", d.t0)?,
        tau: opt_f(ctx, m, "tau", d.tau)?,
        plan_timeout: opt_f(ctx, m, "plan_timeout", d.plan_timeout)?,
        batch: opt_usize(ctx, m, "batch", d.batch, 1)?,
        lr: opt_f(ctx, m, "lr", d.lr)?,
        failure_weight: opt_f(ctx, m, "failure_weight", d.failure_weight)?,
        partial_plans: opt_b(ctx, m, "partial_plans", d.partial_plans)?,
        per_step: opt_b(ctx, m, "per_step", d.per_step)?,
        ss_batch: opt_usize(ctx, m, "ss_batch", d.ss_batch, 1)?,
        ss_timeout: opt_f(ctx, m, "ss_timeout", d.ss_timeout)?,
        ss_effort_per_object: opt_usize(ctx, m, "ss_effort_per_object", d.ss_effort_per_object, 1)?,
        ss_graded: opt_b(ctx, m, "ss_graded", d.ss_graded)?,
        motion_check: opt_s(ctx, m, "motion_check", &d.motion_check.to_string())?.parse().map_err(|e: String| host_error(ctx, e))?,
        inner_keep_optimizer: opt_b(ctx, m, "inner_keep_optimizer", d.inner_keep_optimizer)?,
    })
}

fn opt_learner(ctx: &NativeCallContext, m: &Map, default: Learner) -> HostResult<Learner> {
    match m.get("learner") {
        None => Ok(default),
        Some(_) => Learner::parse(&opt_s(ctx, m, "learner", "")?).map_err(|e| host_error(ctx, format!("`learner`: {e}"))),
    }
}

/// An evaluation's problems and budget, from the options `evaluate` and
/// `adapt_and_evaluate` share.
struct EvalSpec {
    cfg: EvalConfig,
    planner: String,
    params: PlannerParams,
    timeout: f64,
    max_effort: Option<usize>,
}

fn eval_spec(ctx: &NativeCallContext, exp: &ExperimentContext, domain: &Domain, m: &Map, func: &str, default_objects: i64) -> HostResult<EvalSpec> {
    let objects = opt_i(ctx, m, "objects", default_objects)?;
    let problems = opt_i(ctx, m, "problems", 20)?;
    if objects < 1 || problems < 1 {
        return Err(host_error(ctx, format!("{func}: `objects` and `problems` must be at least 1")));
    }
    let timeout = opt_f(ctx, m, "timeout", 30.0)?;
    let timeout_d = metatamp_tamp::search::time_limit(timeout, "`timeout`").map_err(|e| host_error(ctx, format!("{func}: {e}")))?;
    let max_effort = match m.get("max_effort") {
        None => None,
        Some(_) => Some(opt_i(ctx, m, "max_effort", 0)?.max(1) as usize),
    };
    let tasks = match opt_strings(ctx, m, "tasks")? {
        None => domain.tasks_of(TaskRole::Eval).map(|t| t.name.clone()).collect(),
        Some(t) => t,
    };
    if tasks.is_empty() {
        return Err(host_error(ctx, format!("{func}: `tasks` is empty")));
    }
    for t in &tasks {
        domain.task(t).map_err(|e| host_error(ctx, e))?;
    }
    let seed = opt_i(ctx, m, "seed", exp.seed as i64)? as u64;
    let planner = opt_s(ctx, m, "planner", "rrt-connect")?;
    let params = PlannerParams::parse(&opt_s(ctx, m, "planner_params", "")?).map_err(|e| host_error(ctx, e))?;
    let cfg = EvalConfig {
        tasks,
        n_objects: objects as usize,
        problems: problems as usize,
        seed,
        search: SearchConfig { timeout: timeout_d, max_effort, seed, ..SearchConfig::default() },
        validation_refinement: metatamp_tamp::eval::VALIDATION_REFINEMENT,
    };
    Ok(EvalSpec { cfg, planner, params, timeout, max_effort })
}

fn bar(exp: &ExperimentContext, len: u64, template: &str, prefix: String) -> ProgressBar {
    let b = if exp.quiet { ProgressBar::hidden() } else { ProgressBar::new(len) };
    b.set_style(ProgressStyle::with_template(template).expect("static template").progress_chars("=> "));
    b.set_prefix(prefix);
    b
}

const EVAL_BAR: &str = "{prefix:32} [{bar:30}] {pos}/{len} solved {msg} ({elapsed}, eta {eta})";

fn run_meta_train(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, m: &Map) -> HostResult<Map> {
    let mut known = vec![
        "learner", "objects", "iters", "eval_every", "eval_problems", "eval_timeout", "eval_effort_per_object", "adapt_batches", "seed", "train_tasks", "backend",
        "hidden", "inner_iters", "n_grad_est", "label", "checkpoint", "reuse",
    ];
    known.extend(LEARN_OPTIONS);
    check_options(ctx, "meta_train", m, &known)?;
    let domain = d.0.clone();
    let learner = opt_learner(ctx, m, Learner::ad())?;
    let hidden = opt_hidden(ctx, m)?;
    let d = TrainSettings::default();
    let settings = TrainSettings {
        learner: learner.clone(),
        objects: opt_usize(ctx, m, "objects", d.objects, 1)?,
        iters: opt_usize(ctx, m, "iters", d.iters as usize, 0)? as u64,
        eval_every: opt_usize(ctx, m, "eval_every", d.eval_every as usize, 0)? as u64,
        eval_problems: opt_usize(ctx, m, "eval_problems", d.eval_problems, 1)?,
        eval_timeout: opt_f(ctx, m, "eval_timeout", d.eval_timeout)?,
        eval_effort_per_object: opt_usize(ctx, m, "eval_effort_per_object", d.eval_effort_per_object, 0)?,
        adapt_batches: opt_usize(ctx, m, "adapt_batches", d.adapt_batches, 0)?,
        seed: opt_i(ctx, m, "seed", exp.seed as i64)? as u64,
        train_tasks: opt_strings(ctx, m, "train_tasks")?,
        inner_iters: opt_usize(ctx, m, "inner_iters", d.inner_iters, 1)?,
        n_grad_est: opt_usize(ctx, m, "n_grad_est", d.n_grad_est, 1)?,
        learn: learn_settings(ctx, m)?,
    };
    let backend = opt_s(ctx, m, "backend", "native")?;
    let label = opt_s(ctx, m, "label", &format!("{} {} obj", learner.name(), settings.objects))?;
    let checkpoint = match m.get("checkpoint") {
        None => None,
        Some(_) => Some(out_path(ctx, exp, &opt_s(ctx, m, "checkpoint", "")?)?),
    };
    // Settings errors before the (slow) network setup.
    settings.meta_config(&domain).map_err(|e| host_error(ctx, e.to_string()))?;
    settings.eval_config(&domain).map_err(|e| host_error(ctx, e.to_string()))?;
    let reuse = m.get("reuse").map(|v| v.as_bool().map_err(|_| host_error(ctx, format!("`reuse` must be true or false, got {}", v.type_name())))).transpose()?.unwrap_or(false);
    if reuse && checkpoint.is_none() {
        return Err(host_error(ctx, "meta_train: `reuse` needs `checkpoint` (the finished run is found by its checkpoint)"));
    }
    // What must match for a finished run to stand in for this one.
    let settings_key = format!("{settings:?} backend={backend} hidden={hidden:?} domain_hash={}", domain.source_hash);
    if let (true, Some(ck)) = (reuse, &checkpoint)
        && let Some(out) = reuse_run(ctx, exp, &domain, ck, &settings_key)?
    {
        return Ok(out);
    }
    let started = Instant::now();
    let ck_json = || serde_json::json!({ "learner": learner.name(), "learn": &settings.learn, "inner_iters": settings.inner_iters, "n_grad_est": settings.n_grad_est, "hidden": &hidden, "train_tasks": &settings.train_tasks });
    // An unfinished run of these settings (killed or interrupted) goes on
    // from its last progress checkpoint; see `Progress`.
    let resumed = match &checkpoint {
        Some(ck) => Progress::load(ck, &domain, &settings_key, &exp.plugin_dirs).map_err(|e| host_error(ctx, e))?,
        None => None,
    };
    let (mut state, mut curve, before) = match resumed {
        Some((state, p)) => {
            log::info!("meta_train {label}: resuming at iteration {} of {}", state.iteration, settings.iters);
            (state, p.curve, (p.train_time_s, p.eval_time_s, p.wall_time_s))
        }
        None => {
            let set = init_specializers(&domain, &backend, &hidden, settings.objects, settings.seed, &exp.plugin_dirs).map_err(|e| host_error(ctx, e.to_string()))?;
            (MetaState { set, iteration: 0 }, Vec::new(), (0.0, 0.0, 0.0))
        }
    };
    let b = bar(exp, settings.iters, "{prefix:24} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})", format!("meta-train {label}"));
    b.set_position(state.iteration);
    let mut last: Option<f64> = curve.last().map(|p| p.solve_rate);
    // Evaluation time in this session, for the progress record.
    let (mut eval_started, mut eval_here) = (Instant::now(), 0.0);
    let open = rule_opener(exp);
    let summary = meta_train(&domain, &settings, &mut state, &mut curve, &open, &exp.plugin_dirs, None, &mut |ev| {
        match ev {
            TrainEvent::Iteration { state, stats, loss_ema } => {
                b.set_position(state.iteration);
                let solve = last.map_or("-".to_string(), |r| format!("{:.0} %", 100.0 * r));
                b.set_message(format!("loss {loss_ema:.4} feasible {}/{} solve {solve}", stats.test_feasible, stats.test_plans));
            }
            TrainEvent::Evaluating { .. } => {
                eval_started = Instant::now();
                b.set_message("evaluating on the final tasks...");
            }
            TrainEvent::Evaluated { state, curve } => {
                eval_here += eval_started.elapsed().as_secs_f64();
                last = curve.last().map(|p| p.solve_rate);
                // Right after an evaluation the run's whole state is the set,
                // the iteration and the curve (the loss average is the last
                // point's; the PlanT call counters were just reset).
                if let Some(ck) = checkpoint.as_ref().filter(|_| state.iteration < settings.iters) {
                    let p = Progress {
                        settings_key: settings_key.clone(),
                        iteration: state.iteration,
                        curve: curve.to_vec(),
                        train_time_s: before.0 + started.elapsed().as_secs_f64() - eval_here,
                        eval_time_s: before.1 + eval_here,
                        wall_time_s: before.2 + started.elapsed().as_secs_f64(),
                    };
                    p.save(ck, &domain, state, learner.clone(), ck_json()).map_err(crate::training::TrainingError::Setup)?;
                }
            }
        }
        Ok(())
    })
    .map_err(|e| host_error(ctx, format!("meta_train {label}: {e}")))?;
    b.finish_and_clear();
    let summary = crate::training::TrainSummary {
        train_time_s: before.0 + summary.train_time_s,
        eval_time_s: before.1 + summary.eval_time_s,
        ..summary
    };
    let ck_path = match &checkpoint {
        Some(p) => {
            Checkpoint::capture(&domain, &state.set, learner.clone(), state.iteration, ck_json())
                .map_err(|e| host_error(ctx, e.to_string()))?
                .save(p)
                .map_err(|e| host_error(ctx, e.to_string()))?;
            Dynamic::from(p.display().to_string())
        }
        None => Dynamic::UNIT,
    };
    let f = Dynamic::from_float;
    let mut out = Map::new();
    let pts = |g: &dyn Fn(&CurvePoint) -> f64| -> Dynamic { Dynamic::from_array(curve.iter().map(|p| Dynamic::from_array(vec![Dynamic::from_int(p.iteration as INT), f(g(p))])).collect()) };
    out.insert("label".into(), Dynamic::from(label));
    out.insert("learner".into(), Dynamic::from(learner.name().to_string()));
    out.insert("objects".into(), Dynamic::from_int(settings.objects as INT));
    out.insert("iters".into(), Dynamic::from_int(state.iteration as INT));
    out.insert("curve".into(), pts(&|p| 100.0 * p.solve_rate));
    out.insert("loss_curve".into(), pts(&|p| p.train_loss));
    out.insert("final_solve_rate".into(), f(curve.last().map_or(0.0, |p| p.solve_rate)));
    out.insert("final_per_task".into(), Dynamic::from_map(curve.last().map_or_else(Map::new, |p| p.per_task.iter().map(|(t, r)| (t.as_str().into(), f(*r))).collect())));
    out.insert("iters_to_50".into(), Dynamic::from_int(iterations_to(&curve, 0.5).map_or(-1, |i| i as INT)));
    out.insert("train_time_s".into(), f(summary.train_time_s));
    out.insert("eval_time_s".into(), f(summary.eval_time_s));
    out.insert("wall_time_s".into(), f(before.2 + started.elapsed().as_secs_f64()));
    out.insert("checkpoint".into(), ck_path);
    out.insert("reused".into(), Dynamic::FALSE);
    if let Some(ck) = &checkpoint {
        // The run's summary beside its checkpoint, for `reuse`.
        let mut j = to_json(&Dynamic::from_map(out.clone()));
        if let Some(o) = j.as_object_mut() {
            o.insert("settings_key".into(), serde_json::json!(settings_key));
        }
        let p = run_summary_path(ck);
        let text = serde_json::to_string_pretty(&j).map_err(|err| host_error(ctx, err.to_string()))?;
        write_atomic(&p, text.as_bytes()).map_err(|err| host_error(ctx, format!("cannot write {}: {err}", p.display())))?;
        Progress::remove(ck);
    }
    out.insert("specializers".into(), Dynamic::from(SpecializersHandle::new(state.set, learner, state.iteration)));
    Ok(out)
}

/// An unfinished `meta_train` run, saved after each of its evaluations:
/// `CHECKPOINT.progress` (the set, as a [`Checkpoint`]) and
/// `CHECKPOINT.progress.json` (this). Both are written atomically, the
/// checkpoint first; they are used only when the settings and the iteration
/// agree, and removed when the run finishes. Resuming from one gives the run
/// an uninterrupted one would have had (MetaLearn seeds each iteration by its
/// index; the test `a_killed_experiment_resumes_to_the_same_results`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Progress {
    settings_key: String,
    iteration: u64,
    curve: Vec<CurvePoint>,
    /// Time spent before the last resume (training, evaluating, in all).
    train_time_s: f64,
    eval_time_s: f64,
    wall_time_s: f64,
}

impl Progress {
    fn paths(checkpoint: &Path) -> (PathBuf, PathBuf) {
        let with = |ext: &str| {
            let mut s = checkpoint.as_os_str().to_owned();
            s.push(ext);
            PathBuf::from(s)
        };
        (with(".progress"), with(".progress.json"))
    }

    fn save(&self, checkpoint: &Path, domain: &Domain, state: &MetaState, learner: Learner, meta: serde_json::Value) -> Result<(), String> {
        let (ck, run) = Self::paths(checkpoint);
        if let Some(dir) = ck.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        Checkpoint::capture(domain, &state.set, learner, state.iteration, meta).map_err(|e| e.to_string())?.save(&ck).map_err(|e| e.to_string())?;
        let text = serde_json::to_string(self).map_err(|e| e.to_string())?;
        write_atomic(&run, text.as_bytes()).map_err(|e| format!("cannot write {}: {e}", run.display()))
    }

    /// The saved state when there is one for `settings_key`; `Ok(None)`
    /// (with a log line) when there is none or it belongs to other settings.
    fn load(checkpoint: &Path, domain: &Domain, settings_key: &str, plugin_dirs: &[PathBuf]) -> Result<Option<(MetaState, Progress)>, String> {
        let (ck, run) = Self::paths(checkpoint);
        let Ok(text) = std::fs::read_to_string(&run) else { return Ok(None) };
        let p: Progress = match serde_json::from_str(&text) {
            Ok(p) => p,
            Err(e) => {
                log::warn!("{}: not a progress record ({e}); training from the start", run.display());
                return Ok(None);
            }
        };
        if p.settings_key != settings_key {
            log::info!("{}: written with other settings; training from the start", run.display());
            return Ok(None);
        }
        let saved = Checkpoint::load(&ck).map_err(|e| e.to_string())?;
        if saved.iteration != p.iteration {
            log::warn!("{}: at iteration {}, its record at {}; training from the start", ck.display(), saved.iteration, p.iteration);
            return Ok(None);
        }
        let backend = crate::specializer::open_backend(&saved.backend, plugin_dirs).map_err(|e| format!("{}: cannot open specializer backend `{}`: {e}", ck.display(), saved.backend))?;
        let set = saved.restore(&ck, domain, backend).map_err(|e| e.to_string())?;
        Ok(Some((MetaState { set, iteration: p.iteration }, p)))
    }

    fn remove(checkpoint: &Path) {
        let (ck, run) = Self::paths(checkpoint);
        let _ = std::fs::remove_file(run);
        let _ = std::fs::remove_file(ck);
    }
}

/// `CHECKPOINT.run.json`: a finished run's summary.
fn run_summary_path(checkpoint: &Path) -> PathBuf {
    let mut s = checkpoint.as_os_str().to_owned();
    s.push(".run.json");
    PathBuf::from(s)
}

/// A finished run with the same settings (its checkpoint and summary), or
/// `None` when there is none to reuse (missing, other settings, unfinished).
fn reuse_run(ctx: &NativeCallContext, exp: &ExperimentContext, domain: &Domain, checkpoint: &Path, settings_key: &str) -> HostResult<Option<Map>> {
    let summary = run_summary_path(checkpoint);
    let (Ok(text), true) = (std::fs::read_to_string(&summary), checkpoint.is_file()) else { return Ok(None) };
    let Ok(j) = serde_json::from_str::<serde_json::Value>(&text) else {
        log::warn!("{}: not a run summary; training again", summary.display());
        return Ok(None);
    };
    if j.get("settings_key").and_then(|k| k.as_str()) != Some(settings_key) {
        log::info!("{}: written with other settings; training again", summary.display());
        return Ok(None);
    }
    let ck = Checkpoint::load(checkpoint).map_err(|e| host_error(ctx, e.to_string()))?;
    let backend = crate::specializer::open_backend(&ck.backend, &exp.plugin_dirs).map_err(|e| host_error(ctx, format!("{}: cannot open specializer backend `{}`: {e}", checkpoint.display(), ck.backend)))?;
    let set = ck.restore(checkpoint, domain, backend).map_err(|e| host_error(ctx, e.to_string()))?;
    let mut out = from_json(&j).try_cast::<Map>().ok_or_else(|| host_error(ctx, format!("{}: a run summary must be a JSON object", summary.display())))?;
    out.remove("settings_key");
    out.insert("reused".into(), Dynamic::TRUE);
    out.insert("specializers".into(), Dynamic::from(SpecializersHandle::new(set, ck.learner, ck.iteration)));
    Ok(Some(out))
}

/// JSON as script values (integers stay integers).
fn from_json(v: &serde_json::Value) -> Dynamic {
    crate::units::decode(v, &mut |file| Ok(Dynamic::from(file.to_string()))).unwrap_or(Dynamic::UNIT)
}

fn run_init_specializers(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, m: &Map) -> HostResult<SpecializersHandle> {
    check_options(ctx, "init_specializers", m, &["objects", "backend", "hidden", "seed", "learner"])?;
    let hidden = opt_hidden(ctx, m)?;
    let objects = opt_usize(ctx, m, "objects", 3, 1)?;
    let seed = opt_i(ctx, m, "seed", exp.seed as i64)? as u64;
    let backend = opt_s(ctx, m, "backend", "native")?;
    let learner = opt_learner(ctx, m, Learner::ad())?;
    let set = init_specializers(&d.0, &backend, &hidden, objects, seed, &exp.plugin_dirs).map_err(|e| host_error(ctx, e.to_string()))?;
    Ok(SpecializersHandle::new(set, learner, 0))
}

fn deployment(ctx: &NativeCallContext, exp: &ExperimentContext, h: &SpecializersHandle, m: &Map) -> HostResult<Deployment> {
    Ok(Deployment {
        learner: opt_learner(ctx, m, h.learner.clone())?,
        batches: opt_usize(ctx, m, "batches", 10, 0)?,
        learn: learn_settings(ctx, m)?,
        seed: opt_i(ctx, m, "seed", exp.seed as i64)? as u64,
    })
}

fn run_adapt(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, h: &SpecializersHandle, m: &Map) -> HostResult<SpecializersHandle> {
    let mut known = vec!["task", "learner", "batches", "seed"];
    known.extend(LEARN_OPTIONS);
    check_options(ctx, "adapt", m, &known)?;
    let task = match m.get("task") {
        Some(_) => opt_s(ctx, m, "task", "")?,
        None => return Err(host_error(ctx, "adapt: `task` is required (a final task, e.g. tasks(domain, \"eval\")[0])")),
    };
    let deploy = deployment(ctx, exp, h, m)?;
    let set = h.copy(ctx)?;
    let open = rule_opener(exp);
    let (adapted, _) = adapt_copy(&d.0, &task, &set, &deploy, &open, &exp.plugin_dirs).map_err(|e| host_error(ctx, format!("adapt to `{task}`: {e}")))?;
    Ok(SpecializersHandle::new(adapted, deploy.learner, h.iteration))
}

fn run_adapt_and_evaluate(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, h: &SpecializersHandle, m: &Map) -> HostResult<Dynamic> {
    let mut known = vec!["learner", "batches", "objects", "problems", "timeout", "max_effort", "seed", "planner_params", "tasks", "label", "budgets"];
    known.extend(LEARN_OPTIONS);
    check_options(ctx, "adapt_and_evaluate", m, &known)?;
    let domain = d.0.clone();
    let spec = eval_spec(ctx, exp, &domain, m, "adapt_and_evaluate", h.objects as i64)?;
    if spec.cfg.n_objects != h.objects {
        return Err(host_error(ctx, format!("adapt_and_evaluate: the specializers were built for {} objects, not {} (`objects`)", h.objects, spec.cfg.n_objects)));
    }
    let deploy = deployment(ctx, exp, h, m)?;
    let label = opt_s(ctx, m, "label", &format!("learned {}", deploy.learner.name()))?;
    // One adaptation, several budgets: `budgets: [#{ timeout, max_effort, label }, ..]`.
    let budgets: Vec<(String, f64, Option<usize>)> = match m.get("budgets") {
        None => vec![(label.clone(), spec.timeout, spec.max_effort)],
        Some(v) => {
            let arr = v.clone().try_cast::<Array>().ok_or_else(|| host_error(ctx, format!("adapt_and_evaluate: `budgets` must be an array of #{{ timeout, max_effort, label }} maps, got {}", v.type_name())))?;
            let mut out = Vec::new();
            for b in arr {
                let bm = b.try_cast::<Map>().ok_or_else(|| host_error(ctx, "adapt_and_evaluate: each budget must be a map #{ timeout, max_effort, label }"))?;
                check_options(ctx, "adapt_and_evaluate budget", &bm, &["timeout", "max_effort", "label"])?;
                let t = opt_f(ctx, &bm, "timeout", spec.timeout)?;
                metatamp_tamp::search::time_limit(t, "a budget's `timeout`").map_err(|e| host_error(ctx, format!("adapt_and_evaluate: {e}")))?;
                let e = match bm.get("max_effort") {
                    None => None,
                    Some(_) => Some(opt_i(ctx, &bm, "max_effort", 0)?.max(1) as usize),
                };
                out.push((opt_s(ctx, &bm, "label", &label)?, t, e));
            }
            if out.is_empty() {
                return Err(host_error(ctx, "adapt_and_evaluate: `budgets` is empty"));
            }
            out
        }
    };
    let set = h.copy(ctx)?;
    let open = rule_opener(exp);
    let (adapted, adapt_time_s) = adapt_for_tasks(&domain, &set, Some(&deploy), &open, &spec.cfg.tasks, &exp.plugin_dirs)
        .map_err(|e| host_error(ctx, format!("adapt_and_evaluate {label}: {e}")))?;
    let mut results = Array::new();
    for (blabel, timeout, max_effort) in &budgets {
        let mut cfg = spec.cfg.clone();
        cfg.search.timeout = metatamp_tamp::search::time_limit(*timeout, "a budget's `timeout`").map_err(|e| host_error(ctx, e))?;
        cfg.search.max_effort = *max_effort;
        let b = bar(exp, cfg.problems as u64, EVAL_BAR, format!("{blabel} {} obj", h.objects));
        let progress = |done: usize, solved: usize| {
            b.set_position(done as u64);
            b.set_message(solved.to_string());
        };
        let (report, per_task) = evaluate_with(&domain, &adapted, &cfg, &spec.planner, &spec.params, &exp.plugin_dirs, &progress).map_err(|e| host_error(ctx, format!("adapt_and_evaluate {blabel}: {e}")))?;
        b.finish_and_clear();
        let mut out = report_map(blabel, h.objects as INT, *timeout, *max_effort, &report);
        out.insert("strategy".into(), Dynamic::from(format!("learned {}", deploy.learner.name())));
        out.insert("per_task".into(), Dynamic::from_map(per_task.iter().map(|(t, v)| (t.as_str().into(), Dynamic::from_float(*v))).collect()));
        out.insert("adapt_time_s".into(), Dynamic::from_float(adapt_time_s));
        out.insert("batches".into(), Dynamic::from_int(deploy.batches as INT));
        results.push(Dynamic::from_map(out));
    }
    if m.contains_key("budgets") {
        Ok(Dynamic::from_array(results))
    } else {
        Ok(results.pop().unwrap_or(Dynamic::UNIT))
    }
}

/// The learning rules, opened from the learner plugins on the search path.
fn rule_opener(exp: &ExperimentContext) -> impl Fn(&Learner) -> Result<Box<dyn LearnRule>, String> + Sync + use<> {
    let dirs = exp.plugin_dirs.clone();
    move |l: &Learner| crate::learner::open_learner(l.name(), &dirs).map_err(|e| e.to_string())
}

fn run_load_specializers(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, path: &str) -> HostResult<SpecializersHandle> {
    let p = Path::new(path);
    let ck = Checkpoint::load(p).map_err(|e| host_error(ctx, e.to_string()))?;
    let backend = crate::specializer::open_backend(&ck.backend, &exp.plugin_dirs).map_err(|e| host_error(ctx, format!("{path}: cannot open specializer backend `{}`: {e}", ck.backend)))?;
    let set = ck.restore(p, &d.0, backend).map_err(|e| host_error(ctx, e.to_string()))?;
    Ok(SpecializersHandle::new(set, ck.learner, ck.iteration))
}

fn run_save_specializers(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, h: &SpecializersHandle, name: &str) -> HostResult<String> {
    let p = out_path(ctx, exp, name)?;
    let set = h.copy(ctx)?;
    Checkpoint::capture(&d.0, &set, h.learner.clone(), h.iteration, serde_json::json!({ "written_by": "experiment script" }))
        .map_err(|e| host_error(ctx, e.to_string()))?
        .save(&p)
        .map_err(|e| host_error(ctx, e.to_string()))?;
    Ok(p.display().to_string())
}

fn to_json(v: &Dynamic) -> serde_json::Value {
    crate::units::encode(v, &mut |h| Ok(serde_json::Value::String(format!("Specializers({}, {} objects, {} iterations)", h.learner.name(), h.objects, h.iteration)))).unwrap_or(serde_json::Value::Null)
}

/// One line about this machine, for reports.
pub fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mem = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| s.lines().next().and_then(|l| l.split_whitespace().nth(1)).and_then(|k| k.parse::<f64>().ok()))
        .map(|kb| format!("{:.0} GiB", kb / 1024.0 / 1024.0))
        .unwrap_or_default();
    format!("{cpu}, {cores} cores, {mem} RAM, {} {}", std::env::consts::OS, std::env::consts::ARCH)
}

fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let days = secs / 86_400;
    let (h, m, s) = ((secs % 86_400) / 3600, (secs % 3600) / 60, secs % 60);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let mo = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(mo <= 2);
    format!("{y:04}-{mo:02}-{d:02} {h:02}:{m:02}:{s:02} UTC")
}

/// Registers the experiment API on an engine.
pub fn register(engine: &mut Engine, exp: Arc<ExperimentContext>, started: Instant) {
    engine.register_type_with_name::<DomainHandle>("Domain");
    let e = exp.clone();
    engine.register_fn("profile", move || e.profile.clone());
    let e = exp.clone();
    engine.register_fn("out_dir", move || e.out_dir.display().to_string());
    let e = exp.clone();
    engine.register_fn("seed", move || e.seed as INT);
    let e = exp.clone();
    engine.register_fn("arg", move |ctx: NativeCallContext, k: &str| -> HostResult<String> {
        e.args.get(k).map(str::to_string).ok_or_else(|| host_error(&ctx, format!("script argument `{k}` not given: run the script with --arg {k}=VALUE")))
    });
    let e = exp.clone();
    engine.register_fn("arg", move |ctx: NativeCallContext, k: &str, default: Dynamic| script_arg(&ctx, &e.args, k, default));
    engine.register_fn("machine", machine_description);
    engine.register_fn("now", utc_now);
    engine.register_fn("elapsed", move || started.elapsed().as_secs_f64() as FLOAT);
    engine.register_fn("load_domain", |ctx: NativeCallContext, path: &str| -> HostResult<DomainHandle> {
        Domain::load(Path::new(path)).map(|d| DomainHandle(Arc::new(d))).map_err(|e| host_error(&ctx, e.to_string()))
    });
    engine.register_fn("tasks", |ctx: NativeCallContext, d: &mut DomainHandle, split: &str| -> HostResult<Array> {
        let split = match split {
            "eval" => TaskRole::Eval,
            "train" => TaskRole::Train,
            other => return Err(host_error(&ctx, format!("tasks(domain, split): split must be \"eval\" or \"train\", got \"{other}\""))),
        };
        Ok(d.0.tasks_of(split).map(|t| Dynamic::from(t.name.clone())).collect())
    });
    let e = exp.clone();
    engine.register_fn("evaluate", move |ctx: NativeCallContext, d: &mut DomainHandle, m: Map| -> HostResult<Dynamic> {
        crate::units::call(&ctx, &e, "evaluate", d, None, &m, || run_evaluate(&ctx, &e, d, &m).map(Dynamic::from_map))
    });
    engine.register_type_with_name::<SpecializersHandle>("Specializers");
    engine.register_get("objects", |h: &mut SpecializersHandle| h.objects as INT);
    engine.register_get("learner", |h: &mut SpecializersHandle| h.learner.name().to_string());
    engine.register_get("iteration", |h: &mut SpecializersHandle| h.iteration as INT);
    engine.register_fn("to_string", |h: &mut SpecializersHandle| format!("Specializers({}, {} objects, {} iterations)", h.learner.name(), h.objects, h.iteration));
    let e = exp.clone();
    engine.register_fn("meta_train", move |ctx: NativeCallContext, d: &mut DomainHandle, m: Map| -> HostResult<Dynamic> {
        crate::units::call(&ctx, &e, "meta_train", d, None, &m, || run_meta_train(&ctx, &e, d, &m).map(Dynamic::from_map))
    });
    let e = exp.clone();
    engine.register_fn("init_specializers", move |ctx: NativeCallContext, d: &mut DomainHandle, m: Map| -> HostResult<SpecializersHandle> { run_init_specializers(&ctx, &e, d, &m) });
    let e = exp.clone();
    engine.register_fn("adapt", move |ctx: NativeCallContext, d: &mut DomainHandle, h: SpecializersHandle, m: Map| -> HostResult<Dynamic> {
        crate::units::call(&ctx, &e, "adapt", d, Some(&h), &m, || run_adapt(&ctx, &e, d, &h, &m).map(Dynamic::from))
    });
    let e = exp.clone();
    engine.register_fn("adapt_and_evaluate", move |ctx: NativeCallContext, d: &mut DomainHandle, h: SpecializersHandle, m: Map| -> HostResult<Dynamic> {
        crate::units::call(&ctx, &e, "adapt_and_evaluate", d, Some(&h), &m, || run_adapt_and_evaluate(&ctx, &e, d, &h, &m))
    });
    let e = exp.clone();
    engine.register_fn("load_specializers", move |ctx: NativeCallContext, d: &mut DomainHandle, path: &str| -> HostResult<SpecializersHandle> { run_load_specializers(&ctx, &e, d, path) });
    let e = exp.clone();
    engine.register_fn("save_specializers", move |ctx: NativeCallContext, d: &mut DomainHandle, h: SpecializersHandle, name: &str| -> HostResult<String> {
        if e.executor.suppressed() {
            return Ok(out_path(&ctx, &e, name)?.display().to_string());
        }
        run_save_specializers(&ctx, &e, d, &h, name)
    });
    let e = exp.clone();
    engine.register_fn("write_text", move |ctx: NativeCallContext, name: &str, text: &str| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let p = out_path(&ctx, &e, name)?;
        write_atomic(&p, text.as_bytes()).map_err(|err| host_error(&ctx, format!("cannot write {}: {err}", p.display())))?;
        log::info!("wrote {}", p.display());
        Ok(())
    });
    let e = exp.clone();
    engine.register_fn("write_json", move |ctx: NativeCallContext, name: &str, v: Dynamic| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let p = out_path(&ctx, &e, name)?;
        let text = serde_json::to_string_pretty(&to_json(&v)).map_err(|err| host_error(&ctx, err.to_string()))?;
        write_atomic(&p, text.as_bytes()).map_err(|err| host_error(&ctx, format!("cannot write {}: {err}", p.display())))?;
        Ok(())
    });
    let e = exp.clone();
    engine.register_fn("plan_view", move |ctx: NativeCallContext, d: &mut DomainHandle, m: Map, name: &str| -> HostResult<Map> {
        if e.executor.suppressed() {
            let mut r = Map::new();
            r.insert("solved".into(), Dynamic::FALSE);
            r.insert("bytes".into(), Dynamic::from_int(0));
            r.insert("steps".into(), Dynamic::from_int(0));
            return Ok(r);
        }
        run_plan_view(&ctx, &e, d, &m, name)
    });
    let e = exp.clone();
    engine.register_fn("plot_curve", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, yl: &str, series: Map| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        crate::plot::learning_curve(&stem, title, xl, yl, &series_arg(&ctx, &series)?).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_budget", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, series: Map| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        crate::plot::solve_vs_budget(&stem, title, xl, &series_arg(&ctx, &series)?).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_percent", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, yl: &str, series: Map| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        let curves = series.iter().map(|(n, v)| curve_arg(&ctx, n, v)).collect::<HostResult<Vec<_>>>()?;
        crate::plot::percent_curves(&stem, title, xl, yl, &curves).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_percent", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, yl: &str, series: Array| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        let mut curves = Vec::with_capacity(series.len());
        for entry in series {
            let pair = entry.try_cast::<Array>().filter(|p| p.len() == 2).ok_or_else(|| host_error(&ctx, "plot_percent: an ordered series list holds [name, points] pairs"))?;
            curves.push(curve_arg(&ctx, &pair[0].to_string(), &pair[1])?);
        }
        crate::plot::percent_curves(&stem, title, xl, yl, &curves).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_box", move |ctx: NativeCallContext, name: &str, title: &str, yl: &str, keys: Array, groups: Array| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        let keys: Vec<String> = keys.iter().map(|k| k.to_string()).collect();
        let mut gs = Vec::with_capacity(groups.len());
        for g in groups {
            let g = g.try_cast::<Array>().filter(|g| g.len() == 2).ok_or_else(|| host_error(&ctx, "plot_box: each group is [label, [values of key 1, values of key 2, ..]]"))?;
            let boxes = g[1].clone().try_cast::<Array>().ok_or_else(|| host_error(&ctx, "plot_box: a group's boxes must be an array of arrays of numbers"))?;
            let boxes = boxes
                .into_iter()
                .map(|b| b.try_cast::<Array>().map(|b| b.iter().filter_map(num).collect::<Vec<f64>>()).ok_or_else(|| host_error(&ctx, "plot_box: each box must be an array of numbers")))
                .collect::<HostResult<Vec<_>>>()?;
            gs.push(crate::plot::BoxGroup { label: g[0].to_string(), boxes });
        }
        crate::plot::box_plot(&stem, title, yl, &keys, &gs).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    engine.register_fn("wilson", |k: INT, n: INT| -> Array {
        let (lo, hi) = crate::plot::wilson_interval(k.max(0) as u64, n.max(0) as u64, crate::plot::Z95);
        vec![Dynamic::from_float(100.0 * lo), Dynamic::from_float(100.0 * hi)]
    });
    engine.register_fn("box_stats", |values: Array| -> Dynamic {
        let v: Vec<f64> = values.iter().filter_map(num).collect();
        match crate::plot::box_stats(&v) {
            None => Dynamic::UNIT,
            Some(b) => {
                let mut m = Map::new();
                m.insert("n".into(), Dynamic::from_int(b.n as INT));
                for (k, x) in [("q1", b.q1), ("median", b.median), ("q3", b.q3), ("low", b.low), ("high", b.high), ("mean", b.mean)] {
                    m.insert(k.into(), Dynamic::from_float(x));
                }
                m.insert("outliers".into(), Dynamic::from_array(b.outliers.iter().map(|&x| Dynamic::from_float(x)).collect()));
                Dynamic::from_map(m)
            }
        }
    });
    engine.register_fn("read_json", |ctx: NativeCallContext, path: &str| -> HostResult<Dynamic> {
        let text = std::fs::read_to_string(path).map_err(|err| host_error(&ctx, format!("cannot read {path}: {err}")))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|err| host_error(&ctx, format!("{path} is not JSON: {err}")))?;
        crate::units::decode(&v, &mut |_| Err(host_error(&ctx, format!("{path}: read_json does not load specializers"))))
    });
    engine.register_fn("read_csv", |ctx: NativeCallContext, path: &str| -> HostResult<Array> {
        let text = std::fs::read_to_string(path).map_err(|err| host_error(&ctx, format!("cannot read {path}: {err}")))?;
        read_csv(&text).map_err(|err| host_error(&ctx, format!("{path}: {err}")))
    });
    let e = exp.clone();
    engine.register_fn("plot_budget_log", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, series: Map| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        crate::plot::solve_vs_budget_log(&stem, title, xl, &series_arg(&ctx, &series)?).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_histogram", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, values: Array, bins: INT| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        let v: Vec<f64> = values.iter().filter_map(|d| d.as_float().ok().or_else(|| d.as_int().ok().map(|i| i as f64))).collect();
        crate::plot::histogram(&stem, title, xl, &v, bins.clamp(1, 1000) as usize).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    engine.register_fn("fmt", |x: FLOAT, decimals: INT| format!("{x:.*}", decimals.clamp(0, 12) as usize));
    engine.register_fn("fmt", |x: INT, _decimals: INT| x.to_string());
    engine.register_fn("table_md", |ctx: NativeCallContext, headers: Array, rows: Array| -> HostResult<String> {
        let cell = |v: &Dynamic| -> String {
            if let Ok(x) = v.as_float() { format!("{x:.1}") } else { v.to_string() }
        };
        let h: Vec<String> = headers.iter().map(cell).collect();
        let mut s = format!("| {} |\n|{}|\n", h.join(" | "), h.iter().map(|_| "---").collect::<Vec<_>>().join("|"));
        for r in rows {
            let r = r.try_cast::<Array>().ok_or_else(|| host_error(&ctx, "table_md: each row must be an array"))?;
            if r.len() != h.len() {
                return Err(host_error(&ctx, format!("table_md: a row has {} cells, the header {}", r.len(), h.len())));
            }
            s.push_str(&format!("| {} |\n", r.iter().map(cell).collect::<Vec<_>>().join(" | ")));
        }
        Ok(s)
    });
}

/// Named lines of `(x, y)` points, as the plot functions take them.
type Series = Vec<(String, Vec<(f64, f64)>)>;

fn series_arg(ctx: &NativeCallContext, m: &Map) -> HostResult<Series> {
    let mut out = Vec::new();
    for (name, pts) in m {
        let pts = pts.clone().try_cast::<Array>().ok_or_else(|| host_error(ctx, format!("series `{name}` must be an array of [x, y] pairs")))?;
        let mut v = Vec::with_capacity(pts.len());
        for p in pts {
            let p = p.try_cast::<Array>().filter(|p| p.len() == 2).ok_or_else(|| host_error(ctx, format!("series `{name}`: each point must be [x, y]")))?;
            let num = |d: &Dynamic| d.as_float().ok().or_else(|| d.as_int().ok().map(|i| i as f64));
            match (num(&p[0]), num(&p[1])) {
                (Some(x), Some(y)) => v.push((x, y)),
                _ => return Err(host_error(ctx, format!("series `{name}`: points must be numbers"))),
            }
        }
        out.push((name.to_string(), v));
    }
    Ok(out)
}

fn num(d: &Dynamic) -> Option<f64> {
    d.as_float().ok().or_else(|| d.as_int().ok().map(|i| i as f64))
}

/// A curve for `plot_percent`: an array of points `[x, y]` or `[x, y, lo,
/// hi]` (an interval at each point), or a map `#{ points, style: "band" |
/// "bars", dashed, width }`.
fn curve_arg(ctx: &NativeCallContext, name: &str, v: &Dynamic) -> HostResult<crate::plot::Curve> {
    use crate::plot::{Curve, IntervalStyle};
    let (pts, opts) = match v.clone().try_cast::<Map>() {
        Some(m) => (m.get("points").cloned().ok_or_else(|| host_error(ctx, format!("series `{name}`: a map needs `points`")))?, Some(m)),
        None => (v.clone(), None),
    };
    let pts = pts.try_cast::<Array>().ok_or_else(|| host_error(ctx, format!("series `{name}` must be an array of [x, y] or [x, y, lo, hi] points")))?;
    let (mut points, mut intervals) = (Vec::with_capacity(pts.len()), Vec::new());
    for p in pts {
        let p = p.try_cast::<Array>().filter(|p| p.len() == 2 || p.len() == 4).ok_or_else(|| host_error(ctx, format!("series `{name}`: each point must be [x, y] or [x, y, lo, hi]")))?;
        let xs: Vec<f64> = p.iter().filter_map(num).collect();
        if xs.len() != p.len() {
            return Err(host_error(ctx, format!("series `{name}`: points must be numbers")));
        }
        points.push((xs[0], xs[1]));
        if xs.len() == 4 {
            intervals.push((xs[2], xs[3]));
        }
    }
    if !intervals.is_empty() && intervals.len() != points.len() {
        return Err(host_error(ctx, format!("series `{name}`: every point or none has an interval ([x, y, lo, hi])")));
    }
    let mut c = Curve::new(name, points);
    let mut style = IntervalStyle::Band;
    if let Some(m) = opts {
        for (k, v) in &m {
            match k.as_str() {
                "points" => {}
                "style" => {
                    style = match v.to_string().as_str() {
                        "band" => IntervalStyle::Band,
                        "bars" => IntervalStyle::Bars,
                        other => return Err(host_error(ctx, format!("series `{name}`: style must be \"band\" or \"bars\", got \"{other}\""))),
                    }
                }
                "dashed" => c.dashed = v.as_bool().map_err(|_| host_error(ctx, format!("series `{name}`: dashed must be true or false")))?,
                "width" => c.width = v.as_int().map_err(|_| host_error(ctx, format!("series `{name}`: width must be an integer")))?.clamp(1, 12) as u32,
                other => return Err(host_error(ctx, format!("series `{name}`: unknown option `{other}` (points, style, dashed, width)"))),
            }
        }
    }
    Ok(c.with_intervals(intervals, style))
}

/// A CSV text with a header line as an array of maps, one per row (header
/// → cell; cells that parse as numbers are numbers). No quoting.
fn read_csv(text: &str) -> Result<Array, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines.next().ok_or("no header line")?.split(',').map(str::trim).collect();
    let mut rows = Array::new();
    for (i, l) in lines.enumerate() {
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        if cells.len() != header.len() {
            return Err(format!("row {} has {} cells, the header {}", i + 2, cells.len(), header.len()));
        }
        let mut m = Map::new();
        for (h, c) in header.iter().zip(cells) {
            let v = if let Ok(i) = c.parse::<INT>() {
                Dynamic::from_int(i)
            } else if let Ok(x) = c.parse::<FLOAT>() {
                Dynamic::from_float(x)
            } else {
                Dynamic::from(c.to_string())
            };
            m.insert((*h).into(), v);
        }
        rows.push(Dynamic::from_map(m));
    }
    Ok(rows)
}

fn run_plan_view(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, m: &Map, name: &str) -> HostResult<Map> {
    let domain = d.0.clone();
    let task = opt_s(ctx, m, "task", "eval_mix_all")?;
    let objects = opt_i(ctx, m, "objects", 3)?.max(1) as usize;
    let seed = opt_i(ctx, m, "seed", exp.seed as i64)? as u64;
    let strategy = match opt_s(ctx, m, "strategy", "handcrafted")?.as_str() {
        "random" => StrategySpec::Random { samples_per_step: opt_i(ctx, m, "samples_per_step", 3)?.max(1) as usize },
        "handcrafted" => StrategySpec::Handcrafted,
        other => return Err(host_error(ctx, format!("plan_view: unknown strategy `{other}` (random, handcrafted)"))),
    };
    let max_effort = match m.get("max_effort") {
        None => None,
        Some(_) => Some(opt_i(ctx, m, "max_effort", 0)?.max(1) as usize),
    };
    let config = SearchConfig {
        timeout: metatamp_tamp::search::time_limit(opt_f(ctx, m, "timeout", 30.0)?.max(0.01), "`timeout`").map_err(|e| host_error(ctx, e))?,
        max_effort,
        seed,
        ..SearchConfig::default()
    };
    let planner_name = opt_s(ctx, m, "planner", "rrt-connect")?;
    let mut planner = crate::plugin::open_planner(&planner_name, &PlannerParams::default(), seed, &exp.plugin_dirs)
        .map_err(|e| host_error(ctx, e.to_string()))?;
    let problem = metatamp_tamp::generate(&domain, &task, objects, seed).map_err(|e| host_error(ctx, e.to_string()))?;
    // "solved" is the validator's word, as in every evaluation.
    let solved = metatamp_tamp::eval::solve_and_validate(&domain, &problem, &strategy, planner.as_mut(), &config, metatamp_tamp::eval::VALIDATION_REFINEMENT, None).map_err(|e| host_error(ctx, e))?;
    let out = &solved.outcome;
    let path = out_path(ctx, exp, name)?;
    let with_attempts = m.get("attempts").and_then(|v| v.as_bool().ok()).unwrap_or(false);
    let title = format!("{} {task}, {objects} objects, seed {seed}, {}", domain.name, strategy.label());
    let st = crate::view::write_plan_html(&path, &problem, out.plan.as_ref(), with_attempts.then_some(out.attempts.as_slice()), &title)
        .map_err(|e| host_error(ctx, e.to_string()))?;
    let mut r = Map::new();
    r.insert("solved".into(), Dynamic::from_bool(solved.valid()));
    if !solved.validation_errors().is_empty() {
        r.insert("validation_errors".into(), solved.validation_errors().iter().map(|e| Dynamic::from(e.clone())).collect::<Array>().into());
    }
    r.insert("bytes".into(), Dynamic::from_int(st.bytes as INT));
    r.insert("steps".into(), Dynamic::from_int(out.plan.as_ref().map_or(0, |p| p.steps.len()) as INT));
    Ok(r)
}

/// Writes through a temporary file and a rename, so a reader never sees half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// Runs an experiment script.
pub fn run_script(path: &Path, exp: ExperimentContext) -> Result<(), ScriptError> {
    run_script_since(path, exp, Instant::now())
}

/// Runs an experiment script whose `elapsed()` counts from `started` (the
/// slurm driver's start, over all its passes).
pub fn run_script_since(path: &Path, exp: ExperimentContext, started: Instant) -> Result<(), ScriptError> {
    let file = path.display().to_string();
    std::fs::create_dir_all(&exp.out_dir)
        .map_err(|e| ScriptError::in_file(&file, format!("cannot create the output folder {}: {e}", exp.out_dir.display())))?;
    // Experiment scripts run for hours: no operation limit (each evaluation is
    // one native call); the other limits stay.
    let limits = Limits { max_operations: 0, ..Limits::default() };
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
    let mut engine = sandboxed_engine(&limits, Some(&dir));
    // An experiment talks to the person running it: `print` goes to stdout
    // (a collecting pass keeps the lines until it knows they are real).
    match &exp.executor {
        Executor::Local => engine.on_print(|text| println!("{text}")),
        Executor::Collect(c) => {
            let c = c.clone();
            engine.on_print(move |text| c.lock().prints.push(text.to_string()))
        }
    };
    let args = exp.args.clone();
    register(&mut engine, Arc::new(exp), started);
    let ast = metatamp_script::compile_file(&engine, path)?;
    engine.run_ast(&ast).map_err(|e| ScriptError::from_eval(&engine, &e, &file))?;
    for k in args.unread() {
        log::warn!("{file}: --arg {k} was given but the script never read it (misspelt?)");
    }
    Ok(())
}

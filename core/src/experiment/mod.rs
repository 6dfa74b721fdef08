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
//!   ss_effort_per_object, ss_graded, ss_step_memo, motion_check,
//!   inner_keep_optimizer`.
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

// The functions a script calls, by kind: evaluations and plan pages, learning,
// the option maps they read, and the outputs (files, plots, tables).
mod evaluation;
mod learning;
mod options;
mod plots;

use evaluation::*;
use options::*;

pub use learning::SpecializersHandle;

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

/// The script's handle on a loaded domain.
#[derive(Clone)]
pub struct DomainHandle(pub Arc<Domain>);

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
    learning::register(engine, &exp);
    plots::register(engine, &exp);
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


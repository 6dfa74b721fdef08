//! The scripting frontend for experiments: `metatamp run SCRIPT`.
//!
//! An experiment is a short rhai script (see `scripts/`) that loads a domain,
//! runs evaluations (and, where the learners are available, meta-training and
//! adaptation) and writes tables, JSON and plots under an output folder. The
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
//!   `solve_rate, solved, problems, search_effort, median_time_s, p90_time_s,
//!   mean_motion_calls, wall_time_s, validator_rejections` and `times` (each
//!   problem's time, or -1 when unsolved, for anytime curves).
//! - `write_text(name, text)`, `write_json(name, value)`: files under the
//!   output folder (names may not leave it).
//! - `table_md(headers, rows)` → a Markdown table (floats with one decimal);
//!   `fmt(x, decimals)` → a number as text.
//! - `plan_view(domain, #{ task, objects, seed, strategy, timeout, max_effort,
//!   planner, attempts }, "name.html")` → solves one problem and writes the
//!   self-contained 3-D plan viewer page; returns `#{ solved, bytes, steps }`.
//! - `plot_curve(name, title, x_label, y_label, #{ series: [[x, y], ...] })`,
//!   `plot_budget(name, title, x_label, #{ series: [[budget, solve %], ...] })`,
//!   `plot_histogram(name, title, x_label, values, bins)`: SVG + PNG plots.
//! - `machine()` → a one-line description of this machine; `now()` → a UTC
//!   timestamp; `elapsed()` → seconds since the script started.

use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use rhai::{Array, Dynamic, Engine, EvalAltResult, FLOAT, INT, Map, NativeCallContext};

use metatamp_plugin_api::PlannerParams;
use metatamp_script::{Limits, ScriptError, host_error, sandboxed_engine};
use metatamp_tamp::eval::{EvalConfig, StrategySpec, evaluate};
use metatamp_tamp::search::SearchConfig;
use metatamp_tamp::{Domain, Split};

type HostResult<T> = Result<T, Box<EvalAltResult>>;

/// Where and how an experiment runs.
#[derive(Debug, Clone)]
pub struct ExperimentContext {
    pub profile: String,
    pub out_dir: PathBuf,
    pub plugin_dirs: Vec<PathBuf>,
    pub seed: u64,
    pub quiet: bool,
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
    let known = ["strategy", "objects", "problems", "timeout", "max_effort", "seed", "planner", "planner_params", "tasks", "samples_per_step", "label"];
    for k in m.keys() {
        if !known.contains(&k.as_str()) {
            return Err(host_error(ctx, format!("evaluate: unknown option `{k}` (options: {})", known.join(", "))));
        }
    }
    let domain = d.0.clone();
    let strategy = match opt_s(ctx, m, "strategy", "handcrafted")?.as_str() {
        "random" => StrategySpec::Random { samples_per_step: opt_i(ctx, m, "samples_per_step", 3)?.max(1) as usize },
        "handcrafted" => StrategySpec::Handcrafted,
        other => return Err(host_error(ctx, format!("evaluate: unknown strategy `{other}` (random, handcrafted)"))),
    };
    let objects = opt_i(ctx, m, "objects", 3)?;
    let problems = opt_i(ctx, m, "problems", 20)?;
    if objects < 1 || problems < 1 {
        return Err(host_error(ctx, "evaluate: `objects` and `problems` must be at least 1"));
    }
    let timeout = opt_f(ctx, m, "timeout", 30.0)?;
    if !(timeout > 0.0 && timeout.is_finite()) {
        return Err(host_error(ctx, "evaluate: `timeout` must be a positive number of seconds"));
    }
    let max_effort = match m.get("max_effort") {
        None => None,
        Some(_) => Some(opt_i(ctx, m, "max_effort", 0)?.max(1) as usize),
    };
    let tasks: Vec<String> = match m.get("tasks") {
        None => domain.tasks_of(Split::Eval).map(|t| t.name.clone()).collect(),
        Some(v) => v
            .clone()
            .try_cast::<Array>()
            .ok_or_else(|| host_error(ctx, "evaluate: `tasks` must be an array of task names"))?
            .into_iter()
            .map(|t| t.into_immutable_string().map(|s| s.to_string()).map_err(|_| host_error(ctx, "evaluate: `tasks` must contain strings")))
            .collect::<HostResult<_>>()?,
    };
    for t in &tasks {
        domain.task(t).map_err(|e| host_error(ctx, e))?;
    }
    let seed = opt_i(ctx, m, "seed", exp.seed as i64)? as u64;
    let planner = opt_s(ctx, m, "planner", "rrt-connect")?;
    let params = PlannerParams::parse(&opt_s(ctx, m, "planner_params", "")?).map_err(|e| host_error(ctx, e))?;
    let label = opt_s(ctx, m, "label", strategy.label())?;
    let cfg = EvalConfig {
        tasks,
        n_objects: objects as usize,
        problems: problems as usize,
        seed,
        search: SearchConfig { timeout: Duration::from_secs_f64(timeout), max_effort, seed, ..SearchConfig::default() },
        validation_refinement: 0.125,
    };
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
    let mut out = Map::new();
    let f = |v: f64| Dynamic::from_float(v);
    out.insert("label".into(), Dynamic::from(label));
    out.insert("strategy".into(), Dynamic::from(report.strategy.clone()));
    out.insert("objects".into(), Dynamic::from_int(objects));
    out.insert("solve_rate".into(), f(report.solve_rate));
    out.insert("solved".into(), Dynamic::from_int(report.solved as INT));
    out.insert("problems".into(), Dynamic::from_int(report.problems as INT));
    out.insert("search_effort".into(), f(report.search_effort));
    out.insert("median_time_s".into(), f(report.median_time_s));
    out.insert("p90_time_s".into(), f(report.p90_time_s));
    out.insert("mean_motion_calls".into(), f(report.mean_motion_calls));
    out.insert("wall_time_s".into(), f(report.wall_time_s));
    out.insert("timeout_s".into(), f(timeout));
    out.insert("max_effort".into(), max_effort.map_or(Dynamic::UNIT, |e| Dynamic::from_int(e as INT)));
    out.insert("validator_rejections".into(), Dynamic::from_int(report.validator_rejections as INT));
    let times: Array = report.results.iter().map(|r| f(if r.valid { r.time_s } else { -1.0 })).collect();
    out.insert("times".into(), Dynamic::from_array(times));
    Ok(out)
}

fn to_json(v: &Dynamic) -> serde_json::Value {
    if v.is_unit() {
        serde_json::Value::Null
    } else if let Ok(b) = v.as_bool() {
        serde_json::Value::Bool(b)
    } else if let Ok(i) = v.as_int() {
        serde_json::json!(i)
    } else if let Ok(x) = v.as_float() {
        serde_json::json!(x)
    } else if let Some(a) = v.clone().try_cast::<Array>() {
        serde_json::Value::Array(a.iter().map(to_json).collect())
    } else if let Some(m) = v.clone().try_cast::<Map>() {
        serde_json::Value::Object(m.iter().map(|(k, v)| (k.to_string(), to_json(v))).collect())
    } else {
        serde_json::Value::String(v.to_string())
    }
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
    engine.register_fn("machine", machine_description);
    engine.register_fn("now", utc_now);
    engine.register_fn("elapsed", move || started.elapsed().as_secs_f64() as FLOAT);
    engine.register_fn("load_domain", |ctx: NativeCallContext, path: &str| -> HostResult<DomainHandle> {
        Domain::load(Path::new(path)).map(|d| DomainHandle(Arc::new(d))).map_err(|e| host_error(&ctx, e.to_string()))
    });
    engine.register_fn("tasks", |ctx: NativeCallContext, d: &mut DomainHandle, split: &str| -> HostResult<Array> {
        let split = match split {
            "eval" => Split::Eval,
            "train" => Split::Train,
            other => return Err(host_error(&ctx, format!("tasks(domain, split): split must be \"eval\" or \"train\", got \"{other}\""))),
        };
        Ok(d.0.tasks_of(split).map(|t| Dynamic::from(t.name.clone())).collect())
    });
    let e = exp.clone();
    engine.register_fn("evaluate", move |ctx: NativeCallContext, d: &mut DomainHandle, m: Map| -> HostResult<Map> {
        run_evaluate(&ctx, &e, d, &m)
    });
    let e = exp.clone();
    engine.register_fn("write_text", move |ctx: NativeCallContext, name: &str, text: &str| -> HostResult<()> {
        let p = out_path(&ctx, &e, name)?;
        write_atomic(&p, text.as_bytes()).map_err(|err| host_error(&ctx, format!("cannot write {}: {err}", p.display())))?;
        log::info!("wrote {}", p.display());
        Ok(())
    });
    let e = exp.clone();
    engine.register_fn("write_json", move |ctx: NativeCallContext, name: &str, v: Dynamic| -> HostResult<()> {
        let p = out_path(&ctx, &e, name)?;
        let text = serde_json::to_string_pretty(&to_json(&v)).map_err(|err| host_error(&ctx, err.to_string()))?;
        write_atomic(&p, text.as_bytes()).map_err(|err| host_error(&ctx, format!("cannot write {}: {err}", p.display())))?;
        Ok(())
    });
    let e = exp.clone();
    engine.register_fn("plan_view", move |ctx: NativeCallContext, d: &mut DomainHandle, m: Map, name: &str| -> HostResult<Map> {
        run_plan_view(&ctx, &e, d, &m, name)
    });
    let e = exp.clone();
    engine.register_fn("plot_curve", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, yl: &str, series: Map| -> HostResult<()> {
        let stem = out_path(&ctx, &e, name)?;
        crate::plot::learning_curve(&stem, title, xl, yl, &series_arg(&ctx, &series)?).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_budget", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, series: Map| -> HostResult<()> {
        let stem = out_path(&ctx, &e, name)?;
        crate::plot::solve_vs_budget(&stem, title, xl, &series_arg(&ctx, &series)?).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_histogram", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, values: Array, bins: INT| -> HostResult<()> {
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

fn series_arg(ctx: &NativeCallContext, m: &Map) -> HostResult<Vec<(String, Vec<(f64, f64)>)>> {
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
        timeout: Duration::from_secs_f64(opt_f(ctx, m, "timeout", 30.0)?.max(0.01)),
        max_effort,
        seed,
        ..SearchConfig::default()
    };
    let planner_name = opt_s(ctx, m, "planner", "rrt-connect")?;
    let mut planner = crate::plugin::open_planner(&planner_name, &PlannerParams::default(), seed, &exp.plugin_dirs)
        .map_err(|e| host_error(ctx, e.to_string()))?;
    let problem = metatamp_tamp::generate(&domain, &task, objects, seed).map_err(|e| host_error(ctx, e.to_string()))?;
    let mut strat = strategy.build(seed ^ 0xabcd);
    let mut s = metatamp_tamp::Searcher { domain: &domain, problem: &problem, planner: planner.as_mut(), strategy: strat.as_mut(), config: &config, stop: None };
    let out = s.run().map_err(|e| host_error(ctx, e.to_string()))?;
    let path = out_path(ctx, exp, name)?;
    let with_attempts = m.get("attempts").and_then(|v| v.as_bool().ok()).unwrap_or(false);
    let title = format!("{} {task}, {objects} objects, seed {seed}, {}", domain.name, strategy.label());
    let st = metatamp_tamp::view::write_plan_html(&path, &problem, out.plan.as_ref(), with_attempts.then_some(out.attempts.as_slice()), &title)
        .map_err(|e| host_error(ctx, e.to_string()))?;
    let mut r = Map::new();
    r.insert("solved".into(), Dynamic::from_bool(out.solved()));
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
    let file = path.display().to_string();
    std::fs::create_dir_all(&exp.out_dir)
        .map_err(|e| ScriptError::in_file(&file, format!("cannot create the output folder {}: {e}", exp.out_dir.display())))?;
    // Experiment scripts run for hours: no operation limit (each evaluation is
    // one native call); the other limits stay.
    let limits = Limits { max_operations: 0, ..Limits::default() };
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
    let mut engine = sandboxed_engine(&limits, Some(&dir));
    // An experiment talks to the person running it: `print` goes to stdout.
    engine.on_print(|text| println!("{text}"));
    let started = Instant::now();
    register(&mut engine, Arc::new(exp), started);
    let ast = metatamp_script::compile_file(&engine, path)?;
    engine.run_ast(&ast).map_err(|e| ScriptError::from_eval(&engine, &e, &file))
}

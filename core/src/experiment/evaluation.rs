//! The experiment API's evaluations: `evaluate`'s problems and budget, its
//! report as a map, progress bars, and `plan_view`'s solved and validated page.

use super::*;

pub(super) fn run_evaluate(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, m: &Map) -> HostResult<Map> {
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
pub(super) fn report_map(label: &str, objects: INT, timeout: f64, max_effort: Option<usize>, report: &EvalReport) -> Map {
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


/// An evaluation's problems and budget, from the options `evaluate` and
/// `adapt_and_evaluate` share.
pub(super) struct EvalSpec {
    pub(super) cfg: EvalConfig,
    pub(super) planner: String,
    pub(super) params: PlannerParams,
    pub(super) timeout: f64,
    pub(super) max_effort: Option<usize>,
}


pub(super) fn eval_spec(ctx: &NativeCallContext, exp: &ExperimentContext, domain: &Domain, m: &Map, func: &str, default_objects: i64) -> HostResult<EvalSpec> {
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


pub(super) fn bar(exp: &ExperimentContext, len: u64, template: &str, prefix: String) -> ProgressBar {
    let b = if exp.quiet { ProgressBar::hidden() } else { ProgressBar::new(len) };
    b.set_style(ProgressStyle::with_template(template).expect("static template").progress_chars("=> "));
    b.set_prefix(prefix);
    b
}


pub(super) const EVAL_BAR: &str = "{prefix:32} [{bar:30}] {pos}/{len} solved {msg} ({elapsed}, eta {eta})";


pub(super) fn run_plan_view(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, m: &Map, name: &str) -> HostResult<Map> {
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
    let st = crate::view::write_plan_html(&path, &domain, &problem, out.plan.as_ref(), with_attempts.then_some(out.attempts.as_slice()), &title)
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


//! The experiment API's option maps: typed reads with defaults and
//! positions, the names each function knows, and JSON ↔ rhai values.

use super::*;

/// `arg(KEY, default)`: the value given, parsed as the default's type
/// (string, integer, float or bool), or the default.
pub(super) fn script_arg(ctx: &NativeCallContext, args: &ScriptArgs, k: &str, default: Dynamic) -> HostResult<Dynamic> {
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


pub(super) fn opt_f(ctx: &NativeCallContext, m: &Map, k: &str, default: f64) -> HostResult<f64> {
    match m.get(k) {
        None => Ok(default),
        Some(v) => v
            .as_float()
            .ok()
            .or_else(|| v.as_int().ok().map(|i| i as f64))
            .ok_or_else(|| host_error(ctx, format!("`{k}` must be a number, got {}", v.type_name()))),
    }
}


pub(super) fn opt_b(ctx: &NativeCallContext, m: &Map, k: &str, default: bool) -> HostResult<bool> {
    match m.get(k) {
        None => Ok(default),
        Some(v) => v.as_bool().map_err(|_| host_error(ctx, format!("`{k}` must be true or false, got {}", v.type_name()))),
    }
}


pub(super) fn opt_i(ctx: &NativeCallContext, m: &Map, k: &str, default: i64) -> HostResult<i64> {
    match m.get(k) {
        None => Ok(default),
        Some(v) => v.as_int().map_err(|_| host_error(ctx, format!("`{k}` must be an integer, got {}", v.type_name()))),
    }
}


pub(super) fn opt_s(ctx: &NativeCallContext, m: &Map, k: &str, default: &str) -> HostResult<String> {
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
pub(super) fn out_path(ctx: &NativeCallContext, exp: &ExperimentContext, name: &str) -> HostResult<PathBuf> {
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


/// Refuses options a function does not know (typos would otherwise be
/// silently ignored and an experiment would run with defaults).
pub(super) fn check_options(ctx: &NativeCallContext, func: &str, m: &Map, known: &[&str]) -> HostResult<()> {
    for k in m.keys() {
        if !known.contains(&k.as_str()) {
            return Err(host_error(ctx, format!("{func}: unknown option `{k}` (options: {})", known.join(", "))));
        }
    }
    Ok(())
}


pub(super) fn opt_strings(ctx: &NativeCallContext, m: &Map, k: &str) -> HostResult<Option<Vec<String>>> {
    let Some(v) = m.get(k) else { return Ok(None) };
    let a = v.clone().try_cast::<Array>().ok_or_else(|| host_error(ctx, format!("`{k}` must be an array of strings, got {}", v.type_name())))?;
    a.into_iter()
        .map(|t| t.into_immutable_string().map(|s| s.to_string()).map_err(|t| host_error(ctx, format!("`{k}` must contain strings, found {t}"))))
        .collect::<HostResult<Vec<_>>>()
        .map(Some)
}


pub(super) fn opt_usize(ctx: &NativeCallContext, m: &Map, k: &str, default: usize, min: usize) -> HostResult<usize> {
    let v = opt_i(ctx, m, k, default as i64)?;
    if v < min as i64 {
        return Err(host_error(ctx, format!("`{k}` must be at least {min}, got {v}")));
    }
    Ok(v as usize)
}


pub(super) fn opt_specializers(ctx: &NativeCallContext, m: &Map, func: &str) -> HostResult<Option<SpecializersHandle>> {
    match m.get("specializers") {
        None => Ok(None),
        Some(v) => v
            .clone()
            .try_cast::<SpecializersHandle>()
            .map(Some)
            .ok_or_else(|| host_error(ctx, format!("{func}: `specializers` must be a Specializers value (e.g. meta_train(..).specializers), got {}", v.type_name()))),
    }
}


/// The options of the learners (see [`LearnSettings`]), shared by
/// `meta_train`, `adapt` and `adapt_and_evaluate`.
pub(super) const LEARN_OPTIONS: [&str; 18] = ["planner", "n_plans", "n_skeletons", "t0", "tau", "plan_timeout", "batch", "lr", "failure_weight", "partial_plans", "per_step", "ss_batch", "ss_timeout", "ss_effort_per_object", "ss_graded", "ss_step_memo", "motion_check", "inner_keep_optimizer"];


/// The `hidden` option: layer widths, each an integer ≥ 1 (default the
/// paper's, `PAPER_HIDDEN`).
pub(super) fn opt_hidden(ctx: &NativeCallContext, m: &Map) -> HostResult<Vec<usize>> {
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


pub(super) fn learn_settings(ctx: &NativeCallContext, m: &Map) -> HostResult<LearnSettings> {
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
        ss_step_memo: opt_b(ctx, m, "ss_step_memo", d.ss_step_memo)?,
        motion_check: opt_s(ctx, m, "motion_check", &d.motion_check.to_string())?.parse().map_err(|e: String| host_error(ctx, e))?,
        inner_keep_optimizer: opt_b(ctx, m, "inner_keep_optimizer", d.inner_keep_optimizer)?,
    })
}


pub(super) fn opt_learner(ctx: &NativeCallContext, m: &Map, default: Learner) -> HostResult<Learner> {
    match m.get("learner") {
        None => Ok(default),
        Some(_) => Learner::parse(&opt_s(ctx, m, "learner", "")?).map_err(|e| host_error(ctx, format!("`learner`: {e}"))),
    }
}


/// JSON as script values (integers stay integers).
pub(super) fn from_json(v: &serde_json::Value) -> Dynamic {
    crate::units::decode(v, &mut |file| Ok(Dynamic::from(file.to_string()))).unwrap_or(Dynamic::UNIT)
}


pub(super) fn to_json(v: &Dynamic) -> serde_json::Value {
    crate::units::encode(v, &mut |h| Ok(serde_json::Value::String(format!("Specializers({}, {} objects, {} iterations)", h.learner.name(), h.objects, h.iteration)))).unwrap_or(serde_json::Value::Null)
}


//! The experiment API's learning functions: `meta_train` (resumable, with
//! progress), `init_specializers`, `adapt`, `adapt_and_evaluate`, and loading
//! and saving specializers.

use super::*;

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


pub(super) fn run_meta_train(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, m: &Map) -> HostResult<Map> {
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
pub(super) struct Progress {
    pub(super) settings_key: String,
    pub(super) iteration: u64,
    pub(super) curve: Vec<CurvePoint>,
    /// Time spent before the last resume (training, evaluating, in all).
    pub(super) train_time_s: f64,
    pub(super) eval_time_s: f64,
    pub(super) wall_time_s: f64,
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
pub(super) fn run_summary_path(checkpoint: &Path) -> PathBuf {
    let mut s = checkpoint.as_os_str().to_owned();
    s.push(".run.json");
    PathBuf::from(s)
}


/// A finished run with the same settings (its checkpoint and summary), or
/// `None` when there is none to reuse (missing, other settings, unfinished).
pub(super) fn reuse_run(ctx: &NativeCallContext, exp: &ExperimentContext, domain: &Domain, checkpoint: &Path, settings_key: &str) -> HostResult<Option<Map>> {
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


pub(super) fn run_init_specializers(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, m: &Map) -> HostResult<SpecializersHandle> {
    check_options(ctx, "init_specializers", m, &["objects", "backend", "hidden", "seed", "learner"])?;
    let hidden = opt_hidden(ctx, m)?;
    let objects = opt_usize(ctx, m, "objects", 3, 1)?;
    let seed = opt_i(ctx, m, "seed", exp.seed as i64)? as u64;
    let backend = opt_s(ctx, m, "backend", "native")?;
    let learner = opt_learner(ctx, m, Learner::ad())?;
    let set = init_specializers(&d.0, &backend, &hidden, objects, seed, &exp.plugin_dirs).map_err(|e| host_error(ctx, e.to_string()))?;
    Ok(SpecializersHandle::new(set, learner, 0))
}


pub(super) fn deployment(ctx: &NativeCallContext, exp: &ExperimentContext, h: &SpecializersHandle, m: &Map) -> HostResult<Deployment> {
    Ok(Deployment {
        learner: opt_learner(ctx, m, h.learner.clone())?,
        batches: opt_usize(ctx, m, "batches", 10, 0)?,
        learn: learn_settings(ctx, m)?,
        seed: opt_i(ctx, m, "seed", exp.seed as i64)? as u64,
    })
}


pub(super) fn run_adapt(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, h: &SpecializersHandle, m: &Map) -> HostResult<SpecializersHandle> {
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


pub(super) fn run_adapt_and_evaluate(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, h: &SpecializersHandle, m: &Map) -> HostResult<Dynamic> {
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
pub(super) fn rule_opener(exp: &ExperimentContext) -> impl Fn(&Learner) -> Result<Box<dyn LearnRule>, String> + Sync + use<> {
    let dirs = exp.plugin_dirs.clone();
    move |l: &Learner| crate::learner::open_learner(l.name(), &dirs).map_err(|e| e.to_string())
}


pub(super) fn run_load_specializers(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, path: &str) -> HostResult<SpecializersHandle> {
    let p = Path::new(path);
    let ck = Checkpoint::load(p).map_err(|e| host_error(ctx, e.to_string()))?;
    let backend = crate::specializer::open_backend(&ck.backend, &exp.plugin_dirs).map_err(|e| host_error(ctx, format!("{path}: cannot open specializer backend `{}`: {e}", ck.backend)))?;
    let set = ck.restore(p, &d.0, backend).map_err(|e| host_error(ctx, e.to_string()))?;
    Ok(SpecializersHandle::new(set, ck.learner, ck.iteration))
}


pub(super) fn run_save_specializers(ctx: &NativeCallContext, exp: &ExperimentContext, d: &DomainHandle, h: &SpecializersHandle, name: &str) -> HostResult<String> {
    let p = out_path(ctx, exp, name)?;
    let set = h.copy(ctx)?;
    Checkpoint::capture(&d.0, &set, h.learner.clone(), h.iteration, serde_json::json!({ "written_by": "experiment script" }))
        .map_err(|e| host_error(ctx, e.to_string()))?
        .save(&p)
        .map_err(|e| host_error(ctx, e.to_string()))?;
    Ok(p.display().to_string())
}


/// Registers the learning functions (`meta_train`, `init_specializers`,
/// `adapt`, `adapt_and_evaluate`, `load_specializers`, `save_specializers`)
/// and the `Specializers` type.
pub(super) fn register(engine: &mut Engine, exp: &Arc<ExperimentContext>) {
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
}

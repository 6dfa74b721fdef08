//! `metatamp meta-train`: MetaLearn over the domain's training tasks with AD
//! or SS as the inner learner, with a progress bar, periodic evaluation on the
//! final (evaluation) tasks recorded as a learning curve (CSV and JSON next
//! to the checkpoint), periodic atomic checkpoints, `--resume`, and Ctrl-C
//! handling (the first Ctrl-C finishes the current iteration, writes a
//! checkpoint and exits; a second one aborts at once).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use metatamp::plugin_api::{LearnRule, MotionPlanner, PlannerParams};
use metatamp_tamp::Domain;
use metatamp_tamp::Split;
use metatamp_tamp::eval::{EvalConfig, StrategySpec, evaluate};
use metatamp_tamp::learn::ad::AdConfig;
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::meta::{AdaptConfig, Learner, MetaConfig, MetaState, adapt, meta_learn_iteration};
use metatamp_tamp::learn::specializers::{SharedSpecializers, SpecializerSet};
use metatamp_tamp::learn::subset::SubsetConfig;
use metatamp_tamp::search::SearchConfig;

use super::Global;

/// Settings of the learners shared by `meta-train` and `adapt`.
#[derive(Debug, Clone, Args, Serialize, Deserialize)]
pub struct LearnArgs {
    /// Motion planner plugin.
    #[arg(long, default_value = "rrt-connect")]
    pub planner: String,
    /// Plans PlanT draws per call (n_plans).
    #[arg(long, default_value_t = 4)]
    pub n_plans: usize,
    /// Skeletons PlanT takes from the FF generator.
    #[arg(long, default_value_t = 2)]
    pub n_skeletons: usize,
    /// PlanT's initial temperature T0 (T(t) = T0 / (1 + t/τ)).
    #[arg(long, default_value_t = 1.0)]
    pub t0: f64,
    /// PlanT's temperature time constant τ (iterations).
    #[arg(long, default_value_t = 100.0)]
    pub tau: f64,
    /// PlanT's per-plan time limit, seconds.
    #[arg(long, default_value_t = 5.0)]
    pub plan_timeout: f64,
    /// Samples per network per Adam step (the paper: 32; default 8, see
    /// `training::DEFAULT_BATCH`).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Adam learning rate, decaying 10% every 1000 steps (default the
    /// paper's 1e-2, `training::DEFAULT_LR`; `adapt`: the rate the
    /// checkpoint was trained with).
    #[arg(long)]
    pub lr: Option<f64>,
    /// PlanT's failure lessons: weight of the failing steps of infeasible
    /// drawn plans in the gradient (0: the paper's PlanT; see
    /// `learn::plan_t`; `adapt`: the weight the checkpoint was trained with).
    #[arg(long)]
    pub failure_weight: Option<f64>,
    /// PlanT with no feasible plan returns the longest executed prefix to
    /// learn from (true, the default: see `PlanTConfig::partial_plans`) or
    /// nothing (false, the paper's PlanT); `adapt`: as the checkpoint was
    /// trained.
    #[arg(long)]
    pub partial_plans: Option<bool>,
    /// SS: problems per subset-selection batch (default 16,
    /// `training::DEFAULT_SS_BATCH`).
    #[arg(long)]
    pub ss_batch: Option<usize>,
    /// SS: search time limit per problem and combination, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub ss_timeout: f64,
    /// SS: search-effort cap per problem and combination, × objects.
    #[arg(long, default_value_t = 5)]
    pub ss_effort_per_object: usize,
}

impl LearnArgs {
    pub fn ad(&self) -> anyhow::Result<AdConfig> {
        anyhow::ensure!(self.plan_timeout > 0.0 && self.plan_timeout.is_finite(), "--plan-timeout must be positive");
        anyhow::ensure!(self.n_plans >= 1 && self.batch != Some(0), "--n-plans and --batch must be at least 1");
        if let Some(lr) = self.lr {
            anyhow::ensure!(lr > 0.0 && lr.is_finite(), "--lr must be a positive number, got {lr}");
        }
        let settings = self.settings();
        anyhow::ensure!(settings.failure_weight >= 0.0 && settings.failure_weight.is_finite(), "--failure-weight must be a number >= 0, got {}", settings.failure_weight);
        Ok(settings.ad()?)
    }
    pub fn subset(&self, objects: usize) -> anyhow::Result<SubsetConfig> {
        anyhow::ensure!(self.ss_timeout > 0.0 && self.ss_timeout.is_finite(), "--ss-timeout must be positive");
        Ok(self.settings().subset(objects)?)
    }
    /// The flags as the library's settings, unset options at their defaults.
    pub fn settings(&self) -> metatamp::training::LearnSettings {
        let d = metatamp::training::LearnSettings::default();
        metatamp::training::LearnSettings {
            planner: self.planner.clone(),
            n_plans: self.n_plans,
            n_skeletons: self.n_skeletons,
            t0: self.t0,
            tau: self.tau,
            plan_timeout: self.plan_timeout,
            batch: self.batch.unwrap_or(d.batch),
            lr: self.lr.unwrap_or(d.lr),
            failure_weight: self.failure_weight.unwrap_or(d.failure_weight),
            partial_plans: self.partial_plans.unwrap_or(d.partial_plans),
            ss_batch: self.ss_batch.unwrap_or(d.ss_batch),
            ss_timeout: self.ss_timeout,
            ss_effort_per_object: self.ss_effort_per_object,
        }
    }
    pub fn open_planner(&self, global: &Global, seed: u64) -> anyhow::Result<Box<dyn MotionPlanner>> {
        metatamp::plugin::open_planner(&self.planner, &PlannerParams::default(), seed, &global.plugin_dirs).with_context(|| format!("cannot open motion planner `{}`", self.planner))
    }
}

/// Opens the learner plugin `spec` (`ad`, `ss`, or a library path) and the
/// [`Learner`] name checkpoints record for it.
pub fn open_learner(global: &Global, spec: &str) -> anyhow::Result<(Box<dyn LearnRule>, Learner)> {
    let rule = metatamp::learner::open_learner(spec, &global.plugin_dirs).with_context(|| format!("--learner: cannot open learner `{spec}`"))?;
    let learner = Learner::parse(rule.name()).map_err(|e| anyhow::anyhow!("--learner {spec}: the plugin declares learner `{}`, which checkpoints cannot record yet ({e})", rule.name()))?;
    Ok((rule, learner))
}

#[derive(Debug, Args)]
pub struct MetaTrainArgs {
    /// Domain script.
    #[arg(long, value_name = "FILE", default_value = "domains/tabletop.rhai")]
    pub domain: PathBuf,
    /// Inner learner plugin: `ad` (alternating descent) or `ss` (subset
    /// selection), found as `libmetatamp_learner_<name>` on the plugin search
    /// path, or the path of a learner library.
    #[arg(long, default_value = "ad")]
    pub learner: String,
    /// Number of objects (the networks' input width depends on it).
    #[arg(long, default_value_t = 3)]
    pub objects: usize,
    /// MetaLearn iterations (in total, counting those of a resumed run).
    #[arg(long, default_value_t = 100)]
    pub iters: u64,
    /// Checkpoint to write (JSON); the curve goes next to it (FILE.curve.csv/.json).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Continue from a checkpoint written by meta-train.
    #[arg(long, value_name = "FILE")]
    pub resume: Option<PathBuf>,
    /// Evaluate on the final tasks every M iterations (0: only at the end).
    #[arg(long, default_value_t = 0)]
    pub eval_every: u64,
    /// Problems per final task in each evaluation.
    #[arg(long, default_value_t = 4)]
    pub eval_problems: usize,
    /// Evaluation search time limit per problem, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub eval_timeout: f64,
    /// Evaluation search-effort cap, × objects.
    #[arg(long, default_value_t = 15)]
    pub eval_effort_per_object: usize,
    /// Deployment AD in evaluations: batches of the final task's training data.
    #[arg(long, default_value_t = 10)]
    pub adapt_batches: usize,
    /// Write a checkpoint every N iterations.
    #[arg(long, default_value_t = 10)]
    pub checkpoint_every: u64,
    /// Specializer backend plugin.
    #[arg(long, default_value = "native")]
    pub backend: String,
    /// Hidden layer widths (the paper: 100,50,20).
    #[arg(long, value_delimiter = ',', default_value = "100,50,20")]
    pub hidden: Vec<usize>,
    /// AD: AD-Learn iterations of each inner Learn.
    #[arg(long, default_value_t = 3)]
    pub inner_iters: usize,
    /// Test problems per outer gradient estimate (n_gradEst).
    #[arg(long, default_value_t = 2)]
    pub n_grad_est: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub learn: LearnArgs,
}

/// One point of the learning curve.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CurvePoint {
    pub iteration: u64,
    pub wall_s: f64,
    /// Mean L_τ of the last iterations' test plans.
    pub train_loss: f64,
    /// Solve rate over the final tasks after deployment (`adapt`).
    pub solve_rate: f64,
    pub per_task: Vec<(String, f64)>,
    /// Since the previous point: the share of MetaLearn's test PlanT calls
    /// that returned a plan, and that returned one whose L_τ has a nonzero
    /// gradient.
    #[serde(default)]
    pub plan_share: f64,
    #[serde(default)]
    pub grad_share: f64,
    /// Problems per final task in the evaluation (for binomial errors).
    #[serde(default)]
    pub problems: usize,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    // Async-signal-safe: an atomic swap, or `_exit` on the second Ctrl-C.
    if STOP.swap(true, Ordering::SeqCst) {
        unsafe { libc::_exit(130) };
    }
}

fn install_sigint() {
    let handler: extern "C" fn(libc::c_int) = on_sigint;
    // SAFETY: the handler only touches an atomic or calls `_exit`, both
    // async-signal-safe; `signal` is called once, before any worker starts.
    unsafe {
        libc::signal(libc::SIGINT, handler as libc::sighandler_t);
    }
}

/// `FILE.curve.csv` / `FILE.curve.json`.
fn curve_path(out: &Path, ext: &str) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(format!(".curve.{ext}"));
    PathBuf::from(s)
}

fn write_curve(out: &Path, curve: &[CurvePoint]) -> anyhow::Result<()> {
    let mut csv = String::from("iteration,wall_s,train_loss,solve_rate,solve_se,plan_share,grad_share\n");
    for p in curve {
        let n = (p.problems * p.per_task.len()).max(1) as f64;
        let se = (p.solve_rate * (1.0 - p.solve_rate) / n).sqrt();
        csv.push_str(&format!("{},{:.1},{:.6},{:.4},{:.4},{:.3},{:.3}\n", p.iteration, p.wall_s, p.train_loss, p.solve_rate, se, p.plan_share, p.grad_share));
    }
    for (path, text) in [(curve_path(out, "csv"), csv), (curve_path(out, "json"), serde_json::to_string_pretty(curve)?)] {
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, &path)).with_context(|| format!("cannot write {}", path.display()))?;
    }
    // The curve as a plot too (FILE.curve.svg / .png): final-task solve %
    // against meta-training iteration, overall and per task.
    let mut series = vec![("all final tasks".to_string(), curve.iter().map(|p| (p.iteration as f64, 100.0 * p.solve_rate)).collect::<Vec<_>>())];
    if let Some(first) = curve.first() {
        for (k, (task, _)) in first.per_task.iter().enumerate() {
            let pts = curve.iter().filter_map(|p| p.per_task.get(k).map(|(_, r)| (p.iteration as f64, 100.0 * r))).collect();
            series.push((task.clone(), pts));
        }
    }
    let mut stem = out.as_os_str().to_owned();
    stem.push(".curve");
    metatamp::plot::learning_curve(Path::new(&stem), "Final-task solve % during meta-training", "meta-training iteration", "solve % (after adaptation)", &series)
        .map_err(|e| anyhow::anyhow!("cannot plot the learning curve: {e}"))?;
    Ok(())
}

/// Deployment on each final task (a copy of the set adapted with the
/// learner `rule`, named `learner`), then a seeded evaluation: the mean solve
/// rate and per task.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_final_tasks(
    global: &Global,
    domain: &Domain,
    set: &SpecializerSet,
    learner: Learner,
    rule: &mut dyn LearnRule,
    learn: &LearnArgs,
    adapt_batches: usize,
    objects: usize,
    problems: usize,
    search: &SearchConfig,
    seed: u64,
) -> anyhow::Result<(f64, Vec<(String, f64)>)> {
    let mut per_task = Vec::new();
    let mut planner = learn.open_planner(global, seed)?;
    for task in domain.tasks_of(Split::Eval).map(|t| t.name.clone()).collect::<Vec<_>>() {
        let mut copy = set.try_clone()?;
        let acfg = AdaptConfig { learner, batches: adapt_batches, ss_batch: learn.settings().ss_batch, ad: learn.ad()?, subset: learn.subset(objects)?, seed, keep_optimizer: false };
        adapt(domain, &task, &mut copy, &acfg, rule, planner.as_mut())?;
        let cfg = EvalConfig { tasks: vec![task.clone()], n_objects: objects, problems, seed, search: search.clone(), validation_refinement: 0.125 };
        let spec = StrategySpec::Learned { set: SharedSpecializers::new(copy) };
        let make = || metatamp::plugin::open_planner(&learn.planner, &PlannerParams::default(), seed, &global.plugin_dirs).map_err(|e| e.to_string());
        let r = evaluate(domain, &cfg, &spec, &learn.planner, &make, &|_, _| {}, None).map_err(|e| anyhow::anyhow!(e))?;
        per_task.push((task, r.solve_rate));
    }
    let mean = per_task.iter().map(|(_, r)| r).sum::<f64>() / per_task.len().max(1) as f64;
    Ok((mean, per_task))
}

pub fn run(global: &Global, a: MetaTrainArgs) -> anyhow::Result<ExitCode> {
    let (mut rule, learner) = open_learner(global, &a.learner)?;
    anyhow::ensure!(a.objects >= 1, "--objects must be at least 1");
    anyhow::ensure!(a.eval_timeout > 0.0 && a.eval_timeout.is_finite(), "--eval-timeout must be positive");
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        anyhow::ensure!(dir.is_dir(), "--out {}: directory {} does not exist", a.out.display(), dir.display());
    }
    let domain = Domain::load(&a.domain).map_err(|e| anyhow::anyhow!("{e}"))?;
    let backend = metatamp::specializer::open_backend(&a.backend, &global.plugin_dirs).with_context(|| format!("cannot open specializer backend `{}`", a.backend))?;
    let (set, start) = match &a.resume {
        Some(path) => {
            let ck = Checkpoint::load(path)?;
            anyhow::ensure!(ck.learner == learner, "{}: written by meta-train --learner {}, not {}", path.display(), ck.learner.name(), learner.name());
            anyhow::ensure!(ck.n_objects == a.objects, "{}: trained at {} objects, not {} (--objects)", path.display(), ck.n_objects, a.objects);
            anyhow::ensure!(ck.seed == a.seed, "{}: written with --seed {}; resume with the same seed to continue the same run", path.display(), ck.seed);
            (ck.restore_as(path, &domain, backend, &a.backend)?, ck.iteration)
        }
        None => {
            let task = domain.tasks_of(Split::Train).next().ok_or_else(|| anyhow::anyhow!("{}: the domain declares no training tasks", domain.file))?;
            let probe = metatamp_tamp::generate(&domain, &task.name, a.objects, 0).map_err(|e| anyhow::anyhow!("{e}"))?;
            (SpecializerSet::new(&domain, &probe, backend, &a.backend, &a.hidden, a.seed)?, 0)
        }
    };
    let mut cfg = MetaConfig::new(&domain, learner, a.objects, a.seed);
    cfg.inner_iters = a.inner_iters.max(1);
    cfg.n_grad_est = a.n_grad_est.max(1);
    cfg.ss_batch = a.learn.settings().ss_batch.max(1);
    cfg.ad = a.learn.ad()?;
    cfg.subset = a.learn.subset(a.objects)?;
    cfg.outer_adam = cfg.ad.adam;
    let eval_search = SearchConfig {
        timeout: Duration::from_secs_f64(a.eval_timeout),
        max_effort: Some(a.eval_effort_per_object.max(1) * a.objects),
        record_attempts: false,
        seed: a.seed,
        ..SearchConfig::default()
    };
    // The effective learning settings are recorded (adapt defaults to them).
    let learn = LearnArgs {
        lr: Some(cfg.ad.adam.lr),
        failure_weight: Some(cfg.ad.plan_t.failure_weight),
        partial_plans: Some(cfg.ad.plan_t.partial_plans),
        ..a.learn.clone()
    };
    let settings = serde_json::json!({ "learner": learner.name(), "learn": &learn, "inner_iters": cfg.inner_iters, "n_grad_est": cfg.n_grad_est, "hidden": &a.hidden });
    let mut curve: Vec<CurvePoint> = match &a.resume {
        Some(_) => std::fs::read_to_string(curve_path(&a.out, "json")).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default(),
        None => Vec::new(),
    };
    curve.retain(|p| p.iteration <= start);
    let mut state = MetaState { set, iteration: start };
    let mut planner = a.learn.open_planner(global, a.seed)?;
    install_sigint();

    let bar = if a.quiet { ProgressBar::hidden() } else { ProgressBar::new(a.iters) };
    bar.set_style(ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})").expect("static template").progress_chars("=> "));
    bar.set_prefix(format!("meta-train {} {} obj", learner.name(), a.objects));
    bar.set_position(start);
    let started = Instant::now();
    let mut loss_ema = f64::NAN;
    let mut last_rate = curve.last().map(|p| p.solve_rate);
    let save = |state: &MetaState| -> anyhow::Result<()> {
        Checkpoint::capture(&domain, &state.set, learner, state.iteration, settings.clone())?.save(&a.out)?;
        Ok(())
    };
    let mut interrupted = false;
    let mut eval_s = 0.0;
    let (mut calls, mut planned, mut with_grad) = (0usize, 0usize, 0usize);
    // SS: how often the least-L_S subset was unique.
    let (mut selections, mut unique) = (0usize, 0usize);
    // Figure 2 starts at iteration 0: the networks before meta-training.
    if a.eval_every > 0 && curve.is_empty() {
        bar.set_message("evaluating the untrained set on the final tasks...");
        let t_eval = Instant::now();
        let (rate, per_task) = evaluate_final_tasks(global, &domain, &state.set, learner, rule.as_mut(), &a.learn, a.adapt_batches, a.objects, a.eval_problems, &eval_search, a.seed)?;
        eval_s += t_eval.elapsed().as_secs_f64();
        last_rate = Some(rate);
        curve.push(CurvePoint { iteration: state.iteration, wall_s: started.elapsed().as_secs_f64(), train_loss: f64::NAN, solve_rate: rate, per_task, plan_share: 0.0, grad_share: 0.0, problems: a.eval_problems });
        write_curve(&a.out, &curve)?;
    }
    while state.iteration < a.iters {
        if STOP.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        let s = meta_learn_iteration(&domain, &cfg, &mut state, rule.as_mut(), planner.as_mut())?;
        calls += cfg.n_grad_est;
        planned += s.test_plans;
        with_grad += s.test_with_gradient;
        if let Some(t) = s.subset_ties {
            selections += 1;
            unique += usize::from(t == 1);
        }
        if s.test_loss.is_finite() {
            loss_ema = if loss_ema.is_finite() { 0.9 * loss_ema + 0.1 * s.test_loss } else { s.test_loss };
        }
        bar.set_position(state.iteration);
        let ss = if selections > 0 { format!("  unique subset {unique}/{selections}") } else { String::new() };
        bar.set_message(format!(
            "loss {loss_ema:.4}  feasible {}/{}  with gradient {:.0} %{ss}  solve {}",
            s.test_feasible,
            s.test_plans,
            100.0 * with_grad as f64 / calls.max(1) as f64,
            last_rate.map_or("-".to_string(), |r| format!("{:.0} %", 100.0 * r))
        ));
        let at_end = state.iteration == a.iters;
        if (a.eval_every > 0 && state.iteration.is_multiple_of(a.eval_every)) || at_end {
            bar.set_message(format!("loss {loss_ema:.4}  evaluating on the final tasks..."));
            let t_eval = Instant::now();
            let (rate, per_task) = evaluate_final_tasks(global, &domain, &state.set, learner, rule.as_mut(), &a.learn, a.adapt_batches, a.objects, a.eval_problems, &eval_search, a.seed)?;
            eval_s += t_eval.elapsed().as_secs_f64();
            last_rate = Some(rate);
            let share = |k: usize| k as f64 / calls.max(1) as f64;
            curve.push(CurvePoint { iteration: state.iteration, wall_s: started.elapsed().as_secs_f64(), train_loss: loss_ema, solve_rate: rate, per_task, plan_share: share(planned), grad_share: share(with_grad), problems: a.eval_problems });
            (calls, planned, with_grad) = (0, 0, 0);
            write_curve(&a.out, &curve)?;
        }
        if state.iteration.is_multiple_of(a.checkpoint_every.max(1)) || at_end {
            save(&state)?;
        }
    }
    save(&state)?;
    bar.finish_and_clear();
    let done = state.iteration - start;
    let secs = started.elapsed().as_secs_f64();
    println!(
        "meta-train {}: {done} iterations in {secs:.1} s, {eval_s:.1} s of it evaluating ({:.3} training it/s), checkpoint {}",
        learner.name(),
        done as f64 / (secs - eval_s).max(1e-9),
        a.out.display()
    );
    if selections > 0 {
        println!("subset selection: the least-L_S subset was unique in {unique} of {selections} selections");
    }
    if let Some(p) = curve.last() {
        println!("final-task solve rate {:.1} % at iteration {} ({})", 100.0 * p.solve_rate, p.iteration, p.per_task.iter().map(|(t, r)| format!("{t} {:.0} %", 100.0 * r)).collect::<Vec<_>>().join(", "));
    }
    if interrupted {
        println!("interrupted at iteration {}; resume with --resume {}", state.iteration, a.out.display());
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}

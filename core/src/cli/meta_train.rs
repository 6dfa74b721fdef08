//! `metatamp meta-train`: MetaLearn over the domain's training tasks with AD
//! or SS as the inner learner, with a progress bar, periodic evaluation on the
//! final (evaluation) tasks recorded as a learning curve (CSV and JSON next
//! to the checkpoint), periodic atomic checkpoints, `--resume`, and Ctrl-C
//! handling (the first Ctrl-C finishes the current iteration, writes a
//! checkpoint and exits; a second one aborts at once).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressState, ProgressStyle};

use super::eval::{BarTarget, styled_bar};
use serde::{Deserialize, Serialize};

use metatamp::plugin_api::{LearnRule, MotionPlanner, PlannerParams};
use metatamp::training::{CurvePoint, EvalProgress, LearnSettings, TrainEvent, TrainSettings, TrainingError, meta_train_observed};
use metatamp_tamp::Domain;
use metatamp_tamp::TaskRole;
use metatamp_tamp::learn::ad::AdConfig;
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::meta::{Learner, MetaState};
use metatamp_tamp::learn::specializers::SpecializerSet;
use metatamp_tamp::learn::subset::SubsetConfig;
use metatamp_tamp::loss_check::{LossCheckConfig, check_losses};

/// θ drawn per step in `meta-train`'s start-up check of the losses.
const START_CHECK_SAMPLES: usize = 4;

use super::Global;

/// Settings of the learners shared by `meta-train` and `adapt`.
#[derive(Debug, Clone, Args, Serialize, Deserialize)]
pub struct LearnArgs {
    /// Motion planner plugin.
    #[arg(long, default_value_t = LearnSettings::default().planner)]
    pub planner: String,
    /// Plans PlanT draws per call (n_plans).
    #[arg(long, default_value_t = LearnSettings::default().n_plans)]
    pub n_plans: usize,
    /// Skeletons PlanT takes from the FF generator.
    #[arg(long, default_value_t = LearnSettings::default().n_skeletons)]
    pub n_skeletons: usize,
    /// PlanT's initial temperature T0 (T(t) = T0 / (1 + t/τ)).
    #[arg(long, default_value_t = LearnSettings::default().t0)]
    pub t0: f64,
    /// PlanT's temperature time constant τ (iterations).
    #[arg(long, default_value_t = LearnSettings::default().tau)]
    pub tau: f64,
    /// PlanT's per-plan time limit, seconds.
    #[arg(long, default_value_t = LearnSettings::default().plan_timeout)]
    pub plan_timeout: f64,
    /// Samples per network per Adam step (the paper: 32; default 1, see
    /// `training::DEFAULT_BATCH`).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Adam learning rate, decaying 10% every 1000 steps (default 1e-3, see
    /// `training::DEFAULT_LR`; the paper: 1e-2; `adapt`: the rate the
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
    /// PlanT chooses each step's network by its own effects' loss among
    /// the operator's networks (true) instead of uniform random assignments
    /// (false, the default; see `PlanTConfig::per_step`); `adapt`: as the
    /// checkpoint was trained.
    #[arg(long, value_name = "BOOL")]
    pub per_step: Option<bool>,
    /// SS: problems per subset-selection batch (default 16,
    /// `training::DEFAULT_SS_BATCH`).
    #[arg(long)]
    pub ss_batch: Option<usize>,
    /// SS: search time limit per problem and combination, seconds.
    #[arg(long, default_value_t = LearnSettings::default().ss_timeout)]
    pub ss_timeout: f64,
    /// SS: search-effort cap per problem and combination, × objects.
    #[arg(long, default_value_t = LearnSettings::default().ss_effort_per_object)]
    pub ss_effort_per_object: usize,
    /// SS: break `L_S` ties by how far the failed searches got (an
    /// extension; false, the default, is the paper's 0-1 `L_S`).
    #[arg(long, value_name = "BOOL")]
    #[serde(default)]
    pub ss_graded: Option<bool>,
    /// SS: seed every step of `L_S`'s searches from what it is and reuse
    /// the outcomes other combinations already found on the same problem
    /// (true, the default; false: each search seeded by its problem, every
    /// step executed).
    #[arg(long, value_name = "BOOL")]
    #[serde(default)]
    pub ss_step_memo: Option<bool>,
    /// How motions are checked while learning and evaluating: `certified`
    /// (the default) or `discrete` (for comparison).
    #[arg(long, value_name = "certified|discrete")]
    #[serde(default)]
    pub motion_check: Option<metatamp_tamp::search::MotionCheckKind>,
    /// MetaLearn's inner `Learn` continues `W`'s Adam state on its copy
    /// `W_j` (true, the default, as deployment does: one treatment; see
    /// `learn::meta::KEEP_OPTIMIZER`) or starts from fresh moments (false,
    /// the ablation). Meta-training only: `adapt` ignores it.
    #[arg(long, value_name = "BOOL")]
    #[serde(default)]
    pub inner_keep_optimizer: Option<bool>,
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
            per_step: self.per_step.unwrap_or(d.per_step),
            ss_batch: self.ss_batch.unwrap_or(d.ss_batch),
            ss_timeout: self.ss_timeout,
            ss_effort_per_object: self.ss_effort_per_object,
            ss_graded: self.ss_graded.unwrap_or(d.ss_graded),
            ss_step_memo: self.ss_step_memo.unwrap_or(d.ss_step_memo),
            motion_check: self.motion_check.unwrap_or(d.motion_check),
            inner_keep_optimizer: self.inner_keep_optimizer.unwrap_or(d.inner_keep_optimizer),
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
    let learner = Learner::parse(rule.name()).map_err(|e| anyhow::anyhow!("--learner {spec}: the plugin declares a name checkpoints cannot record: {e}"))?;
    Ok((rule, learner))
}

#[derive(Debug, Args)]
#[command(after_help = META_TRAIN_PROGRESS_HELP)]
pub struct MetaTrainArgs {
    /// Domain script.
    #[arg(long, value_name = "FILE", default_value = "domains/tabletop.rhai")]
    pub domain: PathBuf,
    /// Inner learner plugin: `ad` (alternating descent), `ss` (subset
    /// selection), `greedy_ss` (subset selection by coordinate descent) or
    /// any other found as `libmetatamp_learner_<name>` on the plugin search
    /// path (`metatamp plugins` lists them), or the path of a learner library.
    #[arg(long, default_value_t = TrainSettings::default().learner.name().to_string())]
    pub learner: String,
    /// Number of objects (the networks' input width depends on it).
    #[arg(long, default_value_t = TrainSettings::default().objects)]
    pub objects: usize,
    /// MetaLearn iterations (in total, counting those of a resumed run).
    #[arg(long, default_value_t = TrainSettings::default().iters)]
    pub iters: u64,
    /// Checkpoint to write (JSON); the curve goes next to it (FILE.curve.csv/.json).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Continue from a checkpoint written by meta-train.
    #[arg(long, value_name = "FILE")]
    pub resume: Option<PathBuf>,
    /// Start a new run (iteration 0, fresh optimiser moments, this run's
    /// --seed) from the weights of a checkpoint written by meta-train, e.g.
    /// one trained at fewer objects (a curriculum). The domain script must be
    /// the one it was trained with.
    #[arg(long, value_name = "FILE", conflicts_with = "resume")]
    pub warm_start: Option<PathBuf>,
    /// With --warm-start at more objects: where the features grew, as an
    /// index into the checkpoint's inputs (the new inputs, with zero weights,
    /// go before it). For `domains/tabletop.rhai` the object blocks end at
    /// 17 + 9 × objects (44 for a three-object checkpoint).
    #[arg(long, value_name = "K", requires = "warm_start")]
    pub warm_start_inputs_at: Option<usize>,
    /// Replace an existing `--out` checkpoint when not resuming from it
    /// (without it, an existing checkpoint is never overwritten by a new run).
    #[arg(long)]
    pub force: bool,
    /// Evaluate on the final tasks every M iterations (0: only at the end).
    #[arg(long, default_value_t = TrainSettings::default().eval_every)]
    pub eval_every: u64,
    /// Problems per final task in each evaluation.
    #[arg(long, default_value_t = TrainSettings::default().eval_problems)]
    pub eval_problems: usize,
    /// Evaluation search time limit per problem, seconds.
    #[arg(long, default_value_t = TrainSettings::default().eval_timeout)]
    pub eval_timeout: f64,
    /// Evaluation search-effort cap, × objects.
    #[arg(long, default_value_t = TrainSettings::default().eval_effort_per_object)]
    pub eval_effort_per_object: usize,
    /// Deployment AD in evaluations: batches of the final task's training data.
    #[arg(long, default_value_t = TrainSettings::default().adapt_batches)]
    pub adapt_batches: usize,
    /// Write a checkpoint every N iterations.
    #[arg(long, default_value_t = 10)]
    pub checkpoint_every: u64,
    /// Specializer backend plugin.
    #[arg(long, default_value = "native")]
    pub backend: String,
    /// Hidden layer widths [default: 100,50,20, the paper's]. With
    /// --resume, the checkpoint's widths (another value is an error).
    #[arg(long, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// AD: AD-Learn iterations of each inner Learn.
    #[arg(long, default_value_t = TrainSettings::default().inner_iters)]
    pub inner_iters: usize,
    /// Test problems per outer gradient estimate (n_gradEst).
    #[arg(long, default_value_t = TrainSettings::default().n_grad_est)]
    pub n_grad_est: usize,
    #[arg(long, default_value_t = TrainSettings::default().seed)]
    pub seed: u64,
    /// No progress bars (they are drawn on stderr, and only on a terminal).
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub learn: LearnArgs,
}

/// `meta-train --help`: what the progress bars say.
const META_TRAIN_PROGRESS_HELP: &str = "\
Progress bars (stderr, only when it is a terminal; --quiet hides them):
  meta-train LEARNER K obj [===>  ] I/N   I of the N MetaLearn iterations done
    loss L             running mean (EMA 0.9) of L_tau, the loss of the plans
                       PlanT found on the iteration's test problems
    feasible A/B       of the B test plans PlanT returned in the last iteration
                       (one per test problem, --n-grad-est), A were feasible
                       (every step's motion found)
    with gradient G %  of all test PlanT calls so far, the share whose plan's
                       L_tau had a nonzero gradient (something to learn from)
    unique subset U/S  (SS) selections whose least-L_S subset was unique
    solve R %          the last evaluation's final-task solve rate
    eta E              the iterations left at this run's mean training time
                       per iteration, plus the evaluations still due at their
                       mean time (`+ K evaluation(s)` until one has been timed;
                       `?` until an iteration has)
  evaluation at iteration I ...      (while evaluating, a second bar) first
                       `adapting` (a copy of the set adapted to each final task,
                       --adapt-batches), then D/N solved S: D of the N problems
                       finished, S solved, the time left per problem and the
                       longest-running problem (as `metatamp eval --help` says)";

/// Evaluations still due after iteration `at` of a run of `iters` that
/// evaluates every `every` iterations (0: only at the end) and at the end.
pub fn evaluations_after(at: u64, iters: u64, every: u64) -> u64 {
    if at >= iters {
        0
    } else if every == 0 {
        1
    } else {
        iters / every - at / every + u64::from(!iters.is_multiple_of(every))
    }
}

/// What the meta-train bar's time left is computed from: training time per
/// iteration and time per evaluation, each timed apart.
#[derive(Debug)]
struct TrainTrack {
    iters: u64,
    every: u64,
    at: u64,
    iters_timed: u64,
    train_s: f64,
    mark: Instant,
    evals_timed: u64,
    eval_s: f64,
    /// The evaluation running: since when, and its problems once it solves them.
    evaluating: Option<(Instant, Option<Arc<Mutex<super::eval::ProblemTrack>>>)>,
}

impl TrainTrack {
    fn left(&self, now: Instant) -> String {
        if self.iters_timed == 0 {
            return "?".into();
        }
        let train = (self.iters - self.at.min(self.iters)) as f64 * self.train_s / self.iters_timed as f64;
        let due = evaluations_after(self.at, self.iters, self.every);
        let mean_eval = (self.evals_timed > 0).then(|| self.eval_s / self.evals_timed as f64);
        // The evaluation running: its problems' estimate, or the mean less its time so far.
        let current = match &self.evaluating {
            None => Some(0.0),
            Some((since, track)) => {
                let by_problems = track.as_ref().and_then(|t| t.lock().unwrap_or_else(|p| p.into_inner()).eta_s(now));
                by_problems.or_else(|| mean_eval.map(|m| (m - now.saturating_duration_since(*since).as_secs_f64()).max(0.0)))
            }
        };
        match (mean_eval, current) {
            (Some(m), Some(c)) => super::eval::short_duration(train + due as f64 * m + c),
            (None, Some(c)) if due == 0 => super::eval::short_duration(train + c),
            _ => {
                let n = due + u64::from(current.is_none());
                format!("{} + {n} evaluation(s)", super::eval::short_duration(train))
            }
        }
    }
}

/// `FILE.curve.csv` / `FILE.curve.json`.
fn curve_path(out: &Path, ext: &str) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(format!(".curve.{ext}"));
    PathBuf::from(s)
}

fn write_curve(out: &Path, curve: &[CurvePoint]) -> anyhow::Result<()> {
    let csv = metatamp::training::curve_csv(curve);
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

pub fn run(global: &Global, a: MetaTrainArgs) -> anyhow::Result<ExitCode> {
    let (_, learner) = open_learner(global, &a.learner)?;
    metatamp_tamp::problem::check_object_count(a.objects).map_err(|e| anyhow::anyhow!("--objects: {e}"))?;
    anyhow::ensure!(a.eval_timeout > 0.0 && a.eval_timeout.is_finite(), "--eval-timeout must be positive");
    super::check_outputs(&[("--out", a.out.as_path())], &[("--domain", a.domain.as_path())])?;
    if a.resume.is_none() && a.out.exists() && !a.force {
        anyhow::bail!(
            "--out {} exists; a new run would replace it. Continue it with --resume {0}, write elsewhere, or pass --force to replace it",
            a.out.display()
        );
    }
    let domain = Domain::load(&a.domain).map_err(|e| anyhow::anyhow!("{e}"))?;
    let backend = metatamp::specializer::open_backend(&a.backend, &global.plugin_dirs).with_context(|| format!("cannot open specializer backend `{}`", a.backend))?;
    let hidden = a.hidden.clone().unwrap_or_else(|| metatamp_tamp::learn::specializers::PAPER_HIDDEN.to_vec());
    // `warm_start` in the recorded settings: where a warm-started run came
    // from (kept through --resume).
    // An explicit --hidden must be the checkpoint's widths.
    let same_hidden = |ck: &Checkpoint, path: &Path, then: &str| -> anyhow::Result<()> {
        if let (Some(h), Some(net)) = (&a.hidden, ck.networks.first()) {
            anyhow::ensure!(*h == net.hidden, "{}: its networks have hidden layers {:?}, not {:?} (--hidden); leave --hidden out to {then}", path.display(), net.hidden, h);
        }
        Ok(())
    };
    let (set, start, origin) = match (&a.resume, &a.warm_start) {
        (Some(path), _) => {
            let ck = Checkpoint::load(path)?;
            anyhow::ensure!(ck.learner == learner, "{}: written by meta-train --learner {}, not {}", path.display(), ck.learner.name(), learner.name());
            anyhow::ensure!(ck.n_objects == a.objects, "{}: trained at {} objects, not {} (--objects)", path.display(), ck.n_objects, a.objects);
            anyhow::ensure!(ck.seed == a.seed, "{}: written with --seed {}; resume with the same seed to continue the same run", path.display(), ck.seed);
            same_hidden(&ck, path, "resume, or start a new run")?;
            let origin = ck.settings.get("warm_start").cloned();
            (ck.restore_as(path, &domain, backend, &a.backend)?, ck.iteration, origin)
        }
        (None, Some(path)) => {
            let ck = Checkpoint::load(path)?;
            same_hidden(&ck, path, "warm-start from it")?;
            let origin = serde_json::json!({ "from": path.display().to_string(), "n_objects": ck.n_objects, "iteration": ck.iteration, "seed": ck.seed, "weights_checksum": ck.weights_checksum, "inputs_at": a.warm_start_inputs_at });
            (ck.warm_start(path, &domain, backend, &a.backend, a.objects, a.seed, a.warm_start_inputs_at)?, 0, Some(origin))
        }
        (None, None) => {
            let task = domain.tasks_of(TaskRole::Train).next().ok_or_else(|| anyhow::anyhow!("{}: the domain declares no training tasks", domain.file))?;
            let probe = metatamp_tamp::generate(&domain, &task.name, a.objects, 0).map_err(|e| anyhow::anyhow!("{e}"))?;
            (SpecializerSet::new(&domain, &probe, backend, &a.backend, &hidden, a.seed)?, 0, None)
        }
    };
    let settings = TrainSettings {
        learner: learner.clone(),
        objects: a.objects,
        iters: a.iters,
        eval_every: a.eval_every,
        eval_problems: a.eval_problems,
        eval_timeout: a.eval_timeout,
        eval_effort_per_object: a.eval_effort_per_object.max(1),
        adapt_batches: a.adapt_batches,
        seed: a.seed,
        train_tasks: None,
        inner_iters: a.inner_iters,
        n_grad_est: a.n_grad_est,
        learn: a.learn.settings(),
    };
    // Fail fast on bad settings, before any iteration.
    let cfg = settings.meta_config(&domain)?;
    settings.eval_config(&domain)?;
    // A loss positive with no slope in θ teaches nothing: said once, here
    // (what `metatamp check` reports in full); a script error is an error.
    let losses = LossCheckConfig { objects: a.objects, samples: START_CHECK_SAMPLES, problems: 1, seed: a.seed, tasks: cfg.train_tasks.clone() };
    for w in check_losses(&domain, &losses).map_err(|e| anyhow::anyhow!("{e}"))?.warnings() {
        eprintln!("warning: {w} (`metatamp check {}` for the table)", a.domain.display());
    }
    // The effective learning settings are recorded (adapt defaults to them).
    let learn = LearnArgs {
        lr: Some(cfg.ad.adam.lr),
        failure_weight: Some(cfg.ad.plan_t.failure_weight),
        partial_plans: Some(cfg.ad.plan_t.partial_plans),
        per_step: Some(cfg.ad.plan_t.per_step),
        inner_keep_optimizer: Some(cfg.inner_keep_optimizer),
        ..a.learn.clone()
    };
    let mut recorded = serde_json::json!({ "learner": learner.name(), "learn": &learn, "inner_iters": cfg.inner_iters, "n_grad_est": cfg.n_grad_est, "hidden": set.spec(0).hidden.clone() });
    if let Some(origin) = origin {
        recorded["warm_start"] = origin;
    }
    let mut curve: Vec<CurvePoint> = match &a.resume {
        Some(_) => std::fs::read_to_string(curve_path(&a.out, "json")).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default(),
        None => Vec::new(),
    };
    curve.retain(|p| p.iteration <= start);
    let mut state = MetaState { set, iteration: start };
    let stop = super::install_sigint();

    // Two bars: the iterations, and (while one runs) the evaluation's.
    let multi = MultiProgress::new();
    let track = Arc::new(Mutex::new(TrainTrack { iters: a.iters, every: a.eval_every, at: start, iters_timed: 0, train_s: 0.0, mark: Instant::now(), evals_timed: 0, eval_s: 0.0, evaluating: None }));
    let left = track.clone();
    let style = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {left})")
        .expect("static template")
        .with_key("left", move |_: &ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = w.write_str(&left.lock().unwrap_or_else(|p| p.into_inner()).left(Instant::now()));
        })
        .progress_chars("=> ");
    let target = if a.quiet { BarTarget::Hidden } else { BarTarget::In(&multi) };
    let bar = styled_bar(target, a.iters, style, format!("meta-train {} {} obj", learner.name(), a.objects), Duration::from_millis(500));
    bar.set_position(start);
    let adapting: Mutex<Option<ProgressBar>> = Mutex::new(None);
    let solving: Mutex<Option<super::eval::ProblemBar>> = Mutex::new(None);
    let eval_timeout = a.eval_timeout;
    let adapt_batches = a.adapt_batches;
    let progress = |p: EvalProgress<'_>| match p {
        EvalProgress::Adapting { iteration, tasks } => {
            let style = ProgressStyle::with_template("  {prefix} {spinner} adapting a copy of the set to each final task ({msg} batches each): {pos}/{len} tasks adapted ({elapsed})").expect("static template");
            let b = styled_bar(target, tasks as u64, style, format!("evaluation at iteration {iteration}"), Duration::from_millis(200));
            b.set_message(adapt_batches.to_string());
            *adapting.lock().unwrap_or_else(|p| p.into_inner()) = Some(b);
        }
        EvalProgress::Adapted { done, .. } => {
            if let Some(b) = adapting.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
                b.set_position(done as u64);
            }
        }
        EvalProgress::Solving { iteration, problems } => {
            if let Some(b) = adapting.lock().unwrap_or_else(|p| p.into_inner()).take() {
                b.finish_and_clear();
                multi.remove(&b);
            }
            let pb = super::eval::ProblemBar::new(target, format!("  evaluation at iteration {iteration}"), problems, rayon::current_num_threads(), eval_timeout);
            if let Some((_, t)) = track.lock().unwrap_or_else(|p| p.into_inner()).evaluating.as_mut() {
                *t = Some(pb.track.clone());
            }
            *solving.lock().unwrap_or_else(|p| p.into_inner()) = Some(pb);
        }
        EvalProgress::Problem(e) => {
            if let Some(pb) = solving.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
                pb.observe(e);
            }
        }
    };
    let mut last_message = String::new();
    let save = |state: &MetaState| -> anyhow::Result<()> {
        Checkpoint::capture(&domain, &state.set, learner.clone(), state.iteration, recorded.clone())?.save(&a.out)?;
        Ok(())
    };
    let mut last_rate = curve.last().map(|p| p.solve_rate);
    let (mut calls, mut with_grad) = (0usize, 0usize);
    // SS: how often the least-L_S subset was unique.
    let (mut selections, mut unique) = (0usize, 0usize);
    // The learner plugin named on the command line (a name or a path).
    let open = |_: &Learner| metatamp::learner::open_learner(&a.learner, &global.plugin_dirs).map_err(|e| e.to_string());
    // `METATAMP_PROFILE=FILE`: time per phase and allocations, written to
    // FILE at the end (what `metatamp bench learn` reads).
    let profile_out = std::env::var_os("METATAMP_PROFILE").map(PathBuf::from);
    let allocs_before = metatamp_world::profile::ALLOCATIONS.load(std::sync::atomic::Ordering::Relaxed);
    if profile_out.is_some() {
        metatamp_world::profile::reset();
        metatamp_world::profile::set_enabled(true);
    }
    let summary = meta_train_observed(&domain, &settings, &mut state, &mut curve, &open, &global.plugin_dirs, Some(stop), &mut |ev| {
        match ev {
            TrainEvent::Iteration { state, stats: s, loss_ema } => {
                {
                    let mut t = track.lock().unwrap_or_else(|p| p.into_inner());
                    let now = Instant::now();
                    t.train_s += now.saturating_duration_since(t.mark).as_secs_f64();
                    t.iters_timed += 1;
                    t.mark = now;
                    t.at = state.iteration;
                }
                calls += cfg.n_grad_est;
                with_grad += s.test_with_gradient;
                if let Some(t) = s.subset_ties {
                    selections += 1;
                    unique += usize::from(t == 1);
                }
                bar.set_position(state.iteration);
                let ss = if selections > 0 { format!("  unique subset {unique}/{selections}") } else { String::new() };
                last_message = format!(
                    "loss {loss_ema:.4}  feasible {}/{}  with gradient {:.0} %{ss}  solve {}",
                    s.test_feasible,
                    s.test_plans,
                    100.0 * with_grad as f64 / calls.max(1) as f64,
                    last_rate.map_or("-".to_string(), |r| format!("{:.0} %", 100.0 * r))
                );
                bar.set_message(last_message.clone());
                if state.iteration.is_multiple_of(a.checkpoint_every.max(1)) {
                    save(state).map_err(|e| TrainingError::Setup(format!("{e:#}")))?;
                }
            }
            TrainEvent::Evaluating { iteration } => {
                track.lock().unwrap_or_else(|p| p.into_inner()).evaluating = Some((Instant::now(), None));
                bar.set_message(format!("evaluating on the final tasks at iteration {iteration} (below)"));
            }
            TrainEvent::Evaluated { curve, .. } => {
                {
                    let mut t = track.lock().unwrap_or_else(|p| p.into_inner());
                    let now = Instant::now();
                    if let Some((since, _)) = t.evaluating.take() {
                        t.eval_s += now.saturating_duration_since(since).as_secs_f64();
                        t.evals_timed += 1;
                    }
                    t.mark = now;
                }
                if let Some(pb) = solving.lock().unwrap_or_else(|p| p.into_inner()).take() {
                    pb.bar.finish_and_clear();
                    multi.remove(&pb.bar);
                }
                last_rate = curve.last().map(|p| p.solve_rate);
                if let Some(r) = last_rate {
                    let base = last_message.split("  solve ").next().unwrap_or("").to_string();
                    last_message = if base.is_empty() { format!("solve {:.0} %", 100.0 * r) } else { format!("{base}  solve {:.0} %", 100.0 * r) };
                }
                bar.set_message(last_message.clone());
                write_curve(&a.out, curve).map_err(|e| TrainingError::Setup(format!("{e:#}")))?;
            }
        }
        Ok(())
    }, &progress)?;
    let interrupted = summary.interrupted;
    if let Some(path) = &profile_out {
        use metatamp_world::profile;
        profile::set_enabled(false);
        let allocations = profile::ALLOCATIONS.load(std::sync::atomic::Ordering::Relaxed) - allocs_before - profile::evaluation_allocations();
        let phases: serde_json::Map<String, serde_json::Value> = profile::Phase::ALL.iter().zip(profile::totals()).map(|(p, t)| (p.name().to_string(), t.into())).collect();
        let report = serde_json::json!({
            "learner": learner.name(),
            "objects": a.objects,
            "iterations": summary.iterations,
            "train_time_s": summary.train_time_s,
            "eval_time_s": summary.eval_time_s,
            "training_it_per_s": summary.iterations as f64 / summary.train_time_s.max(1e-9),
            "threads": rayon::current_num_threads(),
            "phase_s": phases,
            "allocations": allocations,
            "allocations_per_iteration": allocations as f64 / summary.iterations.max(1) as f64,
        });
        std::fs::write(path, serde_json::to_string_pretty(&report)?).with_context(|| format!("METATAMP_PROFILE: cannot write {}", path.display()))?;
    }
    save(&state)?;
    bar.finish_and_clear();
    let done = summary.iterations;
    println!(
        "meta-train {}: {done} iterations in {:.1} s, {:.1} s of it evaluating ({:.3} training it/s), checkpoint {}",
        learner.name(),
        summary.wall_time_s,
        summary.eval_time_s,
        done as f64 / summary.train_time_s.max(1e-9),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluations_due_count_the_periodic_ones_and_the_last() {
        assert_eq!(evaluations_after(0, 100, 0), 1, "only at the end");
        assert_eq!(evaluations_after(100, 100, 10), 0);
        assert_eq!(evaluations_after(0, 100, 10), 10, "10, 20, ..., 100");
        assert_eq!(evaluations_after(10, 100, 10), 9);
        assert_eq!(evaluations_after(15, 25, 10), 2, "20 and the end at 25");
        assert_eq!(evaluations_after(20, 25, 10), 1);
    }

    #[test]
    fn time_left_adds_training_and_evaluations_timed_apart() {
        let now = Instant::now();
        let mut t = TrainTrack { iters: 10, every: 5, at: 0, iters_timed: 0, train_s: 0.0, mark: now, evals_timed: 0, eval_s: 0.0, evaluating: None };
        assert_eq!(t.left(now), "?", "nothing timed yet");
        (t.at, t.iters_timed, t.train_s) = (2, 2, 4.0);
        // 8 iterations at 2 s; evaluations at 5 and 10 not timed yet.
        assert_eq!(t.left(now), "16s + 2 evaluation(s)");
        (t.evals_timed, t.eval_s) = (1, 20.0);
        assert_eq!(t.left(now), "56s");
        // During an evaluation: its problems' own estimate counts.
        let pt = Arc::new(Mutex::new(super::super::eval::ProblemTrack::new(4, 1, 10.0)));
        t.at = 5;
        t.evaluating = Some((now, Some(pt)));
        // 5 iterations (10 s) + the evaluation at 10 (20 s) + the current one (unknown per problem: the mean less its time, 20 s).
        assert_eq!(t.left(now), "50s");
    }
}

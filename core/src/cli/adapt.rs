//! `metatamp adapt`: deployment of meta-trained specializers on one final
//! task — AD optimises on batches of the task's training data, SS chooses the
//! subset on one batch — written as a new checkpoint for `eval --strategy learned`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use metatamp_tamp::Domain;
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::meta::{AdaptConfig, adapt};

use super::Global;
use super::meta_train::LearnArgs;

#[derive(Debug, Args)]
pub struct AdaptArgs {
    /// Domain script (the one the specializers were trained with).
    #[arg(long, value_name = "FILE", default_value = "domains/tabletop.rhai")]
    pub domain: PathBuf,
    /// Meta-trained specializers (a meta-train checkpoint).
    #[arg(long, value_name = "FILE")]
    pub specializers: PathBuf,
    /// The final task to adapt to.
    #[arg(long)]
    pub task: String,
    /// Where to write the adapted specializers.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// AD: batches of the task's training data (the paper: 10).
    #[arg(long, default_value_t = 10)]
    pub batches: usize,
    /// AD: step samples per network in one batch (the paper's batch size,
    /// 32; see `learn::meta::BATCH_SAMPLES`).
    #[arg(long, default_value_t = metatamp_tamp::learn::meta::BATCH_SAMPLES, value_name = "N")]
    pub batch_samples: usize,
    /// Learner plugin (`ad`, `ss`, `greedy_ss`, another plugin's name or a
    /// library path; default: the learner
    /// the checkpoint was trained with).
    #[arg(long)]
    pub learner: Option<String>,
    /// Specializer backend plugin (default: the one the checkpoint names).
    #[arg(long)]
    pub backend: Option<String>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// AD: start from fresh Adam moments, as MetaLearn's inner loop does,
    /// instead of continuing the meta-trained set's own (an ablation; see
    /// `learn::meta::KEEP_OPTIMIZER`).
    #[arg(long)]
    pub reset_optimizer: bool,
    #[command(flatten)]
    pub learn: LearnArgs,
}

pub fn run(global: &Global, a: AdaptArgs) -> anyhow::Result<ExitCode> {
    super::check_outputs(&[("--out", a.out.as_path())], &[("--domain", a.domain.as_path()), ("--specializers", a.specializers.as_path())])?;
    let domain = Domain::load(&a.domain).map_err(|e| anyhow::anyhow!("{e}"))?;
    domain.task(&a.task).map_err(|e| anyhow::anyhow!(e))?;
    let ck = Checkpoint::load(&a.specializers)?;
    let name = a.backend.clone().unwrap_or_else(|| ck.backend.clone());
    let backend = metatamp::specializer::open_backend(&name, &global.plugin_dirs).with_context(|| format!("cannot open specializer backend `{name}`"))?;
    let mut set = ck.restore_as(&a.specializers, &domain, backend, &name)?;
    let (mut rule, learner) = super::meta_train::open_learner(global, a.learner.as_deref().unwrap_or(ck.learner.name()))?;
    // Deployment uses the learning settings the specializers were trained with unless told.
    let mut learn = a.learn.clone();
    let recorded = |key: &str| ck.settings.get("learn").and_then(|l| l.get(key));
    learn.lr = learn.lr.or_else(|| recorded("lr").and_then(|v| v.as_f64()));
    learn.failure_weight = learn.failure_weight.or_else(|| recorded("failure_weight").and_then(|v| v.as_f64()));
    learn.partial_plans = learn.partial_plans.or_else(|| recorded("partial_plans").and_then(|v| v.as_bool()));
    learn.per_step = learn.per_step.or_else(|| recorded("per_step").and_then(|v| v.as_bool()));
    let cfg = AdaptConfig { learner, batches: a.batches, batch_samples: a.batch_samples, ss_batch: learn.settings().ss_batch, ad: learn.ad()?, subset: learn.subset(ck.n_objects)?, seed: a.seed, keep_optimizer: !a.reset_optimizer };
    let mut planner = learn.open_planner(global, a.seed)?;
    let t0 = std::time::Instant::now();
    let report = adapt(&domain, &a.task, &mut set, &cfg, rule.as_mut(), planner.as_mut())?;
    let mut settings = ck.settings.clone();
    if let Some(m) = settings.as_object_mut() {
        m.insert("adapted_task".into(), serde_json::json!(a.task));
    }
    Checkpoint::capture(&domain, &set, ck.learner.clone(), ck.iteration, settings)?.save(&a.out)?;
    let s = &report.stats;
    // What the rule did, from its stats (any learner: gradient steps,
    // a subset choice, or both).
    let mut did = Vec::new();
    if s.iterations > 0 {
        did.push(format!("{} AD-Learn iterations ({} feasible, {} partial, {} skipped), {} Adam steps, mean L_τ {:.4}", s.iterations, s.feasible, s.partial, s.skipped, s.adam_steps, s.mean_loss));
    }
    if s.combinations > 0 {
        let chosen: Vec<String> = domain
            .operators
            .iter()
            .zip(&report.masks)
            .map(|(op, m)| format!("{}: net {}", op.name, m.iter().enumerate().filter(|(_, b)| **b).map(|(i, _)| i.to_string()).collect::<Vec<_>>().join("+")))
            .collect();
        did.push(format!("{} combinations, L_S {:.2}; {}", s.combinations, s.subset_loss, chosen.join(", ")));
    }
    if did.is_empty() {
        did.push("no iterations and no subset choice (the rule changed nothing)".into());
    }
    println!("adapt {} on {}: {}, {:.1} s → {}", report.learner, a.task, did.join("; "), t0.elapsed().as_secs_f64(), a.out.display());
    Ok(ExitCode::SUCCESS)
}

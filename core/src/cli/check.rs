//! `metatamp check DOMAIN`: loads a domain, draws problems of each task and
//! samples every predicate loss where plans go (`metatamp_tamp::loss_check`):
//! a table per predicate of the share of samples with a positive loss and,
//! of those, the share with no slope in θ. A positive loss with no slope is a
//! warning (exit 0; `--strict`: exit 1); a loss returning an integer, NaN or a
//! negative number, and any other script error, is an error.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use metatamp_tamp::Domain;
use metatamp_tamp::loss_check::{LossCheckConfig, check_losses};

use super::Global;

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The domain script.
    pub domain: PathBuf,
    /// Objects per problem.
    #[arg(long, default_value_t = 2)]
    pub objects: usize,
    /// Uniform θ drawn at each step of each problem's plan skeleton.
    #[arg(long, default_value_t = 16)]
    pub samples: usize,
    /// Problems drawn per task.
    #[arg(long, default_value_t = 1)]
    pub problems: usize,
    /// Seed of the problems and the draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Only these tasks (repeatable; default: every task).
    #[arg(long = "task", value_name = "TASK")]
    pub tasks: Vec<String>,
    /// Exit 1 when there are warnings.
    #[arg(long)]
    pub strict: bool,
}

pub fn run(_global: &Global, a: CheckArgs) -> anyhow::Result<ExitCode> {
    metatamp_tamp::problem::check_object_count(a.objects).map_err(|e| anyhow::anyhow!("--objects: {e}"))?;
    anyhow::ensure!(a.samples >= 1, "--samples must be at least 1");
    anyhow::ensure!(a.problems >= 1, "--problems must be at least 1");
    let domain = Domain::load(&a.domain).map_err(|e| anyhow::anyhow!("{e}"))?;
    for t in &a.tasks {
        domain.task(t).map_err(|e| anyhow::anyhow!("--task: {e}"))?;
    }
    let cfg = LossCheckConfig { objects: a.objects, samples: a.samples, problems: a.problems, seed: a.seed, tasks: a.tasks.clone() };
    let report = check_losses(&domain, &cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    println!(
        "domain {} ({}): {} problems at {} objects, {} sampled θ applied, {} refused by IK",
        domain.name,
        a.domain.display(),
        report.problems,
        a.objects,
        report.applied,
        report.refused
    );
    print!("{}", report.table());
    for t in &report.no_skeleton {
        println!("task {t}: no plan skeleton at {} objects (nothing sampled)", a.objects);
    }
    let warnings = report.warnings();
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    if warnings.is_empty() {
        println!("every loss that was positive had a slope in θ");
    }
    Ok(if a.strict && !warnings.is_empty() { ExitCode::FAILURE } else { ExitCode::SUCCESS })
}

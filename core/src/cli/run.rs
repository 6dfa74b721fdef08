//! `metatamp run SCRIPT`: run an experiment script (see `metatamp::experiment`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};

use metatamp::experiment::{ExperimentContext, ScriptArgs, run_script};
use metatamp::slurm::{Runner, SlurmConfig};

use super::Global;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Profile {
    /// A faithful scaled-down run (fewer iterations and problems, same algorithms).
    Quick,
    /// The paper's settings.
    Full,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The experiment script (rhai), e.g. scripts/table1.rhai.
    pub script: PathBuf,
    /// Which settings the script uses (it reads `profile()`).
    #[arg(long, value_enum, default_value_t = Profile::Quick)]
    pub profile: Profile,
    /// Output folder (default: out/<script name>-<profile>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Base seed (the script reads `seed()`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// A script argument, read by `arg("KEY")` or `arg("KEY", default)`
    /// (repeatable), e.g. --arg trained=runs/ad3_s1.json.
    #[arg(long = "arg", value_name = "KEY=VALUE")]
    pub args: Vec<String>,
    /// Where the experiment's units (each meta-training run, evaluation and
    /// adaptation) run: here, or as a Slurm job array (docs/cluster.md).
    #[arg(long, value_enum, default_value_t = ExecutorKind::Local)]
    pub executor: ExecutorKind,
    /// Slurm: the partition (default: the cluster's).
    #[arg(long, value_name = "NAME")]
    pub slurm_partition: Option<String>,
    /// Slurm: the time limit of each array task, in sbatch's format
    /// (default: twice the slowest unit's estimate plus 10 minutes).
    #[arg(long, value_name = "TIME")]
    pub slurm_time: Option<String>,
    /// Slurm: memory per array task (sbatch's --mem).
    #[arg(long, value_name = "MEM", default_value = "4G")]
    pub slurm_mem: String,
    /// Slurm: cores per array task (the unit's worker threads).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub slurm_cpus: u32,
    /// Slurm: at most N tasks of an array run at once (sbatch's %N).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub slurm_max_parallel: Option<u32>,
    /// Slurm: another sbatch option, as written (repeatable), e.g. --slurm-arg=--qos=long.
    #[arg(long = "slurm-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub slurm_args: Vec<String>,
    /// Slurm: how often a unit without a result is submitted again.
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub slurm_retries: usize,
    /// Slurm: submit and return at once; run the same command again to
    /// collect the results (and resubmit what failed).
    #[arg(long)]
    pub detach: bool,
    /// Local: run the experiment's units (each meta-training run,
    /// evaluation and adaptation) in N processes side by side, each with
    /// cores / N worker threads; results are those of one process, unit for
    /// unit. Without it, one process runs them in order.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=256))]
    pub jobs: Option<u32>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExecutorKind {
    /// In this process.
    Local,
    /// Slurm job arrays (sbatch), one array task per unit.
    Slurm,
}

pub fn run(global: &Global, a: RunArgs) -> anyhow::Result<ExitCode> {
    let profile = match a.profile {
        Profile::Quick => "quick",
        Profile::Full => "full",
    };
    let stem = a.script.file_stem().and_then(|s| s.to_str()).unwrap_or("experiment").to_string();
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join(format!("{stem}-{profile}")));
    let exp = ExperimentContext { profile: profile.to_string(), out_dir: out.clone(), plugin_dirs: global.plugin_dirs.clone(), seed: a.seed, quiet: a.quiet, executor: Default::default(), args: ScriptArgs::parse(&a.args).map_err(|e| anyhow::anyhow!(e))? };
    match a.executor {
        ExecutorKind::Local => {
            if a.detach {
                anyhow::bail!("--detach needs --executor slurm");
            }
            match a.jobs {
                None => run_script(&a.script, exp).map_err(|e| anyhow::anyhow!("{e}"))?,
                Some(jobs) => {
                    check_script(&a.script)?;
                    let cfg = SlurmConfig { runner: Runner::Local { jobs: jobs as usize }, ..SlurmConfig::default() };
                    metatamp::slurm::run(&a.script, &exp, &cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
                }
            }
        }
        ExecutorKind::Slurm => {
            if a.jobs.is_some() {
                anyhow::bail!("--jobs is for --executor local; on Slurm, --slurm-max-parallel limits how many tasks run at once");
            }
            check_script(&a.script)?;
            let cfg = SlurmConfig {
                partition: a.slurm_partition.clone(),
                time: a.slurm_time.clone(),
                mem: a.slurm_mem.clone(),
                cpus: a.slurm_cpus as usize,
                max_parallel: a.slurm_max_parallel.map(|m| m as usize),
                extra: a.slurm_args.clone(),
                detach: a.detach,
                retries: a.slurm_retries,
                ..SlurmConfig::default()
            };
            metatamp::slurm::run(&a.script, &exp, &cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
            if a.detach {
                return Ok(ExitCode::SUCCESS);
            }
        }
    }
    eprintln!("results in {}", out.display());
    Ok(ExitCode::SUCCESS)
}

/// A driven run (units in other processes) reads the script before any of
/// its passes: a missing one is an error here, not in each pass.
fn check_script(p: &std::path::Path) -> anyhow::Result<()> {
    if !p.is_file() {
        anyhow::bail!("{}: no such experiment script", p.display());
    }
    Ok(())
}

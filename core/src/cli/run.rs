//! `metatamp run SCRIPT`: run an experiment script (see `metatamp::experiment`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};

use metatamp::experiment::{ExperimentContext, run_script};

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
}

pub fn run(global: &Global, a: RunArgs) -> anyhow::Result<ExitCode> {
    let profile = match a.profile {
        Profile::Quick => "quick",
        Profile::Full => "full",
    };
    let stem = a.script.file_stem().and_then(|s| s.to_str()).unwrap_or("experiment").to_string();
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out").join(format!("{stem}-{profile}")));
    let exp = ExperimentContext { profile: profile.to_string(), out_dir: out.clone(), plugin_dirs: global.plugin_dirs.clone(), seed: a.seed, quiet: a.quiet };
    run_script(&a.script, exp).map_err(|e| anyhow::anyhow!("{e}"))?;
    eprintln!("results in {}", out.display());
    Ok(ExitCode::SUCCESS)
}

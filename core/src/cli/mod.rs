//! Subcommands of the `metatamp` CLI: the clap definitions and dispatch.
//! Each subcommand lives in its own module with one `run(&Global, Args)`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

pub mod adapt;
pub mod bench;
pub mod bench_learn;
pub mod check;
pub mod conformance;
pub mod eval;
pub mod meta_train;
pub mod migrate;
pub mod plan;
pub mod plugins;
pub mod robot;
pub mod run;
pub mod solve;
pub mod unit;

/// Task and motion planning with meta-learned specializers.
#[derive(Debug, Parser)]
#[command(name = "metatamp", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(flatten)]
    pub global: Global,
    #[command(subcommand)]
    pub command: Command,
}

/// Options every subcommand takes.
#[derive(Debug, Clone, Args)]
pub struct Global {
    /// Also search DIR for plugins (before METATAMP_PLUGIN_PATH and the
    /// executable's directory); repeatable.
    #[arg(long = "plugin-dir", value_name = "DIR", global = true)]
    pub plugin_dirs: Vec<PathBuf>,
    /// More log output: -v info (and the domain script's `print` and
    /// `debug` lines), -vv debug, -vvv trace (RUST_LOG overrides).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
}

// The commands with numeric flags take `allow_negative_numbers`: `--t0 -5`
// reads -5 as the flag's value, which the value's own check then refuses
// with the reason (not clap's "unexpected argument '-5'").
#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the plugins found on the search path, with versions, planner
    /// variants and parameters, and the files that failed checks.
    Plugins(plugins::PluginsArgs),
    /// Run the planner conformance suite against a planner plugin.
    Conformance(conformance::ConformanceArgs),
    /// Solve one problem of a domain and print the plan, its validation and statistics.
    #[command(allow_negative_numbers = true)]
    Plan(plan::PlanArgs),
    /// Evaluate a strategy on a seeded set of problems (solve %, search effort, times).
    #[command(allow_negative_numbers = true)]
    Eval(eval::EvalArgs),
    /// Run an experiment script (rhai), e.g. scripts/table1.rhai.
    Run(run::RunArgs),
    /// Run one unit of an experiment stored in its output folder (what a
    /// Slurm array task of `run --executor slurm` runs).
    Unit(unit::UnitArgs),
    /// Load a robot (URDF) and print its joints, links and collision shapes.
    Robot(robot::RobotArgs),
    /// Check a domain's predicate losses on sampled states: per predicate,
    /// how often the loss is positive and, of those, how often it has no
    /// slope in θ (a warning; --strict makes it an error). A loss that
    /// returns an integer, NaN or a negative number is an error.
    Check(check::CheckArgs),
    /// Benchmarks that print a table: `bench motion` (planners side by side on seeded reach queries).
    Bench(bench::BenchArgs),
    /// Meta-train learned specializers (MetaLearn with AD or SS) on the training tasks.
    ///
    /// Ctrl-C: the first finishes the current iteration, writes the
    /// checkpoint (--out) and exits with status 130 (continue with --resume
    /// FILE); a second one exits at once. A checkpoint is also written every
    /// --checkpoint-every iterations, atomically.
    #[command(allow_negative_numbers = true)]
    MetaTrain(meta_train::MetaTrainArgs),
    /// Adapt meta-trained specializers to one final task (AD or SS deployment).
    #[command(allow_negative_numbers = true)]
    Adapt(adapt::AdaptArgs),
    /// Re-address a checkpoint to an edited copy of the script it was trained
    /// on, after checking that the edit changes nothing its networks see or
    /// mean (operators, bounds, tasks, and features and bases on sampled
    /// problems, bit for bit).
    Migrate(migrate::MigrateArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Plugins(a) => plugins::run(&cli.global, a),
        Command::Conformance(a) => conformance::run(&cli.global, a),
        Command::Plan(a) => plan::run(&cli.global, a),
        Command::Eval(a) => eval::run(&cli.global, a),
        Command::Run(a) => run::run(&cli.global, a),
        Command::Unit(a) => unit::run(&cli.global, a),
        Command::Robot(a) => robot::run(&cli.global, a),
        Command::Check(a) => check::run(&cli.global, a),
        Command::Bench(a) => bench::run(&cli.global, a),
        Command::MetaTrain(a) => meta_train::run(&cli.global, a),
        Command::Adapt(a) => adapt::run(&cli.global, a),
        Command::Migrate(a) => migrate::run(&cli.global, a),
    }
}

pub fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(level)).init();
}

static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    // Async-signal-safe: an atomic swap, or `_exit` on the second Ctrl-C.
    if STOP.swap(true, std::sync::atomic::Ordering::SeqCst) {
        unsafe { libc::_exit(130) };
    }
}

/// Ctrl-C for long commands (`meta-train`, `eval`): the first sets the flag
/// returned here (the command finishes what it must, writes its outputs and
/// exits 130); a second one exits at once.
pub fn install_sigint() -> &'static std::sync::atomic::AtomicBool {
    let handler: extern "C" fn(libc::c_int) = on_sigint;
    // SAFETY: the handler only touches an atomic or calls `_exit`, both
    // async-signal-safe; `signal` is called before any worker starts.
    unsafe {
        libc::signal(libc::SIGINT, handler as libc::sighandler_t);
    }
    &STOP
}

/// An error and its causes joined by ": ", leaving out a cause whose text the
/// message already holds (errors that print their source would otherwise
/// repeat it: "cannot open mesh file m.stl: No such file: No such file").
pub fn error_chain(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let t = cause.to_string();
        if !out.contains(&t) {
            out.push_str(": ");
            out.push_str(&t);
        }
    }
    out
}

/// Joins lines into one paragraph.
pub fn one_paragraph(s: &str) -> String {
    s.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
}

/// Checks the command's output files before any work starts: each output's
/// folder exists, no output is a folder, and no output names one of the
/// inputs (the same file, however spelt), so a typo cannot destroy a domain
/// script or a trained checkpoint. `outputs` and `inputs` pair a flag with
/// its path.
pub fn check_outputs(outputs: &[(&str, &std::path::Path)], inputs: &[(&str, &std::path::Path)]) -> anyhow::Result<()> {
    use std::path::{Path, PathBuf};
    // The file's absolute identity: canonical when it exists, else its
    // canonical folder joined with its name.
    fn identity(p: &Path) -> Option<PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        Some(dir.canonicalize().ok()?.join(p.file_name()?))
    }
    for (flag, out) in outputs {
        let dir = out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        anyhow::ensure!(dir.is_dir(), "{flag} {}: folder {} does not exist", out.display(), dir.display());
        anyhow::ensure!(!out.is_dir(), "{flag} {}: is a folder; give a file name", out.display());
        let Some(o) = identity(out) else { continue };
        for (in_flag, input) in inputs {
            if identity(input).is_some_and(|i| i == o) {
                anyhow::bail!("{flag} {} is the {in_flag} input; refusing to overwrite it (write the output elsewhere)", out.display());
            }
        }
    }
    Ok(())
}

/// Writes an output file atomically (a temporary file beside it, then a
/// rename), so an interrupted write never leaves half a file.
pub fn write_output(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    metatamp::experiment::write_atomic(path, bytes).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

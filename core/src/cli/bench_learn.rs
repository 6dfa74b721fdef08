//! `metatamp bench learn`: MetaLearn training throughput per learner and
//! object count, with the time split by phase and the allocations per
//! iteration, optionally beside another `metatamp` binary (the previous
//! commit's) run with the same flags in the same invocation.
//!
//! Each cell runs `meta-train` as a child process (this executable, and the
//! baseline when given), so both binaries do exactly what a user's
//! `meta-train` does; the phase split comes from this binary's
//! `METATAMP_PROFILE` report (see `metatamp_world::profile`). Training it/s
//! excludes the final-task evaluation that `meta-train` runs at its end.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::Context;
use clap::Args;
use serde::Serialize;

use super::Global;

#[derive(Debug, Args)]
pub struct LearnArgs {
    /// Learners to measure (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "ad,ss")]
    pub learners: Vec<String>,
    /// Object counts to measure (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "3")]
    pub objects: Vec<usize>,
    /// MetaLearn iterations per `ad` cell.
    #[arg(long, default_value_t = 60)]
    pub iters: u64,
    /// MetaLearn iterations per cell of every other learner (`ss`,
    /// `greedy_ss`: a selection searches a batch of problems per candidate,
    /// so an iteration costs far more).
    #[arg(long = "ss-iters", default_value_t = 4)]
    pub ss_iters: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Another `metatamp` binary (e.g. built from the previous commit) to run
    /// with the same flags; the table then shows its it/s and the ratio.
    #[arg(long, value_name = "BIN")]
    pub baseline: Option<PathBuf>,
    /// Extra `meta-train` flags for every run, e.g. `--extra=--n-plans=8`; repeatable.
    #[arg(long = "extra", value_name = "FLAG", allow_hyphen_values = true)]
    pub extra: Vec<String>,
    /// Write every cell (it/s, phases, allocations) as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

#[derive(Debug, Serialize)]
struct Cell {
    learner: String,
    objects: usize,
    iterations: u64,
    it_per_s: f64,
    baseline_it_per_s: Option<f64>,
    /// This binary's profile report (`METATAMP_PROFILE`).
    profile: serde_json::Value,
}

/// Runs `bin meta-train` with `flags`; returns its training it/s (from the
/// line it prints) and its stdout.
fn meta_train(bin: &Path, flags: &[String], profile: Option<&Path>) -> anyhow::Result<f64> {
    let mut cmd = Command::new(bin);
    cmd.arg("meta-train").args(flags);
    if let Some(p) = profile {
        cmd.env("METATAMP_PROFILE", p);
    }
    let out = cmd.output().with_context(|| format!("cannot run {}", bin.display()))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    anyhow::ensure!(
        out.status.success(),
        "{} meta-train {} failed ({}): {}",
        bin.display(),
        flags.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr).trim()
    );
    // "... (4.518 training it/s) ..."
    let rate = stdout
        .split(" training it/s")
        .next()
        .and_then(|head| head.rsplit('(').next())
        .and_then(|v| v.trim().parse::<f64>().ok())
        .ok_or_else(|| anyhow::anyhow!("{} meta-train printed no \"training it/s\": {}", bin.display(), stdout.trim()))?;
    Ok(rate)
}

pub fn run(global: &Global, a: LearnArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(!a.learners.is_empty() && !a.objects.is_empty(), "give at least one learner and one object count");
    anyhow::ensure!(a.iters > 0 && a.ss_iters > 0, "--iters and --ss-iters must be positive");
    let me = std::env::current_exe().context("cannot find this executable")?;
    if let Some(b) = &a.baseline {
        anyhow::ensure!(b.is_file(), "--baseline {}: no such file", b.display());
    }
    let dir = tempfile::tempdir().context("cannot make a scratch directory")?;
    let mut cells = Vec::new();
    let total = a.learners.len() * a.objects.len();
    for learner in &a.learners {
        for &objects in &a.objects {
            let iters = if learner == "ad" { a.iters } else { a.ss_iters };
            eprintln!("bench learn: {learner} at {objects} objects, {iters} iterations ({} of {total})", cells.len() + 1);
            let run_flags = |tag: &str| -> Vec<String> {
                let mut f = vec![
                    "--learner".into(),
                    learner.clone(),
                    "--objects".into(),
                    objects.to_string(),
                    "--iters".into(),
                    iters.to_string(),
                    "--seed".into(),
                    a.seed.to_string(),
                    "--checkpoint-every".into(),
                    iters.to_string(),
                    "--eval-problems".into(),
                    "1".into(),
                    "--quiet".into(),
                    "--out".into(),
                    dir.path().join(format!("{tag}_{learner}_{objects}.json")).display().to_string(),
                ];
                for d in &global.plugin_dirs {
                    f.splice(0..0, ["--plugin-dir".to_string(), d.display().to_string()]);
                }
                f.extend(a.extra.iter().cloned());
                f
            };
            let profile_path = dir.path().join(format!("profile_{learner}_{objects}.json"));
            let it_per_s = meta_train(&me, &run_flags("new"), Some(&profile_path))?;
            let baseline_it_per_s = match &a.baseline {
                Some(b) => Some(meta_train(b, &run_flags("old"), None)?),
                None => None,
            };
            let profile: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&profile_path).context("the profile report")?)?;
            cells.push(Cell { learner: learner.clone(), objects, iterations: iters, it_per_s, baseline_it_per_s, profile });
        }
    }
    print!("{}", format_table(&cells, a.baseline.as_deref()));
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&cells)?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn format_table(cells: &[Cell], baseline: Option<&Path>) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "\nMetaLearn training throughput (final-task evaluation excluded)\n");
    if baseline.is_some() {
        let _ = writeln!(s, "| learner | objects | iterations | it/s | baseline it/s | ratio | allocations / it |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    } else {
        let _ = writeln!(s, "| learner | objects | iterations | it/s | allocations / it |");
        let _ = writeln!(s, "|---|---|---|---|---|");
    }
    for c in cells {
        let allocs = c.profile["allocations_per_iteration"].as_f64().unwrap_or(f64::NAN);
        match c.baseline_it_per_s {
            Some(b) => {
                let _ = writeln!(s, "| {} | {} | {} | {:.3} | {:.3} | {:.2}× | {:.0} |", c.learner, c.objects, c.iterations, c.it_per_s, b, c.it_per_s / b, allocs);
            }
            None => {
                let _ = writeln!(s, "| {} | {} | {} | {:.3} | {:.0} |", c.learner, c.objects, c.iterations, c.it_per_s, allocs);
            }
        }
    }
    if let Some(b) = baseline {
        let _ = writeln!(s, "\nbaseline: {}", b.display());
    }
    let phases: Vec<&str> = metatamp_world::profile::Phase::ALL.iter().filter(|p| **p != metatamp_world::profile::Phase::Evaluation).map(|p| p.name()).collect();
    let _ = writeln!(s, "\nTraining time by phase, % (exclusive; summed over threads; the rest is the loop itself: plan bookkeeping, θ and state copies)\n");
    let _ = writeln!(s, "| learner | objects | threads | {} | rest |", phases.join(" | "));
    let _ = writeln!(s, "|---|---|---|{}---|", "---|".repeat(phases.len()));
    for c in cells {
        let train = c.profile["train_time_s"].as_f64().unwrap_or(f64::NAN);
        let threads = c.profile["threads"].as_u64().unwrap_or(1);
        let secs: Vec<f64> = phases.iter().map(|p| c.profile["phase_s"][*p].as_f64().unwrap_or(0.0)).collect();
        // Work on several threads is CPU time: share it out of the CPU time
        // spent (the phases plus the unattributed rest of the wall time).
        let attributed: f64 = secs.iter().sum();
        let rest = (train - attributed).max(0.0);
        let whole = attributed + rest;
        let cols: Vec<String> = secs.iter().map(|t| format!("{:.1}", 100.0 * t / whole)).collect();
        let _ = writeln!(s, "| {} | {} | {} | {} | {:.1} |", c.learner, c.objects, threads, cols.join(" | "), 100.0 * rest / whole);
    }
    s
}

//! `metatamp bench`: benchmarks that print a table (and optionally write JSON).
//! `bench motion` runs seeded reach queries through one or more motion
//! planners side by side; see [`metatamp::bench`] for what is measured and how.
//! `bench learn` (in `bench_learn.rs`) measures MetaLearn training throughput.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use metatamp::bench::{BenchConfig, format_report, run_motion_bench};
use metatamp_plugin_api::{MotionPlanner, PlannerParams};

use super::Global;

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub which: BenchCommand,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Seeded reach queries on the tabletop scene (feasible, invalid-goal,
    /// unreachable and disconnected-by-construction), planners side by side,
    /// plus FK / collision-check / IK micro-measurements.
    Motion(MotionArgs),
    /// MetaLearn training it/s per learner and object count, the time split
    /// by phase and allocations per iteration; `--baseline BIN` runs another
    /// binary (the previous commit's) with the same flags beside it.
    Learn(super::bench_learn::LearnArgs),
}

#[derive(Debug, Args)]
pub struct MotionArgs {
    /// Planner to benchmark (`name` or `plugin:Variant`); repeatable, run side by side.
    #[arg(long = "planner", value_name = "SPEC")]
    pub planners: Vec<String>,
    /// Planner parameter `NAME=VALUE` for every planner, or `SPEC:NAME=VALUE`
    /// for one (`ompl:RRTConnect:range=0.3`); repeatable.
    #[arg(long = "planner-param", value_name = "[SPEC:]NAME=VALUE")]
    pub planner_params: Vec<String>,
    /// Number of queries (70% feasible, 10% of each infeasible class).
    #[arg(long, default_value_t = 200)]
    pub queries: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Planning time limit per query (s).
    #[arg(long = "time-limit", value_name = "SECONDS", default_value_t = 2.0)]
    pub time_limit: f64,
    /// Motion-checking resolution (joint-space distance) of the discrete
    /// check; every exact path is re-validated 16× finer and densely (1 mm).
    #[arg(long, default_value_t = 0.02)]
    pub resolution: f64,
    /// Motion check to run every planner under (`certified`, `discrete`);
    /// repeatable, side by side. Default: both.
    #[arg(long = "motion-check", value_name = "certified|discrete")]
    pub motion_checks: Vec<metatamp_tamp::search::MotionCheckKind>,
    /// The certified check's tolerance (m).
    #[arg(long, default_value_t = metatamp_world::collision::DEFAULT_CERTIFIED_TOLERANCE, value_name = "M")]
    pub certified_tolerance: f64,
    /// Samples per micro-measurement (FK, collision check, IK).
    #[arg(long = "micro-samples", default_value_t = 2000)]
    pub micro_samples: usize,
    /// Write everything measured (config, queries, runs, summaries, micro) as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Splits `--planner-param` values into per-planner parameter lists. A value
/// whose name part contains `:` is `SPEC:NAME=VALUE` and must name one of
/// `planners`; otherwise it applies to all of them.
pub fn planner_params(planners: &[String], values: &[String]) -> anyhow::Result<Vec<PlannerParams>> {
    let mut out = vec![PlannerParams::default(); planners.len()];
    for v in values {
        let (key, value) = v
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("--planner-param `{v}` is not of the form [SPEC:]NAME=VALUE"))?;
        let (spec, name) = match key.rsplit_once(':') {
            Some((spec, name)) => (Some(spec.trim()), name.trim()),
            None => (None, key.trim()),
        };
        anyhow::ensure!(!name.is_empty(), "--planner-param `{v}` has an empty parameter name");
        match spec {
            None => out.iter_mut().for_each(|p| p.0.push((name.to_string(), value.trim().to_string()))),
            Some(spec) => {
                let i = planners.iter().position(|p| p == spec).ok_or_else(|| {
                    anyhow::anyhow!("--planner-param `{v}` names planner `{spec}`, which is not among the --planner values ({})", planners.join(", "))
                })?;
                out[i].0.push((name.to_string(), value.trim().to_string()));
            }
        }
    }
    Ok(out)
}

pub fn run(global: &Global, b: BenchArgs) -> anyhow::Result<ExitCode> {
    match b.which {
        BenchCommand::Motion(a) => run_motion(global, a),
        BenchCommand::Learn(a) => super::bench_learn::run(global, a),
    }
}

fn run_motion(global: &Global, a: MotionArgs) -> anyhow::Result<ExitCode> {
    let specs = if a.planners.is_empty() { vec!["rrt-connect".to_string()] } else { a.planners.clone() };
    let params = planner_params(&specs, &a.planner_params)?;
    let checks = if a.motion_checks.is_empty() { BenchConfig::default().checks } else { a.motion_checks.clone() };
    let cfg = BenchConfig {
        queries: a.queries,
        seed: a.seed,
        time_limit_s: a.time_limit,
        resolution: a.resolution,
        micro_samples: a.micro_samples,
        checks,
        certified_tolerance: a.certified_tolerance,
    };
    cfg.validate()?;
    let mut planners: Vec<(String, Box<dyn MotionPlanner>)> = Vec::with_capacity(specs.len());
    for (spec, p) in specs.iter().zip(&params) {
        let planner = metatamp::plugin::open_planner(spec, p, a.seed, &global.plugin_dirs)?;
        let label = if p.0.is_empty() { spec.clone() } else { format!("{spec}[{}]", p.to_param_string()) };
        planners.push((label, planner));
    }
    let bar = if a.quiet || !std::io::stderr().is_terminal() { ProgressBar::hidden() } else { ProgressBar::new(a.queries as u64) };
    bar.set_style(
        ProgressStyle::with_template("bench motion [{bar:30}] {pos}/{len} queries ({elapsed}, eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    let progress = |done: usize, _total: usize| bar.set_position(done as u64);
    let report = run_motion_bench(&cfg, &mut planners, &progress)?;
    bar.finish_and_clear();
    print!("{}", format_report(&report));
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    }
    // A certified path that fails re-validation is a bug; a discrete one is
    // the weakness the certified check exists for (reported, not fatal).
    let failed = |check| -> usize {
        report.runs.iter().filter(|r| r.check == check && (r.revalidation_error.is_some() || r.dense_error.is_some())).count()
    };
    let discrete = failed(metatamp_tamp::search::MotionCheckKind::Discrete);
    if discrete > 0 {
        println!("note: {discrete} exact path(s) planned with the discrete check failed re-validation (not counted as successes)");
    }
    let certified = failed(metatamp_tamp::search::MotionCheckKind::Certified);
    if certified > 0 {
        println!("WARNING: {certified} exact path(s) planned with the certified check failed re-validation (not counted as successes)");
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planner_params_split_per_planner() {
        let planners = vec!["rrt-connect".to_string(), "ompl:RRTConnect".to_string()];
        let vals = ["range=0.5".to_string(), "ompl:RRTConnect:range=0.3".to_string(), "rrt-connect:shortcut=false".to_string()];
        let p = planner_params(&planners, &vals).unwrap();
        assert_eq!(p[0].to_param_string(), "range=0.5,shortcut=false");
        assert_eq!(p[1].to_param_string(), "range=0.5,range=0.3");
        assert_eq!(p[1].get("range"), Some("0.3"));
        assert!(planner_params(&planners, &["nope:range=1".to_string()]).is_err());
        assert!(planner_params(&planners, &["range".to_string()]).is_err());
    }
}

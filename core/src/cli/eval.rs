//! `metatamp eval`: a seeded set of problems, in parallel, with a progress
//! bar; prints solve %, search effort, times and motion-planner calls.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use metatamp_tamp::Split;
use metatamp_tamp::eval::{EvalConfig, EvalReport, evaluate};

use super::Global;
use super::solve::SolveArgs;

#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Tasks to draw problems from, round-robin (default: every evaluation task).
    #[arg(long = "task", value_name = "NAME")]
    pub tasks: Vec<String>,
    /// Number of problems.
    #[arg(long, default_value_t = 50)]
    pub problems: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write the report (keys solve_rate, search_effort, median_time_s, problems, solved, ...) as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn print_report(r: &EvalReport) {
    println!(
        "{:<12} {:>4} obj  solved {:>3}/{:<3} ({:5.1} % ± {:4.1})  effort {:7.1} (paper's measure {:6.1})  time median {:6.2} s  p90 {:6.2} s  motion calls {:6.1}",
        r.strategy,
        r.n_objects,
        r.solved,
        r.problems,
        100.0 * r.solve_rate,
        100.0 * (r.solve_rate * (1.0 - r.solve_rate) / r.problems.max(1) as f64).sqrt(),
        r.search_effort,
        r.paper_effort,
        r.median_time_s,
        r.p90_time_s,
        r.mean_motion_calls
    );
    let share = |(a, b): (usize, usize)| if b > 0 { format!("{:.0} % of {b}", 100.0 * a as f64 / b as f64) } else { "none".into() };
    println!("             strategies: first placement in the back half {}; side grasps away from the nearest neighbour {}", share(r.first_place_back), share(r.side_grasps_away));
    if r.validator_rejections > 0 {
        println!("WARNING: {} plan(s) found by the search were refused by the validator (not counted as solved)", r.validator_rejections);
    }
}

/// The most worker threads `eval` starts.
pub const MAX_THREADS: usize = 256;

pub fn run(global: &Global, a: EvalArgs) -> anyhow::Result<ExitCode> {
    let outputs: Vec<(&str, &std::path::Path)> = a.json.iter().map(|p| ("--json", p.as_path())).collect();
    super::check_outputs(&outputs, &a.solve.inputs())?;
    let domain = a.solve.load_domain()?;
    let strategy = a.solve.strategy(global)?;
    let search = a.solve.search_config()?;
    let tasks: Vec<String> = if a.tasks.is_empty() { domain.tasks_of(Split::Eval).map(|t| t.name.clone()).collect() } else { a.tasks.clone() };
    for t in &tasks {
        domain.task(t).map_err(|e| anyhow::anyhow!(e))?;
    }
    anyhow::ensure!(a.problems >= 1, "--problems must be at least 1");
    if let Some(t) = a.threads {
        anyhow::ensure!((1..=MAX_THREADS).contains(&t), "--threads {t}: give 1 to {MAX_THREADS} (this machine has {} cores)", std::thread::available_parallelism().map_or(1, |n| n.get()));
    }
    // Fail fast on a wrong planner name or parameter.
    drop(a.solve.open_planner(global)?);
    let cfg = EvalConfig { tasks, n_objects: a.solve.objects, problems: a.problems, seed: a.solve.seed, search, validation_refinement: metatamp_tamp::eval::VALIDATION_REFINEMENT };
    let bar = if a.quiet { ProgressBar::hidden() } else { ProgressBar::new(a.problems as u64) };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} solved {msg} ({elapsed}, eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("eval {} {} obj", strategy.label(), a.solve.objects));
    let params = a.solve.params()?;
    let make = || metatamp::plugin::open_planner(&a.solve.planner, &params, a.solve.seed, &global.plugin_dirs).map_err(|e| e.to_string());
    let progress = |done: usize, solved: usize| {
        bar.set_position(done as u64);
        bar.set_message(solved.to_string());
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(a.threads.unwrap_or(0)).build()?;
    // Ctrl-C: the problems finished so far are reported and written.
    let stop = super::install_sigint();
    let report = pool.install(|| evaluate(&domain, &cfg, &strategy, &a.solve.planner, &make, &progress, Some(stop))).map_err(|e| anyhow::anyhow!(e))?;
    bar.finish_and_clear();
    print_report(&report);
    if let Some(path) = &a.json {
        super::write_output(path, serde_json::to_string_pretty(&report)?.as_bytes())?;
    }
    if report.interrupted {
        eprintln!("interrupted: {} of {} problems finished; those are reported{}", report.problems, a.problems, a.json.as_ref().map_or(String::new(), |p| format!(" and written to {}", p.display())));
        return Ok(ExitCode::from(130));
    }
    // A problem that could not be run (a script error, a problem the domain
    // cannot generate) is not a search failure: say so and exit non-zero.
    let errors: Vec<&metatamp_tamp::eval::ProblemResult> = report.results.iter().filter(|r| r.error.is_some()).collect();
    if let Some(first) = errors.first() {
        anyhow::bail!(
            "{} of {} problems could not be run (not counted as search failures; each problem's `error` is in --json): problem {} of task {} (seed {}): {}",
            errors.len(),
            report.results.len(),
            report.results.iter().position(|r| std::ptr::eq(r, *first)).map_or(0, |i| i + 1),
            first.problem.task,
            first.problem.seed,
            first.error.as_deref().unwrap_or("")
        );
    }
    Ok(ExitCode::SUCCESS)
}

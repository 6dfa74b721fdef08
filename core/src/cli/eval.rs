//! `metatamp eval`: a seeded set of problems, in parallel, with a progress
//! bar; prints solve %, search effort, times and motion-planner calls.

use std::path::PathBuf;
use std::process::ExitCode;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clap::Args;
use indicatif::{ProgressBar, ProgressState, ProgressStyle};

use metatamp_tamp::TaskRole;
use metatamp_tamp::eval::{EvalConfig, EvalEvent, EvalReport, evaluate_observed};

use super::Global;
use super::solve::SolveArgs;

#[derive(Debug, Args)]
#[command(after_help = EVAL_PROGRESS_HELP)]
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
    /// No progress bar (it is drawn on stderr, and only on a terminal).
    #[arg(long)]
    pub quiet: bool,
}

/// `eval --help`: what the progress bar says.
const EVAL_PROGRESS_HELP: &str = "\
Progress bar (stderr, only when it is a terminal; --quiet hides it):
  [====>   ] D/N solved S   D of the N problems finished, S of them solved with
                            a plan the validator accepted
  (T, eta E)                T elapsed; E the time left, estimated per problem:
                            the finished problems' mean time for each problem
                            not started, and for each running one what the
                            finished problems that ran longer took beyond its
                            elapsed time (half its time left to the timeout if
                            none did), over the worker threads; `?` until the
                            first problem finishes
  now #I/N TASK Ts (+K)     the longest-running problem (its index, task and
                            time so far) and K more running";

/// Formats seconds as `12s`, `3m 05s`, `1h 02m`.
pub fn short_duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, (s % 3600) / 60),
    }
}

/// Seconds left of problems solved in parallel, per problem: `durations`
/// of the finished ones, the elapsed times of the `running` ones, `waiting`
/// not started, on `workers` threads, each stopped by its `timeout_s`. A
/// problem not started costs the mean finished one; a running one that has
/// taken `e` costs what the finished problems that took longer than `e`
/// took beyond it (half its time left to the timeout when none did). The
/// work spreads over the workers, and no running problem ends sooner than
/// its own estimate. `None` before any problem finished.
pub fn eta_per_problem(durations: &[f64], running: &[f64], waiting: usize, workers: usize, timeout_s: f64) -> Option<f64> {
    if durations.is_empty() {
        return None;
    }
    let mean = durations.iter().sum::<f64>() / durations.len() as f64;
    let left = |e: f64| {
        let longer: Vec<f64> = durations.iter().filter(|d| **d > e).map(|d| d - e).collect();
        if longer.is_empty() { ((timeout_s - e) / 2.0).max(0.0) } else { longer.iter().sum::<f64>() / longer.len() as f64 }
    };
    let running_left: Vec<f64> = running.iter().map(|e| left(*e)).collect();
    let longest = running_left.iter().copied().fold(0.0, f64::max);
    let work = running_left.iter().sum::<f64>() + waiting as f64 * mean;
    Some(longest.max(work / workers.max(1) as f64))
}

/// Where a progress bar is drawn: nowhere (`--quiet`), on stderr (only
/// when it is a terminal), or in a group of bars (also on stderr).
#[derive(Clone, Copy)]
pub enum BarTarget<'m> {
    Hidden,
    Stderr,
    In(&'m indicatif::MultiProgress),
}

/// A bar of `len` with its style and prefix set before it is first drawn,
/// redrawn every `tick` (its clock and estimates move while nothing ends).
pub fn styled_bar(target: BarTarget<'_>, len: u64, style: ProgressStyle, prefix: String, tick: Duration) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(len), indicatif::ProgressDrawTarget::hidden());
    bar.set_style(style);
    bar.set_prefix(prefix);
    let bar = match target {
        BarTarget::Hidden => return bar,
        BarTarget::Stderr => {
            bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
            bar
        }
        BarTarget::In(m) => m.add(bar),
    };
    if !bar.is_hidden() {
        bar.enable_steady_tick(tick);
    }
    bar
}

/// The state behind a [`ProblemBar`]: which problems run since when, how
/// long the finished ones took.
#[derive(Debug)]
pub struct ProblemTrack {
    total: usize,
    workers: usize,
    timeout_s: f64,
    running: Vec<(usize, String, Instant)>,
    durations: Vec<f64>,
}

impl ProblemTrack {
    pub fn new(total: usize, workers: usize, timeout_s: f64) -> Self {
        Self { total, workers, timeout_s, running: Vec::new(), durations: Vec::new() }
    }

    /// Seconds left ([`eta_per_problem`]).
    pub fn eta_s(&self, now: Instant) -> Option<f64> {
        let running: Vec<f64> = self.running.iter().map(|(_, _, t)| now.saturating_duration_since(*t).as_secs_f64()).collect();
        let waiting = self.total.saturating_sub(self.durations.len() + self.running.len());
        eta_per_problem(&self.durations, &running, waiting, self.workers, self.timeout_s)
    }

    /// `now #I/N TASK Ts (+K)`: the longest-running problem.
    pub fn current(&self, now: Instant) -> String {
        let Some((i, task, t)) = self.running.iter().min_by_key(|(_, _, t)| *t) else { return String::new() };
        let more = if self.running.len() > 1 { format!(" (+{})", self.running.len() - 1) } else { String::new() };
        format!("now #{}/{} {task} {}{more}", i + 1, self.total, short_duration(now.saturating_duration_since(*t).as_secs_f64()))
    }
}

/// A progress bar over problems solved in parallel (`eval`, meta-train's
/// evaluations): `D/N solved S`, the time left per problem
/// ([`eta_per_problem`]) and the longest-running problem, redrawn every
/// half second.
pub struct ProblemBar {
    pub bar: ProgressBar,
    pub track: Arc<Mutex<ProblemTrack>>,
}

impl ProblemBar {
    /// A bar drawn where `target` says ([`styled_bar`]).
    pub fn new(target: BarTarget<'_>, prefix: String, total: usize, workers: usize, timeout_s: f64) -> Self {
        let track = Arc::new(Mutex::new(ProblemTrack::new(total, workers, timeout_s)));
        let (t1, t2) = (track.clone(), track.clone());
        let style = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} solved {msg} ({elapsed}, eta {left}) {current}")
            .expect("static template")
            .with_key("left", move |_: &ProgressState, w: &mut dyn std::fmt::Write| {
                let eta = t1.lock().unwrap_or_else(|p| p.into_inner()).eta_s(Instant::now());
                let _ = w.write_str(&eta.map_or("?".to_string(), short_duration));
            })
            .with_key("current", move |_: &ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = w.write_str(&t2.lock().unwrap_or_else(|p| p.into_inner()).current(Instant::now()));
            })
            .progress_chars("=> ");
        let bar = styled_bar(target, total as u64, style, prefix, Duration::from_millis(500));
        bar.set_message("0");
        Self { bar, track }
    }

    /// Takes one evaluation event (from any worker thread).
    pub fn observe(&self, e: EvalEvent<'_>) {
        let now = Instant::now();
        {
            let mut t = self.track.lock().unwrap_or_else(|p| p.into_inner());
            match e {
                EvalEvent::Started { index, task } => t.running.push((index, task.to_string(), now)),
                EvalEvent::Finished { index, .. } => {
                    if let Some(k) = t.running.iter().position(|(i, _, _)| *i == index) {
                        let (_, _, since) = t.running.swap_remove(k);
                        t.durations.push(now.saturating_duration_since(since).as_secs_f64());
                    }
                }
            }
        }
        // The bar's lock is taken after the track's is released (the bar's
        // keys take the track's lock while it draws).
        if let EvalEvent::Finished { done, solved, .. } = e {
            self.bar.set_position(done as u64);
            self.bar.set_message(solved.to_string());
        }
    }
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
    let tasks: Vec<String> = if a.tasks.is_empty() { domain.tasks_of(TaskRole::Eval).map(|t| t.name.clone()).collect() } else { a.tasks.clone() };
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
    let params = a.solve.params()?;
    let make = || metatamp::plugin::open_planner(&a.solve.planner, &params, a.solve.seed, &global.plugin_dirs).map_err(|e| e.to_string());
    let pool = rayon::ThreadPoolBuilder::new().num_threads(a.threads.unwrap_or(0)).build()?;
    let bar = ProblemBar::new(
        if a.quiet { BarTarget::Hidden } else { BarTarget::Stderr },
        format!("eval {} {} obj", strategy.label(), a.solve.objects),
        a.problems,
        pool.current_num_threads(),
        cfg.search.timeout.as_secs_f64(),
    );
    let progress = |e: EvalEvent<'_>| bar.observe(e);
    // Ctrl-C: the problems finished so far are reported and written.
    let stop = super::install_sigint();
    let report = pool.install(|| evaluate_observed(&domain, &cfg, &strategy, &a.solve.planner, &make, &progress, Some(stop))).map_err(|e| anyhow::anyhow!(e))?;
    bar.bar.finish_and_clear();
    // A table of problems none of which could be run would read as 0 %
    // solved: the error below says what happened instead.
    if report.results.iter().any(|r| r.error.is_none()) {
        print_report(&report);
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_is_per_problem_and_spread_over_the_workers() {
        assert_eq!(eta_per_problem(&[], &[3.0], 5, 2, 30.0), None, "unknown before a problem finished");
        // 4 waiting at 10 s each on 2 workers.
        assert_eq!(eta_per_problem(&[10.0, 10.0], &[], 4, 2, 30.0), Some(20.0));
        // A running problem at 25 s: the finished ones that took longer (30 s) took 5 s more.
        assert_eq!(eta_per_problem(&[10.0, 30.0], &[25.0], 0, 2, 30.0), Some(5.0));
        // Longer than every finished one: half its time left to the timeout.
        assert_eq!(eta_per_problem(&[1.0], &[20.0], 0, 4, 30.0), Some(5.0));
        // One timeout moves the estimate by its share of the mean, not to the timeout.
        let before = eta_per_problem(&[2.0; 9], &[], 40, 4, 30.0).unwrap();
        let after = eta_per_problem(&[2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 30.0], &[], 40, 4, 30.0).unwrap();
        assert!((before - 20.0).abs() < 1e-9 && (after - 48.0).abs() < 1e-9, "{before} {after}");
    }

    #[test]
    fn the_bar_names_the_longest_running_problem() {
        let b = ProblemBar::new(BarTarget::Hidden, "eval".into(), 3, 2, 30.0);
        b.observe(EvalEvent::Started { index: 0, task: "eval_a" });
        b.observe(EvalEvent::Started { index: 1, task: "eval_b" });
        let now = Instant::now();
        let t = b.track.lock().unwrap();
        assert!(t.current(now).starts_with("now #1/3 eval_a ") && t.current(now).ends_with(" (+1)"), "{}", t.current(now));
        assert_eq!(t.eta_s(now), None);
        drop(t);
        b.observe(EvalEvent::Finished { index: 0, done: 1, solved: 1, valid: true });
        assert_eq!(b.bar.position(), 1);
        let t = b.track.lock().unwrap();
        assert!(t.current(Instant::now()).starts_with("now #2/3 eval_b"));
        assert!(t.eta_s(Instant::now()).is_some());
        assert_eq!(short_duration(65.0), "1m 05s");
        assert_eq!(short_duration(3720.0), "1h 02m");
    }
}

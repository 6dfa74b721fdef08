//! Running the queries under each planner and validator, re-validating every
//! exact path (finer, and by dense Cartesian steps), summaries and the
//! micro-benchmarks.

use super::*;

/// Nearest-rank percentile (`p` in [0, 1]); `None` for no samples.
pub fn percentile(v: &mut [f64], p: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

/// CPU time consumed by the calling thread so far (ms); `NAN` where the
/// clock is unavailable.
pub(super) fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer for the duration of the call.
    if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}

/// Runs one planner on one query and re-validates its answer.
pub(super) fn run_one(
    planner: &mut dyn MotionPlanner,
    name: &str,
    checker: &mut CollisionChecker,
    q: &MotionQuery,
    goal: &[f64],
    cfg: &BenchConfig,
    check: MotionCheckKind,
) -> QueryRun {
    planner.clear();
    planner.set_seed(q.seed);
    let term = Termination::with_time(Duration::from_secs_f64(cfg.time_limit_s));
    let problem = PlanningProblem { start: &q.start, goal };
    let mut space = ArmSpace::new(checker).with_resolution(cfg.resolution).with_motion_check(cfg.motion_check(check));
    let t0 = Instant::now();
    let c0 = thread_cpu_ms();
    let out = planner.solve(&mut space, &problem, &term);
    let cpu_ms = thread_cpu_ms() - c0;
    let time_ms = t0.elapsed().as_secs_f64() * 1e3;
    let validity_checks = space.checks();
    drop(space);
    let (mut revalidation_error, mut dense_error, mut dense_states) = (None, None, 0);
    let exact = out.status == PlannerStatus::Exact;
    if exact {
        revalidation_error = revalidate(checker, &out.path, &q.start, goal, MotionCheck::Discrete { resolution: cfg.resolution / REVALIDATION_REFINEMENT });
        (dense_error, dense_states) = dense_revalidate(checker, &out.path, DENSE_STEP_M);
    }
    QueryRun {
        query: q.index,
        class: q.class,
        planner: name.to_string(),
        check,
        status: out.status.as_str().to_string(),
        success: exact && revalidation_error.is_none() && dense_error.is_none(),
        revalidation_error,
        dense_error,
        dense_states,
        time_ms,
        cpu_ms,
        validity_checks,
        iterations: out.iterations,
        path_states: out.path.len(),
        path_length: out.path.length(),
        message: out.message,
    }
}

/// `None` if `path` goes from `start` to `goal` and passes [`validate_path`]
/// at `resolution`; otherwise why not.
pub fn revalidate(checker: &mut CollisionChecker, path: &Path, start: &[f64], goal: &[f64], check: MotionCheck) -> Option<String> {
    const END_TOLERANCE: f64 = 1e-9;
    if path.is_empty() || path.dim != start.len() {
        return Some(format!("the path has {} states of dimension {}", path.len(), path.dim));
    }
    if metatamp_plugin_api::distance(path.state(0), start) > END_TOLERANCE {
        return Some("the path does not begin at the start".into());
    }
    if metatamp_plugin_api::distance(path.state(path.len() - 1), goal) > END_TOLERANCE {
        return Some("the path does not end at the goal".into());
    }
    validate_path(checker, path, check).err().map(|e| e.to_string())
}

/// Re-checks every segment of `path` at states no more than `step` metres
/// apart for every point of the arm and held object (from
/// [`CollisionChecker::displacement_bound`]): the independent yardstick for
/// both motion checks. Returns why it failed, if it did, and the states
/// checked.
pub fn dense_revalidate(checker: &mut CollisionChecker, path: &Path, step: f64) -> (Option<String>, u64) {
    let mut q = vec![0.0; path.dim];
    let mut states = 0u64;
    for (i, s) in path.states().enumerate() {
        states += 1;
        if let Some(inv) = checker.why_invalid(s) {
            return (Some(format!("waypoint {i}: {}", metatamp_world::motion::describe(checker, &inv))), states);
        }
    }
    for seg in 0..path.len().saturating_sub(1) {
        let (a, b) = (path.state(seg), path.state(seg + 1));
        let n = ((checker.displacement_bound(a, b) / step).ceil() as usize).max(1);
        for i in 1..n {
            let t = i as f64 / n as f64;
            metatamp_plugin_api::interpolate(a, b, t, &mut q);
            states += 1;
            if let Some(inv) = checker.why_invalid(&q) {
                return (Some(format!("segment {seg} at t = {t:.4}: {}", metatamp_world::motion::describe(checker, &inv))), states);
            }
        }
    }
    (None, states)
}

/// Summaries per planner and class (classes with planner runs only).
pub fn summarise(planners: &[String], runs: &[QueryRun]) -> Vec<ClassSummary> {
    let mut out = Vec::new();
    let mut checks: Vec<MotionCheckKind> = Vec::new();
    for r in runs {
        if !checks.contains(&r.check) {
            checks.push(r.check);
        }
    }
    for p in planners {
        for &check in &checks {
        for class in QueryClass::ALL {
            let rs: Vec<&QueryRun> = runs.iter().filter(|r| &r.planner == p && r.check == check && r.class == class).collect();
            if rs.is_empty() {
                continue;
            }
            let n = rs.len();
            let successes = rs.iter().filter(|r| r.success).count();
            let mut times: Vec<f64> = rs.iter().map(|r| r.time_ms).collect();
            let mut ok_times: Vec<f64> = rs.iter().filter(|r| r.success).map(|r| r.time_ms).collect();
            let mut statuses = BTreeMap::new();
            for r in &rs {
                *statuses.entry(r.status.clone()).or_insert(0) += 1;
            }
            out.push(ClassSummary {
                planner: p.clone(),
                check,
                class,
                queries: n,
                exact: rs.iter().filter(|r| r.status == PlannerStatus::Exact.as_str()).count(),
                successes,
                success_rate: successes as f64 / n as f64,
                revalidation_failures: rs.iter().filter(|r| r.revalidation_error.is_some()).count(),
                dense_failures: rs.iter().filter(|r| r.dense_error.is_some()).count(),
                median_ms: percentile(&mut times, 0.5).unwrap_or(f64::NAN),
                p90_ms: percentile(&mut times, 0.9).unwrap_or(f64::NAN),
                median_success_ms: percentile(&mut ok_times, 0.5),
                mean_validity_checks: rs.iter().map(|r| r.validity_checks as f64).sum::<f64>() / n as f64,
                mean_iterations: rs.iter().map(|r| r.iterations as f64).sum::<f64>() / n as f64,
                statuses,
            });
        }
        }
    }
    out
}

/// Runs every query through every planner, in alternation, each planner
/// with its own checkers. `progress(done, total)` is called after each query.
/// Planners are `(label, planner)`.
pub fn run_queries(
    cfg: &BenchConfig,
    set: &QuerySet,
    planners: &mut [(String, Box<dyn MotionPlanner>)],
    progress: &dyn Fn(usize, usize),
) -> Result<Vec<QueryRun>, BenchError> {
    if planners.is_empty() {
        return Err(BenchError::NoPlanners);
    }
    let mut checkers = Vec::with_capacity(planners.len());
    for _ in 0..planners.len() {
        checkers.push((bench_checker(BenchScene::Tabletop)?.0, bench_checker(BenchScene::Caged)?.0));
    }
    let mut runs = Vec::new();
    for (k, q) in set.queries.iter().enumerate() {
        if let Some(goal) = &q.goal
            && q.class != QueryClass::Unreachable
        {
            for ((name, planner), (plain, caged)) in planners.iter_mut().zip(&mut checkers) {
                let checker = if q.scene == BenchScene::Caged { &mut *caged } else { &mut *plain };
                for &check in &cfg.checks {
                    runs.push(run_one(planner.as_mut(), name, checker, q, goal, cfg, check));
                }
            }
        }
        progress(k + 1, set.queries.len());
    }
    Ok(runs)
}

pub(super) fn us_since(t0: Instant) -> f64 {
    t0.elapsed().as_secs_f64() * 1e6
}

/// FK, collision-check and IK micro-measurements over `samples` seeded samples each.
pub fn micro_bench(samples: usize, seed: u64) -> Result<MicroBench, BenchError> {
    let samples = samples.max(1);
    let (mut checker, _) = bench_checker(BenchScene::Tabletop)?;
    let robot: Robot = checker.robot().clone();
    let mut rng = SeededRng::seed_from_u64(seed ^ 0x006d_6963_726f);
    let (lo, hi) = (robot.lower_limits().to_vec(), robot.upper_limits().to_vec());
    let configs: Vec<Vec<f64>> =
        (0..samples).map(|_| (0..lo.len()).map(|j| rng.random_range(lo[j]..=hi[j])).collect()).collect();

    let mut poses = vec![Iso3::identity(); robot.links().len()];
    let mut fk = Vec::with_capacity(samples);
    for q in &configs {
        let t0 = Instant::now();
        robot.link_poses(std::hint::black_box(q), &mut poses);
        std::hint::black_box(&poses);
        fk.push(us_since(t0));
    }
    let mut cc = Vec::with_capacity(samples);
    let mut valid = 0usize;
    for q in &configs {
        let t0 = Instant::now();
        let ok = checker.is_valid(std::hint::black_box(q));
        cc.push(us_since(t0));
        valid += ok as usize;
    }
    // Reachable targets: tool poses of random valid configurations.
    let mut targets = Vec::with_capacity(samples);
    while targets.len() < samples {
        match random_valid_config(&mut checker, &mut rng) {
            Some(q) => targets.push(robot.ee_pose(&q)),
            None => break,
        }
    }
    let mut ik = IkSolver::new(&robot);
    let opts = IkOptions::default();
    let (mut ik_us, mut solved, mut attempts, mut iterations) = (Vec::with_capacity(samples), 0usize, 0usize, 0usize);
    for t in &targets {
        let t0 = Instant::now();
        let ok = ik.solve(&robot, t, &opts, None, &mut rng).is_some();
        ik_us.push(us_since(t0));
        solved += ok as usize;
        attempts += ik.stats().attempts;
        iterations += ik.stats().iterations;
    }
    let nt = targets.len().max(1) as f64;
    Ok(MicroBench {
        samples,
        fk_median_us: percentile(&mut fk, 0.5).unwrap_or(f64::NAN),
        fk_p90_us: percentile(&mut fk, 0.9).unwrap_or(f64::NAN),
        collision_median_us: percentile(&mut cc, 0.5).unwrap_or(f64::NAN),
        collision_p90_us: percentile(&mut cc, 0.9).unwrap_or(f64::NAN),
        collision_valid_fraction: valid as f64 / samples as f64,
        ik_median_us: percentile(&mut ik_us, 0.5).unwrap_or(f64::NAN),
        ik_p90_us: percentile(&mut ik_us, 0.9).unwrap_or(f64::NAN),
        ik_success_rate: solved as f64 / nt,
        ik_mean_attempts: attempts as f64 / nt,
        ik_mean_iterations: iterations as f64 / nt,
    })
}


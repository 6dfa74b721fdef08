//! Planner conformance suite: the behaviour every motion-planner plugin must
//! show, checked on synthetic spaces that need no robot.
//!
//! The spaces are axis-aligned boxes in an N-D box: a 2-D world with a wall and
//! a narrow gap, the same world with the goal walled in, and a 7-D joint-space
//! box with box obstacles. Their `check_motion` is exact (segment against box),
//! stricter than the discrete check their `resolution` describes, so when the
//! suite re-checks a returned path at a resolution 10× finer, only an edge the
//! planner never checked (or altered after checking) can fail.
//!
//! Use it through [`run_conformance`] with a factory `seed -> planner`; a
//! planner from a plugin, opened by the app's loader (`metatamp::plugin::open_planner`,
//! as `metatamp conformance` and the app's tests do), is the intended
//! subject. The crate needs only the plugin API, so a plugin's own tests can
//! run it on their planner in process. A panic in the validity checker is expected to come back as
//! `Crash`; for an in-process planner it unwinds instead, which the suite
//! reports as a failure of that case.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use metatamp_plugin_api::{
    Bounds, MotionPlanner, Path, PlannerStatus, PlanningProblem, SolveOutcome, SpaceInformation, Termination,
};

/// An axis-aligned box obstacle, closed (its boundary is in collision).
#[derive(Debug, Clone, PartialEq)]
pub struct Aabb {
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

impl Aabb {
    pub fn new(lo: &[f64], hi: &[f64]) -> Self {
        Self { lo: lo.to_vec(), hi: hi.to_vec() }
    }
    pub fn contains(&self, q: &[f64]) -> bool {
        q.iter().zip(&self.lo).zip(&self.hi).all(|((x, l), h)| l <= x && x <= h)
    }
    /// Does the closed segment `a`–`b` touch the box? (Slab method.)
    pub fn intersects_segment(&self, a: &[f64], b: &[f64]) -> bool {
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for i in 0..a.len() {
            let d = b[i] - a[i];
            if d.abs() < 1e-300 {
                if a[i] < self.lo[i] || a[i] > self.hi[i] {
                    return false;
                }
                continue;
            }
            let (mut ta, mut tb) = ((self.lo[i] - a[i]) / d, (self.hi[i] - a[i]) / d);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
        true
    }
}

/// An N-D box with box obstacles; counts its checks.
#[derive(Debug, Clone)]
pub struct BoxWorld {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub obstacles: Vec<Aabb>,
    pub resolution: f64,
    pub state_checks: u64,
    pub motion_checks: u64,
}

impl BoxWorld {
    pub fn new(lower: Vec<f64>, upper: Vec<f64>, obstacles: Vec<Aabb>, resolution: f64) -> Self {
        Self { lower, upper, obstacles, resolution, state_checks: 0, motion_checks: 0 }
    }

    /// `[0,10]²` with a wall at x ∈ [4.5, 5.5] open only at y ∈ [8.0, 8.6].
    pub fn wall_with_gap() -> Self {
        Self::new(
            vec![0.0, 0.0],
            vec![10.0, 10.0],
            vec![Aabb::new(&[4.5, 0.0], &[5.5, 8.0]), Aabb::new(&[4.5, 8.6], &[5.5, 10.0])],
            0.05,
        )
    }

    /// [`wall_with_gap`](Self::wall_with_gap) plus a closed frame around `(8.5, 2.5)`.
    pub fn walled_in_goal() -> Self {
        let mut w = Self::wall_with_gap();
        let t = 0.3;
        let (x0, x1, y0, y1) = (7.5, 9.5, 1.5, 3.5);
        w.obstacles.extend([
            Aabb::new(&[x0, y0], &[x1, y0 + t]),
            Aabb::new(&[x0, y1 - t], &[x1, y1]),
            Aabb::new(&[x0, y0], &[x0 + t, y1]),
            Aabb::new(&[x1 - t, y0], &[x1, y1]),
        ]);
        w
    }

    /// `[-π, π]⁷` with a central box blocking the straight line between the
    /// query's corners and a few boxes off the diagonal.
    pub fn joint_space_7d() -> Self {
        let pi = std::f64::consts::PI;
        let c = |lo: f64, hi: f64| Aabb::new(&[lo; 7], &[hi; 7]);
        let mut slab_lo = [-pi; 7];
        let mut slab_hi = [pi; 7];
        slab_lo[0] = 2.5;
        slab_hi[0] = 2.8;
        slab_hi[1] = 0.5;
        let mut post_lo = [-0.5; 7];
        let mut post_hi = [0.5; 7];
        post_lo[3] = -pi;
        post_hi[3] = -1.2;
        Self::new(
            vec![-pi; 7],
            vec![pi; 7],
            vec![c(-1.0, 1.0), Aabb::new(&slab_lo, &slab_hi), Aabb::new(&post_lo, &post_hi)],
            0.05,
        )
    }

    /// Validity without counting (for the suite's own re-checks).
    pub fn valid(&self, q: &[f64]) -> bool {
        self.bounds().contains(q) && !self.obstacles.iter().any(|o| o.contains(q))
    }
}

impl SpaceInformation for BoxWorld {
    fn bounds(&self) -> Bounds<'_> {
        Bounds::new(&self.lower, &self.upper)
    }
    fn resolution(&self) -> f64 {
        self.resolution
    }
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.state_checks += 1;
        self.valid(q)
    }
    fn check_motion(&mut self, a: &[f64], b: &[f64]) -> bool {
        self.motion_checks += 1;
        // The bounds are convex: both ends inside means the segment is.
        self.bounds().contains(a) && self.bounds().contains(b) && !self.obstacles.iter().any(|o| o.intersects_segment(a, b))
    }
}

/// Wraps a space; raises `flag` after `after` state checks.
struct RaiseStopAfter<'f, S> {
    inner: S,
    flag: &'f AtomicBool,
    after: u64,
    calls: u64,
}

impl<S: SpaceInformation> SpaceInformation for RaiseStopAfter<'_, S> {
    fn bounds(&self) -> Bounds<'_> {
        self.inner.bounds()
    }
    fn resolution(&self) -> f64 {
        self.inner.resolution()
    }
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.calls += 1;
        if self.calls > self.after {
            self.flag.store(true, Ordering::Relaxed);
        }
        self.inner.is_valid(q)
    }
    fn check_motion(&mut self, a: &[f64], b: &[f64]) -> bool {
        self.inner.check_motion(a, b)
    }
}

/// The message of the suite's deliberate panics; [`quiet_deliberate_panics`]
/// keeps them out of the output.
const DELIBERATE_PANIC: &str = "conformance: validity checker fails on purpose";

/// Installs (once) a panic hook that stays silent for the suite's deliberate
/// panics and passes every other panic to the hook that was there before.
fn quiet_deliberate_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let msg = info
                .payload()
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| info.payload().downcast_ref::<&str>().copied())
                .unwrap_or("");
            if !msg.starts_with(DELIBERATE_PANIC) {
                previous(info);
            }
        }));
    });
}

/// When [`PanicAfter`] panics.
#[derive(Debug, Clone, Copy)]
enum PanicOn {
    /// The very first callback of either kind.
    FirstCall,
    /// The second `check_motion`: the query's straight line is blocked, so an
    /// exact path needs at least two checked edges, and the panic is certain
    /// to come before any solution.
    SecondMotion,
}

/// Wraps a space; panics as chosen by [`PanicOn`].
struct PanicAfter<S> {
    inner: S,
    on: PanicOn,
    calls: u64,
    motions: u64,
}

impl<S: SpaceInformation> SpaceInformation for PanicAfter<S> {
    fn bounds(&self) -> Bounds<'_> {
        self.inner.bounds()
    }
    fn resolution(&self) -> f64 {
        self.inner.resolution()
    }
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.calls += 1;
        if matches!(self.on, PanicOn::FirstCall) {
            panic!("{DELIBERATE_PANIC} (callback {})", self.calls);
        }
        self.inner.is_valid(q)
    }
    fn check_motion(&mut self, a: &[f64], b: &[f64]) -> bool {
        self.calls += 1;
        self.motions += 1;
        if matches!(self.on, PanicOn::FirstCall) || self.motions >= 2 {
            panic!("{DELIBERATE_PANIC} (callback {}, motion check {})", self.calls, self.motions);
        }
        self.inner.check_motion(a, b)
    }
}

/// The outcome of one conformance case.
#[derive(Debug, Clone)]
pub struct CaseResult {
    pub name: &'static str,
    pub passed: bool,
    /// The last solve's status, if a solve returned.
    pub status: Option<PlannerStatus>,
    /// What was checked, and on failure what went wrong.
    pub detail: String,
    pub elapsed: Duration,
}

/// The 2-D feasible query: across the wall, through the gap.
pub const START_2D: [f64; 2] = [1.0, 1.0];
pub const GOAL_2D: [f64; 2] = [9.0, 1.0];
/// Inside the walled-in frame.
pub const ENCLOSED_GOAL_2D: [f64; 2] = [8.5, 2.5];
/// The 7-D feasible query: opposite corners around the central box.
pub const START_7D: [f64; 7] = [-2.0; 7];
pub const GOAL_7D: [f64; 7] = [2.0; 7];

/// A generous allotment for feasible queries, with a clock as a backstop
/// against a hanging planner.
fn feasible_term() -> Termination<'static> {
    Termination {
        time_limit: Some(Duration::from_secs(20)),
        max_restarts: Some(20),
        max_iterations: None,
        stop: None,
    }
}

/// Runs `solve`, turning an unwinding panic into an error message.
fn guarded(
    planner: &mut dyn MotionPlanner,
    si: &mut dyn SpaceInformation,
    start: &[f64],
    goal: &[f64],
    term: &Termination<'_>,
) -> Result<SolveOutcome, String> {
    catch_unwind(AssertUnwindSafe(|| planner.solve(si, &PlanningProblem { start, goal }, term))).map_err(|p| {
        let msg = metatamp_plugin_api::panic_message(&*p);
        format!("a panic unwound out of solve (it must be caught and reported as Crash): {msg}")
    })
}

/// Checks that `path` runs from `start` to `goal` and that every edge is
/// valid when sampled at `resolution / 10`.
pub fn check_path(world: &BoxWorld, path: &Path, start: &[f64], goal: &[f64]) -> Result<(), String> {
    if path.dim != world.lower.len() {
        return Err(format!("path has dimension {} but the space has {}", path.dim, world.lower.len()));
    }
    if path.len() < 2 {
        return Err(format!("path has {} state(s); a solution needs at least start and goal", path.len()));
    }
    if path.state(0) != start {
        return Err(format!("path starts at {:?}, not at the start {start:?}", path.state(0)));
    }
    if path.state(path.len() - 1) != goal {
        return Err(format!("path ends at {:?}, not at the goal {goal:?}", path.state(path.len() - 1)));
    }
    let fine = world.resolution / 10.0;
    let mut q = vec![0.0; path.dim];
    for i in 1..path.len() {
        let (a, b) = (path.state(i - 1), path.state(i));
        let n = (metatamp_plugin_api::distance(a, b) / fine).ceil().max(1.0) as usize;
        for k in 0..=n {
            metatamp_plugin_api::interpolate(a, b, k as f64 / n as f64, &mut q);
            if !world.valid(&q) {
                return Err(format!(
                    "edge {i} ({a:?} -> {b:?}) is in collision at {q:?} when checked at resolution {fine}"
                ));
            }
        }
    }
    Ok(())
}

fn case(name: &'static str, f: impl FnOnce() -> (Option<PlannerStatus>, Result<String, String>)) -> CaseResult {
    let t = Instant::now();
    let (status, r) = f();
    let elapsed = t.elapsed();
    let passed = r.is_ok();
    CaseResult { name, passed, status, detail: r.unwrap_or_else(|e| e), elapsed }
}

fn feasible_case(
    name: &'static str,
    make: &dyn Fn(u64) -> Box<dyn MotionPlanner>,
    world: BoxWorld,
    start: &[f64],
    goal: &[f64],
) -> CaseResult {
    case(name, || {
        let mut w = world.clone();
        if world.check_motion_free(start, goal) {
            return (None, Err("suite bug: the straight line is free, the query tests nothing".into()));
        }
        let mut p = make(7);
        let out = match guarded(p.as_mut(), &mut w, start, goal, &feasible_term()) {
            Ok(o) => o,
            Err(e) => return (None, Err(e)),
        };
        if out.status != PlannerStatus::Exact {
            return (Some(out.status), Err(format!("expected an exact solution, got {} ({:?})", out.status, out.message)));
        }
        let r = check_path(&world, &out.path, start, goal).map(|()| {
            format!(
                "exact, {} states, length {:.2}, {} state / {} motion checks, {} restarts",
                out.path.len(),
                out.path.length(),
                w.state_checks,
                w.motion_checks,
                out.restarts
            )
        });
        (Some(out.status), r)
    })
}

impl BoxWorld {
    fn check_motion_free(&self, a: &[f64], b: &[f64]) -> bool {
        !self.obstacles.iter().any(|o| o.intersects_segment(a, b))
    }
}

fn expect_status(
    name: &'static str,
    make: &dyn Fn(u64) -> Box<dyn MotionPlanner>,
    world: BoxWorld,
    start: &[f64],
    goal: &[f64],
    expected: PlannerStatus,
) -> CaseResult {
    case(name, || {
        let mut w = world;
        let mut p = make(7);
        match guarded(p.as_mut(), &mut w, start, goal, &feasible_term()) {
            Err(e) => (None, Err(e)),
            Ok(o) if o.status == expected => (Some(o.status), Ok(format!("reported {expected}"))),
            Ok(o) => (Some(o.status), Err(format!("expected {expected}, got {} ({:?})", o.status, o.message))),
        }
    })
}

/// Runs every case against planners from `make(seed)` (a fresh one per case).
pub fn run_conformance(make: &dyn Fn(u64) -> Box<dyn MotionPlanner>) -> Vec<CaseResult> {
    let mut out = vec![
        feasible_case("feasible_2d_narrow_gap", make, BoxWorld::wall_with_gap(), &START_2D, &GOAL_2D),
        feasible_case("feasible_7d_joint_boxes", make, BoxWorld::joint_space_7d(), &START_7D, &GOAL_7D),
        expect_status(
            "invalid_start_in_wall",
            make,
            BoxWorld::wall_with_gap(),
            &[5.0, 1.0],
            &GOAL_2D,
            PlannerStatus::InvalidStart,
        ),
        expect_status(
            "invalid_start_out_of_bounds",
            make,
            BoxWorld::wall_with_gap(),
            &[-1.0, 1.0],
            &GOAL_2D,
            PlannerStatus::InvalidStart,
        ),
        expect_status(
            "invalid_goal_in_wall",
            make,
            BoxWorld::wall_with_gap(),
            &START_2D,
            &[5.0, 5.0],
            PlannerStatus::InvalidGoal,
        ),
    ];

    out.push(case("unreachable_goal_not_exact", || {
        let mut w = BoxWorld::walled_in_goal();
        let mut p = make(7);
        let term = Termination {
            time_limit: Some(Duration::from_secs(20)),
            max_restarts: Some(2),
            max_iterations: Some(300),
            stop: None,
        };
        match guarded(p.as_mut(), &mut w, &START_2D, &ENCLOSED_GOAL_2D, &term) {
            Err(e) => (None, Err(e)),
            Ok(o) if o.status == PlannerStatus::Exact => {
                (Some(o.status), Err(format!("an enclosed goal was reported {}", o.status)))
            }
            Ok(o) if o.status == PlannerStatus::Infeasible => {
                let straight = o.path.len() == 2
                    && o.path.state(0) == START_2D.as_slice()
                    && o.path.state(1) == ENCLOSED_GOAL_2D.as_slice();
                if straight {
                    (Some(o.status), Ok(format!("infeasible after {} restarts, straight-line path", o.restarts)))
                } else {
                    (Some(o.status), Err(format!("infeasible, but the path is not [start, goal]: {:?}", o.path)))
                }
            }
            Ok(o) => (Some(o.status), Ok(format!("reported {} (not exact)", o.status))),
        }
    }));

    out.push(case("same_seed_same_path", || {
        // Determinism is promised for runs that no time limit cuts short: a
        // planner that splits its time over its restarts (OMPL) gets 20 s
        // per attempt here, so a loaded machine (measured: 4 jobs on 2
        // cores) cannot turn a 1 s attempt into a timeout and another path.
        let term = Termination { time_limit: Some(Duration::from_secs(60)), max_restarts: Some(3), max_iterations: None, stop: None };
        let solve = |seed: u64, reseed: Option<u64>| {
            let mut w = BoxWorld::wall_with_gap();
            let mut p = make(seed);
            if let Some(s) = reseed {
                p.set_seed(s);
            }
            guarded(p.as_mut(), &mut w, &START_2D, &GOAL_2D, &term)
        };
        let (a, b, c) = match (solve(42, None), solve(42, None), solve(5, Some(42))) {
            (Ok(a), Ok(b), Ok(c)) => (a, b, c),
            (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => return (None, Err(e)),
        };
        if a.status != PlannerStatus::Exact {
            return (Some(a.status), Err(format!("expected an exact solution, got {}", a.status)));
        }
        if a.status != b.status || a.path != b.path {
            return (Some(b.status), Err("two fresh planners with seed 42 returned different paths".into()));
        }
        if c.status != a.status || c.path != a.path {
            return (Some(c.status), Err("set_seed(42) on a planner made with seed 5 did not reproduce seed 42's path".into()));
        }
        (Some(a.status), Ok(format!("identical {}-state paths; set_seed reproduces them", a.path.len())))
    }));

    out.push(case("time_limit_honoured", || {
        let mut w = BoxWorld::walled_in_goal();
        let mut p = make(7);
        let limit = Duration::from_millis(200);
        let term = Termination { time_limit: Some(limit), ..Termination::default() };
        let t = Instant::now();
        let r = guarded(p.as_mut(), &mut w, &START_2D, &ENCLOSED_GOAL_2D, &term);
        let took = t.elapsed();
        match r {
            Err(e) => (None, Err(e)),
            Ok(o) if !matches!(o.status, PlannerStatus::Timeout | PlannerStatus::Infeasible) => {
                (Some(o.status), Err(format!("expected timeout or infeasible, got {}", o.status)))
            }
            // Generous: this only catches a planner that ignores the clock.
            Ok(o) if took > limit + Duration::from_secs(3) => {
                (Some(o.status), Err(format!("a {limit:?} limit returned after {took:?}")))
            }
            Ok(o) => (Some(o.status), Ok(format!("{} after {took:.2?} (limit {limit:?})", o.status))),
        }
    }));

    out.push(case("stop_flag_preset", || {
        let flag = AtomicBool::new(true);
        let mut w = BoxWorld::walled_in_goal();
        let mut p = make(7);
        let term = Termination { max_restarts: Some(1000), ..Termination::default() }.with_stop(&flag);
        let term = Termination { time_limit: Some(Duration::from_secs(20)), ..term };
        match guarded(p.as_mut(), &mut w, &START_2D, &ENCLOSED_GOAL_2D, &term) {
            Err(e) => (None, Err(e)),
            Ok(o) if o.status == PlannerStatus::Stopped => (Some(o.status), Ok("stopped".into())),
            Ok(o) => (Some(o.status), Err(format!("a raised stop flag gave {}", o.status))),
        }
    }));

    out.push(case("stop_flag_raised_mid_solve", || {
        let flag = AtomicBool::new(false);
        let mut w = RaiseStopAfter { inner: BoxWorld::walled_in_goal(), flag: &flag, after: 500, calls: 0 };
        let mut p = make(7);
        let term = Termination { max_restarts: Some(100_000), time_limit: Some(Duration::from_secs(20)), ..Termination::default() }
            .with_stop(&flag);
        match guarded(p.as_mut(), &mut w, &START_2D, &ENCLOSED_GOAL_2D, &term) {
            Err(e) => (None, Err(e)),
            Ok(o) if o.status == PlannerStatus::Stopped => {
                (Some(o.status), Ok(format!("stopped after {} state checks (flag raised after 500)", w.calls)))
            }
            Ok(o) => (Some(o.status), Err(format!("the stop flag raised mid-solve gave {}", o.status))),
        }
    }));

    quiet_deliberate_panics();
    for (name, on) in [("panicking_checker_at_start", PanicOn::FirstCall), ("panicking_checker_mid_solve", PanicOn::SecondMotion)] {
        out.push(case(name, || {
            let mut w = PanicAfter { inner: BoxWorld::wall_with_gap(), on, calls: 0, motions: 0 };
            let mut p = make(7);
            let term = Termination { time_limit: Some(Duration::from_secs(20)), max_restarts: Some(5), ..Termination::default() };
            match guarded(p.as_mut(), &mut w, &START_2D, &GOAL_2D, &term) {
                Err(e) => (None, Err(e)),
                Ok(o) if o.status == PlannerStatus::Crash => {
                    (Some(o.status), Ok(format!("crash reported: {}", o.message.as_deref().unwrap_or("(no message)"))))
                }
                Ok(o) => (Some(o.status), Err(format!("a panicking validity checker gave {}", o.status))),
            }
        }));
    }
    out
}

/// A plain-text table of results.
pub fn format_results(results: &[CaseResult]) -> String {
    let mut s = String::new();
    for r in results {
        s.push_str(&format!(
            "{} {:<30} {:>10} {:>9.1?}  {}\n",
            if r.passed { "PASS" } else { "FAIL" },
            r.name,
            r.status.map_or("-", |st| st.as_str()),
            r.elapsed,
            r.detail
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_box_test_agrees_with_sampling() {
        let b = Aabb::new(&[4.5, 0.0], &[5.5, 8.0]);
        assert!(b.intersects_segment(&[1.0, 1.0], &[9.0, 1.0]));
        assert!(!b.intersects_segment(&[1.0, 9.0], &[9.0, 9.0]));
        // Clips the corner (5.5, 8.0) by a hair.
        assert!(b.intersects_segment(&[5.0, 8.5], &[6.0, 7.5]));
        assert!(!b.intersects_segment(&[5.0, 8.5 + 1e-6], &[6.0, 7.5 + 1e-6]));
    }

    #[test]
    fn queries_are_valid_and_not_trivial() {
        for (w, s, g) in [
            (BoxWorld::wall_with_gap(), START_2D.to_vec(), GOAL_2D.to_vec()),
            (BoxWorld::walled_in_goal(), START_2D.to_vec(), ENCLOSED_GOAL_2D.to_vec()),
            (BoxWorld::joint_space_7d(), START_7D.to_vec(), GOAL_7D.to_vec()),
        ] {
            assert!(w.valid(&s) && w.valid(&g));
            assert!(!w.check_motion_free(&s, &g));
        }
    }
}

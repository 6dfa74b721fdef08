//! `metatamp bench motion`: seeded reach queries on the tabletop scene, run
//! through several motion planners side by side, plus micro-measurements of
//! the kinematic hot paths (FK, full collision check, IK).
//!
//! Why it is built this way:
//! - Queries are generated once, from `seed` alone (each query from its own
//!   sub-seed), so two runs, or two planners, see exactly the same problems.
//! - Planners run in alternation (query 1 planner A, query 1 planner B,
//!   query 2 A, ...) so that slow drift of the machine (thermal, other load)
//!   hits every planner alike; each planner is cleared and reseeded from the
//!   query's seed before each query, so a per-query status is reproducible.
//! - A planner's `Exact` is not trusted: the path is re-validated at a
//!   resolution [`REVALIDATION_REFINEMENT`] times finer than planning, and its
//!   end points are compared with the query's. Only a path that passes counts
//!   as a success; one that does not is counted as a re-validation failure.
//! - Some queries are infeasible *by construction* (see [`QueryClass`]), so
//!   that a planner that claims success on them is caught, and the time a
//!   planner takes to give up is measured.
//!
//! Timing uses `std::time::Instant` around the call being measured; nothing
//! here asserts on time (benchmarks are not timed tests).

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use metatamp_plugin_api::{MotionPlanner, Path, PlannerStatus, PlanningProblem, Termination};
use metatamp_world::SeededRng;
use metatamp_world::collision::CollisionChecker;
use metatamp_world::geometry::parry::GeometryError;
use metatamp_world::geometry::{Iso3, Vec3};
use metatamp_tamp::search::MotionCheckKind;
use metatamp_world::motion::{ArmSpace, MotionCheck, random_valid_config, validate_path};
use metatamp_world::robot::{IkOptions, IkSolver, Robot};
use metatamp_world::scene::{GOAL_TABLE, ObjectKind, START_TABLE, Scene, SceneObject, Table, WorldState};

/// Re-validation checks paths this many times finer than planning did.
pub const REVALIDATION_REFINEMENT: f64 = 16.0;

/// Dense re-validation: at most this far (m) between checked states, for
/// every point of the arm and the held object
/// ([`CollisionChecker::displacement_bound`]).
pub const DENSE_STEP_M: f64 = 1e-3;

/// Shoulder angle (joint 2, `q[1]`, radians from vertical) at which the
/// [cage ring](cage_ring_tables) blocks the upper arm. See [`QueryClass::Disconnected`].
pub const CAGE_SHOULDER_ANGLE: f64 = 1.2;
/// Every configuration with `|q[1] − CAGE_SHOULDER_ANGLE| ≤ CAGE_BAND` collides
/// with the ring (checked by the `bench_motion` tests on random samples); the
/// band is far wider than any planning resolution, so no discretely checked
/// motion can step over it.
pub const CAGE_BAND: f64 = 0.15;
/// Distance along the upper arm, from the shoulder joint, of the point the
/// ring passes through (on link 3's capsule axis, radius 0.07).
pub const CAGE_ARM_POINT: f64 = 0.3;
/// Height of the shoulder joint (joint 2) above the base of the bundled iiwa14.
const SHOULDER_Z: f64 = 0.36;
pub const CAGE_SEGMENTS: usize = 16;
/// Cross-section of each ring segment (m).
const CAGE_THICKNESS: f64 = 0.03;

/// Attempts (IK targets) per query end before generation gives up.
const GENERATION_ATTEMPTS: usize = 500;

/// What is wrong with a benchmark run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BenchError {
    #[error("bench setting `{what}` is invalid: {reason}")]
    BadConfig { what: &'static str, reason: String },
    #[error("no planners to benchmark: give at least one --planner")]
    NoPlanners,
    #[error("the benchmark scene cannot be built: {0}")]
    Scene(#[from] GeometryError),
    #[error(
        "query {index} ({class}): no usable {end} found in {attempts} attempts; try another --seed \
         (this is a bug in the query generator if it happens for every seed)"
    )]
    QueryGeneration { index: usize, class: QueryClass, end: &'static str, attempts: usize },
}

/// Settings of one `bench motion` run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchConfig {
    /// Number of queries (all classes together).
    pub queries: usize,
    pub seed: u64,
    /// Per-query planning time limit (s).
    pub time_limit_s: f64,
    /// Planning resolution (joint-space distance between checked states).
    pub resolution: f64,
    /// Samples for each micro-measurement (at least 1000 for the report).
    pub micro_samples: usize,
    /// The motion checks every planner runs under, side by side (default:
    /// certified and discrete).
    #[serde(default = "default_checks")]
    pub checks: Vec<MotionCheckKind>,
    /// The certified check's tolerance (m).
    #[serde(default = "default_tolerance")]
    pub certified_tolerance: f64,
}

fn default_checks() -> Vec<MotionCheckKind> {
    vec![MotionCheckKind::Certified, MotionCheckKind::Discrete]
}

fn default_tolerance() -> f64 {
    metatamp_world::collision::DEFAULT_CERTIFIED_TOLERANCE
}

impl BenchConfig {
    /// The [`MotionCheck`] of kind `kind` at this configuration's settings.
    pub fn motion_check(&self, kind: MotionCheckKind) -> MotionCheck {
        MotionCheck::new(kind == MotionCheckKind::Certified, self.certified_tolerance, self.resolution)
    }
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig { queries: 200, seed: 0, time_limit_s: 2.0, resolution: 0.02, micro_samples: 2000, checks: default_checks(), certified_tolerance: default_tolerance() }
    }
}

impl BenchConfig {
    pub fn validate(&self) -> Result<(), BenchError> {
        let bad = |what, reason: String| Err(BenchError::BadConfig { what, reason });
        if self.queries == 0 {
            return bad("queries", "must be at least 1".into());
        }
        if let Err(e) = metatamp_tamp::search::time_limit(self.time_limit_s, "--time-limit") {
            return bad("time-limit", e);
        }
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return bad("resolution", format!("must be a positive joint-space distance, got {}", self.resolution));
        }
        if self.checks.is_empty() {
            return bad("motion-check", "give at least one".into());
        }
        if !(self.certified_tolerance > 0.0 && self.certified_tolerance <= 1e-3) {
            return bad("certified-tolerance", format!("must be in (0, 0.001] m, got {}", self.certified_tolerance));
        }
        if self.resolution >= CAGE_BAND {
            return bad(
                "resolution",
                format!("must be below {CAGE_BAND} (the cage band), or disconnected queries could be stepped over"),
            );
        }
        Ok(())
    }
}

/// How a query was built, and what the right answer is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QueryClass {
    /// Start and goal are valid IK solutions in the same scene. Expected
    /// solvable (not proved: connectivity is not checked).
    Feasible,
    /// The goal is an IK solution whose gripper sits inside a solid object:
    /// the configuration collides, the planner must report `InvalidGoal`.
    InvalidGoal,
    /// The goal target lies outside the arm's workspace: IK must fail, no
    /// planner is run (counted as an IK failure).
    Unreachable,
    /// Start and goal are both valid but lie in different connected
    /// components of the free space, so no path exists. Construction: a
    /// closed horizontal ring of boxes around the robot (the "cage", see
    /// [`cage_ring_tables`]) passes through the upper arm's axis whenever the
    /// shoulder angle `q[1]` is [`CAGE_SHOULDER_ANGLE`], whatever the other
    /// joints, and every configuration within [`CAGE_BAND`] of it collides.
    /// Any continuous path from `q[1] < angle − band` to `q[1] > angle + band`
    /// passes through that band (intermediate value theorem), so a start below
    /// and a goal above are disconnected. (A cage around a region of the
    /// workspace does not work for a fixed-base arm: the gripper inside a
    /// closed cage leaves no way for the arm to reach it, so no such goal is
    /// valid; the obstacle must cut configuration space, not the workspace.)
    Disconnected,
}

impl QueryClass {
    pub const ALL: [QueryClass; 4] =
        [QueryClass::Feasible, QueryClass::InvalidGoal, QueryClass::Unreachable, QueryClass::Disconnected];
    pub fn as_str(self) -> &'static str {
        match self {
            QueryClass::Feasible => "feasible",
            QueryClass::InvalidGoal => "invalid_goal",
            QueryClass::Unreachable => "unreachable",
            QueryClass::Disconnected => "disconnected",
        }
    }
    pub fn is_feasible(self) -> bool {
        self == QueryClass::Feasible
    }
    /// Class of query `i`: a fixed pattern of ten, 70% feasible and 10% of
    /// each infeasible class, so that even a short run has every class.
    pub fn of_index(i: usize) -> QueryClass {
        const PATTERN: [QueryClass; 10] = [
            QueryClass::Feasible,
            QueryClass::InvalidGoal,
            QueryClass::Feasible,
            QueryClass::Disconnected,
            QueryClass::Unreachable,
            QueryClass::Feasible,
            QueryClass::Feasible,
            QueryClass::Feasible,
            QueryClass::Feasible,
            QueryClass::Feasible,
        ];
        PATTERN[i % PATTERN.len()]
    }
}

impl std::fmt::Display for QueryClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Which scene a query is planned in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchScene {
    /// The tabletop with [`bench_objects`] on the start table.
    Tabletop,
    /// The same plus the cage ring ([`cage_ring_tables`]).
    Caged,
}

/// One reach query. `goal` is `None` for [`QueryClass::Unreachable`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionQuery {
    pub index: usize,
    pub class: QueryClass,
    pub scene: BenchScene,
    /// Seeds the query's generation and every planner's solve of it.
    pub seed: u64,
    pub start: Vec<f64>,
    pub goal: Option<Vec<f64>>,
    /// How the start was made, in words.
    pub start_target: String,
    /// How the goal was made, in words ("top-down above cylinder_1").
    pub goal_target: String,
    /// Goal tool pose `[x, y, z, qx, qy, qz, qw]` (none for a sampled goal).
    pub goal_pose: Option<[f64; 7]>,
}

/// A query set and how long making it took.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuerySet {
    pub queries: Vec<MotionQuery>,
    /// IK calls made for unreachable targets, and how many failed (all, if
    /// the construction is right), with their median time.
    pub unreachable_ik_calls: usize,
    pub unreachable_ik_failures: usize,
    /// `None` when there were no unreachable queries.
    pub unreachable_ik_median_us: Option<f64>,
}

/// One planner on one query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QueryRun {
    pub query: usize,
    pub class: QueryClass,
    pub planner: String,
    /// The motion check the planner ran under.
    pub check: MotionCheckKind,
    /// The planner's status (`exact`, `invalid goal`, `timeout`, ...).
    pub status: String,
    /// `Exact` and the path passed both re-validations and starts/ends at the query's ends.
    pub success: bool,
    /// `Some(reason)` when an `Exact` path failed re-validation at
    /// 1/[`REVALIDATION_REFINEMENT`] of the planning resolution.
    pub revalidation_error: Option<String>,
    /// `Some(reason)` when an `Exact` path failed dense re-validation
    /// ([`DENSE_STEP_M`] between checked states for every point of the arm).
    #[serde(default)]
    pub dense_error: Option<String>,
    /// States the dense re-validation checked.
    #[serde(default)]
    pub dense_states: u64,
    pub time_ms: f64,
    /// CPU time of the planning thread over the same span (ms): what the
    /// query cost, without the time the thread waited for a core (on a
    /// loaded machine a preemption adds a scheduler slice, 10–30 ms, to
    /// `time_ms` of whichever query it falls in).
    #[serde(default)]
    pub cpu_ms: f64,
    pub validity_checks: u64,
    pub iterations: u64,
    pub path_states: usize,
    pub path_length: f64,
    pub message: Option<String>,
}

/// One planner over one query class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassSummary {
    pub planner: String,
    pub check: MotionCheckKind,
    pub class: QueryClass,
    pub queries: usize,
    pub exact: usize,
    /// Exact and re-validated.
    pub successes: usize,
    pub success_rate: f64,
    pub revalidation_failures: usize,
    /// Exact paths that failed dense re-validation.
    #[serde(default)]
    pub dense_failures: usize,
    /// Over all queries of the class (for infeasible classes: time to give up).
    pub median_ms: f64,
    pub p90_ms: f64,
    /// Over successful queries only (`None` if none).
    pub median_success_ms: Option<f64>,
    pub mean_validity_checks: f64,
    /// Planner-reported iterations (tree extensions) per query.
    pub mean_iterations: f64,
    /// Status name → count.
    pub statuses: BTreeMap<String, usize>,
}

/// Micro-measurements of the kinematic hot paths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MicroBench {
    pub samples: usize,
    /// `Robot::link_poses` on random in-limit configurations.
    pub fk_median_us: f64,
    pub fk_p90_us: f64,
    /// `CollisionChecker::is_valid` (FK + broad + narrow phase) on random
    /// in-limit configurations of the tabletop scene.
    pub collision_median_us: f64,
    pub collision_p90_us: f64,
    /// Fraction of those configurations that were valid.
    pub collision_valid_fraction: f64,
    /// `IkSolver::solve` (default options, random first guess) on tool poses
    /// of random valid configurations (reachable by construction).
    pub ik_median_us: f64,
    pub ik_p90_us: f64,
    pub ik_success_rate: f64,
    pub ik_mean_attempts: f64,
    pub ik_mean_iterations: f64,
}

/// Everything `bench motion` measured (what `--json` writes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionBenchReport {
    pub config: BenchConfig,
    pub planners: Vec<String>,
    pub queries: QuerySet,
    pub runs: Vec<QueryRun>,
    pub summaries: Vec<ClassSummary>,
    pub micro: MicroBench,
    /// How the disconnected queries are built, in words.
    pub disconnected_construction: String,
}

/// Objects on the start table: two cylinders, a bowl and a vase, sized for
/// the bundled gripper.
pub fn bench_objects() -> Vec<SceneObject> {
    let cyl = |name: &str, radius, height| SceneObject { name: name.into(), kind: ObjectKind::Cylinder { radius, height } };
    vec![
        cyl("cylinder_1", 0.025, 0.15),
        SceneObject { name: "bowl_2".into(), kind: ObjectKind::Bowl { radius: 0.07, height: 0.06, thickness: 0.01 } },
        SceneObject {
            name: "vase_3".into(),
            kind: ObjectKind::Vase {
                body_radius: 0.045,
                body_height: 0.12,
                neck_radius: 0.025,
                neck_height: 0.04,
                lip_radius: 0.035,
                lip_height: 0.015,
                thickness: 0.005,
            },
        },
        cyl("cylinder_4", 0.028, 0.12),
    ]
}

/// The ring of [`CAGE_SEGMENTS`] boxes around the robot (as tables, which are
/// boxes the checker tests every arm link against). It is a regular polygon
/// through the circle traced by the point [`CAGE_ARM_POINT`] along the upper
/// arm when `q[1] = CAGE_SHOULDER_ANGLE`; the polygon's sides stay within
/// 6 mm of that circle, inside each box's 3 cm cross-section.
pub fn cage_ring_tables() -> Vec<Table> {
    let radius = CAGE_ARM_POINT * CAGE_SHOULDER_ANGLE.sin();
    let z = SHOULDER_Z + CAGE_ARM_POINT * CAGE_SHOULDER_ANGLE.cos();
    let half_angle = PI / CAGE_SEGMENTS as f64;
    // Tangential half length reaching the polygon's corners, plus overlap.
    let half_length = radius * half_angle.tan() + 0.5 * CAGE_THICKNESS;
    // Centre the box on the circle at each side's middle: the chord's middle
    // lies inside by r(1 − cos), which the thickness absorbs.
    (0..CAGE_SEGMENTS)
        .map(|i| {
            let yaw = (2 * i) as f64 * half_angle;
            let c = Vec3::new(radius * yaw.cos(), radius * yaw.sin(), z + 0.5 * CAGE_THICKNESS);
            Table {
                name: format!("cage_{i}"),
                pose: Iso3::new(c, Vec3::new(0.0, 0.0, yaw)),
                half_extents: [0.5 * CAGE_THICKNESS, half_length],
                height: CAGE_THICKNESS,
            }
        })
        .collect()
}

/// The benchmark scenes: tabletop with [`bench_objects`], and that plus the cage.
pub fn bench_scene(which: BenchScene) -> Scene {
    let mut scene = Scene::tabletop(bench_objects());
    if which == BenchScene::Caged {
        scene.tables.extend(cage_ring_tables());
    }
    scene
}

/// A checker posed at the scene's initial state (objects on the start table).
pub fn bench_checker(which: BenchScene) -> Result<(CollisionChecker, WorldState), GeometryError> {
    let scene = bench_scene(which);
    let state = scene.initial_state();
    let mut checker = CollisionChecker::new(&scene)?;
    checker.set_state(&state);
    Ok((checker, state))
}

/// The tool pointing straight down at `p`, turned by `yaw` about +Z.
fn top_down(p: Vec3, yaw: f64) -> Iso3 {
    Iso3::translation(p.x, p.y, p.z) * Iso3::rotation(Vec3::new(0.0, 0.0, yaw)) * Iso3::rotation(Vec3::new(PI, 0.0, 0.0))
}

/// The tool horizontal at `p`, approaching along yaw `approach`, fingers
/// closing horizontally.
fn side(p: Vec3, approach: f64) -> Iso3 {
    let d = Vec3::new(approach.cos(), approach.sin(), 0.0);
    let t = Vec3::new(-approach.sin(), approach.cos(), 0.0);
    let rot = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[t.cross(&d), t, d]));
    Iso3::from_parts(p.into(), nalgebra::UnitQuaternion::from_rotation_matrix(&rot))
}

fn pose_array(p: &Iso3) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

/// A random reach target over the scene: top-down above an object, a side
/// pose beside the objects, top-down between two objects, or top-down or
/// side over either table. Returns (pose, description).
fn reach_target(scene: &Scene, state: &WorldState, rng: &mut SeededRng) -> (Iso3, String) {
    let n = scene.objects.len();
    let yaw = rng.random_range(-PI..PI);
    match rng.random_range(0..5u32) {
        0 if n > 0 => {
            let i = rng.random_range(0..n);
            let o = &scene.objects[i];
            let p = state.object_poses[i].translation.vector + Vec3::new(0.0, 0.0, o.kind.height() + rng.random_range(0.03..0.15));
            (top_down(p, yaw), format!("top-down above {}", o.name))
        }
        1 if n > 0 => {
            let i = rng.random_range(0..n);
            let o = &scene.objects[i];
            let c = state.object_poses[i].translation.vector;
            // Beside the object, on the side facing the base or tangentially.
            let radial = c.y.atan2(c.x);
            let around = radial + PI + rng.random_range(-1.2..1.2);
            let r = o.kind.footprint_radius() + rng.random_range(0.06..0.12);
            let p = c + Vec3::new(r * around.cos(), r * around.sin(), rng.random_range(0.06..0.16));
            (side(p, radial + rng.random_range(-0.4..0.4)), format!("side beside {}", o.name))
        }
        2 if n > 1 => {
            let i = rng.random_range(0..n);
            let j = (i + rng.random_range(1..n)) % n;
            let mid = 0.5 * (state.object_poses[i].translation.vector + state.object_poses[j].translation.vector);
            let h = scene.objects[i].kind.height().max(scene.objects[j].kind.height());
            let p = mid + Vec3::new(0.0, 0.0, h + rng.random_range(0.03..0.12));
            (top_down(p, yaw), format!("top-down between {} and {}", scene.objects[i].name, scene.objects[j].name))
        }
        k => {
            let ti = if rng.random_bool(0.5) { START_TABLE } else { GOAL_TABLE };
            let t = &scene.tables[ti];
            let x = rng.random_range(-t.half_extents[0]..t.half_extents[0]);
            let y = rng.random_range(-t.half_extents[1]..t.half_extents[1]);
            let on = t.place(x, y, 0.0).translation.vector;
            if k == 3 {
                let p = on + Vec3::new(0.0, 0.0, rng.random_range(0.05..0.35));
                (top_down(p, yaw), format!("top-down over table {}", t.name))
            } else {
                let p = on + Vec3::new(0.0, 0.0, rng.random_range(0.08..0.3));
                (side(p, on.y.atan2(on.x) + rng.random_range(-0.4..0.4)), format!("side over table {}", t.name))
            }
        }
    }
}

/// Splits the run seed into query `i`'s seed (splitmix64 of both).
pub fn query_seed(seed: u64, i: usize) -> u64 {
    let mut z = seed ^ (i as u64).wrapping_add(1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

struct Generator {
    scene: Scene,
    state: WorldState,
    checker: CollisionChecker,
    caged: CollisionChecker,
    ik: IkSolver,
    opts: IkOptions,
}

impl Generator {
    fn new() -> Result<Generator, GeometryError> {
        let (checker, state) = bench_checker(BenchScene::Tabletop)?;
        let (caged, _) = bench_checker(BenchScene::Caged)?;
        let scene = bench_scene(BenchScene::Tabletop);
        let ik = IkSolver::new(&scene.robot);
        Ok(Generator { scene, state, checker, caged, ik, opts: IkOptions::default() })
    }

    /// A valid IK solution to a random reach target for which `accept` holds.
    fn reach(
        &mut self,
        rng: &mut SeededRng,
        caged: bool,
        accept: impl Fn(&[f64]) -> bool,
    ) -> Option<(Vec<f64>, Iso3, String)> {
        for _ in 0..GENERATION_ATTEMPTS {
            let (target, what) = reach_target(&self.scene, &self.state, rng);
            let Some(q) = self.ik.solve(&self.scene.robot, &target, &self.opts, None, rng) else { continue };
            let q = q.to_vec();
            let checker = if caged { &mut self.caged } else { &mut self.checker };
            if accept(&q) && checker.is_valid(&q) {
                return Some((q, target, what));
            }
        }
        None
    }

    /// A valid configuration of the caged scene with `q[1]` uniform in
    /// `[q1_lo, q1_hi)` and the other joints uniform within their limits.
    fn sample_caged(&mut self, rng: &mut SeededRng, q1_lo: f64, q1_hi: f64) -> Option<Vec<f64>> {
        let robot = self.scene.robot.clone();
        let (lo, hi) = (robot.lower_limits(), robot.upper_limits());
        let mut g = vec![0.0; robot.dof()];
        for _ in 0..GENERATION_ATTEMPTS * 20 {
            for (j, v) in g.iter_mut().enumerate() {
                *v = rng.random_range(lo[j]..hi[j]);
            }
            g[1] = rng.random_range(q1_lo..q1_hi);
            if self.caged.is_valid(&g) {
                return Some(g);
            }
        }
        None
    }

    fn query(&mut self, index: usize, seed: u64, unreachable_us: &mut Vec<f64>) -> Result<(MotionQuery, bool), BenchError> {
        let class = QueryClass::of_index(index);
        let mut rng = SeededRng::seed_from_u64(seed);
        let fail = |end| BenchError::QueryGeneration { index, class, end, attempts: GENERATION_ATTEMPTS };
        let caged = class == QueryClass::Disconnected;
        let below = |q: &[f64]| q[1].abs() < CAGE_SHOULDER_ANGLE - CAGE_BAND - 0.05;
        let (start, start_target) = if caged {
            // Most reach targets need the shoulder near or past the cage
            // angle; fall back to a sampled configuration below the cage.
            match self.reach(&mut rng, true, below) {
                Some((q, _, what)) => (q, what),
                None => {
                    let top = CAGE_SHOULDER_ANGLE - CAGE_BAND - 0.05;
                    let q = self.sample_caged(&mut rng, -top, top).ok_or_else(|| fail("start below the cage"))?;
                    (q, format!("random valid configuration with |q[1]| < {top:.2} (below the cage)"))
                }
            }
        } else {
            let (q, _, what) = self.reach(&mut rng, false, |_| true).ok_or_else(|| fail("start"))?;
            (q, what)
        };
        let mut q = MotionQuery {
            index,
            class,
            scene: if caged { BenchScene::Caged } else { BenchScene::Tabletop },
            seed,
            start,
            start_target,
            goal: None,
            goal_target: String::new(),
            goal_pose: None,
        };
        let mut ik_failed = false;
        match class {
            QueryClass::Feasible => {
                let start = q.start.clone();
                let far_enough = move |g: &[f64]| metatamp_plugin_api::distance(&start, g) > 0.1;
                let (g, pose, what) = self.reach(&mut rng, false, far_enough).ok_or_else(|| fail("goal"))?;
                (q.goal, q.goal_pose, q.goal_target) = (Some(g), Some(pose_array(&pose)), what);
            }
            QueryClass::InvalidGoal => {
                // The tool point low inside a solid object (a cylinder or the
                // vase's body): the palm and fingers overlap it.
                let solid: Vec<usize> = (0..self.scene.objects.len())
                    .filter(|&i| matches!(self.scene.objects[i].kind, ObjectKind::Cylinder { .. } | ObjectKind::Vase { .. }))
                    .collect();
                let mut found = None;
                for _ in 0..GENERATION_ATTEMPTS {
                    let i = solid[rng.random_range(0..solid.len())];
                    let h = match self.scene.objects[i].kind {
                        ObjectKind::Vase { body_height, .. } => body_height,
                        ref k => k.height(),
                    };
                    let p = self.state.object_poses[i].translation.vector + Vec3::new(0.0, 0.0, rng.random_range(0.2..0.4) * h);
                    let target = top_down(p, rng.random_range(-PI..PI));
                    let Some(g) = self.ik.solve(&self.scene.robot, &target, &self.opts, None, &mut rng) else { continue };
                    let g = g.to_vec();
                    if self.checker.first_collision(&g).is_some() {
                        found = Some((g, target, format!("tool inside {}", self.scene.objects[i].name)));
                        break;
                    }
                }
                let (g, pose, what) = found.ok_or_else(|| fail("colliding goal"))?;
                (q.goal, q.goal_pose, q.goal_target) = (Some(g), Some(pose_array(&pose)), what);
            }
            QueryClass::Unreachable => {
                // 1.5–2.5 m from the base: the iiwa14 with its gripper reaches ~1.3 m.
                let d = rng.random_range(1.5..2.5);
                let a = rng.random_range(-PI..PI);
                let p = Vec3::new(d * a.cos(), d * a.sin(), rng.random_range(0.0..0.6));
                let target = top_down(p, rng.random_range(-PI..PI));
                let t0 = Instant::now();
                let solved = self.ik.solve(&self.scene.robot, &target, &self.opts, None, &mut rng).map(<[f64]>::to_vec);
                unreachable_us.push(t0.elapsed().as_secs_f64() * 1e6);
                ik_failed = solved.is_none();
                q.goal = solved;
                q.goal_pose = Some(pose_array(&target));
                q.goal_target = format!("top-down {d:.2} m from the base (outside the workspace)");
            }
            QueryClass::Disconnected => {
                // A valid configuration beyond the cage band, sampled directly
                // (the other joints uniform within their limits).
                let top = self.scene.robot.upper_limits()[1];
                let g = self.sample_caged(&mut rng, CAGE_SHOULDER_ANGLE + CAGE_BAND + 0.05, top).ok_or_else(|| fail("goal beyond the cage"))?;
                q.goal = Some(g);
                q.goal_target = format!("random valid configuration with q[1] > {CAGE_SHOULDER_ANGLE} + {CAGE_BAND} (beyond the cage)");
            }
        }
        Ok((q, ik_failed))
    }
}

/// Generates the query set of `cfg` (depends on `queries` and `seed` only).
pub fn generate_queries(cfg: &BenchConfig) -> Result<QuerySet, BenchError> {
    cfg.validate()?;
    let mut g = Generator::new()?;
    let mut queries = Vec::with_capacity(cfg.queries);
    let mut us = Vec::new();
    let mut failures = 0;
    for i in 0..cfg.queries {
        let (q, ik_failed) = g.query(i, query_seed(cfg.seed, i), &mut us)?;
        failures += ik_failed as usize;
        queries.push(q);
    }
    let calls = us.len();
    Ok(QuerySet {
        queries,
        unreachable_ik_calls: calls,
        unreachable_ik_failures: failures,
        unreachable_ik_median_us: percentile(&mut us, 0.5),
    })
}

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
fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer for the duration of the call.
    if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}

/// Runs one planner on one query and re-validates its answer.
fn run_one(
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

fn us_since(t0: Instant) -> f64 {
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

/// The whole benchmark: queries, planner runs, summaries, micro-measurements.
pub fn run_motion_bench(
    cfg: &BenchConfig,
    planners: &mut [(String, Box<dyn MotionPlanner>)],
    progress: &dyn Fn(usize, usize),
) -> Result<MotionBenchReport, BenchError> {
    cfg.validate()?;
    if planners.is_empty() {
        return Err(BenchError::NoPlanners);
    }
    let set = generate_queries(cfg)?;
    let runs = run_queries(cfg, &set, planners, progress)?;
    let names: Vec<String> = planners.iter().map(|(n, _)| n.clone()).collect();
    let summaries = summarise(&names, &runs);
    let micro = micro_bench(cfg.micro_samples, cfg.seed)?;
    Ok(MotionBenchReport {
        config: cfg.clone(),
        planners: names,
        queries: set,
        runs,
        summaries,
        micro,
        disconnected_construction: format!(
            "a closed ring of {CAGE_SEGMENTS} boxes around the robot through the upper arm's axis at shoulder angle \
             q[1] = {CAGE_SHOULDER_ANGLE} rad; every configuration within {CAGE_BAND} rad of it collides, so starts \
             with |q[1]| < {} and goals with q[1] > {} are in different components",
            CAGE_SHOULDER_ANGLE - CAGE_BAND,
            CAGE_SHOULDER_ANGLE + CAGE_BAND
        ),
    })
}

/// The report as the table `bench motion` prints.
pub fn format_report(r: &MotionBenchReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let c = &r.config;
    let count = |k: QueryClass| r.queries.queries.iter().filter(|q| q.class == k).count();
    let _ = writeln!(
        s,
        "bench motion: {} queries (feasible {}, invalid goal {}, unreachable {}, disconnected {}), seed {}, time limit {} s, resolution {}, certified tolerance {} mm; every exact path re-validated at {} rad and densely ({} mm)",
        c.queries,
        count(QueryClass::Feasible),
        count(QueryClass::InvalidGoal),
        count(QueryClass::Unreachable),
        count(QueryClass::Disconnected),
        c.seed,
        c.time_limit_s,
        c.resolution,
        c.certified_tolerance * 1000.0,
        c.resolution / REVALIDATION_REFINEMENT,
        DENSE_STEP_M * 1000.0
    );
    let w = r.summaries.iter().map(|x| x.planner.len()).max().unwrap_or(0).max(7);
    let _ = writeln!(
        s,
        "{:<w$} {:<9} {:<13} {:>5} {:>9} {:>7} {:>7} {:>9} {:>9} {:>10} {:>9}  statuses",
        "planner", "check", "class", "n", "success", "reval!", "dense!", "med ms", "p90 ms", "checks/q", "iters/q"
    );
    for x in &r.summaries {
        let st: Vec<String> = x.statuses.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(
            s,
            "{:<w$} {:<9} {:<13} {:>5} {:>8.1}% {:>7} {:>7} {:>9.2} {:>9.2} {:>10.0} {:>9.1}  {}",
            x.planner,
            x.check.to_string(),
            x.class.as_str(),
            x.queries,
            100.0 * x.success_rate,
            x.revalidation_failures,
            x.dense_failures,
            x.median_ms,
            x.p90_ms,
            x.mean_validity_checks,
            x.mean_iterations,
            st.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "(success = exact and re-validated; reval! / dense! = exact paths that failed re-validation at 1/{} of the resolution / densely; checks/q = states checked; for infeasible classes the times are times to give up)",
        REVALIDATION_REFINEMENT
    );
    for p in &r.planners {
        let feasible = |check| r.summaries.iter().find(|x| &x.planner == p && x.check == check && x.class == QueryClass::Feasible);
        if let (Some(c), Some(d)) = (feasible(MotionCheckKind::Certified), feasible(MotionCheckKind::Discrete)) {
            let mean_ms = |check| {
                let ts: Vec<f64> = r.runs.iter().filter(|x| &x.planner == p && x.check == check && x.class == QueryClass::Feasible).map(|x| x.time_ms).collect();
                ts.iter().sum::<f64>() / ts.len().max(1) as f64
            };
            let mean_cpu = |check| {
                let ts: Vec<f64> = r.runs.iter().filter(|x| &x.planner == p && x.check == check && x.class == QueryClass::Feasible).map(|x| x.cpu_ms).collect();
                ts.iter().sum::<f64>() / ts.len().max(1) as f64
            };
            let (tc, td) = (mean_ms(MotionCheckKind::Certified), mean_ms(MotionCheckKind::Discrete));
            let (cc, cd) = (mean_cpu(MotionCheckKind::Certified), mean_cpu(MotionCheckKind::Discrete));
            let _ = writeln!(
                s,
                "{p}, feasible queries: certified / discrete = {:.2}× mean time ({tc:.2} / {td:.2} ms), {:.2}× mean CPU time ({cc:.2} / {cd:.2} ms), {:.2}× checks per query, {:.2}× median time",
                tc / td,
                cc / cd,
                c.mean_validity_checks / d.mean_validity_checks,
                c.median_ms / d.median_ms
            );
        }
    }
    let _ = writeln!(
        s,
        "unreachable targets: {}/{} IK failures (no planner run), IK median {} to give up",
        r.queries.unreachable_ik_failures,
        r.queries.unreachable_ik_calls,
        r.queries.unreachable_ik_median_us.map_or("-".to_string(), |v| format!("{v:.1} µs"))
    );
    let m = &r.micro;
    let _ = writeln!(s, "micro ({} samples each):", m.samples);
    let _ = writeln!(s, "  FK (link_poses)              median {:8.3} µs  p90 {:8.3} µs", m.fk_median_us, m.fk_p90_us);
    let _ = writeln!(
        s,
        "  FK + full collision check    median {:8.3} µs  p90 {:8.3} µs  ({:.1}% of random configs valid)",
        m.collision_median_us,
        m.collision_p90_us,
        100.0 * m.collision_valid_fraction
    );
    let _ = writeln!(
        s,
        "  IK (reachable targets)       median {:8.3} µs  p90 {:8.3} µs  success {:.2}%  ({:.2} attempts, {:.1} iterations on average)",
        m.ik_median_us,
        m.ik_p90_us,
        100.0 * m.ik_success_rate,
        m.ik_mean_attempts,
        m.ik_mean_iterations
    );
    s
}

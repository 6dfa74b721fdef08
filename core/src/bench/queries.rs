//! `bench motion`'s seeded queries by class (free, near contact, through an
//! obstacle, infeasible) and their generator.

use super::*;

/// Attempts (IK targets) per query end before generation gives up.
pub(super) const GENERATION_ATTEMPTS: usize = 500;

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

/// The tool pointing straight down at `p`, turned by `yaw` about +Z.
pub(super) fn top_down(p: Vec3, yaw: f64) -> Iso3 {
    Iso3::translation(p.x, p.y, p.z) * Iso3::rotation(Vec3::new(0.0, 0.0, yaw)) * Iso3::rotation(Vec3::new(PI, 0.0, 0.0))
}

/// The tool horizontal at `p`, approaching along yaw `approach`, fingers
/// closing horizontally.
pub(super) fn side(p: Vec3, approach: f64) -> Iso3 {
    let d = Vec3::new(approach.cos(), approach.sin(), 0.0);
    let t = Vec3::new(-approach.sin(), approach.cos(), 0.0);
    let rot = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[t.cross(&d), t, d]));
    Iso3::from_parts(p.into(), nalgebra::UnitQuaternion::from_rotation_matrix(&rot))
}

pub(super) fn pose_array(p: &Iso3) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

/// A random reach target over the scene: top-down above an object, a side
/// pose beside the objects, top-down between two objects, or top-down or
/// side over either table. Returns (pose, description).
pub(super) fn reach_target(scene: &Scene, state: &WorldState, rng: &mut SeededRng) -> (Iso3, String) {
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

pub(super) struct Generator {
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


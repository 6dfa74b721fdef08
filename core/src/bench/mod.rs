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

// `bench motion` in four rooms: the scenes (the tabletop and the cage ring),
// the seeded queries, running and re-validating them, and the report.
mod queries;
mod report;
mod run;
mod scenes;

pub use queries::*;
pub use report::*;
pub use run::*;
pub use scenes::*;

/// Re-validation checks paths this many times finer than planning did.
pub const REVALIDATION_REFINEMENT: f64 = 16.0;

/// Dense re-validation: at most this far (m) between checked states, for
/// every point of the arm and the held object
/// ([`CollisionChecker::displacement_bound`]).
pub const DENSE_STEP_M: f64 = 1e-3;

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


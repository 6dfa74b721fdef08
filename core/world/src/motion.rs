//! The arm's configuration space as planners see it, and an independent
//! check of the paths they return.
//!
//! [`ArmSpace`] is the [`SpaceInformation`] the core hands to motion-planner
//! plugins: joint-limit bounds, Euclidean joint-space distance, and validity
//! from a [`CollisionChecker`] posed at one [`crate::scene::WorldState`].
//! Motions are checked by a [`MotionCheck`]: certified by default
//! (conservative advancement, [`CollisionChecker::certify_motion`]: no state
//! of a segment is in collision, checked or not), or discretely as OMPL's
//! `DiscreteMotionValidator` at a stated joint-space resolution, end state
//! first, then midpoints by bisection so that a collision in the middle is
//! found early (kept for comparison: it can step over a thin contact).
//!
//! [`validate_path`] does not trust the planner (nor `ArmSpace`): it walks
//! every segment again with a caller-given check and says which segment
//! failed, where, and which bodies collided.

use metatamp_plugin_api::{Path, SpaceInformation, discrete_check_motion, discrete_steps, distance, interpolate};
use rand::RngExt;

use crate::SeededRng;
use crate::collision::{CollisionChecker, DEFAULT_CERTIFIED_TOLERANCE, Invalidity};

/// Default [`ArmSpace`] resolution: at most 0.02 rad of joint-space distance
/// between consecutive checked states (about 1.5 cm at the iiwa's wrist at
/// full reach).
pub const DEFAULT_RESOLUTION: f64 = 0.02;

/// How a straight joint-space segment is checked.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MotionCheck {
    /// Conservative advancement ([`CollisionChecker::certify_motion`]):
    /// every state of the segment is collision-free; a checked state closer
    /// than `tolerance` (m) to contact refuses the segment.
    Certified { tolerance: f64 },
    /// States at most `resolution` apart (joint-space distance) are checked;
    /// a contact between two of them is missed.
    Discrete { resolution: f64 },
}

impl Default for MotionCheck {
    fn default() -> MotionCheck {
        MotionCheck::Certified { tolerance: DEFAULT_CERTIFIED_TOLERANCE }
    }
}

impl std::fmt::Display for MotionCheck {
    /// "certified (tolerance 0.10 mm)" or "at 0.0025 rad".
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            MotionCheck::Certified { tolerance } => write!(f, "certified (tolerance {:.2} mm)", tolerance * 1000.0),
            MotionCheck::Discrete { resolution } => write!(f, "at {resolution:.4} rad"),
        }
    }
}

impl MotionCheck {
    /// The check of kind `certified` (else discrete at `resolution`).
    pub fn new(certified: bool, tolerance: f64, resolution: f64) -> MotionCheck {
        if certified { MotionCheck::Certified { tolerance } } else { MotionCheck::Discrete { resolution } }
    }

    /// Checks the segment `a → b` (both of the robot's length; the checker
    /// posed at the world state): `Ok(states checked)`, or where (t in
    /// [0, 1]) and why it fails. Discrete checking walks from `a`, so the
    /// failure reported is the first along the segment; its ends are not
    /// checked by the discrete walk (the caller checks waypoints).
    pub fn check_segment(&self, checker: &mut CollisionChecker, a: &[f64], b: &[f64], q: &mut [f64]) -> Result<u64, crate::collision::EdgeFailure> {
        match *self {
            MotionCheck::Certified { tolerance } => checker.certify_motion(a, b, tolerance),
            MotionCheck::Discrete { resolution } => {
                let n = discrete_steps(distance(a, b), resolution);
                for i in 1..n {
                    let t = i as f64 / n as f64;
                    interpolate(a, b, t, q);
                    if let Some(invalidity) = checker.why_invalid(q) {
                        return Err(crate::collision::EdgeFailure { t, invalidity });
                    }
                }
                Ok(n as u64 - 1)
            }
        }
    }

    fn is_valid(&self) -> bool {
        match *self {
            MotionCheck::Certified { tolerance } => tolerance.is_finite() && tolerance > 0.0,
            MotionCheck::Discrete { resolution } => resolution.is_finite() && resolution > 0.0,
        }
    }
}

/// Before certifying a motion, [`ArmSpace`] samples it at this many times its
/// resolution (bisection order), so that motions through an obstacle are
/// refused cheaply.
pub const PRECHECK_COARSENING: f64 = 8.0;

/// The arm's configuration space over a posed collision checker.
pub struct ArmSpace<'a> {
    checker: &'a mut CollisionChecker,
    lower: Vec<f64>,
    upper: Vec<f64>,
    resolution: f64,
    check: MotionCheck,
    /// Interpolation buffer, so checks do not allocate.
    scratch: Vec<f64>,
    checks: u64,
}

impl<'a> ArmSpace<'a> {
    /// A space with [`DEFAULT_RESOLUTION`]. The checker should already be
    /// posed at the world state to plan in ([`CollisionChecker::set_state`]).
    pub fn new(checker: &'a mut CollisionChecker) -> ArmSpace<'a> {
        let robot = checker.robot();
        let lower = robot.lower_limits().to_vec();
        let upper = robot.upper_limits().to_vec();
        let scratch = vec![0.0; lower.len()];
        ArmSpace { checker, lower, upper, resolution: DEFAULT_RESOLUTION, check: MotionCheck::default(), scratch, checks: 0 }
    }

    /// Sets how motions are checked (certified by default). A discrete check
    /// also sets the space's resolution; a check with a non-positive or
    /// non-finite parameter is ignored.
    pub fn with_motion_check(mut self, check: MotionCheck) -> ArmSpace<'a> {
        if check.is_valid() {
            if let MotionCheck::Discrete { resolution } = check {
                self.resolution = resolution;
            }
            self.check = check;
        }
        self
    }

    /// Sets the motion-checking resolution (joint-space distance). Values that
    /// are not positive and finite are ignored (the resolution is kept).
    pub fn with_resolution(mut self, resolution: f64) -> ArmSpace<'a> {
        if resolution.is_finite() && resolution > 0.0 {
            self.resolution = resolution;
            if let MotionCheck::Discrete { .. } = self.check {
                self.check = MotionCheck::Discrete { resolution };
            }
        }
        self
    }

    /// Number of states checked through this space.
    pub fn checks(&self) -> u64 {
        self.checks
    }

    pub fn checker(&mut self) -> &mut CollisionChecker {
        self.checker
    }
}

impl SpaceInformation for ArmSpace<'_> {
    fn bounds(&self) -> metatamp_plugin_api::Bounds<'_> {
        metatamp_plugin_api::Bounds::new(&self.lower, &self.upper)
    }
    fn resolution(&self) -> f64 {
        self.resolution
    }
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.checks += 1;
        self.checker.is_valid(q)
    }
    fn end_violation(&mut self, q: &[f64]) -> Option<String> {
        self.checks += 1;
        let why = match self.check {
            MotionCheck::Certified { tolerance } => self.checker.certify_state(q, tolerance),
            MotionCheck::Discrete { .. } => self.checker.why_invalid(q),
        }?;
        Some(describe(self.checker, &why))
    }
    fn check_motion(&mut self, a: &[f64], b: &[f64]) -> bool {
        let mut scratch = std::mem::take(&mut self.scratch);
        let resolution = self.resolution;
        let ok = if let MotionCheck::Certified { tolerance } = self.check {
            // The end state by itself first (most refused motions end in a
            // collision, and a plain validity check finds that cheaply), then
            // a coarse bisection walk, so that a motion through an obstacle
            // is refused after a few states instead of marching up to it.
            discrete_check_motion(self, a, b, resolution * PRECHECK_COARSENING, &mut scratch)
                && match self.checker.certify_motion(a, b, tolerance) {
                    Ok(states) => {
                        self.checks += states;
                        true
                    }
                    Err(_) => false,
                }
        } else {
            discrete_check_motion(self, a, b, resolution, &mut scratch)
        };
        self.scratch = scratch;
        ok
    }
}

/// How a path fails [`validate_path`]. `reason` says it in words
/// ("link lbr_iiwa_link_4 collides with table goal (depth 0.0120 m)").
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathViolation {
    #[error("the path has no states")]
    Empty,
    #[error("the path's states have {got} values, but the robot has {expected} joints")]
    WrongDimension { expected: usize, got: usize },
    #[error("the motion check's resolution or tolerance must be positive and finite, got {0:?}")]
    BadCheck(MotionCheck),
    #[error("waypoint {index} is invalid: {reason}")]
    Waypoint { index: usize, q: Vec<f64>, invalidity: Invalidity, reason: String },
    #[error("segment {segment} (waypoint {segment} to {next}) is invalid at t = {t:.3} of the segment: {reason}", next = segment + 1)]
    Segment { segment: usize, t: f64, q: Vec<f64>, invalidity: Invalidity, reason: String },
}

/// Describes an invalidity in words, naming bodies.
pub fn describe(checker: &CollisionChecker, invalidity: &Invalidity) -> String {
    match *invalidity {
        Invalidity::WrongDimension { expected, got } => {
            format!("the configuration has {got} values, the robot has {expected} joints")
        }
        Invalidity::JointLimit { joint, value, lower, upper } => {
            let name = checker.robot().joint_names().get(joint).cloned().unwrap_or_else(|| format!("#{joint}"));
            format!("joint {name} is at {value}, outside its limits [{lower}, {upper}]")
        }
        Invalidity::Collision(c) => format!(
            "{} collides with {} (depth {:.4} m)",
            checker.body_name(c.a),
            checker.body_name(c.b),
            c.depth
        ),
        Invalidity::Clearance { a, b, clearance, tolerance } => format!(
            "{} comes within {:.2} mm of {} (the certified check's tolerance is {:.2} mm)",
            checker.body_name(a),
            clearance.max(0.0) * 1000.0,
            checker.body_name(b),
            tolerance * 1000.0
        ),
    }
}

/// Re-checks a path independently of whoever planned it: every waypoint, and
/// every segment by `check`, walking from its start so the first failure
/// along the path is reported. The checker must be posed at the path's world
/// state.
pub fn validate_path(checker: &mut CollisionChecker, path: &Path, check: MotionCheck) -> Result<(), PathViolation> {
    if !check.is_valid() {
        return Err(PathViolation::BadCheck(check));
    }
    let dof = checker.robot().dof();
    if path.is_empty() {
        return Err(PathViolation::Empty);
    }
    if path.dim != dof || !path.data.len().is_multiple_of(dof) {
        return Err(PathViolation::WrongDimension { expected: dof, got: path.dim });
    }
    for (index, q) in path.states().enumerate() {
        if let Some(invalidity) = checker.why_invalid(q) {
            let reason = describe(checker, &invalidity);
            return Err(PathViolation::Waypoint { index, q: q.to_vec(), invalidity, reason });
        }
    }
    let mut q = vec![0.0; dof];
    for segment in 0..path.len().saturating_sub(1) {
        let (a, b) = (path.state(segment), path.state(segment + 1));
        if let Err(e) = check.check_segment(checker, a, b, &mut q) {
            interpolate(a, b, e.t, &mut q);
            let reason = describe(checker, &e.invalidity);
            return Err(PathViolation::Segment { segment, t: e.t, q, invalidity: e.invalidity, reason });
        }
    }
    Ok(())
}

/// Attempts [`random_valid_config`] makes before giving up.
pub const RANDOM_CONFIG_ATTEMPTS: usize = 10_000;

/// A uniformly random configuration within the joint limits that is valid
/// for the checker's current state, or `None` after
/// [`RANDOM_CONFIG_ATTEMPTS`] invalid samples.
pub fn random_valid_config(checker: &mut CollisionChecker, rng: &mut SeededRng) -> Option<Vec<f64>> {
    let robot = checker.robot();
    let lower = robot.lower_limits().to_vec();
    let upper = robot.upper_limits().to_vec();
    let mut q = vec![0.0; lower.len()];
    for _ in 0..RANDOM_CONFIG_ATTEMPTS {
        for ((v, &lo), &hi) in q.iter_mut().zip(&lower).zip(&upper) {
            *v = if hi > lo { rng.random_range(lo..=hi) } else { lo };
        }
        if checker.is_valid(&q) {
            return Some(q);
        }
    }
    None
}

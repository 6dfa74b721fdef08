//! Collision checking and signed distance over a [`Scene`].
//!
//! Why this shape: motion planning calls [`CollisionChecker::is_valid`]
//! hundreds of thousands of times, so everything that can be done once is
//! done in [`CollisionChecker::new`]: every shape becomes parry geometry,
//! compounds are flattened into convex pieces ("colliders"), each with a local
//! bounding box, and the list of body pairs to test is fixed. That work is done
//! once per scene: the scene keeps what was built ([`PreparedCollision`]) and
//! later calls clone it, after checking that the robot, tables and objects are
//! still the ones it was built from. A query then only
//! re-poses the colliders (forward kinematics) and runs a two-level AABB broad
//! phase (body, then piece) before the narrow phase; it does not allocate.
//!
//! Narrow phase: sphere and capsule pairs (all arm links of the bundled iiwa)
//! use the exact segment–segment distance minus the radii; other pairs use
//! parry's f64 GJK. Every piece is a support-map shape (checked at build
//! time), so no query can meet an unsupported pair.
//!
//! What is tested against what (and why):
//! - arm link vs arm link, except [`Robot::adjacent_pairs`] (links that meet
//!   at a joint or touch by design);
//! - arm link vs every table and every object not held;
//! - the held object vs every table, every other object and every arm link
//!   except the gripper (the links on the tool's rigid body: palm, fingers,
//!   flange), whose contact with it is what holding means. Resting contact is
//!   expected when an object is picked up from (or set down on) a table or out
//!   of a bowl, so held-object contacts count only when deeper than
//!   [`CollisionChecker::contact_tolerance`];
//! - objects vs tables and objects vs objects are never tested: they rest on
//!   each other and nothing moves them but the gripper.

use std::ops::Range;
use std::sync::Arc;

use parry3d_f64::math::Pose;
use parry3d_f64::shape::SharedShape;
use serde::{Deserialize, Serialize};

use crate::geometry::parry::{
    GeometryError, flatten_convex, from_vector, segment_segment_distance, signed_distance, to_pose, to_vector,
};
use crate::geometry::{Iso3, Shape, Vec3};
use nalgebra::Matrix3;
use crate::robot::Robot;
use crate::scene::{Scene, WorldState};

/// Default for [`CollisionChecker::contact_tolerance`]: how deep (m) the held
/// object may sink into a table or another object before it counts as a
/// collision. 1 mm absorbs IK and round-off error at pick and place.
pub const DEFAULT_CONTACT_TOLERANCE: f64 = 1e-3;

/// A body of the scene, as collision results name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BodyId {
    /// Index into [`Robot::links`].
    Link(usize),
    /// Index into [`Scene::tables`].
    Table(usize),
    /// Index into [`Scene::bodies`] (fixed bodies that are not supports).
    Fixed(usize),
    /// Index into [`Scene::objects`], while not held.
    Object(usize),
    /// Index into [`Scene::objects`] of the object in the gripper.
    Held(usize),
}

/// Two bodies in collision at a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Collision {
    pub a: BodyId,
    pub b: BodyId,
    /// Penetration depth (m), ≥ 0.
    pub depth: f64,
}

/// Why a configuration is invalid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Invalidity {
    /// `q` has the wrong number of joints.
    WrongDimension { expected: usize, got: usize },
    /// Joint `joint` is at `value`, outside `[lower, upper]` (or not a number).
    JointLimit { joint: usize, value: f64, lower: f64, upper: f64 },
    Collision(Collision),
    /// Along a motion certified by [`CollisionChecker::certify_motion`], two
    /// bodies came within `tolerance` of contact: `clearance` (m) is their
    /// signed distance there (held-object pairs counted with the contact
    /// tolerance added, as validity checks count them).
    Clearance { a: BodyId, b: BodyId, clearance: f64, tolerance: f64 },
}

/// Default for the certified motion check's tolerance (m): a motion is refused
/// when a checked state brings two bodies closer than this, and between
/// checked states the clearance is proven non-negative.
pub const DEFAULT_CERTIFIED_TOLERANCE: f64 = 1e-4;

/// Most states [`CollisionChecker::certify_motion`] poses along one segment
/// before it gives up (refuses the segment): a bound on work, reached only by
/// segments that stay within a few tolerances of contact over a long stretch.
pub const MAX_CERTIFIED_STATES: u64 = 100_000;

/// Conservative advancement proves a pair clear for at least this fraction
/// of the segment from cheap bounds (box gaps, separating axes, bounding
/// spheres) before it asks for the exact distance.
const ADVANCE_HORIZON: f64 = 0.025;

/// Below this bound (m) on a pair's clearance, advancement asks for the
/// exact distance even where a cheap bound is tight (boxes, swept spheres).
const NEAR_EXACT: f64 = 4e-3;

/// Where along a segment (`t` in [0, 1]) [`CollisionChecker::certify_motion`]
/// refused it, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeFailure {
    pub t: f64,
    pub invalidity: Invalidity,
}

/// One checked body pair during conservative advancement.
#[derive(Debug, Clone, Copy, Default)]
struct AdvancePair {
    x: usize,
    y: usize,
    /// Added to the pair's distance (the contact tolerance of held pairs).
    slack: f64,
    /// Bound on the rate of change of the pair's distance per unit of the
    /// segment parameter t.
    rate: f64,
    /// The pair is proven clear up to this t.
    until: f64,
    /// The pair's body farther down the chain, and the first joint that
    /// moves it relative to the other (0 against a table or resting
    /// object): at each state its rate is also bounded from its bounding
    /// sphere's distance to those joints' axes (tighter than `rate`).
    moving: usize,
    first_joint: usize,
    /// A lower bound (≥ 0) on the pair's clearance (slack added) at the
    /// segment's end, 0 until bounded: a pair with clearance `d` at `t` is
    /// clear to the end when `d + end ≥ rate (1 − t)` (both-ends proof).
    end: f64,
}

/// Narrow-phase fast path of a piece, in its own frame.
#[derive(Debug, Clone, Copy)]
enum Core {
    /// Points within `radius` of the segment `a→b` (a sphere when `a == b`).
    Swept { a: Vec3, b: Vec3, radius: f64 },
    /// A box centred on the piece's origin (tables, palm, fingers): parry
    /// answers the narrow phase, but separating-axis tests on the box's own
    /// axes reject most pairs first.
    Box { half: Vec3 },
    /// Anything else: ask parry.
    General,
}

/// One convex piece of a body.
#[derive(Clone)]
struct Collider {
    /// Index into `CollisionChecker::bodies`.
    body: usize,
    /// Pose of the piece in its body's frame.
    local: Iso3,
    shape: SharedShape,
    core: Core,
    /// Local bounding box of the piece in its own frame: centre, half extents.
    aabb_center: Vec3,
    aabb_half: Vec3,
    /// Radius of a sphere about the box centre that contains the piece.
    bound: f64,
    // Updated per query:
    /// `local` as a rotation matrix and translation (posing multiplies
    /// matrices: cheaper than quaternions for the box and segment updates).
    local_rot: Matrix3<f64>,
    local_t: Vec3,
    world_rot: Matrix3<f64>,
    world_t: Vec3,
    min: Vec3,
    max: Vec3,
    /// World centre of the bounding sphere.
    center: Vec3,
    seg: (Vec3, Vec3),
}

impl Collider {
    fn place(&mut self, body_pose: &Iso3, body_rot: &Matrix3<f64>) {
        let (rot, t) = (body_rot, &body_pose.translation.vector);
        self.world_rot = rot * self.local_rot;
        self.world_t = rot * self.local_t + t;
        let c = self.world_rot * self.aabb_center + self.world_t;
        let h = self.world_rot.abs() * self.aabb_half;
        self.min = c - h;
        self.max = c + h;
        self.center = c;
        if let Core::Swept { a, b, .. } = self.core {
            self.seg = (self.world_rot * a + self.world_t, self.world_rot * b + self.world_t);
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BodyKind {
    Link,
    Table,
    Fixed,
    Object,
}

#[derive(Clone)]
struct Body {
    kind: BodyKind,
    /// Index within its kind.
    index: usize,
    name: String,
    colliders: Range<usize>,
    /// World pose at the last posing.
    pose: Iso3,
    min: Vec3,
    max: Vec3,
}

#[inline]
fn overlap(amin: &Vec3, amax: &Vec3, bmin: &Vec3, bmax: &Vec3) -> bool {
    amin.x <= bmax.x && bmin.x <= amax.x && amin.y <= bmax.y && bmin.y <= amax.y && amin.z <= bmax.z && bmin.z <= amax.z
}

/// Lower bound on the distance between two boxes (0 when they overlap).
#[inline]
fn box_gap(amin: &Vec3, amax: &Vec3, bmin: &Vec3, bmax: &Vec3) -> f64 {
    let g = |i: usize| (amin[i] - bmax[i]).max(bmin[i] - amax[i]).max(0.0);
    (g(0).powi(2) + g(1).powi(2) + g(2).powi(2)).sqrt()
}

/// Collision checker for one scene; see the module documentation.
/// Cloning is cheap (shapes are shared): clone one per thread to check in
/// parallel.
#[derive(Clone)]
pub struct CollisionChecker {
    robot: Arc<Robot>,
    colliders: Vec<Collider>,
    /// Links first (index = link index), then tables, then objects.
    bodies: Vec<Body>,
    n_links: usize,
    first_table: usize,
    /// Fixed bodies follow the tables: `first_table..first_fixed` are tables,
    /// `first_fixed..first_object` fixed bodies (both never move).
    first_fixed: usize,
    first_object: usize,
    /// Pairs of link bodies to test against each other.
    self_pairs: Vec<(usize, usize)>,
    /// Parallel to links: on the tool's rigid body (excluded vs the held object).
    gripper: Vec<bool>,
    /// Pose of the tool frame in the ee link's frame (fixed: same rigid body).
    tool_in_ee: Iso3,
    /// The held object's body index and its pose in the ee link's frame.
    held: Option<(usize, Iso3)>,
    link_poses: Vec<Iso3>,
    /// The configuration the link colliders are posed at (to skip re-posing).
    posed_q: Vec<f64>,
    posed_valid: bool,
    checks: u64,
    /// Narrow-phase piece-pair tests run (a cost measure for benchmarks).
    narrow: std::cell::Cell<u64>,
    /// See [`DEFAULT_CONTACT_TOLERANCE`].
    pub contact_tolerance: f64,
    /// Conservative advancement, per body: the rigid chain body it moves with
    /// (0 for tables and objects) and, for links, its lever arms
    /// ([`Robot::lever_arm`]), `dof` per link.
    chain_body: Vec<usize>,
    levers: Vec<f64>,
    /// Lever arms of the held object (set by [`set_state`](Self::set_state)).
    held_levers: Vec<f64>,
    /// Scratch of [`certify_motion`](Self::certify_motion) (kept to not allocate).
    advance: Vec<AdvancePair>,
    advance_q: Vec<f64>,
    /// Joint axes at the posed state (scratch of `certify_motion`), and
    /// whether they are up to date.
    axes: Vec<(Vec3, Vec3)>,
    axes_valid: bool,
    /// Per joint: a link on the body the joint moves, that link's frame in
    /// the body's frame inverted, and the axis in the body's frame (axes
    /// are read off the posed links instead of a second FK pass).
    axis_links: Vec<Option<(usize, Iso3, Vec3)>>,
    /// Per body: a ball holding it, in the body's own frame (centre, radius).
    spheres: Vec<(Vec3, f64)>,
    /// Per body and first joint (`dof + 1` slots a body), at the posed state
    /// of `certify_motion`: the rate `A` of [`advance_step`](Self::advance_step)
    /// over the joints from that one on, `NAN` until computed at this state.
    /// Every pair of one moving body shares them.
    rate_now: Vec<f64>,
}

/// Radius of a sphere about `center` containing the piece: exact for hulls
/// (farthest vertex), the box corner otherwise.
fn bounding_radius(shape: &dyn parry3d_f64::shape::Shape, center: Vec3, half: Vec3) -> f64 {
    if let Some(ball) = shape.as_ball() {
        return ball.radius;
    }
    if let Some(c) = shape.as_capsule() {
        return 0.5 * (from_vector(c.segment.b) - from_vector(c.segment.a)).norm() + c.radius;
    }
    if let Some(h) = shape.as_convex_polyhedron() {
        return h.points().iter().map(|p| (from_vector(*p) - center).norm()).fold(0.0, f64::max);
    }
    half.norm()
}

/// Is `b` certainly apart from the box `a` (separating axis among the box's
/// own three axes)? `b` is a swept sphere, another box, or any piece by its
/// bounding sphere.
#[inline]
fn box_rejects(a: &Collider, half: &Vec3, b: &Collider) -> bool {
    let m = &a.world_rot;
    let t = a.world_t;
    let to_local = |p: &Vec3| m.tr_mul(&(p - t));
    match b.core {
        Core::Swept { radius, .. } => {
            let (p, q) = (to_local(&b.seg.0), to_local(&b.seg.1));
            (0..3).any(|k| p[k].min(q[k]) - radius > half[k] || p[k].max(q[k]) + radius < -half[k])
        }
        Core::Box { half: hb } => {
            // B's axes in A's frame.
            let rel = m.tr_mul(&b.world_rot);
            let c = to_local(&b.world_t);
            (0..3).any(|k| {
                let extent = hb[0] * rel[(k, 0)].abs() + hb[1] * rel[(k, 1)].abs() + hb[2] * rel[(k, 2)].abs();
                c[k].abs() > half[k] + extent
            })
        }
        Core::General => {
            let c = to_local(&b.center);
            let d = Vec3::new(
                (c.x.abs() - half.x).max(0.0),
                (c.y.abs() - half.y).max(0.0),
                (c.z.abs() - half.z).max(0.0),
            );
            d.norm() > b.bound
        }
    }
}

impl std::fmt::Debug for CollisionChecker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionChecker")
            .field("robot", &self.robot.name())
            .field("bodies", &self.bodies.len())
            .field("pieces", &self.colliders.len())
            .field("self_pairs", &self.self_pairs.len())
            .field("held", &self.held.map(|(b, _)| self.bodies[b].name.as_str()))
            .field("checks", &self.checks)
            .finish()
    }
}

/// Adds the convex pieces of `shapes` (each at a pose in the body frame) as
/// colliders of body `body`; returns their range.
fn add_colliders(
    colliders: &mut Vec<Collider>,
    body: usize,
    shapes: &[(Iso3, Shape)],
    scratch: &mut Vec<(Iso3, SharedShape)>,
) -> Result<Range<usize>, GeometryError> {
    let start = colliders.len();
    scratch.clear();
    for (pose, shape) in shapes {
        flatten_convex(shape, pose, scratch)?;
    }
    for (local, shape) in scratch.drain(..) {
        if shape.as_support_map().is_none() {
            return Err(GeometryError::Unsupported { a: "non-convex piece", b: "collision checker" });
        }
        let core = if let Some(ball) = shape.as_ball() {
            Core::Swept { a: Vec3::zeros(), b: Vec3::zeros(), radius: ball.radius }
        } else if let Some(c) = shape.as_capsule() {
            Core::Swept { a: from_vector(c.segment.a), b: from_vector(c.segment.b), radius: c.radius }
        } else if let Some(b) = shape.as_cuboid() {
            Core::Box { half: from_vector(b.half_extents) }
        } else {
            Core::General
        };
        let aabb = shape.compute_local_aabb();
        let (mn, mx) = (from_vector(aabb.mins), from_vector(aabb.maxs));
        let bound = bounding_radius(shape.as_ref(), 0.5 * (mn + mx), 0.5 * (mx - mn));
        colliders.push(Collider {
            body,
            local,
            shape,
            core,
            aabb_center: 0.5 * (mn + mx),
            aabb_half: 0.5 * (mx - mn),
            bound,
            local_rot: *local.rotation.to_rotation_matrix().matrix(),
            local_t: local.translation.vector,
            world_rot: Matrix3::identity(),
            world_t: Vec3::zeros(),
            min: Vec3::zeros(),
            max: Vec3::zeros(),
            center: Vec3::zeros(),
            seg: (Vec3::zeros(), Vec3::zeros()),
        });
    }
    Ok(start..colliders.len())
}

/// What [`CollisionChecker::new`] built for a scene, with the robot, tables
/// and objects it was built from (a scene whose fields were edited since does
/// not reuse it).
#[derive(Clone, Default)]
pub struct PreparedCollision(std::sync::OnceLock<Arc<Prepared>>);

struct Prepared {
    robot: Arc<Robot>,
    tables: Vec<crate::scene::Table>,
    bodies: Vec<crate::scene::FixedBody>,
    objects: Vec<crate::scene::SceneObject>,
    /// Behind a lock only because the checker's cost counter is a `Cell`
    /// (a scene is shared between threads); it is only ever cloned.
    checker: std::sync::Mutex<CollisionChecker>,
}

impl Prepared {
    fn matches(&self, scene: &Scene) -> bool {
        Arc::ptr_eq(&self.robot, &scene.robot) && self.tables == scene.tables && self.bodies == scene.bodies && self.objects == scene.objects
    }
}

impl std::fmt::Debug for PreparedCollision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.get().is_some() { "PreparedCollision(built)" } else { "PreparedCollision(empty)" })
    }
}

impl CollisionChecker {
    /// Converts every shape of the scene into collision geometry, once per
    /// scene: later calls on the same (unedited) scene, or on a clone of it,
    /// return a copy of the checker built the first time, in the scene's
    /// initial state. Fails on invalid geometry (non-positive sizes,
    /// degenerate hulls), naming the shape.
    pub fn new(scene: &Scene) -> Result<CollisionChecker, GeometryError> {
        if let Some(p) = scene.prepared.0.get() {
            if p.matches(scene) {
                return Ok(p.checker.lock().unwrap_or_else(|e| e.into_inner()).clone());
            }
            return Self::build(scene);
        }
        let checker = Self::build(scene)?;
        let prepared = Prepared {
            robot: scene.robot.clone(),
            tables: scene.tables.clone(),
            bodies: scene.bodies.clone(),
            objects: scene.objects.clone(),
            checker: std::sync::Mutex::new(checker.clone()),
        };
        let _ = scene.prepared.0.set(Arc::new(prepared));
        Ok(checker)
    }

    fn build(scene: &Scene) -> Result<CollisionChecker, GeometryError> {
        let robot = scene.robot.clone();
        let mut colliders = Vec::new();
        let mut bodies = Vec::new();
        let mut scratch = Vec::new();
        let mut push_body = |colliders: &mut Vec<Collider>,
                             bodies: &mut Vec<Body>,
                             kind,
                             index,
                             name: String,
                             shapes: &[(Iso3, Shape)]|
         -> Result<(), GeometryError> {
            let range = add_colliders(colliders, bodies.len(), shapes, &mut scratch).map_err(|e| {
                let what = match kind {
                    BodyKind::Link => "link",
                    BodyKind::Table => "table",
                    BodyKind::Fixed => "body",
                    BodyKind::Object => "object",
                };
                GeometryError::InBody { body: format!("{what} `{name}`"), source: Box::new(e) }
            })?;
            bodies.push(Body {
                kind,
                index,
                name,
                colliders: range,
                pose: Iso3::identity(),
                min: Vec3::zeros(),
                max: Vec3::zeros(),
            });
            Ok(())
        };
        for (i, link) in robot.links().iter().enumerate() {
            push_body(&mut colliders, &mut bodies, BodyKind::Link, i, link.name.clone(), &link.collision)?;
        }
        let n_links = bodies.len();
        for (i, t) in scene.tables.iter().enumerate() {
            push_body(&mut colliders, &mut bodies, BodyKind::Table, i, t.name.clone(), &[t.body()])?;
        }
        let first_fixed = bodies.len();
        for (i, b) in scene.bodies.iter().enumerate() {
            push_body(&mut colliders, &mut bodies, BodyKind::Fixed, i, b.name.clone(), &b.shapes)?;
        }
        let first_object = bodies.len();
        for (i, o) in scene.objects.iter().enumerate() {
            o.kind.validate(&o.name).map_err(|e| match e {
                crate::scene::SceneError::BadObject { object, reason } => GeometryError::BadObject { object, reason },
                other => GeometryError::BadObject { object: o.name.clone(), reason: other.to_string() },
            })?;
            let shape = o.kind.shape();
            push_body(&mut colliders, &mut bodies, BodyKind::Object, i, o.name.clone(), &[(Iso3::identity(), shape)])?;
        }

        let excluded = robot.adjacent_pairs();
        let mut self_pairs = Vec::new();
        for i in 0..n_links {
            for j in i + 1..n_links {
                let has_geometry = !bodies[i].colliders.is_empty() && !bodies[j].colliders.is_empty();
                if has_geometry && !excluded.contains(&(i, j)) {
                    self_pairs.push((i, j));
                }
            }
        }
        let link_bodies: Vec<usize> = robot.link_bodies().collect();
        let ee = robot.ee_link();
        let gripper = link_bodies.iter().map(|&b| Some(&b) == link_bodies.get(ee)).collect();

        let home = robot.home();
        let mut link_poses = vec![Iso3::identity(); n_links];
        robot.link_poses(&home, &mut link_poses);
        let tool_in_ee = match link_poses.get(ee) {
            Some(ee_pose) => ee_pose.inverse() * robot.ee_pose(&home),
            None => Iso3::identity(),
        };

        let mut checker = CollisionChecker {
            robot,
            colliders,
            bodies,
            n_links,
            first_table: n_links,
            first_fixed,
            first_object,
            self_pairs,
            gripper,
            tool_in_ee,
            held: None,
            link_poses,
            posed_q: vec![f64::NAN; home.len()],
            posed_valid: false,
            checks: 0,
            narrow: std::cell::Cell::new(0),
            contact_tolerance: DEFAULT_CONTACT_TOLERANCE,
            chain_body: Vec::new(),
            levers: Vec::new(),
            held_levers: vec![0.0; home.len()],
            advance: Vec::new(),
            advance_q: vec![0.0; home.len()],
            axes: vec![(Vec3::zeros(), Vec3::zeros()); home.len()],
            axes_valid: false,
            axis_links: Vec::new(),
            spheres: Vec::new(),
            rate_now: Vec::new(),
        };
        {
            let offsets: Vec<Iso3> = checker.robot.link_offsets().collect();
            checker.axis_links = (0..home.len())
                .map(|k| link_bodies.iter().position(|&b| b == k + 1).map(|l| (l, offsets[l].inverse(), checker.robot.joint_axis_local(k))))
                .collect();
        }
        // Every pair `for_each_pair` can visit: self pairs, links against
        // tables and objects, and the held object against links and the rest.
        let n_bodies = checker.bodies.len();
        checker.advance = vec![AdvancePair::default(); checker.self_pairs.len() + n_links * (n_bodies - n_links) + n_links + n_bodies];
        checker.spheres = (0..checker.bodies.len())
            .map(|b| {
                let pieces = &checker.colliders[checker.bodies[b].colliders.clone()];
                let centers: Vec<Vec3> = pieces.iter().map(|c| (c.local * nalgebra::Point3::from(c.aabb_center)).coords).collect();
                let center = if centers.is_empty() { Vec3::zeros() } else { centers.iter().sum::<Vec3>() / centers.len() as f64 };
                let radius = pieces.iter().zip(&centers).map(|(c, p)| (p - center).norm() + c.bound).fold(0.0, f64::max);
                (center, radius)
            })
            .collect();
        checker.rate_now = vec![f64::NAN; checker.bodies.len() * (home.len() + 1)];
        checker.chain_body = (0..checker.bodies.len()).map(|b| link_bodies.get(b).copied().filter(|_| b < n_links).unwrap_or(0)).collect();
        let dof = home.len();
        let offsets: Vec<Iso3> = checker.robot.link_offsets().collect();
        let mut levers = vec![0.0; n_links * dof];
        for l in 0..n_links {
            let extent = checker.body_extent(l, &offsets[l]);
            for k in 0..dof {
                levers[l * dof + k] = checker.robot.lever_arm(k, link_bodies[l], extent);
            }
        }
        checker.levers = levers;
        // Tables and fixed bodies never move: pose them now.
        for (i, t) in scene.tables.iter().enumerate() {
            checker.place_body(n_links + i, &t.pose);
        }
        for (i, b) in scene.bodies.iter().enumerate() {
            checker.place_body(first_fixed + i, &b.pose);
        }
        let initial = scene.initial_state();
        checker.set_state(&initial);
        Ok(checker)
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// Number of [`is_valid`](Self::is_valid) / [`first_collision`](Self::first_collision)
    /// evaluations since creation or the last [`reset_checks`](Self::reset_checks).
    pub fn checks(&self) -> u64 {
        self.checks
    }

    /// Narrow-phase tests (piece pairs whose boxes overlapped) run by
    /// validity checks since creation or the last reset.
    pub fn narrow_phase_tests(&self) -> u64 {
        self.narrow.get()
    }

    pub fn reset_checks(&mut self) {
        self.checks = 0;
        self.narrow.set(0);
    }

    /// Poses the objects and records the held object (its pose is taken
    /// from the gripper at each query). Object poses beyond the scene's
    /// objects are ignored; missing ones keep their previous pose.
    pub fn set_state(&mut self, state: &WorldState) {
        self.held = None;
        for (i, pose) in state.object_poses.iter().enumerate().take(self.bodies.len() - self.first_object) {
            let b = self.first_object + i;
            self.place_body(b, pose);
        }
        if let Some(h) = &state.held
            && h.object < self.bodies.len() - self.first_object
        {
            self.held = Some((self.first_object + h.object, self.tool_in_ee * h.grasp));
        }
        if let Some((b, in_ee)) = self.held {
            let ee = self.robot.ee_link();
            let ee_body = self.chain_body.get(ee).copied().unwrap_or(0);
            let offset = self.robot.link_offsets().nth(ee).unwrap_or_else(Iso3::identity);
            let extent = self.body_extent(b, &(offset * in_ee));
            for k in 0..self.held_levers.len() {
                self.held_levers[k] = self.robot.lever_arm(k, ee_body, extent);
            }
        }
        self.posed_valid = false;
    }

    /// Radius about the origin of the frame `frame` (in which the body's own
    /// frame sits at `frame`) of a ball holding every piece of body `b`.
    fn body_extent(&self, b: usize, frame: &Iso3) -> f64 {
        self.colliders[self.bodies[b].colliders.clone()]
            .iter()
            .map(|c| (frame * c.local * nalgebra::Point3::from(c.aabb_center)).coords.norm() + c.bound)
            .fold(0.0, f64::max)
    }

    fn place_body(&mut self, b: usize, pose: &Iso3) {
        let rot = *pose.rotation.to_rotation_matrix().matrix();
        self.bodies[b].pose = *pose;
        for c in self.bodies[b].colliders.clone() {
            self.colliders[c].place(pose, &rot);
        }
        self.update_body_aabb(b);
    }

    fn update_body_aabb(&mut self, b: usize) {
        let body = &mut self.bodies[b];
        let mut min = Vec3::repeat(f64::INFINITY);
        let mut max = Vec3::repeat(f64::NEG_INFINITY);
        for c in &self.colliders[body.colliders.clone()] {
            min = min.inf(&c.min);
            max = max.sup(&c.max);
        }
        body.min = min;
        body.max = max;
    }

    /// Poses the arm (and the held object) at `q`. `q` must have `dof` values.
    fn pose_arm(&mut self, q: &[f64]) {
        if self.posed_valid && self.posed_q.as_slice() == q {
            return;
        }
        self.robot.link_poses(q, &mut self.link_poses);
        for l in 0..self.n_links {
            let pose = self.link_poses[l];
            self.place_body(l, &pose);
        }
        if let Some((b, in_ee)) = self.held {
            let pose = self.link_poses[self.robot.ee_link()] * in_ee;
            self.place_body(b, &pose);
        }
        self.posed_q.copy_from_slice(q);
        self.posed_valid = true;
    }

    fn limits_violation(&self, q: &[f64]) -> Option<Invalidity> {
        let dof = self.robot.dof();
        if q.len() != dof {
            return Some(Invalidity::WrongDimension { expected: dof, got: q.len() });
        }
        let (lo, hi) = (self.robot.lower_limits(), self.robot.upper_limits());
        (0..dof)
            .find(|&j| !(q[j] >= lo[j] && q[j] <= hi[j]))
            .map(|j| Invalidity::JointLimit { joint: j, value: q[j], lower: lo[j], upper: hi[j] })
    }

    /// Is `q` within the joint limits and free of collisions (see the module
    /// documentation for which pairs count)?
    pub fn is_valid(&mut self, q: &[f64]) -> bool {
        let _phase = crate::profile::enter(crate::profile::Phase::Collision);
        self.checks += 1;
        if self.limits_violation(q).is_some() {
            return false;
        }
        self.pose_arm(q);
        self.scan().is_none()
    }

    /// The first colliding pair at `q` with its penetration depth, or `None`
    /// if there is none. Joint limits are not considered (see
    /// [`why_invalid`](Self::why_invalid)); a `q` of the wrong length gives `None`.
    pub fn first_collision(&mut self, q: &[f64]) -> Option<Collision> {
        let _phase = crate::profile::enter(crate::profile::Phase::Collision);
        self.checks += 1;
        if q.len() != self.robot.dof() {
            return None;
        }
        self.pose_arm(q);
        let (ci, cj) = self.scan()?;
        let depth = (-self.collider_distance(ci, cj)).max(0.0);
        Some(Collision { a: self.body_id(self.colliders[ci].body), b: self.body_id(self.colliders[cj].body), depth })
    }

    /// The first pair of the arm's own links that collide at `q` (the
    /// world's tables and objects, and the held object, are not looked at):
    /// what inverse kinematics can avoid by choosing another configuration
    /// for the same tool pose. `None` when the arm is clear of itself or `q`
    /// has the wrong length.
    pub fn self_collision(&mut self, q: &[f64]) -> Option<Collision> {
        let _phase = crate::profile::enter(crate::profile::Phase::Collision);
        self.checks += 1;
        if q.len() != self.robot.dof() {
            return None;
        }
        self.pose_arm(q);
        let (ci, cj) = self.self_pairs.iter().find_map(|&(i, j)| self.bodies_hit(i, j, 0.0))?;
        let depth = (-self.collider_distance(ci, cj)).max(0.0);
        Some(Collision { a: self.body_id(self.colliders[ci].body), b: self.body_id(self.colliders[cj].body), depth })
    }

    /// Why `q` is invalid (limits first, then the first collision), or `None`
    /// if it is valid.
    pub fn why_invalid(&mut self, q: &[f64]) -> Option<Invalidity> {
        if let Some(v) = self.limits_violation(q) {
            return Some(v);
        }
        self.first_collision(q).map(Invalidity::Collision)
    }

    /// Is `q` valid by the certified check's standard: within the joint
    /// limits, and every checked pair at least `tolerance` apart (held-object
    /// pairs with the contact tolerance added, as in
    /// [`certify_motion`](Self::certify_motion))? A state that fails here is
    /// one no certified motion can start from, and one a certified motion
    /// can reach only along a segment short enough to be proven from its
    /// other end: motion planners get it refused as a start or goal
    /// ([`crate::motion::ArmSpace`]'s end check). `None` when valid; else
    /// the limit violation, or the closest pair (a collision when they
    /// overlap). Does not allocate.
    pub fn certify_state(&mut self, q: &[f64], tolerance: f64) -> Option<Invalidity> {
        let _phase = crate::profile::enter(crate::profile::Phase::Collision);
        self.checks += 1;
        let tolerance = if tolerance.is_finite() && tolerance > 0.0 { tolerance } else { DEFAULT_CERTIFIED_TOLERANCE };
        if let Some(v) = self.limits_violation(q) {
            return Some(v);
        }
        self.pose_arm(q);
        let mut worst: Option<(usize, usize, f64)> = None;
        self.for_each_pair(|x, y, slack| {
            let (bx, by) = (&self.bodies[x], &self.bodies[y]);
            let limit = worst.map_or(tolerance, |w| w.2);
            if box_gap(&bx.min, &bx.max, &by.min, &by.max) + slack >= limit {
                return None::<()>;
            }
            let d = self.body_distance(x, y, limit - slack) + slack;
            if d < limit {
                worst = Some((x, y, d));
            }
            None
        });
        let (x, y, d) = worst?;
        let (a, b) = (self.body_id(x), self.body_id(y));
        Some(if d < 0.0 { Invalidity::Collision(Collision { a, b, depth: -d }) } else { Invalidity::Clearance { a, b, clearance: d, tolerance } })
    }

    /// Certifies the straight joint-space segment `a → b` by conservative
    /// advancement: at each checked state every checked pair's clearance `d`
    /// (held-object pairs with the contact tolerance added) must be at least
    /// `tolerance`, and the pair is then proven clear for the next `d / rate`
    /// of the segment, where `rate` bounds how fast the pair's distance can
    /// shrink per unit of the segment parameter (joint increments times lever
    /// arms, [`Robot::lever_arm`]; joints that move both bodies rigidly do not
    /// count). The next state is where the first pair's proof runs out. So no
    /// state of the segment, checked or not, is in collision, and a refusal
    /// names a checked state within `tolerance` of contact (or a joint limit
    /// at an end: limits are a box, so the segment stays inside when its ends
    /// do).
    ///
    /// Pairs not proven to the end from the first state have their clearance
    /// at the end state bounded too (cheap bounds only), and from then on a
    /// pair with clearance `d` at `t` is proven to the end when `d` plus
    /// that end clearance is at least `rate (1 − t)`: the distance can fall
    /// at most at `rate`, so it cannot reach zero on the way from one end
    /// and from the other at once.
    ///
    /// Returns the number of states posed (the end state included when it
    /// was bounded). Far pairs are proven for the whole segment at once from
    /// their bounding boxes, so a segment in free space costs a few states.
    /// Does not allocate (after the first call).
    pub fn certify_motion(&mut self, a: &[f64], b: &[f64], tolerance: f64) -> Result<u64, EdgeFailure> {
        let _phase = crate::profile::enter(crate::profile::Phase::Collision);
        let tolerance = if tolerance.is_finite() && tolerance > 0.0 { tolerance } else { DEFAULT_CERTIFIED_TOLERANCE };
        for (t, q) in [(0.0, a), (1.0, b)] {
            if let Some(invalidity) = self.limits_violation(q) {
                return Err(EdgeFailure { t, invalidity });
            }
        }
        let dof = self.robot.dof();
        // Sized for every pair that can be checked when the checker is built
        // (and cloned with it), so that no call allocates.
        let mut pairs = std::mem::take(&mut self.advance);
        let mut n = 0;
        let held = self.held.map(|(h, _)| h);
        let ee_body = self.chain_body.get(self.robot.ee_link()).copied().unwrap_or(0);
        self.for_each_pair(|x, y, slack| {
            let source = |body: usize| -> (usize, Option<&[f64]>) {
                if body < self.n_links {
                    (self.chain_body[body], Some(&self.levers[body * dof..(body + 1) * dof]))
                } else if Some(body) == held {
                    (ee_body, Some(&self.held_levers[..]))
                } else {
                    (0, None)
                }
            };
            let ((bx, lx), (by, ly)) = (source(x), source(y));
            let mut rate = 0.0;
            for k in bx.min(by)..dof {
                let lever = lx.map_or(0.0, |l| l[k]) + ly.map_or(0.0, |l| l[k]);
                rate += (b[k] - a[k]).abs() * lever;
            }
            let (moving, first_joint) = if by >= bx { (y, bx) } else { (x, by) };
            let pair = AdvancePair { x, y, slack, rate, until: f64::NEG_INFINITY, moving, first_joint, end: 0.0 };
            match pairs.get_mut(n) {
                Some(slot) => *slot = pair,
                None => pairs.push(pair), // never with the sizing above; kept safe
            }
            n += 1;
            None::<()>
        });
        let mut q = std::mem::take(&mut self.advance_q);
        let result = self.advance(a, b, tolerance, &mut pairs[..n], &mut q);
        self.advance = pairs;
        self.advance_q = q;
        result
    }

    /// How far (in t) a pair with clearance `d` at the posed state is proven
    /// clear, from the moving body's bounding sphere and the joint axes at
    /// this state: the sphere's distance from joint k's axis (plus its
    /// radius) is the lever `ρ_k` now, so the distance shrinks at most at
    /// `A = Σ |Δq_k| ρ_k`; over a step τ each `ρ_k` grows by at most the
    /// body's own displacement bound (`rate τ`), so the rate grows at most at
    /// `C = Σ |Δq_k| · rate`, and `A τ + C τ² / 2 ≤ d` is safe. For two
    /// bodies of the arm only the joints between them count: the others
    /// move both rigidly.
    fn advance_step(&mut self, p: &AdvancePair, d: f64, a: &[f64], b: &[f64], sum_dq: f64) -> f64 {
        let slot = p.moving * (a.len() + 1) + p.first_joint.min(a.len());
        let cached = self.rate_now.get(slot).copied().unwrap_or(f64::NAN);
        let rate_now = if cached.is_nan() { self.rate_now_of(p.moving, p.first_joint, a, b) } else { cached };
        let c = sum_dq * p.rate;
        if c <= 0.0 {
            return if rate_now > 0.0 { d / rate_now } else { f64::INFINITY };
        }
        // Root of C τ² / 2 + A τ − d = 0, written to avoid cancellation.
        2.0 * d / (rate_now + (rate_now * rate_now + 2.0 * c * d).sqrt())
    }

    /// The rate `A` of [`advance_step`](Self::advance_step): how fast the
    /// distance of body `m` to anything the joints before `first_joint` do
    /// not move can shrink at the posed state, from its bounding sphere.
    /// Fills the body's slots of `rate_now` for every first joint (sums of
    /// the same terms from the last joint down).
    fn rate_now_of(&mut self, m: usize, first_joint: usize, a: &[f64], b: &[f64]) -> f64 {
        if !self.axes_valid {
            self.update_axes();
        }
        let (center_local, radius) = self.spheres[m];
        let center = self.bodies[m].pose * nalgebra::Point3::from(center_local);
        let body = if m < self.n_links { self.chain_body[m] } else { self.chain_body.get(self.robot.ee_link()).copied().unwrap_or(0) };
        let dof = a.len();
        let base = m * (dof + 1);
        if base + dof >= self.rate_now.len() {
            return f64::INFINITY; // never with the sizing in `build`; safe: the pair falls back to its global rate
        }
        let mut rate_now = 0.0;
        for k in (0..=dof).rev() {
            if k < body.min(dof) {
                let dq = (b[k] - a[k]).abs();
                if dq != 0.0 {
                    let lever = if self.robot.is_prismatic(k) {
                        1.0
                    } else {
                        let (origin, dir) = &self.axes[k];
                        let r = center.coords - origin;
                        (r - dir * r.dot(dir)).norm() + radius
                    };
                    rate_now += dq * lever;
                }
            }
            self.rate_now[base + k] = rate_now;
        }
        self.rate_now[base + first_joint.min(dof)]
    }

    /// The joint axes at the posed configuration, from the posed links (a
    /// joint whose body has no link falls back to forward kinematics).
    fn update_axes(&mut self) {
        if self.axis_links.iter().any(Option::is_none) {
            let mut axes = std::mem::take(&mut self.axes);
            self.robot.joint_axes(&self.posed_q, &mut axes);
            self.axes = axes;
        } else {
            for (slot, src) in self.axes.iter_mut().zip(&self.axis_links) {
                if let Some((l, inv, axis)) = src {
                    let body = self.link_poses[*l] * inv;
                    *slot = (body.translation.vector, body.rotation * axis);
                }
            }
        }
        self.axes_valid = true;
    }

    /// An upper bound (m) on how far any point of the arm, or of the held
    /// object, moves along the straight joint-space segment `a → b` (lever
    /// arms times joint increments, as [`certify_motion`](Self::certify_motion)
    /// uses). Dense re-validation steps by it; `NAN` for ends of the wrong length.
    pub fn displacement_bound(&self, a: &[f64], b: &[f64]) -> f64 {
        let dof = self.robot.dof();
        if a.len() != dof || b.len() != dof {
            return f64::NAN;
        }
        let sweep = |levers: &[f64]| -> f64 { (0..dof).map(|k| (b[k] - a[k]).abs() * levers[k]).sum() };
        let mut bound = if self.held.is_some() { sweep(&self.held_levers) } else { 0.0 };
        for l in 0..self.n_links {
            bound = bound.max(sweep(&self.levers[l * dof..(l + 1) * dof]));
        }
        bound
    }

    fn advance(&mut self, a: &[f64], b: &[f64], tolerance: f64, pairs: &mut [AdvancePair], q: &mut [f64]) -> Result<u64, EdgeFailure> {
        let mut t = 0.0f64;
        let mut states = 0u64;
        let dof = q.len();
        let sum_dq: f64 = (0..dof).map(|k| (b[k] - a[k]).abs()).sum();
        let mut last_step = 0.0;
        loop {
            metatamp_plugin_api::interpolate(a, b, t, q);
            self.pose_arm(q);
            self.axes_valid = false;
            self.rate_now.fill(f64::NAN);
            states += 1;
            self.checks += 1;
            let mut next = f64::INFINITY;
            // Pairs whose proof runs out within the next two steps (judged by
            // the last one) are bounded again now, not only those due:
            // re-proving pairs one at a time would stagger their proofs and
            // crowd the segment with states.
            let horizon = t + 2.0 * last_step;
            for p in pairs.iter_mut() {
                if p.until < 1.0 && p.until <= horizon {
                    // Clearance that proves the pair clear to the segment's
                    // end (with its clearance there), and a shorter horizon
                    // for which cheap bounds do.
                    let need = (p.rate * (1.0 - t) - p.end).max(0.0) + tolerance;
                    let enough = (p.rate * (1.0 - t).min(ADVANCE_HORIZON) + tolerance).min(need);
                    let (bx, by) = (&self.bodies[p.x], &self.bodies[p.y]);
                    let gap = box_gap(&bx.min, &bx.max, &by.min, &by.max) + p.slack;
                    let mut d = if gap >= enough { gap } else { self.body_lower_bound(p.x, p.y, enough - p.slack, NEAR_EXACT - p.slack) + p.slack };
                    if d < tolerance {
                        // Near contact by the bounds: the exact distance decides.
                        d = self.body_distance(p.x, p.y, need - p.slack) + p.slack;
                    }
                    if d < tolerance {
                        let invalidity = Invalidity::Clearance { a: self.body_id(p.x), b: self.body_id(p.y), clearance: d, tolerance };
                        return Err(EdgeFailure { t, invalidity });
                    }
                    p.until = if p.rate <= 0.0 || d + p.end >= p.rate * (1.0 - t) {
                        f64::INFINITY
                    } else {
                        t + self.advance_step(p, d, a, b, sum_dq).max(d / p.rate)
                    };
                    if t == 0.0 {
                        p.end = d; // kept until the end is bounded, below
                    }
                }
                next = next.min(p.until);
            }
            if next >= 1.0 {
                return Ok(states);
            }
            if t == 0.0 {
                // Both-ends proofs: bound the clearance at the segment's end
                // (cheap bounds only) of every pair not yet proven to it,
                // and prove from both ends at once those whose clearances
                // here and there add up to their motion bound.
                self.pose_arm(b);
                states += 1;
                self.checks += 1;
                next = f64::INFINITY;
                for p in pairs.iter_mut() {
                    let d0 = p.end;
                    p.end = 0.0;
                    if p.until < 1.0 {
                        let enough = (p.rate * (1.0 - t) - d0).max(0.0) + tolerance;
                        let (bx, by) = (&self.bodies[p.x], &self.bodies[p.y]);
                        let gap = box_gap(&bx.min, &bx.max, &by.min, &by.max) + p.slack;
                        let d1 = if gap >= enough { gap } else { self.body_lower_bound(p.x, p.y, enough - p.slack, f64::NEG_INFINITY) + p.slack };
                        p.end = d1.max(0.0);
                        if d0 + p.end >= p.rate * (1.0 - t) {
                            p.until = f64::INFINITY;
                        }
                    }
                    next = next.min(p.until);
                }
                if next >= 1.0 {
                    return Ok(states);
                }
            }
            if next <= t || states >= MAX_CERTIFIED_STATES {
                // No progress (round-off) or the work bound: refuse, naming
                // the closest pair.
                let p = pairs.iter().min_by(|u, v| u.until.total_cmp(&v.until)).copied();
                let (x, y) = p.map_or((0, 0), |p| (p.x, p.y));
                let clearance = p.map_or(0.0, |p| self.body_distance(p.x, p.y, f64::INFINITY) + p.slack);
                let invalidity = Invalidity::Clearance { a: self.body_id(x), b: self.body_id(y), clearance, tolerance };
                return Err(EdgeFailure { t, invalidity });
            }
            last_step = next - t;
            t = next;
        }
    }

    fn body_id(&self, b: usize) -> BodyId {
        let body = &self.bodies[b];
        match body.kind {
            BodyKind::Link => BodyId::Link(body.index),
            BodyKind::Table => BodyId::Table(body.index),
            BodyKind::Fixed => BodyId::Fixed(body.index),
            BodyKind::Object if self.held.is_some_and(|(h, _)| h == b) => BodyId::Held(body.index),
            BodyKind::Object => BodyId::Object(body.index),
        }
    }

    fn body_index(&self, id: BodyId) -> Option<usize> {
        let b = match id {
            BodyId::Link(i) => (i < self.n_links).then_some(i)?,
            BodyId::Table(i) => (i < self.first_fixed - self.first_table).then(|| self.first_table + i)?,
            BodyId::Fixed(i) => (i < self.first_object - self.first_fixed).then(|| self.first_fixed + i)?,
            BodyId::Object(i) | BodyId::Held(i) => {
                (i < self.bodies.len() - self.first_object).then(|| self.first_object + i)?
            }
        };
        Some(b)
    }

    /// A human-readable name: "link lbr_iiwa_link_4", "table goal",
    /// "object bowl_2", "held object cylinder_1". Unknown ids are named as such.
    pub fn body_name(&self, id: BodyId) -> String {
        let name = |b: Option<usize>| b.map_or("<unknown>".to_string(), |b| self.bodies[b].name.clone());
        match id {
            BodyId::Link(_) => format!("link {}", name(self.body_index(id))),
            BodyId::Table(_) => format!("table {}", name(self.body_index(id))),
            BodyId::Fixed(_) => format!("body {}", name(self.body_index(id))),
            BodyId::Object(_) => format!("object {}", name(self.body_index(id))),
            BodyId::Held(_) => format!("held object {}", name(self.body_index(id))),
        }
    }

    /// Every body the checker knows, in a fixed order (links, tables, fixed
    /// bodies, objects).
    pub fn bodies(&self) -> impl Iterator<Item = BodyId> + '_ {
        (0..self.bodies.len()).map(|b| self.body_id(b))
    }

    /// parry pose of a piece at its body's current pose (only the narrow
    /// phase needs it, so it is not kept up to date while posing).
    #[inline]
    fn pose_of(&self, c: &Collider) -> Pose {
        to_pose(&(self.bodies[c.body].pose * c.local))
    }

    /// Signed distance between two pieces at their current poses.
    fn collider_distance(&self, i: usize, j: usize) -> f64 {
        let (a, b) = (&self.colliders[i], &self.colliders[j]);
        match (a.core, b.core) {
            (Core::Swept { radius: ra, .. }, Core::Swept { radius: rb, .. }) => {
                segment_segment_distance(&a.seg.0, &a.seg.1, &b.seg.0, &b.seg.1) - ra - rb
            }
            // A capsule against anything else: GJK on its core segment (a
            // polytope, so GJK ends in a few iterations; on the rounded
            // capsule it converges slowly near contact, and this is the
            // certified check's hot path), minus the radius. The signed
            // distance of a segment swept by a ball is exactly that while the
            // segment itself is clear of the other piece.
            (Core::Swept { a: sa, b: sb, radius }, _) if sa != sb => self.swept_distance(a, &sa, &sb, radius, b),
            (_, Core::Swept { a: sa, b: sb, radius }) if sa != sb => self.swept_distance(b, &sa, &sb, radius, a),
            // Invariant: every piece is a support map (checked in `new`), and
            // parry answers contact and distance for every support-map pair.
            // The distance alone settles separated pieces (one GJK run);
            // the contact query (for the depth) only runs on touching ones.
            _ => {
                let (pa, pb) = (self.pose_of(a), self.pose_of(b));
                match parry3d_f64::query::distance(&pa, a.shape.as_ref(), &pb, b.shape.as_ref()) {
                    Ok(d) if d.distance > 0.0 => d.distance,
                    _ => signed_distance(&pa, a.shape.as_ref(), &pb, b.shape.as_ref()).unwrap_or(0.0),
                }
            }
        }
    }

    /// Signed distance between the capsule piece `c` (core segment `sa → sb`
    /// in its own frame, `radius`) and the piece `o`, from GJK on the
    /// segment; the full contact query only when the segment touches `o`.
    fn swept_distance(&self, c: &Collider, sa: &Vec3, sb: &Vec3, radius: f64, o: &Collider) -> f64 {
        let (pc, po) = (self.pose_of(c), self.pose_of(o));
        let segment = parry3d_f64::shape::Segment::new(to_vector(sa), to_vector(sb));
        // Invariant as in `collider_distance`: every piece is a support map.
        if let Some(other) = o.shape.as_support_map() {
            let d = parry3d_f64::query::details::distance_support_map_support_map(&pc.inv_mul(&po), &segment, other);
            if d > 0.0 {
                return d - radius;
            }
        }
        signed_distance(&pc, c.shape.as_ref(), &po, o.shape.as_ref()).unwrap_or(0.0)
    }

    /// A cheap lower bound on the signed distance between two posed pieces:
    /// exact for two swept spheres; otherwise the separation along the face
    /// axes of the pieces' oriented bounding boxes (a swept sphere by its
    /// segment and radius). Signed distance is at least the separation along
    /// any axis, and a piece lies inside its box, so each is a true lower
    /// bound, overlapping or not.
    fn piece_lower_bound(&self, i: usize, j: usize) -> f64 {
        let (a, b) = (&self.colliders[i], &self.colliders[j]);
        // Separation of `other` from the oriented box of `bx` along its axes.
        let box_separation = |bx: &Collider, other: &Collider| -> f64 {
            let (m, half) = (&bx.world_rot, &bx.aabb_half);
            let to_local = |p: &Vec3| m.tr_mul(&(p - bx.center));
            match other.core {
                Core::Swept { radius, .. } => {
                    let (p, q) = (to_local(&other.seg.0), to_local(&other.seg.1));
                    (0..3).map(|k| (p[k].min(q[k]) - half[k]).max(-half[k] - p[k].max(q[k]))).fold(f64::NEG_INFINITY, f64::max) - radius
                }
                _ => {
                    let rel = m.tr_mul(&other.world_rot);
                    let c = to_local(&other.center);
                    let hb = &other.aabb_half;
                    (0..3)
                        .map(|k| c[k].abs() - half[k] - (hb[0] * rel[(k, 0)].abs() + hb[1] * rel[(k, 1)].abs() + hb[2] * rel[(k, 2)].abs()))
                        .fold(f64::NEG_INFINITY, f64::max)
                }
            }
        };
        match (a.core, b.core) {
            (Core::Swept { radius: ra, .. }, Core::Swept { radius: rb, .. }) => {
                segment_segment_distance(&a.seg.0, &a.seg.1, &b.seg.0, &b.seg.1) - ra - rb
            }
            (Core::Swept { .. }, _) => box_separation(b, a),
            (_, Core::Swept { .. }) => box_separation(a, b),
            _ => box_separation(a, b).max(box_separation(b, a)),
        }
    }

    /// A lower bound on the signed distance between bodies `ba` and `bb`
    /// that is at least `enough` when cheap bounds prove that much. Below
    /// that, piece pairs keep their cheap bound unless it is under `near`,
    /// where parry's exact distance decides.
    fn body_lower_bound(&self, ba: usize, bb: usize, enough: f64, near: f64) -> f64 {
        let mut best = f64::INFINITY;
        for i in self.bodies[ba].colliders.clone() {
            for j in self.bodies[bb].colliders.clone() {
                let (ci, cj) = (&self.colliders[i], &self.colliders[j]);
                let gap = box_gap(&ci.min, &ci.max, &cj.min, &cj.max);
                if gap >= best {
                    continue;
                }
                if gap >= enough {
                    best = gap;
                    continue;
                }
                let lb = self.piece_lower_bound(i, j);
                if lb >= best {
                    continue;
                }
                if lb >= enough || lb >= near {
                    best = lb;
                    continue;
                }
                self.narrow.set(self.narrow.get() + 1);
                best = best.min(self.collider_distance(i, j));
            }
        }
        best
    }

    /// Do two posed pieces collide, allowing `tolerance` of penetration?
    #[inline]
    fn colliders_hit(&self, i: usize, j: usize, tolerance: f64) -> bool {
        let (a, b) = (&self.colliders[i], &self.colliders[j]);
        if !overlap(&a.min, &a.max, &b.min, &b.max) {
            return false;
        }
        if (a.center - b.center).norm() > a.bound + b.bound {
            return false;
        }
        match (a.core, b.core) {
            (Core::Box { half }, _) if box_rejects(a, &half, b) => return false,
            (_, Core::Box { half }) if box_rejects(b, &half, a) => return false,
            _ => {}
        }
        self.narrow.set(self.narrow.get() + 1);
        match (a.core, b.core) {
            (Core::Swept { radius: ra, .. }, Core::Swept { radius: rb, .. }) => {
                let r = ra + rb - tolerance;
                segment_segment_distance(&a.seg.0, &a.seg.1, &b.seg.0, &b.seg.1) < r
            }
            _ => {
                let hit = parry3d_f64::query::intersection_test(&self.pose_of(a), a.shape.as_ref(), &self.pose_of(b), b.shape.as_ref())
                    .map(|r| r.intersecting)
                    .unwrap_or(true); // invariant as in `collider_distance`; conservative
                if !hit || tolerance <= 0.0 {
                    return hit;
                }
                self.collider_distance(i, j) < -tolerance
            }
        }
    }

    /// First colliding piece pair between bodies `ba` and `bb`.
    #[inline]
    fn bodies_hit(&self, ba: usize, bb: usize, tolerance: f64) -> Option<(usize, usize)> {
        let (a, b) = (&self.bodies[ba], &self.bodies[bb]);
        if !overlap(&a.min, &a.max, &b.min, &b.max) {
            return None;
        }
        for i in a.colliders.clone() {
            let ci = &self.colliders[i];
            if !overlap(&ci.min, &ci.max, &b.min, &b.max) {
                continue;
            }
            for j in b.colliders.clone() {
                if self.colliders_hit(i, j, tolerance) {
                    return Some((i, j));
                }
            }
        }
        None
    }

    /// Visits every body pair that is checked, with its tolerance, until `f`
    /// returns `Some`.
    fn for_each_pair<T>(&self, mut f: impl FnMut(usize, usize, f64) -> Option<T>) -> Option<T> {
        let held = self.held.map(|(b, _)| b);
        for &(i, j) in &self.self_pairs {
            if let Some(t) = f(i, j, 0.0) {
                return Some(t);
            }
        }
        for l in 0..self.n_links {
            for s in self.first_table..self.bodies.len() {
                if Some(s) == held {
                    continue;
                }
                if let Some(t) = f(l, s, 0.0) {
                    return Some(t);
                }
            }
        }
        if let Some(h) = held {
            let tol = self.contact_tolerance;
            for l in 0..self.n_links {
                if self.gripper[l] {
                    continue;
                }
                if let Some(t) = f(l, h, tol) {
                    return Some(t);
                }
            }
            for s in self.first_table..self.bodies.len() {
                if s == h {
                    continue;
                }
                if let Some(t) = f(h, s, tol) {
                    return Some(t);
                }
            }
        }
        None
    }

    /// The first colliding piece pair at the current poses.
    fn scan(&self) -> Option<(usize, usize)> {
        self.for_each_pair(|a, b, tol| self.bodies_hit(a, b, tol))
    }

    /// Signed distance (m) between bodies `a` and `b` at `q`: positive when
    /// apart, negative (minus the penetration depth) when overlapping. Any
    /// pair may be asked, checked or not. `None` if an id names no body of
    /// this scene or `q` has the wrong length.
    pub fn signed_distance(&mut self, q: &[f64], a: BodyId, b: BodyId) -> Option<f64> {
        let _phase = crate::profile::enter(crate::profile::Phase::Collision);
        let (ba, bb) = (self.body_index(a)?, self.body_index(b)?);
        if q.len() != self.robot.dof() {
            return None;
        }
        self.pose_arm(q);
        Some(self.body_distance(ba, bb, f64::INFINITY))
    }

    /// Minimum signed distance between bodies, or anything ≥ `cutoff` if the
    /// bodies are at least `cutoff` apart (bounding boxes prune the pieces).
    fn body_distance(&self, ba: usize, bb: usize, cutoff: f64) -> f64 {
        let mut best = cutoff;
        for i in self.bodies[ba].colliders.clone() {
            for j in self.bodies[bb].colliders.clone() {
                let (ci, cj) = (&self.colliders[i], &self.colliders[j]);
                if box_gap(&ci.min, &ci.max, &cj.min, &cj.max) >= best {
                    continue;
                }
                best = best.min(self.collider_distance(i, j));
            }
        }
        best
    }

    /// The smallest signed distance over every checked pair at `q` (the
    /// held object's pairs without the contact tolerance): the clearance when
    /// positive, minus the deepest penetration when negative. Returns `f64::INFINITY` when nothing is checked, `NAN` for a `q` of
    /// the wrong length.
    pub fn min_distance_to_obstacles(&mut self, q: &[f64]) -> f64 {
        let _phase = crate::profile::enter(crate::profile::Phase::Collision);
        if q.len() != self.robot.dof() {
            return f64::NAN;
        }
        self.pose_arm(q);
        let mut best = f64::INFINITY;
        self.for_each_pair(|a, b, _| {
            let (ba, bb) = (&self.bodies[a], &self.bodies[b]);
            if box_gap(&ba.min, &ba.max, &bb.min, &bb.max) < best {
                best = best.min(self.body_distance(a, b, best));
            }
            None::<()>
        });
        best
    }

    /// The smallest signed distance at `q` over every checked pair that does
    /// not involve object `skip` (free or held), capped at `cutoff`: what a
    /// loss needs to keep the arm clear of everything but the object it is
    /// about to grasp. The held object's pairs count without the contact
    /// tolerance. `NAN` for a `q` of the wrong length.
    pub fn clearance_excluding(&mut self, q: &[f64], skip: Option<usize>, cutoff: f64) -> f64 {
        let _phase = crate::profile::enter(crate::profile::Phase::Collision);
        if q.len() != self.robot.dof() {
            return f64::NAN;
        }
        self.pose_arm(q);
        let skip = skip.and_then(|o| self.body_index(BodyId::Object(o)));
        let mut best = cutoff;
        self.for_each_pair(|a, b, _| {
            if Some(a) == skip || Some(b) == skip {
                return None::<()>;
            }
            let (ba, bb) = (&self.bodies[a], &self.bodies[b]);
            if box_gap(&ba.min, &ba.max, &bb.min, &bb.max) < best {
                best = best.min(self.body_distance(a, b, best));
            }
            None
        });
        best
    }

    /// World-frame bounding box (min, max) of a body at the last posed
    /// configuration, for viewers and diagnostics.
    pub fn body_aabb(&self, id: BodyId) -> Option<(Vec3, Vec3)> {
        let b = self.body_index(id)?;
        Some((self.bodies[b].min, self.bodies[b].max))
    }
}

/// Signed distance between two of our shapes at world poses: positive when
/// apart, negative when overlapping. A free function for callers outside a
/// scene (losses, tests); it converts both shapes per call.
pub fn shape_signed_distance(
    pose1: &Iso3,
    shape1: &Shape,
    pose2: &Iso3,
    shape2: &Shape,
) -> Result<f64, GeometryError> {
    crate::geometry::parry::shape_signed_distance(pose1, shape1, pose2, shape2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{ObjectKind, SceneObject};
    use rand::{RngExt, SeedableRng};

    /// The capsule fast path of `collider_distance` (GJK on the core
    /// segment, minus the radius) against an independent reference, for
    /// every piece pair with a capsule at random configurations: the
    /// distance from the other piece to the segment's points is convex
    /// along the segment, so a ternary search over exact point projections
    /// finds its minimum. parry's GJK on the rounded capsule stops within its
    /// own tolerance above that (an overestimate a certificate must not
    /// rely on); overlapping pieces take parry's contact query on both paths.
    #[test]
    fn capsule_distances_agree_with_point_projections_along_the_segment() {
        let objects = vec![
            SceneObject { name: "cylinder_1".into(), kind: ObjectKind::Cylinder { radius: 0.025, height: 0.15 } },
            SceneObject { name: "bowl_2".into(), kind: ObjectKind::Bowl { radius: 0.08, height: 0.06, thickness: 0.01 } },
        ];
        let scene = Scene::tabletop(objects);
        let mut c = CollisionChecker::new(&scene).unwrap();
        let mut rng = crate::SeededRng::seed_from_u64(3);
        let (lo, hi) = (c.robot.lower_limits().to_vec(), c.robot.upper_limits().to_vec());
        let (mut compared, mut near, mut overlapping, mut polytope_parry_over) = (0, 0, 0, 0.0f64);
        for _ in 0..400 {
            let q: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| rng.random_range(*l..*h)).collect();
            c.pose_arm(&q);
            for i in 0..c.colliders.len() {
                for j in 0..c.colliders.len() {
                    let (a, b) = (&c.colliders[i], &c.colliders[j]);
                    let Core::Swept { a: sa, b: sb, radius } = a.core else { continue };
                    if a.body == b.body || sa == sb || matches!(b.core, Core::Swept { .. }) {
                        continue;
                    }
                    let (pa, pb) = (c.pose_of(a), c.pose_of(b));
                    let parry = match parry3d_f64::query::distance(&pa, a.shape.as_ref(), &pb, b.shape.as_ref()) {
                        Ok(d) if d.distance > 0.0 => d.distance,
                        _ => signed_distance(&pa, a.shape.as_ref(), &pb, b.shape.as_ref()).unwrap(),
                    };
                    if parry > 0.05 {
                        continue;
                    }
                    let fast = c.collider_distance(i, j);
                    assert_eq!(fast, c.collider_distance(j, i), "pieces {i}, {j}: not symmetric");
                    let at = |t: f64| {
                        let p = pa * to_vector(&(sa + (sb - sa) * t));
                        b.shape.distance_to_point(&pb, p, true)
                    };
                    let (mut l, mut h) = (0.0, 1.0);
                    for _ in 0..200 {
                        let (m1, m2) = (l + (h - l) / 3.0, h - (h - l) / 3.0);
                        if at(m1) <= at(m2) { h = m2 } else { l = m1 }
                    }
                    let segment = at(0.5 * (l + h)).min(at(0.0)).min(at(1.0));
                    if segment > 0.0 {
                        let exact = segment - radius;
                        if b.shape.as_cuboid().is_some() || b.shape.as_convex_polyhedron().is_some() {
                            // Against a polytope the segment's GJK is exact.
                            assert!((fast - exact).abs() < 1e-9, "pieces {i}, {j} at {q:?}: {fast} against {exact}");
                            polytope_parry_over = polytope_parry_over.max(parry - exact);
                        } else {
                            // Against a rounded piece (a cylinder) GJK still
                            // converges from above, within parry's tolerance.
                            assert!(fast - exact > -1e-9 && fast - exact < 5e-5, "pieces {i}, {j} at {q:?}: {fast} against {exact}");
                        }
                    } else {
                        assert_eq!(fast, parry, "pieces {i}, {j}: the segment touches, so both take the contact query");
                    }
                    compared += 1;
                    near += (fast.abs() < 5e-3) as usize;
                    overlapping += (fast < 0.0) as usize;
                }
            }
        }
        eprintln!("{compared} compared, {near} near, {overlapping} overlapping; against polytopes parry's GJK on the capsule overestimates by up to {polytope_parry_over:e} m");
        assert!(compared > 200 && near > 10 && overlapping > 10, "{compared} compared, {near} near, {overlapping} overlapping");
    }
}

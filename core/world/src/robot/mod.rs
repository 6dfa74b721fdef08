//! The robot: a serial kinematic chain loaded from URDF, with forward
//! kinematics, the geometric Jacobian and damped-least-squares inverse
//! kinematics.
//!
//! Why a serial chain and not a tree: TAMP here plans for one arm. The loader
//! keeps the chain from the root link to one end link (the tool frame by
//! default), folds fixed joints into link offsets, and keeps every link that is
//! rigidly attached to the chain (gripper fingers hanging off the palm) so that
//! collision checking sees the whole arm. Actuated joints off the chain are
//! ignored.
//!
//! Hot paths ([`Robot::link_poses`], [`Robot::ee_pose`], [`Robot::jacobian`],
//! [`ik::IkSolver::solve`]) do not allocate: each joint's fixed transform is
//! precomputed at load time and callers pass the output buffers.
//!
//! The URDF reader lives at the edge, in [`urdf`]; mesh files are read by
//! [`crate::geometry::mesh`].

pub mod ik;
pub mod urdf;

use std::path::{Path, PathBuf};

use nalgebra::{Matrix6xX, Unit, UnitQuaternion};

use crate::geometry::mesh::MeshError;
use crate::geometry::{Iso3, Shape, Vec3};

pub use ik::{IkOptions, IkSolver, IkStats};

/// The bundled KUKA LBR iiwa 14 R820 with a parallel gripper (see the comment
/// at the top of the file for its conventions).
pub const IIWA14_URDF: &str = include_str!("../../../../assets/iiwa14.urdf");

/// Home configuration of the bundled iiwa: shoulder and elbow bent so that the
/// gripper points straight down (J2 − J4 + J6 = π) with the tool point 0.55 m
/// in front of the base (+X) and 0.31 m above it: clear of the robot's own
/// links and of a table at the base's height, and away from singularities.
const IIWA14_HOME: [f64; 7] = [0.0, 0.5, 0.0, -1.6, 0.0, std::f64::consts::PI - 2.1, 0.0];

/// Everything that can go wrong turning a URDF into a [`Robot`]. `file` is the
/// URDF's path (or the `source_name` given to [`Robot::from_urdf_str`]).
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("cannot read URDF file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: not a valid URDF: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: link `{link}`: cannot load mesh {}: {source}", mesh.display())]
    Mesh {
        file: String,
        link: String,
        mesh: PathBuf,
        /// Boxed: keeps `RobotError` small on the `Ok` path.
        #[source]
        source: Box<MeshError>,
    },
    #[error("{file}: link `{link}`: mesh filename `{filename}` cannot be resolved: {reason}")]
    MeshPath {
        file: String,
        link: String,
        filename: String,
        reason: String,
    },
    #[error(
        "{file}: joint `{joint}` on the chain is of type {kind}, which is not supported \
         (supported: revolute, continuous, prismatic, fixed)"
    )]
    UnsupportedJoint {
        file: String,
        joint: String,
        kind: String,
    },
    #[error("{file}: joint `{joint}`: {reason}")]
    InvalidJoint {
        file: String,
        joint: String,
        reason: String,
    },
    #[error("{file}: link `{link}`: {reason}")]
    InvalidGeometry {
        file: String,
        link: String,
        reason: String,
    },
    #[error("{file}: joint `{joint}` refers to link `{link}`, which the URDF does not define")]
    UnknownLink {
        file: String,
        joint: String,
        link: String,
    },
    #[error("{file}: end link `{link}` does not exist (links: {available})")]
    UnknownEndLink {
        file: String,
        link: String,
        available: String,
    },
    #[error(
        "{file}: the URDF must have exactly one root link (a link that is no joint's child); found {roots:?}"
    )]
    Root { file: String, roots: Vec<String> },
    #[error("{file}: no chain of joints leads from root link `{root}` to end link `{end}`")]
    NoChain {
        file: String,
        root: String,
        end: String,
    },
    /// A [`RobotSpec`] that does not fit its URDF (a home of the wrong
    /// length or outside the joint limits, a non-finite base or offset).
    #[error("{file}: {reason}")]
    BadSpec { file: String, reason: String },
}

/// Where the declared robots' URDFs are looked up after the domain's own
/// folder: the repository's `assets/` (an absolute path fixed at build time).
pub const ASSETS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets");

/// A robot as a domain declares it (`robot("file.urdf", #{ .. })`): which
/// URDF, which link is the tool, how the base stands, where home is. It is
/// what a serialised [`crate::scene::Scene`] records of its robot, so a
/// scene read back gets the same robot ([`RobotSpec::load_shared`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotSpec {
    /// The URDF file (resolved: the path it was loaded from).
    pub urdf: PathBuf,
    /// The link that ends the chain and carries the tool frame; `None`: the
    /// loader's default end link.
    pub tool: Option<String>,
    /// The tool point's offset in the tool link's frame (m): for an arm
    /// without a gripper, where the grasp point lies beyond its flange.
    pub tool_offset: [f64; 3],
    /// The base: position (m) and turn about +Z (rad), `[x, y, z, yaw]`.
    pub base: [f64; 4],
    /// The home configuration; `None`: every joint at zero, clamped into its limits.
    pub home: Option<Vec<f64>>,
}

impl RobotSpec {
    /// The bare URDF at `urdf`: default tool link, base at the origin.
    pub fn urdf(urdf: &Path) -> RobotSpec {
        RobotSpec { urdf: urdf.to_path_buf(), tool: None, tool_offset: [0.0; 3], base: [0.0; 4], home: None }
    }

    /// Builds the robot: the URDF's joints, limits and collision geometry,
    /// the chain ending at `tool`, the tool point moved by `tool_offset`, the
    /// base posed, home set (checked against the length and the limits).
    pub fn load(&self) -> Result<Robot, RobotError> {
        let file = self.urdf.display().to_string();
        let bad = |reason: String| RobotError::BadSpec { file: file.clone(), reason };
        if !self.base.iter().chain(&self.tool_offset).all(|v| v.is_finite()) {
            return Err(bad(format!("base {:?} and tool offset {:?} must be finite", self.base, self.tool_offset)));
        }
        let options = urdf::UrdfOptions { end_link: self.tool.clone(), ..Default::default() };
        let mut robot = urdf::load_file(&self.urdf, &options)?;
        let [ox, oy, oz] = self.tool_offset;
        robot.tool = Attachment::new(robot.tool.body, robot.tool.offset * Iso3::translation(ox, oy, oz));
        let [x, y, z, yaw] = self.base;
        robot.base_pose = Iso3::new(Vec3::new(x, y, z), Vec3::new(0.0, 0.0, yaw));
        if let Some(home) = &self.home {
            if home.len() != robot.dof() {
                return Err(bad(format!("home has {} values; the chain to `{}` has {} joints ({})", home.len(), robot.tool_name, robot.dof(), robot.joint_names.join(", "))));
            }
            if !robot.set_home(home) {
                let out: Vec<String> = home
                    .iter()
                    .enumerate()
                    .filter(|&(i, v)| !(*v >= robot.lower[i] && *v <= robot.upper[i]))
                    .map(|(i, v)| format!("{} = {v} not in [{}, {}]", robot.joint_names[i], robot.lower[i], robot.upper[i]))
                    .collect();
                return Err(bad(format!("home is outside the joint limits: {}", out.join("; "))));
            }
        }
        robot.spec = Some(self.clone());
        Ok(robot)
    }

    /// [`RobotSpec::load`], shared: one robot per spec per process, so every
    /// scene of a domain (and every scene read back from JSON) holds the same
    /// `Arc` and shares the collision geometry prepared for it.
    pub fn load_shared(&self) -> Result<std::sync::Arc<Robot>, RobotError> {
        type Cache = std::sync::Mutex<Vec<(RobotSpec, std::sync::Arc<Robot>)>>;
        static CACHE: std::sync::OnceLock<Cache> = std::sync::OnceLock::new();
        let cache = CACHE.get_or_init(Default::default);
        if let Some((_, r)) = cache.lock().unwrap_or_else(|e| e.into_inner()).iter().find(|(s, _)| s == self) {
            return Ok(r.clone());
        }
        let robot = std::sync::Arc::new(self.load()?);
        let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, r)) = cache.iter().find(|(s, _)| s == self) {
            return Ok(r.clone());
        }
        cache.push((self.clone(), robot.clone()));
        Ok(robot)
    }
}

/// One link of the robot with its geometry, in the link's own frame (the
/// URDF link frame; poses come from [`Robot::link_poses`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLink {
    pub name: String,
    /// Collision shapes. Meshes are replaced by their convex hull
    /// ([`Shape::ConvexHull`]).
    pub collision: Vec<(Iso3, Shape)>,
    /// Visual shapes, for viewers. Meshes are kept as [`Shape::TriMesh`].
    pub visual: Vec<(Iso3, Shape)>,
}

/// How an actuated joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, in radians. URDF `continuous` joints are
    /// revolute joints bounded to ±2π so that sampling and IK stay finite.
    Revolute,
    /// Translation along the axis, in metres.
    Prismatic,
}

/// An actuated joint, precomputed for FK.
#[derive(Debug, Clone)]
pub(crate) struct Joint {
    pub(crate) kind: JointKind,
    /// Pose of the joint frame (at q = 0) in the frame of the previous
    /// actuated joint's child (or the robot base), with fixed joints folded in.
    pub(crate) origin: Iso3,
    pub(crate) axis: Unit<Vec3>,
}

impl Joint {
    /// `frame` moved across the joint at position `q`.
    #[inline]
    fn apply(&self, frame: &Iso3, q: f64) -> Iso3 {
        self.move_at(frame * self.origin, q)
    }

    /// The joint frame `at_joint` (world pose of the joint at q = 0) moved by `q`.
    #[inline]
    fn move_at(&self, mut at_joint: Iso3, q: f64) -> Iso3 {
        match self.kind {
            JointKind::Revolute => {
                at_joint.rotation *= UnitQuaternion::from_axis_angle(&self.axis, q)
            }
            JointKind::Prismatic => {
                at_joint.translation.vector += at_joint.rotation * (self.axis.into_inner() * q);
            }
        }
        at_joint
    }
}

/// Where a frame sits on the chain: on the body after `body` actuated joints
/// (0 = the base body), at `offset` from that body's frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Attachment {
    pub(crate) body: usize,
    pub(crate) offset: Iso3,
    /// `offset` is exactly the identity.
    pub(crate) at_body_frame: bool,
}

impl Attachment {
    pub(crate) fn new(body: usize, offset: Iso3) -> Attachment {
        Attachment {
            body,
            offset,
            at_body_frame: offset == Iso3::identity(),
        }
    }
}

/// What the loader hands over to build a [`Robot`].
pub(crate) struct Chain {
    pub(crate) name: String,
    pub(crate) joint_names: Vec<String>,
    pub(crate) joints: Vec<Joint>,
    /// (lower, upper, velocity) per actuated joint.
    pub(crate) limits: Vec<(f64, f64, f64)>,
    pub(crate) links: Vec<(RobotLink, Attachment)>,
    pub(crate) tool: Attachment,
    pub(crate) tool_name: String,
    /// The last chain link with geometry (carries the tool).
    pub(crate) carrier: Option<String>,
}

/// A serial-chain robot. Build it with [`Robot::from_urdf_file`],
/// [`Robot::from_urdf_str`] or [`Robot::iiwa14`].
#[derive(Debug, Clone)]
pub struct Robot {
    name: String,
    joint_names: Vec<String>,
    joints: Vec<Joint>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    velocity: Vec<f64>,
    links: Vec<RobotLink>,
    /// Parallel to `links`, sorted by `body`.
    attachments: Vec<Attachment>,
    tool: Attachment,
    tool_name: String,
    ee_link: usize,
    base_pose: Iso3,
    home: Vec<f64>,
    /// How it was declared; `None` for the bundled iiwa14 and robots built
    /// by the URDF functions directly.
    spec: Option<RobotSpec>,
}

impl Robot {
    /// Loads a URDF file; mesh paths are resolved relative to its directory.
    /// The chain ends at the default end link (see [`urdf::UrdfOptions`]).
    pub fn from_urdf_file(path: &Path) -> Result<Robot, RobotError> {
        urdf::load_file(path, &urdf::UrdfOptions::default())
    }

    /// Loads a URDF document held in memory. `base_dir` resolves relative mesh
    /// paths; `source_name` names the document in error messages.
    pub fn from_urdf_str(
        xml: &str,
        base_dir: &Path,
        source_name: &str,
    ) -> Result<Robot, RobotError> {
        urdf::load_str(xml, base_dir, source_name, &urdf::UrdfOptions::default())
    }

    /// The bundled iiwa 14 with its gripper; the tool frame is `iiwa_tool`
    /// (origin between the finger tips, +Z approach, fingers close along ±Y).
    /// The document is parsed once per process; later calls clone it.
    pub fn iiwa14() -> Robot {
        static PARSED: std::sync::OnceLock<Robot> = std::sync::OnceLock::new();
        PARSED
            .get_or_init(|| {
                // Invariant: the bundled URDF parses and has no meshes (tested in
                // tests/robot.rs, `bundled_iiwa_loads`), so this cannot fail.
                let mut robot = Robot::from_urdf_str(IIWA14_URDF, Path::new("."), "assets/iiwa14.urdf")
                    .expect("the bundled iiwa14.urdf is valid");
                robot.home = IIWA14_HOME.to_vec();
                robot
            })
            .clone()
    }

    pub(crate) fn from_chain(chain: Chain) -> Robot {
        let Chain {
            name,
            joint_names,
            joints,
            limits,
            mut links,
            tool,
            tool_name,
            carrier,
        } = chain;
        // Stable sort: links keep URDF chain order within a body.
        links.sort_by_key(|(_, a)| a.body);
        let (links, attachments): (Vec<_>, Vec<_>) = links.into_iter().unzip();
        let lower: Vec<f64> = limits.iter().map(|l| l.0).collect();
        let upper: Vec<f64> = limits.iter().map(|l| l.1).collect();
        let velocity = limits.iter().map(|l| l.2).collect();
        // The link carrying the tool: the last chain link with geometry (the
        // loader names it); 0 if the chain has no geometry at all.
        let ee_link = carrier
            .and_then(|name| links.iter().position(|l: &RobotLink| l.name == name))
            .unwrap_or(0);
        // Home: every joint at zero, moved inside its limits.
        let home = lower
            .iter()
            .zip(&upper)
            .map(|(&lo, &hi): (&f64, &f64)| 0.0f64.clamp(lo, hi))
            .collect();
        Robot {
            name,
            joint_names,
            joints,
            lower,
            upper,
            velocity,
            links,
            attachments,
            tool,
            tool_name,
            ee_link,
            base_pose: Iso3::identity(),
            home,
            spec: None,
        }
    }

    /// The declaration this robot was built from ([`RobotSpec::load`]);
    /// `None` for the bundled iiwa14 and robots loaded without one.
    pub fn spec(&self) -> Option<&RobotSpec> {
        self.spec.as_ref()
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    pub fn joint_kinds(&self) -> impl Iterator<Item = JointKind> + '_ {
        self.joints.iter().map(|j| j.kind)
    }

    pub fn lower_limits(&self) -> &[f64] {
        &self.lower
    }

    pub fn upper_limits(&self) -> &[f64] {
        &self.upper
    }

    /// Velocity limits from the URDF (rad/s or m/s; 0 where the URDF gives none).
    pub fn velocity_limits(&self) -> &[f64] {
        &self.velocity
    }

    /// Name of the link whose frame is the tool (end-effector) frame.
    pub fn tool_link_name(&self) -> &str {
        &self.tool_name
    }

    /// Pose of the robot's root link in the world.
    pub fn base_pose(&self) -> Iso3 {
        self.base_pose
    }

    /// Poses the base. A robot built from a [`RobotSpec`] forgets it (the
    /// spec could no longer rebuild it).
    pub fn set_base_pose(&mut self, pose: Iso3) {
        self.base_pose = pose;
        self.spec = None;
    }

    /// Every link with geometry on the chain, base first, in chain order
    /// (links on the same rigid body keep URDF order).
    pub fn links(&self) -> &[RobotLink] {
        &self.links
    }

    /// Index into [`Robot::links`] of the named link.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Number of actuated joints between the base and each link (links with
    /// the same number are on one rigid body). Parallel to [`Robot::links`].
    pub fn link_bodies(&self) -> impl Iterator<Item = usize> + '_ {
        self.attachments.iter().map(|a| a.body)
    }

    /// Pose of each link's frame in the frame of its rigid body (the body
    /// after [`link_bodies`](Self::link_bodies) actuated joints). Parallel to
    /// [`Robot::links`].
    pub fn link_offsets(&self) -> impl Iterator<Item = Iso3> + '_ {
        self.attachments.iter().map(|a| a.offset)
    }

    /// Each actuated joint's axis at `q`: a point on it and its unit
    /// direction (for a prismatic joint, the direction of travel), in the
    /// world frame, written to `out` (`dof` entries). Does not allocate.
    ///
    /// # Panics
    /// If `q.len() != self.dof()` or `out.len() != self.dof()`.
    pub fn joint_axes(&self, q: &[f64], out: &mut [(Vec3, Vec3)]) {
        assert_eq!(q.len(), self.dof(), "joint_axes: q has the wrong length");
        assert_eq!(out.len(), self.dof(), "joint_axes: out has the wrong length");
        let mut frame = self.base_pose;
        for ((joint, &qk), slot) in self.joints.iter().zip(q).zip(out.iter_mut()) {
            let at_joint = frame * joint.origin;
            *slot = (at_joint.translation.vector, at_joint.rotation * joint.axis.into_inner());
            frame = joint.move_at(at_joint, qk);
        }
    }

    /// Joint `k`'s axis in the frame of the body it moves (the body after
    /// `k + 1` actuated joints, whose frame origin is on the axis); zero for
    /// an unknown joint.
    pub fn joint_axis_local(&self, k: usize) -> Vec3 {
        self.joints.get(k).map_or(Vec3::zeros(), |j| j.axis.into_inner())
    }

    /// Is joint `k` prismatic?
    pub fn is_prismatic(&self, k: usize) -> bool {
        self.joints.get(k).is_some_and(|j| j.kind == JointKind::Prismatic)
    }

    /// An upper bound, over every configuration, on how fast a point of body
    /// `body` (the rigid body after `body` actuated joints) lying within
    /// `extent` metres of that body's frame origin moves per unit of joint
    /// `k` (m/rad, or m/m for a prismatic joint), the other joints held: its
    /// distance from joint `k`'s axis (the joint frame's origin is on it),
    /// bounded by the fixed offsets down the chain. Zero when joint `k` does
    /// not move the body (`k >= body`). Summed over joints with the joint
    /// increments, it bounds the Cartesian displacement of the body along a
    /// joint-space segment (conservative advancement,
    /// [`crate::collision::CollisionChecker::certify_motion`]).
    pub fn lever_arm(&self, k: usize, body: usize, extent: f64) -> f64 {
        if k >= body || k >= self.joints.len() {
            return 0.0;
        }
        if self.joints[k].kind == JointKind::Prismatic {
            return 1.0;
        }
        let mut reach = extent.max(0.0);
        for m in k + 1..body.min(self.joints.len()) {
            reach += self.joints[m].origin.translation.vector.norm();
            if self.joints[m].kind == JointKind::Prismatic {
                reach += self.lower[m].abs().max(self.upper[m].abs());
            }
        }
        reach
    }

    /// World pose of each link's frame at configuration `q`, written to `out`.
    /// Does not allocate.
    ///
    /// # Panics
    /// If `q.len() != self.dof()` or `out.len() != self.links().len()`
    /// (a programming error, not a user input).
    pub fn link_poses(&self, q: &[f64], out: &mut [Iso3]) {
        assert_eq!(q.len(), self.dof(), "link_poses: q has the wrong length");
        assert_eq!(
            out.len(),
            self.links.len(),
            "link_poses: out has the wrong length"
        );
        let mut frame = self.base_pose;
        let mut applied = 0;
        for (slot, attachment) in out.iter_mut().zip(&self.attachments) {
            while applied < attachment.body {
                frame = self.joints[applied].apply(&frame, q[applied]);
                applied += 1;
            }
            // Most links sit at their body's frame; skip the identity product.
            *slot = if attachment.at_body_frame {
                frame
            } else {
                frame * attachment.offset
            };
        }
    }

    /// World pose of the frame of the body after `body` actuated joints.
    #[inline]
    fn body_frame(&self, q: &[f64], body: usize) -> Iso3 {
        let mut frame = self.base_pose;
        for (joint, &qi) in self.joints[..body].iter().zip(q) {
            frame = joint.apply(&frame, qi);
        }
        frame
    }

    /// World pose of the tool frame at `q`.
    ///
    /// # Panics
    /// If `q.len() != self.dof()`.
    pub fn ee_pose(&self, q: &[f64]) -> Iso3 {
        assert_eq!(q.len(), self.dof(), "ee_pose: q has the wrong length");
        self.body_frame(q, self.tool.body) * self.tool.offset
    }

    /// Index into [`Robot::links`] of the link that carries the tool frame
    /// (rigidly: a held object moves with it).
    pub fn ee_link(&self) -> usize {
        self.ee_link
    }

    /// Link pairs excluded from self-collision checks, each as `(i, j)` with
    /// `i < j`, sorted. The rule:
    /// 1. links on the same rigid body (no actuated joint between them: the
    ///    palm and the fingers, links fused by fixed joints);
    /// 2. links separated by exactly one actuated joint (parent and child:
    ///    their geometry meets at the joint by construction);
    /// 3. any other pair whose collision shapes touch or overlap at the home
    ///    configuration ([`Robot::home`]), since a pair in contact at rest is
    ///    modelled as touching by design (this also covers pairs that touch
    ///    in every configuration, which touch at home). A pair whose distance cannot be
    ///    computed (an unsupported shape) is kept (checked), never excluded
    ///    silently.
    pub fn adjacent_pairs(&self) -> Vec<(usize, usize)> {
        let n = self.links.len();
        let mut poses = vec![Iso3::identity(); n];
        self.link_poses(&self.home, &mut poses);
        let mut pairs = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let (bi, bj) = (self.attachments[i].body, self.attachments[j].body);
                if bj - bi <= 1 || self.touching(i, j, &poses) {
                    pairs.push((i, j));
                }
            }
        }
        pairs
    }

    fn touching(&self, i: usize, j: usize, poses: &[Iso3]) -> bool {
        self.links[i].collision.iter().any(|(oi, si)| {
            self.links[j].collision.iter().any(|(oj, sj)| {
                crate::geometry::parry::shape_signed_distance(
                    &(poses[i] * oi),
                    si,
                    &(poses[j] * oj),
                    sj,
                )
                .is_ok_and(|d| d <= 0.0)
            })
        })
    }

    /// Geometric Jacobian of the tool frame in world coordinates at `q`: row
    /// 0..3 linear velocity, rows 3..6 angular velocity, one column per
    /// actuated joint. `out` is resized (allocating) only if it does not have
    /// `dof` columns.
    ///
    /// # Panics
    /// If `q.len() != self.dof()`.
    pub fn jacobian(&self, q: &[f64], out: &mut Matrix6xX<f64>) {
        assert_eq!(q.len(), self.dof(), "jacobian: q has the wrong length");
        if out.ncols() != self.dof() {
            *out = Matrix6xX::zeros(self.dof());
        }
        self.jacobian_and_pose(q, out);
    }

    /// Fills the Jacobian (which must have `dof` columns) and returns the tool
    /// pose, in one pass over the chain.
    pub(crate) fn jacobian_and_pose(&self, q: &[f64], out: &mut Matrix6xX<f64>) -> Iso3 {
        let mut frame = self.base_pose;
        // First pass: store each joint's world axis (angular rows) and origin
        // (linear rows, temporarily) while walking the chain.
        for (k, (joint, &qk)) in self.joints.iter().zip(q).enumerate() {
            let at_joint = frame * joint.origin;
            let axis = at_joint.rotation * joint.axis.into_inner();
            let origin = at_joint.translation.vector;
            out.fixed_view_mut::<3, 1>(0, k).copy_from(&origin);
            out.fixed_view_mut::<3, 1>(3, k).copy_from(&axis);
            frame = joint.move_at(at_joint, qk);
        }
        // Invariant: the chain ends at the tool's link, so the tool rides on
        // the last body (`tool.body == dof`, set by the loader) and every joint moves it.
        let tool = frame * self.tool.offset;
        let p = tool.translation.vector;
        for (k, joint) in self.joints.iter().enumerate() {
            let axis: Vec3 = out.fixed_view::<3, 1>(3, k).into_owned();
            match joint.kind {
                JointKind::Revolute => {
                    let origin: Vec3 = out.fixed_view::<3, 1>(0, k).into_owned();
                    out.fixed_view_mut::<3, 1>(0, k)
                        .copy_from(&axis.cross(&(p - origin)));
                }
                JointKind::Prismatic => {
                    out.fixed_view_mut::<3, 1>(0, k).copy_from(&axis);
                    out.fixed_view_mut::<3, 1>(3, k).fill(0.0);
                }
            }
        }
        tool
    }

    /// Is `q` of the right length and inside the joint limits (inclusive)?
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(self.lower.iter().zip(&self.upper))
                .all(|(&v, (&lo, &hi))| v >= lo && v <= hi)
    }

    /// Clamps `q` into the joint limits in place.
    pub fn clamp_to_limits(&self, q: &mut [f64]) {
        for (v, (&lo, &hi)) in q.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
            *v = v.clamp(lo, hi);
        }
    }

    /// A collision-free home configuration. For [`Robot::iiwa14`]:
    /// `[0, 0.5, 0, -1.6, 0, π − 2.1, 0]`, the gripper pointing straight down,
    /// tool point at (0.55, 0, 0.31) in the base frame (tested free of
    /// self-collision). For a loaded URDF:
    /// every joint at zero, clamped into its limits (override with
    /// [`Robot::set_home`]).
    pub fn home(&self) -> Vec<f64> {
        self.home.clone()
    }

    /// Replaces the home configuration (it must be within limits).
    pub fn set_home(&mut self, q: &[f64]) -> bool {
        if self.within_limits(q) {
            self.home = q.to_vec();
            if let Some(spec) = &mut self.spec {
                spec.home = Some(q.to_vec());
            }
            true
        } else {
            false
        }
    }
}

//! Scenes: a robot, the tables objects rest on, fixed bodies that are not
//! supports, and movable objects of five kinds (the paper's cylinders, bowls
//! and vases, boxes, and convex meshes). A domain script declares its scene;
//! [`Scene::tabletop`] is the paper's (a KUKA iiwa between a START and a GOAL
//! table), for benches and tests.
//!
//! Why the split between [`Scene`] and [`WorldState`]: the scene is what does
//! not change during a task (robot, tables, the objects' shapes); the state is
//! what planning changes (the arm configuration, where each object is, what is
//! held). Collision checkers are built once per scene and re-posed per state.
//!
//! Object frames: origin at the centre of the object's bottom face, +Z up, so
//! an object standing on a table has its pose's translation on the table top.
//!
//! Grasp geometry (used by the grasp-legality test): cylinders are grasped
//! from the side ([`ObjectKind::side_grasp_height_range`]); bowls and vases
//! from above, on their lip: the fingers straddle the rim wall, one inside the
//! mouth and one outside ([`ObjectKind::lip_radius`],
//! [`ObjectKind::lip_thickness`], [`ObjectKind::lip_height`],
//! [`ObjectKind::mouth_depth`]). Bowls and vases are therefore hollow
//! compounds of convex pieces.

use std::f64::consts::PI;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::geometry::{Iso3, Pt3, Shape, Vec3};
use crate::robot::Robot;

/// Number of convex wall pieces around a bowl's or vase's rim. 16 keeps the
/// polygonal rim within 2% of the circle's radius while keeping checks cheap.
pub const RIM_SEGMENTS: usize = 16;

/// Height of both table tops (m). The robot's base stands at z = 0, on a
/// pedestal level with the tables, so the arm reaches the table tops both from
/// above and from the side.
pub const TABLE_TOP_Z: f64 = 0.0;
/// Thickness of the table body below its top (m): tables are solid blocks
/// reaching down to the floor, so no plan can pass under a table.
pub const TABLE_HEIGHT: f64 = 0.7;
/// Height of the paper's floor (m), the default of [`Scene::floor_z`]: the
/// tables' bottom, where an object let go over no table comes to rest.
pub const DEFAULT_FLOOR_Z: f64 = TABLE_TOP_Z - TABLE_HEIGHT;
/// Half extents of each table top (m): `[radial, tangential]`. Each table's
/// local +x points radially away from the robot base, so local −x is the
/// table's FRONT (nearest the robot) and +x its BACK.
pub const TABLE_HALF_EXTENTS: [f64; 2] = [0.15, 0.2];
/// Horizontal distance from the robot base axis to each table's centre (m).
/// With the half extents above, the table tops span 0.52 m to 0.82 m from
/// the base axis. Measured with `cargo run -p metatamp-tamp --example
/// reach_map`: the iiwa14 with this gripper reaches horizontal (side) grasps
/// at table height from ~0.55 m to ~0.95 m, and downward (top) grasps from
/// ~0.5 m to ~0.8 m; nearer than that the folded wrist collides with the arm.
pub const TABLE_DISTANCE: f64 = 0.67;
/// Direction (yaw about +Z from the world +x axis) of the START table's
/// centre as seen from the base: to the robot's right.
pub const START_TABLE_YAW: f64 = -std::f64::consts::FRAC_PI_4;
/// Direction of the GOAL table's centre: to the robot's left, mirroring the
/// start table. Objects placed near the FRONT of the goal table (local −x,
/// nearest the robot) block the arm's way to its back: place order matters,
/// as in the paper.
pub const GOAL_TABLE_YAW: f64 = std::f64::consts::FRAC_PI_4;

/// The pose of a default table's top centre, facing away from the base.
pub fn table_pose(yaw: f64) -> Iso3 {
    Iso3::new(
        Vec3::new(TABLE_DISTANCE * yaw.cos(), TABLE_DISTANCE * yaw.sin(), TABLE_TOP_Z),
        Vec3::new(0.0, 0.0, yaw),
    )
}
/// Index of the start table in [`Scene::tables`] for [`Scene::tabletop`].
pub const START_TABLE: usize = 0;
/// Index of the goal table in [`Scene::tables`] for [`Scene::tabletop`].
pub const GOAL_TABLE: usize = 1;

/// A scene description that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    #[error("object `{object}`: {reason}")]
    BadObject { object: String, reason: String },
    #[error("table `{table}`: {reason}")]
    BadTable { table: String, reason: String },
    #[error("body `{body}`: {reason}")]
    BadBody { body: String, reason: String },
    #[error("world state: {reason}")]
    BadState { reason: String },
}

/// The object kinds: the paper's three, boxes and convex meshes, with their
/// sizes as parameters (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ObjectKind {
    /// A solid upright cylinder. Grasped from the side.
    Cylinder { radius: f64, height: f64 },
    /// An open bowl: a base disc of `thickness` and a vertical wall of radial
    /// `thickness` whose outer radius is `radius`. Grasped from above, on the rim.
    Bowl { radius: f64, height: f64, thickness: f64 },
    /// A vase: a solid cylindrical body, then a hollow narrower neck (outer
    /// radius `neck_radius`, wall `thickness`), topped by a hollow lip flange
    /// (outer radius `lip_radius` ≥ `neck_radius`, height `lip_height`) whose
    /// opening is the neck's. Grasped from above, on the lip.
    Vase {
        body_radius: f64,
        body_height: f64,
        neck_radius: f64,
        neck_height: f64,
        lip_radius: f64,
        lip_height: f64,
        thickness: f64,
    },
    /// An upright box (its yaw is the object pose's), `half_x` × `half_y`
    /// half extents, `height` tall. Grasped from the side, on two faces.
    Box { half_x: f64, half_y: f64, height: f64 },
    /// The convex hull of a mesh file (`file`, scaled by `scale`), moved so
    /// that its lowest point is at z = 0 and its bounding box is centred on
    /// the z axis: `points` are the hull's vertices in the object frame.
    Mesh { file: std::path::PathBuf, scale: f64, points: Vec<Pt3> },
}

/// Volume of the convex hull of `points` (parry's hull, m³; 0 if degenerate).
fn hull_volume(points: &[Pt3]) -> f64 {
    match crate::geometry::parry::convex_hull(points, "mesh object") {
        Ok(h) => h.mass_properties(1.0).mass(),
        Err(_) => 0.0,
    }
}

/// Area of a regular `n`-gon with circumradius `r`.
fn polygon_area(r: f64, n: usize) -> f64 {
    0.5 * n as f64 * r * r * (2.0 * PI / n as f64).sin()
}

/// Vertex `i` of the regular rim polygon with circumradius `r` at height `z`.
fn rim_vertex(r: f64, i: usize, z: f64) -> Pt3 {
    let a = 2.0 * PI * i as f64 / RIM_SEGMENTS as f64;
    Pt3::new(r * a.cos(), r * a.sin(), z)
}

/// A hollow ring between circumradii `r_in < r_out`, from `z0` to `z1`, as
/// [`RIM_SEGMENTS`] convex prisms that tile it exactly (no gaps, no overlap).
fn ring(r_in: f64, r_out: f64, z0: f64, z1: f64, out: &mut Vec<(Iso3, Shape)>) {
    for i in 0..RIM_SEGMENTS {
        let mut points = Vec::with_capacity(8);
        for k in [i, i + 1] {
            for r in [r_in, r_out] {
                for z in [z0, z1] {
                    points.push(rim_vertex(r, k, z));
                }
            }
        }
        out.push((Iso3::identity(), Shape::ConvexHull { points }));
    }
}

/// A solid cylinder of `radius` from `z0` to `z1` in the object frame.
fn upright_cylinder(radius: f64, z0: f64, z1: f64) -> (Iso3, Shape) {
    (
        Iso3::translation(0.0, 0.0, 0.5 * (z0 + z1)),
        Shape::Cylinder { radius, half_height: 0.5 * (z1 - z0) },
    )
}

impl ObjectKind {
    /// A short name of the kind ("cylinder", "bowl", "vase").
    pub fn kind_name(&self) -> &'static str {
        match self {
            Self::Cylinder { .. } => "cylinder",
            Self::Bowl { .. } => "bowl",
            Self::Vase { .. } => "vase",
            Self::Box { .. } => "box",
            Self::Mesh { .. } => "mesh",
        }
    }

    /// A mesh object: the hull of `points` (a mesh's vertices, any frame),
    /// moved so that the lowest point is at z = 0 and the bounding box is
    /// centred on the z axis.
    pub fn mesh(file: std::path::PathBuf, scale: f64, points: &[Pt3]) -> ObjectKind {
        let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
        for p in points {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        let shift = Vec3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), lo.z);
        ObjectKind::Mesh { file, scale, points: points.iter().map(|p| p - shift).collect() }
    }

    /// Checks that every size is positive and finite and the parts fit
    /// together (a wall thinner than the radius, a neck narrower than the body).
    pub fn validate(&self, name: &str) -> Result<(), SceneError> {
        let bad = |reason: String| SceneError::BadObject { object: name.to_string(), reason };
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(bad(format!("{field} must be positive and finite, got {v}"))) }
        };
        match *self {
            Self::Cylinder { radius, height } => {
                positive("radius", radius)?;
                positive("height", height)
            }
            Self::Bowl { radius, height, thickness } => {
                positive("radius", radius)?;
                positive("height", height)?;
                positive("thickness", thickness)?;
                if thickness >= radius {
                    return Err(bad(format!("thickness {thickness} must be less than radius {radius}")));
                }
                if thickness >= height {
                    return Err(bad(format!("thickness {thickness} must be less than height {height}")));
                }
                Ok(())
            }
            Self::Vase { body_radius, body_height, neck_radius, neck_height, lip_radius, lip_height, thickness } => {
                for (f, v) in [
                    ("body_radius", body_radius),
                    ("body_height", body_height),
                    ("neck_radius", neck_radius),
                    ("neck_height", neck_height),
                    ("lip_radius", lip_radius),
                    ("lip_height", lip_height),
                    ("thickness", thickness),
                ] {
                    positive(f, v)?;
                }
                if neck_radius > body_radius {
                    return Err(bad(format!("neck_radius {neck_radius} must not exceed body_radius {body_radius}")));
                }
                if lip_radius < neck_radius {
                    return Err(bad(format!("lip_radius {lip_radius} must be at least neck_radius {neck_radius}")));
                }
                if thickness >= neck_radius {
                    return Err(bad(format!("thickness {thickness} must be less than neck_radius {neck_radius}")));
                }
                Ok(())
            }
            Self::Box { half_x, half_y, height } => {
                positive("half_x", half_x)?;
                positive("half_y", half_y)?;
                positive("height", height)
            }
            Self::Mesh { ref points, .. } => {
                if points.len() < 4 || points.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
                    return Err(bad(format!("a mesh object needs at least 4 finite points, got {}", points.len())));
                }
                positive("height", self.height())?;
                positive("footprint radius", self.footprint_radius())
            }
        }
    }

    /// The collision shape in the object frame (origin at the centre of the
    /// bottom face, +Z up). Cylinders are one [`Shape::Cylinder`]; bowls and
    /// vases are [`Shape::Compound`]s of convex pieces, hollow inside.
    pub fn shape(&self) -> Shape {
        match *self {
            Self::Cylinder { radius, height } => {
                Shape::Compound { parts: vec![upright_cylinder(radius, 0.0, height)] }
            }
            Self::Bowl { radius, height, thickness } => {
                let r_in = radius - thickness;
                let mut parts = Vec::with_capacity(RIM_SEGMENTS + 1);
                // Base: the inner polygon as a prism, so base and wall tile.
                let base: Vec<Pt3> = (0..RIM_SEGMENTS)
                    .flat_map(|i| [rim_vertex(r_in, i, 0.0), rim_vertex(r_in, i, thickness)])
                    .collect();
                parts.push((Iso3::identity(), Shape::ConvexHull { points: base }));
                ring(r_in, radius, 0.0, height, &mut parts);
                Shape::Compound { parts }
            }
            Self::Vase { body_radius, body_height, neck_radius, neck_height, lip_radius, lip_height, thickness } => {
                let r_open = neck_radius - thickness;
                let z_neck = body_height + neck_height;
                let mut parts = Vec::with_capacity(2 * RIM_SEGMENTS + 1);
                parts.push(upright_cylinder(body_radius, 0.0, body_height));
                ring(r_open, neck_radius, body_height, z_neck, &mut parts);
                ring(r_open, lip_radius, z_neck, z_neck + lip_height, &mut parts);
                Shape::Compound { parts }
            }
            Self::Box { half_x, half_y, height } => Shape::Compound {
                parts: vec![(Iso3::translation(0.0, 0.0, 0.5 * height), Shape::Box { half_extents: Vec3::new(half_x, half_y, 0.5 * height) })],
            },
            Self::Mesh { ref points, .. } => Shape::Compound { parts: vec![(Iso3::identity(), Shape::ConvexHull { points: points.clone() })] },
        }
    }

    /// Total height above the bottom face.
    pub fn height(&self) -> f64 {
        match *self {
            Self::Cylinder { height, .. } | Self::Bowl { height, .. } => height,
            Self::Vase { body_height, neck_height, lip_height, .. } => body_height + neck_height + lip_height,
            Self::Box { height, .. } => height,
            Self::Mesh { ref points, .. } => points.iter().map(|p| p.z).fold(0.0, f64::max),
        }
    }

    /// Radius of the smallest upright cylinder about the object's Z axis that
    /// contains it (for placement spacing and table-fit tests).
    pub fn footprint_radius(&self) -> f64 {
        match *self {
            Self::Cylinder { radius, .. } | Self::Bowl { radius, .. } => radius,
            Self::Vase { body_radius, lip_radius, .. } => body_radius.max(lip_radius),
            Self::Box { half_x, half_y, .. } => half_x.hypot(half_y),
            Self::Mesh { ref points, .. } => points.iter().map(|p| p.x.hypot(p.y)).fold(0.0, f64::max),
        }
    }

    /// Volume of [`ObjectKind::shape`] (the polygonal rims included), m³.
    pub fn volume(&self) -> f64 {
        let n = RIM_SEGMENTS;
        match *self {
            Self::Cylinder { radius, height } => PI * radius * radius * height,
            Self::Bowl { radius, height, thickness } => {
                let r_in = radius - thickness;
                polygon_area(r_in, n) * thickness + (polygon_area(radius, n) - polygon_area(r_in, n)) * height
            }
            Self::Vase { body_radius, body_height, neck_radius, neck_height, lip_radius, lip_height, thickness } => {
                let open = polygon_area(neck_radius - thickness, n);
                PI * body_radius * body_radius * body_height
                    + (polygon_area(neck_radius, n) - open) * neck_height
                    + (polygon_area(lip_radius, n) - open) * lip_height
            }
            Self::Box { half_x, half_y, height } => 4.0 * half_x * half_y * height,
            Self::Mesh { ref points, .. } => hull_volume(points),
        }
    }

    /// Radius (from the object's axis) of the centre line of the rim wall that
    /// a top grasp pinches: the finger tips' midpoint should be here. `None`
    /// for kinds that are not grasped by a lip (cylinders).
    pub fn lip_radius(&self) -> Option<f64> {
        match *self {
            Self::Cylinder { .. } | Self::Box { .. } | Self::Mesh { .. } => None,
            Self::Bowl { radius, thickness, .. } => Some(radius - 0.5 * thickness),
            Self::Vase { neck_radius, lip_radius, thickness, .. } => {
                Some(0.5 * (neck_radius - thickness + lip_radius))
            }
        }
    }

    /// Radial width of the rim wall (the fingers must open wider than this).
    pub fn lip_thickness(&self) -> Option<f64> {
        match *self {
            Self::Cylinder { .. } | Self::Box { .. } | Self::Mesh { .. } => None,
            Self::Bowl { thickness, .. } => Some(thickness),
            Self::Vase { neck_radius, lip_radius, thickness, .. } => Some(lip_radius - neck_radius + thickness),
        }
    }

    /// Height of the top of the rim above the bottom face (where a top grasp's
    /// finger tips close, minus however deep the fingers reach).
    pub fn lip_height(&self) -> Option<f64> {
        match self {
            Self::Bowl { .. } | Self::Vase { .. } => Some(self.height()),
            _ => None,
        }
    }

    /// How far below the rim top the inside of the mouth goes before it meets
    /// the bottom (bowl base, vase body top): the most an inner finger can dip.
    pub fn mouth_depth(&self) -> Option<f64> {
        match *self {
            Self::Cylinder { .. } | Self::Box { .. } | Self::Mesh { .. } => None,
            Self::Bowl { height, thickness, .. } => Some(height - thickness),
            Self::Vase { neck_height, lip_height, .. } => Some(neck_height + lip_height),
        }
    }

    /// Free radius inside the mouth (inscribed in the polygonal inner wall):
    /// anything narrower can sit inside.
    pub fn mouth_radius(&self) -> Option<f64> {
        let c = (PI / RIM_SEGMENTS as f64).cos();
        match *self {
            Self::Cylinder { .. } | Self::Box { .. } | Self::Mesh { .. } => None,
            Self::Bowl { radius, thickness, .. } => Some((radius - thickness) * c),
            Self::Vase { neck_radius, thickness, .. } => Some((neck_radius - thickness) * c),
        }
    }

    /// For side grasps (cylinders, boxes, meshes): the range of heights above
    /// the bottom face at which the grasp point (the tool origin) may sit,
    /// keeping [`SIDE_GRASP_MARGIN`] (or a quarter of the height, if smaller)
    /// between the grasp point and the top and bottom faces.
    pub fn side_grasp_height_range(&self) -> Option<(f64, f64)> {
        match *self {
            Self::Cylinder { .. } | Self::Box { .. } | Self::Mesh { .. } => {
                let height = self.height();
                let m = SIDE_GRASP_MARGIN.min(0.25 * height);
                Some((m, height - m))
            }
            _ => None,
        }
    }

    /// For side grasps: the width the fingers must span (a cylinder's
    /// diameter; a box's narrower side, across the faces a face-on grasp
    /// closes on; a mesh's footprint diameter).
    pub fn side_grasp_width(&self) -> Option<f64> {
        match *self {
            Self::Cylinder { radius, .. } => Some(2.0 * radius),
            Self::Box { half_x, half_y, .. } => Some(2.0 * half_x.min(half_y)),
            Self::Mesh { .. } => Some(2.0 * self.footprint_radius()),
            _ => None,
        }
    }
}

/// Distance kept between a side grasp point and a cylinder's top or bottom
/// face (m): about half a finger pad, so the pads stay on the side.
pub const SIDE_GRASP_MARGIN: f64 = 0.02;

/// Clearance between neighbouring objects in [`Scene::start_layout`] (m).
pub const LAYOUT_GAP: f64 = 0.02;

/// A table: a solid box whose top surface is centred at `pose`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub name: String,
    /// Pose of the centre of the top surface (+Z up, out of the table).
    pub pose: Iso3,
    /// Half extents of the top in its local x and y (m).
    pub half_extents: [f64; 2],
    /// Thickness of the box body below the top (m).
    pub height: f64,
}

impl Table {
    /// The box body as (pose of its centre in the table frame, shape).
    pub fn body(&self) -> (Iso3, Shape) {
        (
            Iso3::translation(0.0, 0.0, -0.5 * self.height),
            Shape::Box { half_extents: Vec3::new(self.half_extents[0], self.half_extents[1], 0.5 * self.height) },
        )
    }

    /// World pose of an object standing on this table at local (x, y) of the
    /// top's centre, turned by `yaw` about +Z.
    pub fn place(&self, x: f64, y: f64, yaw: f64) -> Iso3 {
        self.pose * Iso3::new(Vec3::new(x, y, 0.0), Vec3::new(0.0, 0.0, yaw))
    }

    /// Does a footprint of `radius` centred at the world point `p` lie within
    /// the top (by its x, y in the table frame)? Touching the edge counts
    /// as inside (to 1 µm, absorbing round-off).
    pub fn contains_footprint(&self, p: &Pt3, radius: f64) -> bool {
        const EPS: f64 = 1e-6;
        let local = self.pose.inverse_transform_point(p);
        local.x.abs() + radius <= self.half_extents[0] + EPS && local.y.abs() + radius <= self.half_extents[1] + EPS
    }
}

/// A fixed body that is not a support: a wall, a post, a bin's side, a
/// mesh. The arm and the held object must keep clear of it; objects are
/// never released onto it (supports are [`Table`]s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixedBody {
    pub name: String,
    /// World pose of the body's frame.
    pub pose: Iso3,
    /// Its convex pieces in the body frame (a mesh is its hull, or one hull
    /// per object group of an OBJ file).
    pub shapes: Vec<(Iso3, Shape)>,
}

fn default_floor_z() -> f64 {
    DEFAULT_FLOOR_Z
}

/// One object of the scene (its pose lives in [`WorldState`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    pub name: String,
    pub kind: ObjectKind,
}

/// The bundled iiwa14, parsed once per process and shared by every scene
/// (so the geometry prepared for it is shared too).
pub fn default_robot() -> Arc<Robot> {
    static ROBOT: std::sync::OnceLock<Arc<Robot>> = std::sync::OnceLock::new();
    ROBOT.get_or_init(|| Arc::new(Robot::iiwa14())).clone()
}

/// How a scene's robot is written: its [`RobotSpec`](crate::robot::RobotSpec)
/// (`null` for the bundled iiwa14), and read back: the same spec loaded
/// again ([`RobotSpec::load_shared`](crate::robot::RobotSpec::load_shared)),
/// the iiwa14 for `null` or a scene written before robots were recorded.
/// A robot that has no spec and is not the bundled one (built in code)
/// cannot be written: serialising its scene is an error, not a silent iiwa14.
mod robot_serde {
    use std::sync::Arc;

    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::robot::{Robot, RobotSpec};

    pub fn serialize<S: Serializer>(robot: &Arc<Robot>, s: S) -> Result<S::Ok, S::Error> {
        match robot.spec() {
            Some(spec) => Some(spec).serialize(s),
            None if Arc::ptr_eq(robot, &super::default_robot()) => None::<&RobotSpec>.serialize(s),
            None => Err(serde::ser::Error::custom(format!(
                "the scene's robot `{}` was built in code, not declared (no RobotSpec): it cannot be written",
                robot.name()
            ))),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Arc<Robot>, D::Error> {
        match Option::<RobotSpec>::deserialize(d)? {
            None => Ok(super::default_robot()),
            Some(spec) => spec.load_shared().map_err(|e| serde::de::Error::custom(format!("the scene's robot: {e}"))),
        }
    }
}

/// Robot, tables and objects. Serialising a scene records its robot by its
/// declaration ([`RobotSpec`](crate::robot::RobotSpec); `null`: the bundled
/// iiwa14), the tables and the objects; a deserialised scene loads that
/// robot again.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Scene {
    #[serde(default = "default_robot", with = "robot_serde")]
    pub robot: Arc<Robot>,
    pub tables: Vec<Table>,
    /// Fixed bodies that are not supports (walls, posts, meshes), posed
    /// once; a scene written before they existed has none.
    #[serde(default)]
    pub bodies: Vec<FixedBody>,
    pub objects: Vec<SceneObject>,
    /// Height of the floor (m): where an object released over no support
    /// comes to rest (a domain's `floor_at(z)`; default [`DEFAULT_FLOOR_Z`]).
    #[serde(default = "default_floor_z")]
    pub floor_z: f64,
    /// Collision geometry built from this scene on first use
    /// ([`crate::collision::CollisionChecker::new`]); it is checked against
    /// the fields above before it is reused, so editing them is safe.
    #[serde(skip)]
    pub(crate) prepared: crate::collision::PreparedCollision,
}

impl Scene {
    /// The paper's setting: the bundled iiwa14 at the origin, a START table
    /// (at [`START_TABLE_YAW`]) and a GOAL table (at [`GOAL_TABLE_YAW`]), both
    /// [`TABLE_DISTANCE`] from the base with tops at [`TABLE_TOP_Z`], with the given objects (poses are in
    /// the [`WorldState`]; see [`Scene::start_layout`] for a default one).
    pub fn tabletop(objects: Vec<SceneObject>) -> Scene {
        Self::tabletop_with_robot(default_robot(), objects)
    }

    /// [`Scene::tabletop`] with another robot.
    pub fn tabletop_with_robot(robot: Arc<Robot>, objects: Vec<SceneObject>) -> Scene {
        let table = |name: &str, yaw: f64| Table {
            name: name.to_string(),
            pose: table_pose(yaw),
            half_extents: TABLE_HALF_EXTENTS,
            height: TABLE_HEIGHT,
        };
        Scene {
            robot,
            tables: vec![table("start", START_TABLE_YAW), table("goal", GOAL_TABLE_YAW)],
            bodies: Vec::new(),
            objects,
            floor_z: DEFAULT_FLOOR_Z,
            prepared: Default::default(),
        }
    }

    /// A scene of the given tables (a domain's declared ones) with the
    /// bundled iiwa14 at the origin: [`Scene::tabletop`] with other tables.
    pub fn with_tables(tables: Vec<Table>, objects: Vec<SceneObject>) -> Scene {
        Self::with_bodies(tables, Vec::new(), objects)
    }

    /// [`Scene::with_tables`] with fixed bodies besides the tables.
    pub fn with_bodies(tables: Vec<Table>, bodies: Vec<FixedBody>, objects: Vec<SceneObject>) -> Scene {
        Scene { robot: default_robot(), tables, bodies, objects, floor_z: DEFAULT_FLOOR_Z, prepared: Default::default() }
    }

    /// Checks every object's sizes and every table's extents.
    pub fn validate(&self) -> Result<(), SceneError> {
        for o in &self.objects {
            o.kind.validate(&o.name)?;
        }
        for t in &self.tables {
            let ok = t.half_extents.iter().chain([&t.height]).all(|v| v.is_finite() && *v > 0.0);
            if !ok {
                return Err(SceneError::BadTable {
                    table: t.name.clone(),
                    reason: format!(
                        "half_extents {:?} and height {} must be positive and finite",
                        t.half_extents, t.height
                    ),
                });
            }
        }
        for b in &self.bodies {
            if b.shapes.is_empty() {
                return Err(SceneError::BadBody { body: b.name.clone(), reason: "it has no shape".into() });
            }
        }
        Ok(())
    }

    pub fn table_index(&self, name: &str) -> Option<usize> {
        self.tables.iter().position(|t| t.name == name)
    }

    pub fn object_index(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }

    /// A default start layout on the START table: objects in scene order,
    /// in rows across the table (tangentially) filled from the back of the
    /// table towards the robot, [`LAYOUT_GAP`] apart, each row centred.
    /// Objects that do not fit continue in rows past the table's front edge;
    /// [`Table::contains_footprint`] tells which.
    pub fn start_layout(&self) -> Vec<Iso3> {
        let Some(table) = self.tables.get(START_TABLE) else {
            return vec![Iso3::identity(); self.objects.len()];
        };
        let [hx, hy] = table.half_extents;
        let radii: Vec<f64> = self.objects.iter().map(|o| o.kind.footprint_radius()).collect();
        // Greedy rows: (first object, one past the last, row depth).
        let mut rows = Vec::new();
        let mut start = 0;
        while start < radii.len() {
            let mut end = start;
            let mut width = 0.0;
            while end < radii.len() {
                let w = width + if end > start { LAYOUT_GAP } else { 0.0 } + 2.0 * radii[end];
                if end > start && w > 2.0 * hy {
                    break;
                }
                width = w;
                end += 1;
            }
            let depth = radii[start..end].iter().fold(0.0, |m: f64, &r| m.max(2.0 * r));
            rows.push((start, end, width, depth));
            start = end;
        }
        let mut poses = Vec::with_capacity(radii.len());
        let mut x_back = hx;
        for (start, end, width, depth) in rows {
            let x = x_back - 0.5 * depth;
            let mut y = -0.5 * width;
            for &r in &radii[start..end] {
                poses.push(table.place(x, y + r, 0.0));
                y += 2.0 * r + LAYOUT_GAP;
            }
            x_back -= depth + LAYOUT_GAP;
        }
        poses
    }

    /// The initial state: the robot at home, objects at [`Scene::start_layout`].
    pub fn initial_state(&self) -> WorldState {
        WorldState { q: self.robot.home(), object_poses: self.start_layout(), held: None }
    }
}

/// An object held in the gripper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Held {
    /// Index into [`Scene::objects`].
    pub object: usize,
    /// Pose of the object's frame in the tool frame.
    pub grasp: Iso3,
}

/// What planning changes: the arm, the object poses, what is held.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldState {
    pub q: Vec<f64>,
    /// World pose of each object, parallel to [`Scene::objects`]. For the held
    /// object this is stale; use [`WorldState::object_pose`].
    pub object_poses: Vec<Iso3>,
    pub held: Option<Held>,
}

impl WorldState {
    /// Checks that the state fits the scene (lengths, held index).
    pub fn validate(&self, scene: &Scene) -> Result<(), SceneError> {
        let bad = |reason: String| Err(SceneError::BadState { reason });
        if self.q.len() != scene.robot.dof() {
            return bad(format!("q has {} values, the robot has {} joints", self.q.len(), scene.robot.dof()));
        }
        if self.object_poses.len() != scene.objects.len() {
            return bad(format!(
                "{} object poses for {} objects",
                self.object_poses.len(),
                scene.objects.len()
            ));
        }
        if let Some(h) = &self.held
            && h.object >= scene.objects.len()
        {
            return bad(format!("held object index {} out of range ({} objects)", h.object, scene.objects.len()));
        }
        Ok(())
    }

    /// World pose of the held object at arm configuration `q`:
    /// `ee_pose(q) * grasp`.
    pub fn held_pose(&self, robot: &Robot, q: &[f64]) -> Option<Iso3> {
        self.held.map(|h| robot.ee_pose(q) * h.grasp)
    }

    /// World pose of object `i` in this state (following the gripper if held).
    pub fn object_pose(&self, robot: &Robot, i: usize) -> Iso3 {
        match self.held {
            Some(h) if h.object == i => robot.ee_pose(&self.q) * h.grasp,
            _ => self.object_poses[i],
        }
    }

    /// Grasps object `i` at the current configuration: records its pose in the
    /// tool frame, so it moves with the gripper from now on.
    pub fn grasp(&mut self, robot: &Robot, i: usize) {
        let grasp = robot.ee_pose(&self.q).inverse() * self.object_poses[i];
        self.held = Some(Held { object: i, grasp });
    }

    /// Releases the held object where it is now.
    pub fn release(&mut self, robot: &Robot) {
        if let Some(h) = self.held.take() {
            self.object_poses[h.object] = robot.ee_pose(&self.q) * h.grasp;
        }
    }
}

//! Shapes and poses. Everything is `f64` (parry's f32 capsule queries are wrong
//! near contact). Shapes are described by [`Shape`], a plain data enum, and
//! turned into parry shapes once, when a scene is built (see [`parry`]).
//!
//! Conventions: cylinders and capsules run along their local **Z** axis (URDF's
//! convention); the conversion to parry (whose cylinders run along Y) happens in
//! one place, [`parry::to_parry`].

pub mod mesh;
pub mod parry;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

pub type Iso3 = Isometry3<f64>;
pub type Vec3 = Vector3<f64>;
pub type Pt3 = Point3<f64>;

/// A collision or visual shape in its local frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// Axis-aligned box centred at the origin.
    Box { half_extents: Vec3 },
    /// Cylinder along local Z, centred at the origin.
    Cylinder { radius: f64, half_height: f64 },
    /// Capsule along local Z: segment from -half_length to +half_length, inflated by radius.
    Capsule { radius: f64, half_length: f64 },
    Sphere { radius: f64 },
    /// Convex hull of these points (from a mesh, or a vase profile).
    ConvexHull { points: Vec<Pt3> },
    /// Rigid union of convex pieces (a bowl, a decomposed mesh).
    Compound { parts: Vec<(Iso3, Shape)> },
    /// A triangle mesh kept for display only (collision uses its hull).
    TriMesh { vertices: Vec<Pt3>, indices: Vec<[u32; 3]> },
}

//! The one bridge between our [`Shape`] data and parry's shapes and poses.
//!
//! Why a bridge: our shapes are plain serialisable data in nalgebra types with
//! cylinders along Z (URDF); parry 0.31 works in glam (through glamx) with
//! cylinders along Y. Converting in one place keeps the axis fix-up and the
//! error handling (degenerate hulls, empty compounds) out of the hot paths:
//! scenes convert every shape once, when a [`crate::collision::CollisionChecker`]
//! is built.
//!
//! Everything is `f64` (`parry3d-f64`): parry's f32 capsule queries are wrong
//! near contact. Even in f64, parry's GJK distances stop within about 1e-5 m
//! (from above) and its EPA penetration depths within about 1e-4 m (measured
//! in `tests/collision.rs`), so for capsule and sphere pairs the collision
//! checker does not call parry at all: it uses the exact segment–segment
//! distance in [`segment_segment_distance`] and subtracts the radii.
//!
//! Queries are free functions over (pose, shape) pairs, as in parry
//! ([`signed_distance`], [`intersects`]). An unsupported pair of shapes is a
//! [`GeometryError::Unsupported`], never a panic.

use std::panic::{AssertUnwindSafe, catch_unwind};

use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::SharedShape;

use super::{Iso3, Pt3, Shape, Vec3};

/// What can go wrong when turning shape data into collision geometry or
/// querying it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A size that must be positive and finite is not.
    #[error("{shape}: {field} must be a positive finite number, got {value}")]
    BadDimension { shape: &'static str, field: &'static str, value: f64 },
    /// Points whose convex hull has no volume (fewer than 4, all on one plane,
    /// or not finite).
    #[error(
        "degenerate convex hull ({context}): {reason}; give at least 4 finite points that are not all on one plane"
    )]
    DegenerateHull { context: &'static str, reason: String },
    /// A compound (or a mesh) with nothing in it.
    #[error("empty {what}: it needs at least one part")]
    Empty { what: &'static str },
    /// A shape of a named body (a robot link, a table, an object) is bad.
    #[error("{body}: {source}")]
    InBody {
        body: String,
        #[source]
        source: Box<GeometryError>,
    },
    /// An object's sizes do not fit together (checked before its shape is built).
    #[error("object `{object}`: {reason}")]
    BadObject { object: String, reason: String },
    /// parry has no algorithm for this pair of shapes.
    #[error("unsupported geometry query between a {a} and a {b}")]
    Unsupported { a: &'static str, b: &'static str },
}

/// A short name of a shape kind, for messages.
pub fn shape_kind(shape: &Shape) -> &'static str {
    match shape {
        Shape::Box { .. } => "box",
        Shape::Cylinder { .. } => "cylinder",
        Shape::Capsule { .. } => "capsule",
        Shape::Sphere { .. } => "sphere",
        Shape::ConvexHull { .. } => "convex hull",
        Shape::Compound { .. } => "compound",
        Shape::TriMesh { .. } => "triangle mesh",
    }
}

/// nalgebra pose → parry pose.
#[inline]
pub fn to_pose(iso: &Iso3) -> Pose {
    let t = &iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(Vector::new(t.x, t.y, t.z), Rotation::from_xyzw(q.i, q.j, q.k, q.w))
}

/// parry pose → nalgebra pose.
#[inline]
pub fn from_pose(pose: &Pose) -> Iso3 {
    let t = pose.translation;
    let r = pose.rotation;
    Iso3::from_parts(
        nalgebra::Translation3::new(t.x, t.y, t.z),
        nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

#[inline]
pub fn to_vector(v: &Vec3) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

#[inline]
pub fn to_point_vector(p: &Pt3) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

#[inline]
pub fn from_vector(v: Vector) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

fn positive(shape: &'static str, field: &'static str, value: f64) -> Result<f64, GeometryError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(GeometryError::BadDimension { shape, field, value })
    }
}

/// The pose that turns parry's Y-axis cylinder into our Z-axis one
/// (rotation by +90° about X maps +Y onto +Z).
fn y_to_z() -> Pose {
    Pose::from_rotation(Rotation::from_rotation_x(std::f64::consts::FRAC_PI_2))
}

/// Convex hull of points, with the degenerate cases turned into errors
/// before parry sees them (its hull code may panic on them).
pub fn convex_hull(points: &[Pt3], context: &'static str) -> Result<SharedShape, GeometryError> {
    let degenerate = |reason: String| GeometryError::DegenerateHull { context, reason };
    if points.len() < 4 {
        return Err(degenerate(format!("only {} points", points.len())));
    }
    if let Some(p) = points.iter().find(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return Err(degenerate(format!("point {p} is not finite")));
    }
    // Volume check: find two far-apart points, the point farthest from their
    // line, and the point farthest from the plane of the three.
    let a = points[0];
    let b = points
        .iter()
        .max_by(|p, q| (*p - a).norm().total_cmp(&(*q - a).norm()))
        .copied()
        .unwrap_or(a); // invariant: points is non-empty (checked above)
    let ab = b - a;
    let scale = ab.norm();
    if scale < 1e-9 {
        return Err(degenerate("all points coincide".into()));
    }
    let c = points
        .iter()
        .max_by(|p, q| ab.cross(&(*p - a)).norm().total_cmp(&ab.cross(&(*q - a)).norm()))
        .copied()
        .unwrap_or(a);
    let n = ab.cross(&(c - a));
    if n.norm() < 1e-9 * scale * scale {
        return Err(degenerate("all points are on one line".into()));
    }
    let n = n.normalize();
    let off_plane = points.iter().map(|p| n.dot(&(p - a)).abs()).fold(0.0, f64::max);
    if off_plane < 1e-9 * scale {
        return Err(degenerate("all points are on one plane".into()));
    }
    let pts: Vec<Vector> = points.iter().map(to_point_vector).collect();
    // parry's hull code is not documented panic-free on near-degenerate input;
    // guard so that bad user geometry is an error, never a crash.
    match catch_unwind(AssertUnwindSafe(|| SharedShape::convex_hull(&pts))) {
        Ok(Some(s)) => Ok(s),
        Ok(None) => Err(degenerate("parry could not build a hull".into())),
        Err(_) => Err(degenerate("parry's hull computation failed".into())),
    }
}

/// Turns a [`Shape`] into a parry shape (in the same local frame).
///
/// - Cylinders are rotated so they run along Z, as ours do.
/// - A `TriMesh` becomes its convex hull: collision uses the hull (the mesh
///   stays for display). Concave meshes should be given as a `Compound` of
///   convex pieces instead.
/// - Nested compounds are flattened (parry forbids nesting).
pub fn to_parry(shape: &Shape) -> Result<SharedShape, GeometryError> {
    match shape {
        Shape::Compound { .. } => {
            let mut flat = Vec::new();
            flatten_convex(shape, &Iso3::identity(), &mut flat)?;
            if flat.is_empty() {
                return Err(GeometryError::Empty { what: "compound" });
            }
            Ok(SharedShape::compound(flat.into_iter().map(|(iso, s)| (to_pose(&iso), s)).collect()))
        }
        _ => convex_to_parry(shape),
    }
}

/// Converts a non-compound shape (every such shape is convex, or is turned
/// into its hull) into a parry shape whose frame is the shape's own frame.
fn convex_to_parry(shape: &Shape) -> Result<SharedShape, GeometryError> {
    Ok(match shape {
        Shape::Box { half_extents: h } => SharedShape::cuboid(
            positive("box", "half_extents.x", h.x)?,
            positive("box", "half_extents.y", h.y)?,
            positive("box", "half_extents.z", h.z)?,
        ),
        Shape::Cylinder { radius, half_height } => {
            let cyl = SharedShape::cylinder(
                positive("cylinder", "half_height", *half_height)?,
                positive("cylinder", "radius", *radius)?,
            );
            // A one-part compound carries the Y→Z rotation. Compounds cost
            // little in parry and keep the cylinder exact (no hull).
            SharedShape::compound(vec![(y_to_z(), cyl)])
        }
        Shape::Capsule { radius, half_length } => {
            let r = positive("capsule", "radius", *radius)?;
            if !(half_length.is_finite() && *half_length >= 0.0) {
                return Err(GeometryError::BadDimension {
                    shape: "capsule",
                    field: "half_length",
                    value: *half_length,
                });
            }
            SharedShape::capsule_z(*half_length, r)
        }
        Shape::Sphere { radius } => SharedShape::ball(positive("sphere", "radius", *radius)?),
        Shape::ConvexHull { points } => convex_hull(points, "convex hull shape")?,
        Shape::TriMesh { vertices, indices } => {
            if indices.is_empty() {
                return Err(GeometryError::Empty { what: "triangle mesh" });
            }
            convex_hull(vertices, "hull of a triangle mesh")?
        }
        Shape::Compound { .. } => return to_parry(shape),
    })
}

/// Appends the convex pieces of `shape` (placed at `pose` in the parent
/// frame) to `out`, flattening compounds. Each piece is a parry shape in its
/// own frame with its pose in the parent frame. A cylinder piece comes out as
/// a bare parry cylinder with the Y→Z rotation folded into its pose, so that
/// the collision checker never meets a compound.
pub fn flatten_convex(
    shape: &Shape,
    pose: &Iso3,
    out: &mut Vec<(Iso3, SharedShape)>,
) -> Result<(), GeometryError> {
    match shape {
        Shape::Compound { parts } => {
            if parts.is_empty() {
                return Err(GeometryError::Empty { what: "compound" });
            }
            for (local, part) in parts {
                flatten_convex(part, &(pose * local), out)?;
            }
        }
        Shape::Cylinder { radius, half_height } => {
            let cyl = SharedShape::cylinder(
                positive("cylinder", "half_height", *half_height)?,
                positive("cylinder", "radius", *radius)?,
            );
            out.push((pose * from_pose(&y_to_z()), cyl));
        }
        _ => out.push((*pose, convex_to_parry(shape)?)),
    }
    Ok(())
}

fn parry_kind(s: &dyn parry3d_f64::shape::Shape) -> &'static str {
    use parry3d_f64::shape::ShapeType as T;
    match s.shape_type() {
        T::Ball => "sphere",
        T::Cuboid => "box",
        T::Capsule => "capsule",
        T::Cylinder => "cylinder",
        T::ConvexPolyhedron => "convex hull",
        T::Compound => "compound",
        T::TriMesh => "triangle mesh",
        _ => "shape",
    }
}

/// Signed distance between two placed shapes: positive when separated (the
/// gap), negative when they overlap (minus the penetration depth), zero when
/// touching.
pub fn signed_distance(
    pos1: &Pose,
    s1: &dyn parry3d_f64::shape::Shape,
    pos2: &Pose,
    s2: &dyn parry3d_f64::shape::Shape,
) -> Result<f64, GeometryError> {
    let unsupported = || GeometryError::Unsupported { a: parry_kind(s1), b: parry_kind(s2) };
    match query::contact(pos1, s1, pos2, s2, 0.0).map_err(|_| unsupported())? {
        Some(c) if c.dist <= 0.0 => Ok(c.dist),
        _ => Ok(query::distance(pos1, s1, pos2, s2).map_err(|_| unsupported())?.distance),
    }
}

/// Do two placed shapes overlap (or touch)?
pub fn intersects(
    pos1: &Pose,
    s1: &dyn parry3d_f64::shape::Shape,
    pos2: &Pose,
    s2: &dyn parry3d_f64::shape::Shape,
) -> Result<bool, GeometryError> {
    query::intersection_test(pos1, s1, pos2, s2)
        .map(|r| r.intersecting)
        .map_err(|_| GeometryError::Unsupported { a: parry_kind(s1), b: parry_kind(s2) })
}

/// Signed distance between two of our shapes at nalgebra poses (converts
/// both shapes; for repeated queries convert once with [`to_parry`]).
pub fn shape_signed_distance(
    pose1: &Iso3,
    shape1: &Shape,
    pose2: &Iso3,
    shape2: &Shape,
) -> Result<f64, GeometryError> {
    let a = to_parry(shape1)?;
    let b = to_parry(shape2)?;
    signed_distance(&to_pose(pose1), a.as_ref(), &to_pose(pose2), b.as_ref())
}

/// Exact distance between segments `p1→q1` and `p2→q2` (closest points by
/// clamped parameters, after Ericson, *Real-Time Collision Detection* §5.1.9).
/// Degenerate segments (points) are handled. With radii subtracted this is the
/// exact capsule–capsule (and sphere–capsule) distance.
#[inline]
pub fn segment_segment_distance(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3) -> f64 {
    const EPS: f64 = 1e-18;
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    let (s, t);
    if a <= EPS && e <= EPS {
        return r.norm();
    }
    if a <= EPS {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > EPS * a * e { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    let c1 = p1 + d1 * s;
    let c2 = p2 + d2 * t;
    (c1 - c2).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip() {
        let iso = Iso3::new(Vec3::new(0.1, -0.2, 0.3), Vec3::new(0.3, 0.5, -0.7));
        let back = from_pose(&to_pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
        let p = Pt3::new(0.4, 0.5, 0.6);
        let a = iso * p;
        let b = to_pose(&iso).transform_point(to_point_vector(&p));
        assert!((a.coords - from_vector(b)).norm() < 1e-12);
    }

    #[test]
    fn cylinder_runs_along_z() {
        let s = to_parry(&Shape::Cylinder { radius: 0.1, half_height: 0.5 }).unwrap();
        let aabb = s.compute_local_aabb();
        assert!((aabb.maxs.z - 0.5).abs() < 1e-9, "{aabb:?}");
        assert!((aabb.maxs.y - 0.1).abs() < 1e-9, "{aabb:?}");
    }

    #[test]
    fn degenerate_hull_is_an_error() {
        let flat: Vec<Pt3> = (0..6).map(|i| Pt3::new(i as f64, (i * i) as f64, 0.0)).collect();
        assert!(matches!(
            to_parry(&Shape::ConvexHull { points: flat }),
            Err(GeometryError::DegenerateHull { .. })
        ));
        assert!(to_parry(&Shape::ConvexHull { points: vec![] }).is_err());
        assert!(to_parry(&Shape::Compound { parts: vec![] }).is_err());
        assert!(to_parry(&Shape::Sphere { radius: -1.0 }).is_err());
        assert!(to_parry(&Shape::Sphere { radius: f64::NAN }).is_err());
    }

    #[test]
    fn segment_distance_cases() {
        let z = |x: f64, y: f64, z: f64| Vec3::new(x, y, z);
        // Parallel segments one unit apart.
        let d = segment_segment_distance(&z(0., 0., 0.), &z(1., 0., 0.), &z(0., 1., 0.), &z(1., 1., 0.));
        assert!((d - 1.0).abs() < 1e-12);
        // Crossing skew segments.
        let d = segment_segment_distance(&z(-1., 0., 0.), &z(1., 0., 0.), &z(0., -1., 0.5), &z(0., 1., 0.5));
        assert!((d - 0.5).abs() < 1e-12);
        // Endpoint regions.
        let d = segment_segment_distance(&z(0., 0., 0.), &z(1., 0., 0.), &z(2., 0., 0.), &z(3., 0., 0.));
        assert!((d - 1.0).abs() < 1e-12);
        // Point vs segment.
        let d = segment_segment_distance(&z(0.5, 2., 0.), &z(0.5, 2., 0.), &z(0., 0., 0.), &z(1., 0., 0.));
        assert!((d - 2.0).abs() < 1e-12);
    }
}

//! Geometry queries over dual vectors, for predicate losses of tabletop domains
//! ("the gripper is within r of the cup's lip", "the grasp axis is horizontal").
//!
//! They are plain functions (parry style) computed natively with [`Dual`]
//! arithmetic, so their derivatives are exact and a script pays one call instead of
//! dozens of interpreted operations. Script arguments may be `vec3`s or arrays of
//! three numbers/duals; degenerate inputs (zero-length directions) are errors at the
//! script position, not NaN.

use rhai::{Dynamic, Engine, EvalAltResult, NativeCallContext};

use crate::dual::{DVec3, Dual, num_arg, vec_arg};
use crate::error::host_error;

/// Euclidean distance between points `p` and `q` (gradient 0 where they coincide).
pub fn distance(p: DVec3, q: DVec3) -> Dual {
    (p - q).norm()
}

/// Distance from `p` to the segment `a`–`b` (a point when `a == b`).
pub fn point_segment_distance(p: DVec3, a: DVec3, b: DVec3) -> Dual {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2.v <= 0.0 {
        return distance(p, a);
    }
    let t = ((p - a).dot(ab) / len2).clamp(Dual::constant(0.0), Dual::constant(1.0));
    distance(p, a + ab * t)
}

/// Signed distance from `p` to the axis-aligned box with `center` and
/// `half_extents`: negative inside, 0 on the surface, positive outside.
pub fn point_box_signed_distance(p: DVec3, center: DVec3, half_extents: DVec3) -> Dual {
    let w = p - center;
    let q = [
        w.x.abs() - half_extents.x,
        w.y.abs() - half_extents.y,
        w.z.abs() - half_extents.z,
    ];
    let zero = Dual::constant(0.0);
    let outside = DVec3::new(q[0].max(zero), q[1].max(zero), q[2].max(zero)).norm();
    let inside = q[0].max(q[1]).max(q[2]).min(zero);
    outside + inside
}

/// Angle in [0, π] between directions `u` and `v`; `None` if either is zero.
/// Uses `atan2(|u×v|, u·v)`, which stays accurate near 0 and π (acos does not).
pub fn angle_between(u: DVec3, v: DVec3) -> Option<Dual> {
    if u.norm_squared().v <= 0.0 || v.norm_squared().v <= 0.0 {
        return None;
    }
    Some(u.cross(v).norm().atan2(u.dot(v)))
}

/// Distance from `p` to the rim of the circle with `center`, plane `normal` and
/// `radius` (e.g. a cup's lip). `None` if `normal` is zero. On the axis every rim
/// point is nearest; the gradient across the axis is then 0.
pub fn point_circle_distance(p: DVec3, center: DVec3, normal: DVec3, radius: Dual) -> Option<Dual> {
    let n = normal.normalize()?;
    let w = p - center;
    let h = w.dot(n);
    let radial = (w - n * h).norm();
    Some(((radial - radius).square() + h.square()).sqrt())
}

/// Registers the geometry queries on `engine` (called by `sandboxed_engine`).
pub fn register_geometry_api(engine: &mut Engine) {
    type R = Result<Dual, Box<EvalAltResult>>;
    engine.register_fn(
        "distance",
        |ctx: NativeCallContext, p: Dynamic, q: Dynamic| -> R {
            Ok(distance(
                vec_arg(&ctx, "distance", "p", &p)?,
                vec_arg(&ctx, "distance", "q", &q)?,
            ))
        },
    );
    engine.register_fn(
        "point_segment_distance",
        |ctx: NativeCallContext, p: Dynamic, a: Dynamic, b: Dynamic| -> R {
            let f = "point_segment_distance";
            Ok(point_segment_distance(
                vec_arg(&ctx, f, "p", &p)?,
                vec_arg(&ctx, f, "a", &a)?,
                vec_arg(&ctx, f, "b", &b)?,
            ))
        },
    );
    engine.register_fn(
        "point_box_signed_distance",
        |ctx: NativeCallContext, p: Dynamic, c: Dynamic, h: Dynamic| -> R {
            let f = "point_box_signed_distance";
            let half = vec_arg(&ctx, f, "half_extents", &h)?;
            if half.values().iter().any(|&e| e.is_nan() || e < 0.0) {
                return Err(host_error(
                    &ctx,
                    format!(
                        "{f}: half extents must be non-negative, found {:?}",
                        half.values()
                    ),
                ));
            }
            Ok(point_box_signed_distance(
                vec_arg(&ctx, f, "p", &p)?,
                vec_arg(&ctx, f, "center", &c)?,
                half,
            ))
        },
    );
    engine.register_fn(
        "angle_between",
        |ctx: NativeCallContext, u: Dynamic, v: Dynamic| -> R {
            let f = "angle_between";
            angle_between(vec_arg(&ctx, f, "u", &u)?, vec_arg(&ctx, f, "v", &v)?)
                .ok_or_else(|| host_error(&ctx, format!("{f}: a direction has zero length")))
        },
    );
    engine.register_fn(
        "point_circle_distance",
        |ctx: NativeCallContext, p: Dynamic, c: Dynamic, n: Dynamic, r: Dynamic| -> R {
            let f = "point_circle_distance";
            let radius = num_arg(&ctx, f, "radius", &r)?.dual();
            if radius.v.is_nan() || radius.v < 0.0 {
                return Err(host_error(
                    &ctx,
                    format!("{f}: radius must be non-negative, found {}", radius.v),
                ));
            }
            point_circle_distance(
                vec_arg(&ctx, f, "p", &p)?,
                vec_arg(&ctx, f, "center", &c)?,
                vec_arg(&ctx, f, "normal", &n)?,
                radius,
            )
            .ok_or_else(|| host_error(&ctx, format!("{f}: `normal` has zero length")))
        },
    );
}

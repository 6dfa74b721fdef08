//! Every dual-number function and geometry query: gradient from forward-mode duals
//! vs central finite differences of the values, at random points (fixed seed).

use metatamp_script::geometry::{
    angle_between, distance, point_box_signed_distance, point_circle_distance,
    point_segment_distance,
};
use metatamp_script::{DVec3, Dual, seed_duals};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 4;
const H: f64 = 1e-6;
const POINTS: usize = 25;

fn constants(theta: &[f64]) -> Vec<Dual> {
    theta.iter().map(|&v| Dual::constant(v)).collect()
}

/// Checks `f`'s dual gradient at random θ ∈ [lo, hi]^N against central differences.
fn check(name: &str, lo: f64, hi: f64, f: impl Fn(&[Dual]) -> Dual) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed ^ name.len() as u64);
    for _ in 0..POINTS {
        let theta: Vec<f64> = (0..N).map(|_| rng.random_range(lo..hi)).collect();
        let out = f(&seed_duals(&theta).unwrap());
        assert!(out.v.is_finite(), "{name}: value {} at {theta:?}", out.v);
        assert_eq!(
            out.v,
            f(&constants(&theta)).v,
            "{name}: dual value differs from plain value"
        );
        for i in 0..N {
            let mut tp = theta.clone();
            let mut tm = theta.clone();
            tp[i] += H;
            tm[i] -= H;
            let fd = (f(&constants(&tp)).v - f(&constants(&tm)).v) / (2.0 * H);
            let g = out.grad().get(i).copied().unwrap_or(0.0);
            let tol = 1e-6 * g.abs().max(fd.abs()).max(1.0);
            assert!(
                (g - fd).abs() <= tol,
                "{name}: ∂/∂θ{i} dual {g} vs finite difference {fd} at θ = {theta:?}"
            );
        }
    }
}

/// A mix of all components, so each test exercises the chain rule in every slot.
fn mix(t: &[Dual]) -> Dual {
    t[0] + t[1] * 0.3 - t[2] * 0.2 + t[3] * 0.1
}

fn v3(t: &[Dual], a: usize, b: usize, c: usize) -> DVec3 {
    DVec3::new(t[a], t[b] * 0.7 + t[3] * 0.2, t[c])
}

#[test]
fn arithmetic() {
    check("add", -2.0, 2.0, |t| t[0] + t[1] + 1.5 + (2.0 + t[2]));
    check("sub", -2.0, 2.0, |t| t[0] - t[1] - 1.5 - (2.0 - t[3]));
    check("mul", -2.0, 2.0, |t| t[0] * t[1] * 1.5 * (2.0 * t[2]));
    check("div", 0.5, 2.0, |t| {
        t[0] / t[1] / 1.5 + 2.0 / t[2] + t[3] / (t[0] + 3.0)
    });
    check("neg", -2.0, 2.0, |t| -(t[0] * t[1]) - t[3]);
}

#[test]
fn elementary_functions() {
    check("sqrt", 0.2, 3.0, |t| (t[0] * t[1] + t[2]).sqrt());
    check("abs", -2.0, 2.0, |t| mix(t).abs());
    check("sin", -3.0, 3.0, |t| mix(t).sin());
    check("cos", -3.0, 3.0, |t| mix(t).cos());
    check("tan", -0.5, 0.5, |t| mix(t).tan());
    check("asin", -0.5, 0.5, |t| mix(t).asin());
    check("acos", -0.5, 0.5, |t| mix(t).acos());
    check("atan", -2.0, 2.0, |t| mix(t).atan());
    check("tanh", -2.0, 2.0, |t| mix(t).tanh());
    check("exp", -2.0, 2.0, |t| mix(t).exp());
    check("ln", 0.3, 3.0, |t| (t[0] * t[1] + t[2]).ln());
    check("square", -2.0, 2.0, |t| mix(t).square());
    check("powf", 0.3, 3.0, |t| {
        (t[0] + t[1]).powf(2.5) + (t[2] * t[3]).powf(0.5)
    });
    check("powf_int", -2.0, 2.0, |t| mix(t).powf(3.0));
    check("pow_dual", 0.3, 2.0, |t| (t[0] + t[1]).pow(t[2] * t[3]));
    check("atan2", -2.0, 2.0, |t| mix(t).atan2(t[1] - t[3] * 0.5));
    check("min", -2.0, 2.0, |t| {
        t[0].min(t[1] * t[2]).min(Dual::constant(0.3))
    });
    check("max", -2.0, 2.0, |t| {
        t[0].max(t[1] * t[2]).max(Dual::constant(-0.3))
    });
    check("clamp", -2.0, 2.0, |t| {
        mix(t).clamp(Dual::constant(-0.5), t[3] * 0.5 + 1.5)
    });
    check("relu", -2.0, 2.0, |t| (mix(t) * t[2]).relu());
    check("smooth_abs", -2.0, 2.0, |t| mix(t).smooth_abs(0.1));
    check("softplus", -40.0, 40.0, |t| mix(t).softplus());
}

#[test]
fn vector_operations() {
    check("dot", -2.0, 2.0, |t| v3(t, 0, 1, 2).dot(v3(t, 3, 2, 1)));
    check("cross_x", -2.0, 2.0, |t| {
        v3(t, 0, 1, 2).cross(v3(t, 3, 2, 1)).x
    });
    check("cross_y", -2.0, 2.0, |t| {
        v3(t, 0, 1, 2).cross(v3(t, 3, 2, 1)).y
    });
    check("cross_z", -2.0, 2.0, |t| {
        v3(t, 0, 1, 2).cross(v3(t, 3, 2, 1)).z
    });
    check("norm", -2.0, 2.0, |t| v3(t, 0, 1, 2).norm());
    check("norm_squared", -2.0, 2.0, |t| v3(t, 0, 1, 2).norm_squared());
    check("normalize", -2.0, 2.0, |t| {
        let n = v3(t, 0, 1, 2).normalize().unwrap();
        n.x * 0.3 + n.y * 0.5 - n.z
    });
    check("scale_sub_neg", -2.0, 2.0, |t| {
        let v = -(v3(t, 0, 1, 2) * t[3] - v3(t, 2, 0, 1) * 2.0) / (t[0].square() + 1.0);
        v.x + v.y * 2.0 + v.z * 3.0
    });
}

#[test]
fn geometry_queries() {
    check("distance", -2.0, 2.0, |t| {
        distance(v3(t, 0, 1, 2), DVec3::constant([0.3, -0.2, 0.1]))
    });
    check("point_segment_distance", -2.0, 2.0, |t| {
        point_segment_distance(
            v3(t, 0, 1, 2),
            DVec3::constant([-0.5, 0.0, 0.2]),
            DVec3::new(t[3], Dual::constant(1.0), Dual::constant(0.5)),
        )
    });
    // Points inside and outside the box, all faces.
    check("point_box_signed_distance", -1.5, 1.5, |t| {
        point_box_signed_distance(
            v3(t, 0, 1, 2),
            DVec3::constant([0.1, 0.0, -0.1]),
            DVec3::constant([0.5, 0.7, 0.3]),
        )
    });
    check("angle_between", -2.0, 2.0, |t| {
        angle_between(v3(t, 0, 1, 2), DVec3::constant([0.0, 0.0, 1.0])).unwrap()
    });
    check("point_circle_distance", -1.0, 1.0, |t| {
        point_circle_distance(
            v3(t, 0, 1, 2),
            DVec3::constant([0.1, 0.2, 0.0]),
            DVec3::new(
                Dual::constant(0.1),
                Dual::constant(0.0),
                Dual::constant(1.0),
            ),
            t[3] * 0.1 + 0.3,
        )
        .unwrap()
    });
}

#[test]
fn geometry_values_are_right() {
    let p = DVec3::constant([2.0, 0.0, 0.0]);
    let o = DVec3::constant([0.0, 0.0, 0.0]);
    assert_eq!(distance(p, o).v, 2.0);
    let seg = point_segment_distance(DVec3::constant([0.5, 1.0, 0.0]), o, p);
    assert!((seg.v - 1.0).abs() < 1e-15);
    // Beyond the end: distance to the end point.
    let seg = point_segment_distance(DVec3::constant([3.0, 0.0, 0.0]), o, p);
    assert!((seg.v - 1.0).abs() < 1e-15);
    let half = DVec3::constant([1.0, 1.0, 1.0]);
    assert!((point_box_signed_distance(o, o, half).v + 1.0).abs() < 1e-15);
    assert!(
        (point_box_signed_distance(DVec3::constant([2.0, 2.0, 0.0]), o, half).v - 2f64.sqrt())
            .abs()
            < 1e-15
    );
    let z = DVec3::constant([0.0, 0.0, 1.0]);
    let ang = angle_between(DVec3::constant([1.0, 0.0, 0.0]), z).unwrap();
    assert!((ang.v - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert!(angle_between(o, z).is_none());
    // Rim of the unit circle in the xy plane: a point on it, at its center, above it.
    let r = Dual::constant(1.0);
    assert!(
        point_circle_distance(DVec3::constant([0.0, 1.0, 0.0]), o, z, r)
            .unwrap()
            .v
            .abs()
            < 1e-15
    );
    assert!((point_circle_distance(o, o, z, r).unwrap().v - 1.0).abs() < 1e-15);
    let above = point_circle_distance(DVec3::constant([1.0, 0.0, 1.0]), o, z, r).unwrap();
    assert!((above.v - 1.0).abs() < 1e-15);
    assert!(point_circle_distance(p, o, o, r).is_none());
}

#[test]
fn kinks_have_finite_gradients() {
    let t = seed_duals(&[0.0, 0.0, 0.0]).unwrap();
    let v = DVec3::new(t[0], t[1], t[2]);
    for d in [
        v.norm(),
        t[0].sqrt(),
        t[0].abs(),
        t[0].relu(),
        t[0].powf(0.5),
        t[0].atan2(t[1]),
    ] {
        assert!(d.grad().iter().all(|g| g.is_finite()), "{d:?}");
    }
    // At the minimum of a distance loss the gradient is 0, not NaN.
    assert_eq!(
        distance(v, DVec3::constant([0.0; 3])).grad(),
        &[0.0, 0.0, 0.0]
    );
}

#[test]
fn seeds() {
    let s = seed_duals(&[1.0, 2.0]).unwrap();
    assert_eq!(s[1].v, 2.0);
    assert_eq!(s[1].grad(), &[0.0, 1.0]);
    assert!(seed_duals(&[0.0; 9]).is_err());
    assert_eq!(seed_duals(&[0.0; 8]).unwrap().len(), 8);
}

/// The checker itself must catch a wrong derivative (here: d/dx sin = sin).
#[test]
#[should_panic(expected = "finite difference")]
fn checker_catches_wrong_derivative() {
    check("wrong", -1.0, 1.0, |t| {
        let mut out = Dual::constant(t[0].v.sin());
        out.n = t[0].n;
        out.d[0] = t[0].v.sin();
        out
    });
}

//! Losses written in rhai: gradients from `eval_loss` vs finite differences, every
//! mixed-type operator as scripts would write it, and clear errors for bad losses.

use metatamp_script::rhai::{Array, Dynamic};
use metatamp_script::{Limits, compile_str, eval_loss, sandboxed_engine};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A pick-and-place style loss using most of the script API: θ = gripper position
/// (3) + yaw (1) + tilt (1).
const POSE_LOSS: &str = r#"
fn pose_loss(theta, cup, lip_radius) {
    let p = vec3(theta[0], theta[1], theta[2]);
    // Gripper within reach of the cup's lip (a circle of the cup's radius).
    let lip = point_circle_distance(p, cup, [0, 0, 1], lip_radius);
    // Grasp axis horizontal: angle to +z is 90°.
    let axis = vec3(cos(theta[3]), sin(theta[3]), 0.3 * theta[4]);
    let horizontal = square(angle_between(axis, [0, 0, 1]) - PI() / 2);
    // Stay away from the table edge segment, and inside the workspace box.
    let edge = point_segment_distance(p, [-1, -1, 0], [1, -1, 0]);
    let stay = hinge(0.2 - edge) + relu(point_box_signed_distance(p, [0, 0, 0.5], [1, 1, 0.5]));
    let misc = softplus(theta[0] - 1) + smooth_abs(theta[1], 0.01) + pow(theta[2] * theta[2] + 1, 1.5) / 10
        + sqrt(theta[3] * theta[3] + 1) + exp(-theta[0]) + ln(2 + sin(theta[1]))
        + atan2(theta[1], 2) ** 2 + square(clamp(theta[4], -1, 1)) + abs(tan(0.3 * theta[4]))
        + max(theta[0], 0) * min(theta[1] * theta[1], 1.0) + distance(p, cup) / 2
        + norm(cross(p, axis)) + dot(p, p) * 0.01 + (p - cup).norm_squared() * 0.1
        + normalize(axis + vec3(0, 0, 2)).z
        + acos(0.5 * tanh(theta[1])) + asin(0.3 * sin(theta[2])) + atan(theta[3]) + 2;
    let total = square(lip) * 10 + horizontal + stay + misc;
    total
}
"#;

fn cup() -> Dynamic {
    let a: Array = [0.2, 0.1, 0.3]
        .iter()
        .map(|&v| Dynamic::from_float(v))
        .collect();
    Dynamic::from_array(a)
}

#[test]
fn script_loss_gradient_matches_finite_differences() {
    let engine = sandboxed_engine(&Limits::default(), None);
    let ast = compile_str(&engine, POSE_LOSS, "pick.rhai").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let h = 1e-6;
    for _ in 0..20 {
        let theta: Vec<f64> = (0..5).map(|_| rng.random_range(-0.9..0.9)).collect();
        let (v, g) = eval_loss(&engine, &ast, "pose_loss", (cup(), 0.05), &theta).unwrap();
        assert!(v > 0.0 && v.is_finite());
        assert_eq!(g.len(), 5);
        for i in 0..5 {
            let mut tp = theta.clone();
            let mut tm = theta.clone();
            tp[i] += h;
            tm[i] -= h;
            let vp = eval_loss(&engine, &ast, "pose_loss", (cup(), 0.05), &tp)
                .unwrap()
                .0;
            let vm = eval_loss(&engine, &ast, "pose_loss", (cup(), 0.05), &tm)
                .unwrap()
                .0;
            let fd = (vp - vm) / (2.0 * h);
            let tol = 1e-6 * g[i].abs().max(fd.abs()).max(1.0);
            assert!(
                (g[i] - fd).abs() <= tol,
                "∂/∂θ{i}: dual {} vs fd {fd} at {theta:?}",
                g[i]
            );
        }
    }
}

/// Each mixed-type operator in script equals the native dual computation, value and
/// gradient. `x` = θ0 (slot 0), `y` = θ1 (slot 1); expected (∂x, ∂y).
#[test]
fn mixed_operators_in_script() {
    let engine = sandboxed_engine(&Limits::default(), None);
    type Expected = fn(f64, f64) -> (f64, f64);
    let cases: &[(&str, Expected)] = &[
        ("x + y", |_, _| (1.0, 1.0)),
        ("x + 2", |_, _| (1.0, 0.0)),
        ("2 + x", |_, _| (1.0, 0.0)),
        ("x + 2.0", |_, _| (1.0, 0.0)),
        ("2.0 + x", |_, _| (1.0, 0.0)),
        ("10 - x", |_, _| (-1.0, 0.0)),
        ("x - 1", |_, _| (1.0, 0.0)),
        ("x - y + 3.0", |_, _| (1.0, -1.0)),
        ("3 * x", |_, _| (3.0, 0.0)),
        ("x * 3", |_, _| (3.0, 0.0)),
        ("x * 0.5 + 0.5 * y", |_, _| (0.5, 0.5)),
        ("x * y", |x, y| (y, x)),
        ("x / 2", |_, _| (0.5, 0.0)),
        ("x / 2.0", |_, _| (0.5, 0.0)),
        ("2 / x", |x, _| (-2.0 / (x * x), 0.0)),
        ("1.0 / y", |_, y| (0.0, -1.0 / (y * y))),
        ("x / y", |x, y| (1.0 / y, -x / (y * y))),
        ("-x + 5", |_, _| (-1.0, 0.0)),
        ("x ** 2", |x, _| (2.0 * x, 0.0)),
        ("x ** 2.0", |x, _| (2.0 * x, 0.0)),
        ("pow(x, 3)", |x, _| (3.0 * x * x, 0.0)),
        ("{ let z = x; z += 1; z *= y; z }", |x, y| (y, x + 1.0)),
        ("if x < y { y - x } else { x - y }", |x, y| {
            (
                if x < y { -1.0 } else { 1.0 },
                if x < y { 1.0 } else { -1.0 },
            )
        }),
        (
            "if x > 0 && x >= 0.0 && x != 0 && !(x == 0.5) && x <= 10 { x } else { 0 }",
            |x, _| (if x > 0.0 { 1.0 } else { 0.0 }, 0.0),
        ),
        ("min(x, 5) + max(0.0, y)", |_, y| {
            (1.0, if y > 0.0 { 1.0 } else { 0.0 })
        }),
    ];
    for &(x, y) in &[(1.3, 0.7), (0.4, 2.5)] {
        for (expr, expected) in cases {
            // + 100 keeps the loss positive for these x, y without changing ∂.
            let src = format!(
                "fn f(theta) {{ let x = theta[0]; let y = theta[1]; let r = {expr}; r + 100 }}"
            );
            let ast =
                compile_str(&engine, &src, "ops.rhai").unwrap_or_else(|e| panic!("{expr}: {e}"));
            let (v, g) = eval_loss(&engine, &ast, "f", (), &[x, y])
                .unwrap_or_else(|e| panic!("{expr}: {e}"));
            // The value equals the same expression on plain floats.
            let plain_src = format!("let x = {x:?}; let y = {y:?}; {expr}");
            let plain = engine.eval::<Dynamic>(&plain_src).unwrap();
            let plain = plain
                .as_float()
                .or_else(|_| plain.as_int().map(|i| i as f64))
                .unwrap();
            assert!(
                (v - 100.0 - plain).abs() < 1e-12,
                "{expr}: value {} vs {plain}",
                v - 100.0
            );
            let (ex, ey) = expected(x, y);
            assert!((g[0] - ex).abs() < 1e-12, "{expr}: ∂x {} vs {ex}", g[0]);
            assert!((g[1] - ey).abs() < 1e-12, "{expr}: ∂y {} vs {ey}", g[1]);
        }
    }
}

#[test]
fn value_and_grad_accessors() {
    let engine = sandboxed_engine(&Limits::default(), None);
    let src = "fn f(theta) { let p = theta[0] * theta[1];\n [value(p), grad(p, 0), grad(p, 1), grad(p, 7), p.value, value(2), grad(2.0, 0)] + grad(p) }";
    let ast = compile_str(&engine, src, "acc.rhai").unwrap();
    let theta = metatamp_script::seed_duals(&[1.5, 4.0]).unwrap();
    let theta: Array = theta.into_iter().map(Dynamic::from).collect();
    let out: Array = engine
        .call_fn(&mut Default::default(), &ast, "f", (theta,))
        .unwrap();
    let out: Vec<f64> = out.iter().map(|d| d.as_float().unwrap()).collect();
    assert_eq!(out, vec![6.0, 4.0, 1.5, 0.0, 6.0, 2.0, 0.0, 4.0, 1.5]);
    let err = engine
        .call_fn::<Dynamic>(&mut Default::default(), &ast, "f", (Array::new(),))
        .unwrap_err();
    assert!(err.to_string().contains("out of bounds"), "{err}");
}

fn loss_err(src: &str, theta: &[f64]) -> String {
    let engine = sandboxed_engine(&Limits::default(), None);
    let ast = compile_str(&engine, src, "domains/x.rhai").unwrap();
    eval_loss(&engine, &ast, "pose_loss", (), theta)
        .unwrap_err()
        .to_string()
}

#[test]
fn nan_loss_is_an_error_at_the_function() {
    let src = "// header\n\nfn pose_loss(theta) {\n    sqrt(theta[0] - 10)\n}\n";
    let msg = loss_err(src, &[1.0]);
    assert_eq!(
        msg, "domains/x.rhai:3:21: loss `pose_loss` returned NaN",
        "{msg}"
    );
}

#[test]
fn bad_losses_are_errors() {
    let msg = loss_err("fn pose_loss(theta) { theta[0] - 5 }", &[1.0]);
    assert!(
        msg.starts_with("domains/x.rhai:1:21: loss `pose_loss` returned -4"),
        "{msg}"
    );
    let msg = loss_err(
        "fn pose_loss(theta) { 1.0 / (theta[0] - theta[0]) }",
        &[1.0],
    );
    assert!(msg.contains("returned inf"), "{msg}");
    let msg = loss_err("fn pose_loss(theta) { \"zero\" }", &[1.0]);
    assert!(
        msg.contains("must return a number or a Dual, but returned string"),
        "{msg}"
    );
    // Value fine, gradient infinite: ln'(x) = 1/x overflows at the smallest x > 0.
    let msg = loss_err("fn pose_loss(theta) { ln(theta[0]) + 1000 }", &[5e-324]);
    assert!(msg.contains("non-finite gradient"), "{msg}");
    let msg = loss_err("fn other(theta) { 1 }", &[1.0]);
    assert!(
        msg.contains(
            "loss `pose_loss` with 1 parameters (θ and 0 arguments) is not defined: no function"
        ),
        "{msg}"
    );
    let msg = loss_err("fn pose_loss(theta, cup) { 1 }", &[1.0]);
    assert!(msg.contains("it is defined with 2 parameters"), "{msg}");
    // A missing helper inside the loss is reported where it is called.
    let msg = loss_err("fn pose_loss(theta) {\n  helper(theta)\n}", &[1.0]);
    assert!(
        msg.starts_with("domains/x.rhai:2:3: Function not found: helper"),
        "{msg}"
    );
    let msg = loss_err("fn pose_loss(theta) { 1 }", &[0.0; 9]);
    assert!(msg.contains("at most 8"), "{msg}");
    // Plain-float losses are fine and have zero gradient.
    let engine = sandboxed_engine(&Limits::default(), None);
    let ast = compile_str(&engine, "fn pose_loss(theta) { 3.0 }", "x.rhai").unwrap();
    assert_eq!(
        eval_loss(&engine, &ast, "pose_loss", (), &[1.0, 2.0]).unwrap(),
        (3.0, vec![0.0, 0.0])
    );
    // An integer is refused at the function, not read as a float (issue 17 item 4).
    let msg = loss_err("fn pose_loss(theta) {\n  if theta[0] > 0.5 { 1 } else { 0.0 }\n}", &[1.0]);
    assert!(
        msg.starts_with("domains/x.rhai:1:21: loss `pose_loss` returned the integer 1: a loss is a float or a dual"),
        "{msg}"
    );
}

#[test]
fn host_errors_point_at_the_script_call() {
    let msg = loss_err(
        "fn pose_loss(theta) {\n  distance([1, 2], theta)\n}",
        &[1.0, 2.0, 3.0],
    );
    assert!(
        msg.starts_with(
            "domains/x.rhai:2:3: distance: `p` must have 3 components, found an array of 2"
        ),
        "{msg}"
    );
    let msg = loss_err(
        "fn pose_loss(theta) {\n  normalize(vec3(0, 0, 0)).x\n}",
        &[1.0],
    );
    assert!(
        msg.starts_with("domains/x.rhai:2:3: normalize: the vector has zero length"),
        "{msg}"
    );
    let msg = loss_err(
        "fn pose_loss(theta) { angle_between([0,0,0], [1,0,0]) }",
        &[1.0],
    );
    assert!(
        msg.contains("angle_between: a direction has zero length"),
        "{msg}"
    );
    let msg = loss_err("fn pose_loss(theta) { vec3(1, \"a\", 3).x }", &[1.0]);
    assert!(
        msg.contains("vec3: `y` must be a number or a Dual, found string"),
        "{msg}"
    );
    let msg = loss_err("fn pose_loss(theta) { clamp(theta[0], 2, 1) }", &[1.0]);
    assert!(
        msg.contains("lower bound 2 is above upper bound 1"),
        "{msg}"
    );
}

/// Planners evaluate losses from several threads: the engine and AST are shared
/// read-only and every thread gets the same numbers.
#[test]
fn losses_evaluate_in_parallel_threads() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<metatamp_script::rhai::Engine>();
    assert_send_sync::<metatamp_script::rhai::AST>();
    let engine = sandboxed_engine(&Limits::default(), None);
    let ast = compile_str(&engine, POSE_LOSS, "pick.rhai").unwrap();
    let theta = [0.1, -0.2, 0.3, 0.4, -0.5];
    let reference = eval_loss(&engine, &ast, "pose_loss", (cup(), 0.05), &theta).unwrap();
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                for _ in 0..50 {
                    let got = eval_loss(&engine, &ast, "pose_loss", (cup(), 0.05), &theta).unwrap();
                    assert_eq!(got, reference);
                }
            });
        }
    });
}

/// rhai functions see only their arguments: a top-level `const` is not visible
/// to a loss (eval_loss does not re-run the top level), and the error says so.
#[test]
fn top_level_constants_are_not_visible_to_losses() {
    let msg = loss_err(
        "const R = 2.0;\nfn pose_loss(theta) {\n  theta[0] * R\n}",
        &[1.0],
    );
    assert!(
        msg.starts_with("domains/x.rhai:3:14: Variable not found: R"),
        "{msg}"
    );
}

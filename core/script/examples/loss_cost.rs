//! Measures the cost of one `eval_loss` call for small predicate losses (a
//! benchmark that prints a table; nothing is asserted).
//!
//! Run: `cargo run -p metatamp-script --example loss_cost` (add `--release` for
//! release numbers).

use std::hint::black_box;
use std::time::Instant;

use metatamp_script::rhai::{Array, Dynamic};
use metatamp_script::{Limits, compile_str, eval_loss, sandboxed_engine};

const SCRIPT: &str = r#"
// "gripper within r of the cup's lip" and "grasp axis horizontal"
fn near_lip(theta, cup, r) {
    let p = vec3(theta[0], theta[1], theta[2]);
    square(hinge(point_circle_distance(p, cup, [0, 0, 1], r) - 0.01))
}
fn horizontal(theta) {
    let axis = vec3(cos(theta[3]), sin(theta[3]), theta[4]);
    square(angle_between(axis, [0, 0, 1]) - PI() / 2)
}
fn both(theta, cup, r) {
    near_lip(theta, cup, r) + horizontal(theta)
}
// the same lip loss written with interpreted arithmetic only
fn near_lip_scripted(theta, cup, r) {
    let dx = theta[0] - cup[0];
    let dy = theta[1] - cup[1];
    let dz = theta[2] - cup[2];
    let radial = sqrt(dx * dx + dy * dy);
    let d = sqrt((radial - r) * (radial - r) + dz * dz);
    square(hinge(d - 0.01))
}
fn constant(theta) { 1.0 }
"#;

fn main() {
    let engine = sandboxed_engine(&Limits::default(), None);
    let ast = compile_str(&engine, SCRIPT, "bench.rhai").expect("bench script compiles");
    let cup: Array = [0.2, 0.1, 0.3]
        .iter()
        .map(|&v| Dynamic::from_float(v))
        .collect();
    let theta = [0.25, 0.12, 0.35, 0.3, 0.1];
    let n = 50_000;
    println!("{:<22} {:>12}", "loss", "µs per call");
    for name in [
        "constant",
        "horizontal",
        "near_lip",
        "near_lip_scripted",
        "both",
    ] {
        let call = || {
            if name == "constant" || name == "horizontal" {
                eval_loss(&engine, &ast, name, (), &theta)
            } else {
                eval_loss(
                    &engine,
                    &ast,
                    name,
                    (Dynamic::from_array(cup.clone()), 0.04),
                    &theta,
                )
            }
        };
        call().expect("loss evaluates"); // warm up, and fail loudly on a script error
        let t = Instant::now();
        for _ in 0..n {
            black_box(call().ok());
        }
        println!(
            "{:<22} {:>12.2}",
            name,
            t.elapsed().as_secs_f64() * 1e6 / n as f64
        );
    }
}

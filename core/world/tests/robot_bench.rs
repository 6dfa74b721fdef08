//! Timing of FK, Jacobian and IK on the bundled iiwa: a benchmark, not a
//! timed test (nothing asserts a time). Run with
//! `cargo test --release -p metatamp-world --test robot_bench -- --ignored --nocapture`.

use std::hint::black_box;
use std::time::Instant;

use metatamp_world::SeededRng;
use metatamp_world::geometry::Iso3;
use metatamp_world::robot::{IkOptions, IkSolver, Robot};
use nalgebra::Matrix6xX;
use rand::{RngExt, SeedableRng};

#[test]
#[ignore = "benchmark: run with --ignored --nocapture (ideally --release)"]
fn robot_timings() {
    let robot = Robot::iiwa14();
    let mut rng = SeededRng::seed_from_u64(7);
    let configs: Vec<Vec<f64>> = (0..2000)
        .map(|_| {
            robot
                .lower_limits()
                .iter()
                .zip(robot.upper_limits())
                .map(|(&l, &h)| rng.random_range(l..=h))
                .collect()
        })
        .collect();

    let mut poses = vec![Iso3::identity(); robot.links().len()];
    let reps = 50;
    let start = Instant::now();
    for _ in 0..reps {
        for q in &configs {
            robot.link_poses(black_box(q), &mut poses);
            black_box(&poses);
        }
    }
    let fk_all = start.elapsed().as_secs_f64() * 1e9 / (reps * configs.len()) as f64;

    let start = Instant::now();
    for _ in 0..reps {
        for q in &configs {
            black_box(robot.ee_pose(black_box(q)));
        }
    }
    let fk_ee = start.elapsed().as_secs_f64() * 1e9 / (reps * configs.len()) as f64;

    let mut jac = Matrix6xX::zeros(robot.dof());
    let start = Instant::now();
    for _ in 0..reps {
        for q in &configs {
            robot.jacobian(black_box(q), &mut jac);
            black_box(&jac);
        }
    }
    let jac_ns = start.elapsed().as_secs_f64() * 1e9 / (reps * configs.len()) as f64;

    let opts = IkOptions::default();
    let mut solver = IkSolver::new(&robot);
    let mut times = Vec::with_capacity(configs.len());
    let (mut ok, mut attempts, mut iterations) = (0usize, 0usize, 0usize);
    for q in &configs {
        let target = robot.ee_pose(q);
        let start = Instant::now();
        let solved = solver
            .solve(&robot, &target, &opts, None, &mut rng)
            .is_some();
        times.push(start.elapsed().as_secs_f64() * 1e6);
        ok += solved as usize;
        attempts += solver.stats().attempts;
        iterations += solver.stats().iterations;
    }
    times.sort_by(f64::total_cmp);
    let n = configs.len();
    println!(
        "link_poses ({} links): {fk_all:.0} ns   ee_pose: {fk_ee:.0} ns   jacobian: {jac_ns:.0} ns",
        poses.len()
    );
    println!(
        "IK ({n} FK-generated targets, no seed): success {:.2}%, median {:.1} us, mean {:.1} us, p90 {:.1} us, \
         p99 {:.1} us; {:.2} attempts and {:.1} iterations per solve",
        100.0 * ok as f64 / n as f64,
        times[n / 2],
        times.iter().sum::<f64>() / n as f64,
        times[n * 9 / 10],
        times[n * 99 / 100],
        attempts as f64 / n as f64,
        iterations as f64 / n as f64
    );
    assert!(ok as f64 >= 0.99 * n as f64);
}

//! Robot model tests: the bundled iiwa, FK against pybullet's reference, the
//! Jacobian against finite differences, IK round trips, URDF and mesh loading
//! and the errors for broken input.

use metatamp_world::geometry::{Iso3, Vec3};
use metatamp_world::robot::Robot;

#[test]
fn bundled_iiwa_loads() {
    let robot = Robot::iiwa14();
    assert_eq!(robot.dof(), 7);
    assert_eq!(robot.tool_link_name(), "iiwa_tool");
    let names: Vec<&str> = robot.links().iter().map(|l| l.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "lbr_iiwa_link_0",
            "lbr_iiwa_link_1",
            "lbr_iiwa_link_2",
            "lbr_iiwa_link_3",
            "lbr_iiwa_link_4",
            "lbr_iiwa_link_5",
            "lbr_iiwa_link_6",
            "lbr_iiwa_link_7",
            "gripper_palm",
            "gripper_finger_left",
            "gripper_finger_right"
        ]
    );
    assert!(robot.within_limits(&robot.home()));
    // Zero configuration: the arm stands straight up; flange at 1.306 m, tool 0.09 m above it.
    let tool = robot.ee_pose(&[0.0; 7]);
    assert!(
        (tool.translation.vector - Vec3::new(0.0, 0.0, 1.306 + 0.09)).norm() < 1e-9,
        "{tool}"
    );
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    robot.link_poses(&[0.0; 7], &mut poses);
    assert!((poses[8].translation.vector - Vec3::new(0.0, 0.0, 1.306)).norm() < 1e-9);
    assert_eq!(robot.links()[robot.ee_link()].name, "gripper_palm");
}

use metatamp_world::SeededRng;
use metatamp_world::robot::{IkOptions, IkSolver};
use nalgebra::{Matrix6xX, Quaternion, UnitQuaternion};
use rand::{RngExt, SeedableRng};

fn random_q(robot: &Robot, rng: &mut SeededRng) -> Vec<f64> {
    robot
        .lower_limits()
        .iter()
        .zip(robot.upper_limits())
        .map(|(&lo, &hi)| rng.random_range(lo..=hi))
        .collect()
}

/// FK of the bundled URDF against pybullet's FK of its own kuka_iiwa model
/// (same joint frames), on 50 random configurations recorded with
/// `robot_data/gen_pybullet_fk.py --kuka 50 7` (robot_data/README.md).
#[test]
fn fk_matches_pybullet() {
    let data: serde_json::Value =
        serde_json::from_str(include_str!("robot_data/pybullet_kuka_iiwa_fk.json")).unwrap();
    let robot = Robot::iiwa14();
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    let configs = data["configs"].as_array().unwrap();
    assert_eq!(configs.len(), 50);
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    for config in configs {
        let q: Vec<f64> = config["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        robot.link_poses(&q, &mut poses);
        for k in 1..=7 {
            let name = format!("lbr_iiwa_link_{k}");
            let reference = &config["links"][&name];
            let p: Vec<f64> = reference["position"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let r: Vec<f64> = reference["quaternion_xyzw"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let expected_r =
                UnitQuaternion::from_quaternion(Quaternion::new(r[3], r[0], r[1], r[2]));
            let ours = &poses[robot.link_index(&name).unwrap()];
            worst_p = worst_p.max((ours.translation.vector - Vec3::new(p[0], p[1], p[2])).norm());
            worst_r = worst_r.max(ours.rotation.angle_to(&expected_r));
        }
    }
    println!(
        "FK vs pybullet: worst position error {worst_p:.2e} m, worst rotation error {worst_r:.2e} rad"
    );
    assert!(worst_p < 1e-7, "position error {worst_p}");
    assert!(worst_r < 1e-6, "rotation error {worst_r}");
}

fn reference_pose(entry: &serde_json::Value) -> Iso3 {
    let v = |key: &str| -> Vec<f64> {
        entry[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (p, r) = (v("position"), v("quaternion_xyzw"));
    Iso3::from_parts(
        nalgebra::Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(r[3], r[0], r[1], r[2])),
    )
}

/// Every frame of our URDF (gripper parts and the tool frame included)
/// against pybullet loading the same file (tests/robot_data/README.md).
#[test]
fn all_frames_match_pybullet_on_our_urdf() {
    let data: serde_json::Value =
        serde_json::from_str(include_str!("robot_data/pybullet_iiwa14_fk.json")).unwrap();
    let robot = Robot::iiwa14();
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    let configs = data["configs"].as_array().unwrap();
    assert_eq!(configs.len(), 30);
    let mut compared = 0;
    for config in configs {
        let q: Vec<f64> = config["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        robot.link_poses(&q, &mut poses);
        for (i, link) in robot.links().iter().enumerate().skip(1) {
            let (dp, dr) = pose_error(&poses[i], &reference_pose(&config["links"][&link.name]));
            assert!(dp < 1e-7 && dr < 1e-6, "{}: {dp} m, {dr} rad", link.name);
            compared += 1;
        }
        let (dp, dr) = pose_error(
            &robot.ee_pose(&q),
            &reference_pose(&config["links"]["iiwa_tool"]),
        );
        assert!(dp < 1e-7 && dr < 1e-6, "tool: {dp} m, {dr} rad");
    }
    assert_eq!(compared, 30 * 10);
}

/// The geometric Jacobian against central differences of FK.
#[test]
fn jacobian_matches_finite_differences() {
    let mut robot = Robot::iiwa14();
    // A base pose off the origin, so the world-frame convention is exercised.
    robot.set_base_pose(Iso3::new(
        Vec3::new(0.3, -0.2, 0.7),
        Vec3::new(0.1, -0.3, 0.5),
    ));
    let mut rng = SeededRng::seed_from_u64(11);
    let mut jac = Matrix6xX::zeros(0);
    let h = 1e-6;
    for _ in 0..20 {
        let q = random_q(&robot, &mut rng);
        robot.jacobian(&q, &mut jac);
        for k in 0..robot.dof() {
            let (mut plus, mut minus) = (q.clone(), q.clone());
            plus[k] += h;
            minus[k] -= h;
            let (a, b) = (robot.ee_pose(&plus), robot.ee_pose(&minus));
            let linear = (a.translation.vector - b.translation.vector) / (2.0 * h);
            let angular = (a.rotation * b.rotation.inverse()).scaled_axis() / (2.0 * h);
            let column = jac.column(k);
            assert!(
                (column.fixed_rows::<3>(0) - linear).norm() < 1e-6,
                "linear column {k}"
            );
            assert!(
                (column.fixed_rows::<3>(3) - angular).norm() < 1e-6,
                "angular column {k}"
            );
        }
    }
}

fn pose_error(a: &Iso3, b: &Iso3) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

/// FK of random in-limit configurations → IK → FK matches the target; at
/// least 99% succeed within 20 restarts. Prints the timing (not asserted).
#[test]
fn ik_round_trips() {
    let robot = Robot::iiwa14();
    let opts = IkOptions::default();
    let mut rng = SeededRng::seed_from_u64(2024);
    let mut solver = IkSolver::new(&robot);
    let trials = 1000;
    let mut successes = 0;
    let mut times = Vec::with_capacity(trials);
    for _ in 0..trials {
        let q = random_q(&robot, &mut rng);
        let target = robot.ee_pose(&q);
        let start = std::time::Instant::now();
        let solution = solver
            .solve(&robot, &target, &opts, None, &mut rng)
            .map(<[f64]>::to_vec);
        times.push(start.elapsed().as_secs_f64() * 1e6);
        if let Some(solution) = solution {
            assert!(robot.within_limits(&solution));
            let (dp, dr) = pose_error(&robot.ee_pose(&solution), &target);
            assert!(
                dp <= opts.position_tolerance && dr <= opts.orientation_tolerance,
                "{dp} {dr}"
            );
            successes += 1;
        }
    }
    times.sort_by(f64::total_cmp);
    let rate = successes as f64 / trials as f64;
    println!(
        "IK: success {:.1}% of {trials}, median {:.1} us, p90 {:.1} us, max {:.1} us (this build's opt-level)",
        100.0 * rate,
        times[trials / 2],
        times[trials * 9 / 10],
        times[trials - 1]
    );
    assert!(rate >= 0.99, "IK success rate {rate}");
}

#[test]
fn ik_is_deterministic_and_uses_the_seed() {
    let robot = Robot::iiwa14();
    let opts = IkOptions::default();
    let mut rng = SeededRng::seed_from_u64(5);
    let q = random_q(&robot, &mut rng);
    let target = robot.ee_pose(&q);
    let a = robot.ik(&target, &opts, None, &mut SeededRng::seed_from_u64(99));
    let b = robot.ik(&target, &opts, None, &mut SeededRng::seed_from_u64(99));
    assert!(a.is_some());
    assert_eq!(a, b);
    // Seeded with a nearby configuration, IK stays near it (no restart needed).
    let near: Vec<f64> = q.iter().map(|v| v + 0.02).collect();
    let c = robot
        .ik(
            &target,
            &opts,
            Some(&near),
            &mut SeededRng::seed_from_u64(1),
        )
        .unwrap();
    let distance: f64 = c
        .iter()
        .zip(&q)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(distance < 0.05, "seeded IK moved {distance} rad away");
}

#[test]
fn ik_fails_cleanly_on_unreachable_targets() {
    let robot = Robot::iiwa14();
    let target = Iso3::translation(3.0, 0.0, 0.5);
    let opts = IkOptions {
        max_restarts: 3,
        ..IkOptions::default()
    };
    assert!(
        robot
            .ik(&target, &opts, None, &mut SeededRng::seed_from_u64(0))
            .is_none()
    );
    let nan = Iso3::translation(f64::NAN, 0.0, 0.5);
    let mut rng = SeededRng::seed_from_u64(0);
    assert!(robot.ik(&nan, &opts, None, &mut rng).is_none());
}

#[test]
fn fk_does_not_depend_on_buffer_contents_and_follows_the_base() {
    let mut robot = Robot::iiwa14();
    let q = robot.home();
    let mut a = vec![Iso3::identity(); robot.links().len()];
    let mut b = vec![Iso3::translation(5.0, 5.0, 5.0); robot.links().len()];
    robot.link_poses(&q, &mut a);
    robot.link_poses(&q, &mut b);
    assert_eq!(a, b);
    let base = Iso3::new(Vec3::new(1.0, 2.0, 0.5), Vec3::new(0.0, 0.0, 1.0));
    robot.set_base_pose(base);
    robot.link_poses(&q, &mut b);
    for (x, y) in a.iter().zip(&b) {
        let (dp, dr) = pose_error(&(base * x), y);
        assert!(dp < 1e-12 && dr < 1e-12);
    }
    assert!(pose_error(&robot.ee_pose(&q), &(base * Robot::iiwa14().ee_pose(&q))).0 < 1e-12);
}

/// The tool frame convention others rely on: at home the gripper points
/// down (+Z of the tool is world -Z) and the fingers sit at ±Y of the tool.
#[test]
fn tool_frame_convention() {
    let robot = Robot::iiwa14();
    let q = robot.home();
    let tool = robot.ee_pose(&q);
    let approach = tool.rotation * Vec3::z();
    // 1e-9, not 1e-15: the URDF writes π/2 with 12 digits, as pybullet does.
    assert!(
        (approach - Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
        "approach {approach}"
    );
    let p = tool.translation.vector;
    assert!(
        (p.x - 0.547).abs() < 1e-3 && p.y.abs() < 1e-9 && (p.z - 0.311).abs() < 1e-3,
        "{p}"
    );
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    robot.link_poses(&q, &mut poses);
    let in_tool = |name: &str| tool.inverse() * poses[robot.link_index(name).unwrap()];
    let left = in_tool("gripper_finger_left").translation.vector;
    let right = in_tool("gripper_finger_right").translation.vector;
    assert!(
        (left - Vec3::new(0.0, 0.0375, -0.06)).norm() < 1e-9,
        "{left}"
    );
    assert!(
        (right - Vec3::new(0.0, -0.0375, -0.06)).norm() < 1e-9,
        "{right}"
    );
}

/// Self-collision exclusions for the iiwa: exactly the parent/child and
/// same-body pairs; no other pair touches at home (so home is free of
/// self-collision), and the wrist pair 5–7 is still checked.
#[test]
fn iiwa_adjacent_pairs_and_home_is_free() {
    let robot = Robot::iiwa14();
    let pairs = robot.adjacent_pairs();
    let bodies: Vec<usize> = robot.link_bodies().collect();
    for &(i, j) in &pairs {
        assert!(
            i < j && bodies[j] - bodies[i] <= 1,
            "pair {i},{j} excluded only for touching at home"
        );
    }
    let idx = |n: &str| robot.link_index(n).unwrap();
    assert!(pairs.contains(&(idx("lbr_iiwa_link_0"), idx("lbr_iiwa_link_1"))));
    assert!(pairs.contains(&(idx("gripper_palm"), idx("gripper_finger_left"))));
    assert!(pairs.contains(&(idx("lbr_iiwa_link_7"), idx("gripper_finger_right"))));
    assert!(pairs.contains(&(idx("lbr_iiwa_link_6"), idx("gripper_palm"))));
    assert!(!pairs.contains(&(idx("lbr_iiwa_link_5"), idx("lbr_iiwa_link_7"))));
    assert!(!pairs.contains(&(idx("lbr_iiwa_link_1"), idx("lbr_iiwa_link_3"))));
    // Checked pairs really are apart at home.
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    robot.link_poses(&robot.home(), &mut poses);
    let links = robot.links();
    for i in 0..links.len() {
        for j in i + 1..links.len() {
            if pairs.contains(&(i, j)) {
                continue;
            }
            for (oi, si) in &links[i].collision {
                for (oj, sj) in &links[j].collision {
                    let d = metatamp_world::geometry::parry::shape_signed_distance(
                        &(poses[i] * oi),
                        si,
                        &(poses[j] * oj),
                        sj,
                    )
                    .unwrap();
                    assert!(
                        d > 0.0,
                        "{} and {} touch at home",
                        links[i].name,
                        links[j].name
                    );
                }
            }
        }
    }
}

#[test]
fn capsule_convention_and_link_geometry() {
    use metatamp_world::geometry::Shape;
    let robot = Robot::iiwa14();
    let link2 = &robot.links()[robot.link_index("lbr_iiwa_link_2").unwrap()];
    assert!(
        matches!(link2.collision[0].1, Shape::Capsule { radius, half_length }
        if (radius - 0.075).abs() < 1e-12 && (half_length - 0.10225).abs() < 1e-12)
    );
    let base = &robot.links()[0];
    assert!(matches!(base.collision[0].1, Shape::Cylinder { .. }));
    let palm = &robot.links()[robot.link_index("gripper_palm").unwrap()];
    assert!(matches!(palm.collision[0].1, Shape::Box { .. }));
    assert!(
        robot
            .links()
            .iter()
            .all(|l| !l.visual.is_empty() && !l.collision.is_empty())
    );
}

/// `assets/panda.urdf`, written from Franka's modified-DH parameters, puts
/// every arm link and the hand where pybullet puts them for pybullet's own
/// `franka_panda/panda.urdf` (30 random configurations recorded with
/// `tests/robot_data/gen_pybullet_panda_fk.py`): the numbers, not a copied
/// file, give the same kinematics. Also loaded through a `RobotSpec` with a
/// base pose: every frame moves by exactly that pose.
#[test]
fn panda_urdf_matches_pybullets_panda() {
    use metatamp_world::robot::RobotSpec;
    let data: serde_json::Value = serde_json::from_str(include_str!("robot_data/pybullet_panda_fk.json")).unwrap();
    let urdf = std::path::Path::new(metatamp_world::robot::ASSETS_DIR).join("panda.urdf");
    let robot = RobotSpec { tool: Some("panda_tool".into()), ..RobotSpec::urdf(&urdf) }.load().unwrap();
    let base = [0.2, -0.1, 0.05, 0.7];
    let moved = RobotSpec { tool: Some("panda_tool".into()), base, ..RobotSpec::urdf(&urdf) }.load().unwrap();
    let base = Iso3::new(Vec3::new(base[0], base[1], base[2]), Vec3::new(0.0, 0.0, base[3]));
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    let mut moved_poses = poses.clone();
    let configs = data["configs"].as_array().unwrap();
    assert_eq!(configs.len(), 30);
    let (mut worst_p, mut worst_r, mut worst_base) = (0.0f64, 0.0f64, 0.0f64);
    for config in configs {
        let q: Vec<f64> = config["q"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        robot.link_poses(&q, &mut poses);
        moved.link_poses(&q, &mut moved_poses);
        let names: Vec<String> = (1..=7).map(|k| format!("panda_link{k}")).chain(["panda_hand".to_string()]).collect();
        for name in &names {
            let want = reference_pose(&config["links"][name.as_str()]);
            let i = robot.link_index(name).unwrap_or_else(|| panic!("no link {name}"));
            worst_p = worst_p.max((poses[i].translation.vector - want.translation.vector).norm());
            worst_r = worst_r.max(poses[i].rotation.angle_to(&want.rotation));
            let b = base * poses[i];
            worst_base = worst_base.max((moved_poses[i].translation.vector - b.translation.vector).norm() + moved_poses[i].rotation.angle_to(&b.rotation));
        }
    }
    println!("panda FK vs pybullet's panda: worst position error {worst_p:.2e} m, rotation {worst_r:.2e} rad; based: {worst_base:.2e}");
    assert!(worst_p < 1e-7, "position error {worst_p}");
    assert!(worst_r < 1e-6, "rotation error {worst_r}");
    assert!(worst_base < 1e-12, "base pose error {worst_base}");
}

//! Collision checking over the tabletop scene: validity, naming of the
//! colliding bodies, the held object, signed distance, and path validation.

use std::f64::consts::{FRAC_PI_4, PI};

use metatamp_plugin_api::{Path, SpaceInformation};
use metatamp_world::SeededRng;
use metatamp_world::collision::{BodyId, CollisionChecker, Invalidity};
use metatamp_world::geometry::parry::{segment_segment_distance, shape_signed_distance, signed_distance, to_parry, to_pose};
use metatamp_world::geometry::{Iso3, Shape, Vec3};
use metatamp_world::motion::{ArmSpace, MotionCheck, PathViolation, random_valid_config, validate_path};
use metatamp_world::robot::IkOptions;
use metatamp_world::scene::*;
use rand::SeedableRng;

/// Sizes fit the bundled gripper: its fingers are 6 cm apart (objects up to
/// 5.6 cm wide fit between them).
fn objects() -> Vec<SceneObject> {
    vec![
        SceneObject { name: "cylinder_1".into(), kind: ObjectKind::Cylinder { radius: 0.025, height: 0.15 } },
        SceneObject { name: "bowl_2".into(), kind: ObjectKind::Bowl { radius: 0.08, height: 0.06, thickness: 0.01 } },
        SceneObject {
            name: "vase_3".into(),
            kind: ObjectKind::Vase {
                body_radius: 0.05,
                body_height: 0.12,
                neck_radius: 0.025,
                neck_height: 0.04,
                lip_radius: 0.035,
                lip_height: 0.015,
                thickness: 0.005,
            },
        },
    ]
}

/// Tables only: collisions with the table cannot be masked by an object.
fn setup_empty() -> (Scene, CollisionChecker) {
    let scene = Scene::tabletop(vec![]);
    let checker = CollisionChecker::new(&scene).unwrap();
    (scene, checker)
}

fn setup() -> (Scene, CollisionChecker) {
    let scene = Scene::tabletop(objects());
    let checker = CollisionChecker::new(&scene).unwrap();
    (scene, checker)
}

/// The tool pointing straight down (tool +Z = world −Z) at `p`.
fn down_at(x: f64, y: f64, z: f64) -> Iso3 {
    Iso3::translation(x, y, z) * Iso3::rotation(Vec3::new(PI, 0.0, 0.0))
}

/// Arm bent down towards the start table, forearm through its top.
fn into_start_table() -> Vec<f64> {
    vec![-FRAC_PI_4, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0]
}

#[test]
fn home_is_valid_and_limits_are_enforced() {
    let (scene, mut c) = setup();
    let home = scene.robot.home();
    assert!(c.is_valid(&home), "home must be valid: {:?}", c.why_invalid(&home));
    assert_eq!(c.first_collision(&home), None);
    let mut q = home.clone();
    q[3] = scene.robot.upper_limits()[3] + 0.01;
    assert!(!c.is_valid(&q));
    assert!(matches!(c.why_invalid(&q), Some(Invalidity::JointLimit { joint: 3, .. })));
    q[3] = f64::NAN;
    assert!(!c.is_valid(&q), "NaN joints are invalid");
    assert!(!c.is_valid(&home[..6]), "wrong length is invalid");
    assert!(c.checks() >= 4);
}

#[test]
fn arm_into_table_is_invalid_and_named() {
    let (_, mut c) = setup_empty();
    let q = into_start_table();
    assert!(!c.is_valid(&q));
    let hit = c.first_collision(&q).expect("a collision");
    let (link, table) = match (hit.a, hit.b) {
        (BodyId::Link(l), BodyId::Table(t)) => (l, t),
        other => panic!("expected a link against a table, got {other:?}"),
    };
    assert_eq!(table, START_TABLE);
    assert!(hit.depth > 0.0);
    let (la, lb) = (c.body_name(hit.a), c.body_name(hit.b));
    assert!(la.starts_with("link ") && la.contains("iiwa_link") || la.contains("gripper"), "{la}");
    assert_eq!(lb, "table start");
    assert!(link < c.robot().links().len());
    // Signed distance agrees: negative between those two.
    let d = c.signed_distance(&q, hit.a, hit.b).unwrap();
    assert!(d < 0.0, "{d}");
    assert!(c.min_distance_to_obstacles(&q) < 0.0);
    // At home, clear of the table, positive.
    let home = c.robot().home();
    let d = c.signed_distance(&home, hit.a, hit.b).unwrap();
    assert!(d > 0.05, "{d}");
    assert!(c.min_distance_to_obstacles(&home) > 0.0);
    assert_eq!(c.signed_distance(&home, BodyId::Table(9), hit.a), None);
    let (_, c) = setup();
    assert_eq!(c.body_name(BodyId::Object(1)), "object bowl_2");
}

#[test]
fn arm_against_object_is_detected() {
    let (scene, mut c) = setup();
    let state = scene.initial_state();
    let mut rng = SeededRng::seed_from_u64(3);
    // From above, tool 9 cm below the cylinder's top: the cylinder fits
    // between the open fingers, but the palm (its face 6 cm behind the tool
    // point) sinks 3 cm into its top.
    let p = state.object_poses[0].translation.vector;
    let target = down_at(p.x, p.y, 0.15 - 0.09);
    let q = scene.robot.ik(&target, &IkOptions::default(), Some(&scene.robot.home()), &mut rng).expect("ik");
    let hit = c.first_collision(&q).expect("the gripper hits the cylinder");
    let names = [c.body_name(hit.a), c.body_name(hit.b)];
    assert!(names.iter().any(|n| n == "object cylinder_1"), "{names:?}");
    assert!(names.iter().any(|n| n.starts_with("link ")), "{names:?}");
    assert!(hit.depth >= 0.0);
    let palm = BodyId::Link(c.robot().link_index("gripper_palm").unwrap());
    let d = c.signed_distance(&q, palm, BodyId::Object(0)).unwrap();
    assert!((d + 0.03).abs() < 2e-3, "palm 3 cm into the cylinder, got {d}");
    // Tool 3 cm below the top: the cylinder is between the fingers, no contact.
    let target = down_at(p.x, p.y, 0.15 - 0.03);
    let q = scene.robot.ik(&target, &IkOptions::default(), Some(&scene.robot.home()), &mut rng).expect("ik");
    for l in 0..c.robot().links().len() {
        let d = c.signed_distance(&q, BodyId::Link(l), BodyId::Object(0)).unwrap();
        assert!(d > 0.0, "link {l} touches the cylinder: {d}");
    }
    // 10 cm above the cylinder, it is free.
    let target = down_at(p.x, p.y, 0.25);
    let q = scene.robot.ik(&target, &IkOptions::default(), Some(&scene.robot.home()), &mut rng).expect("ik");
    assert!(c.is_valid(&q), "{:?}", c.why_invalid(&q));
}

#[test]
fn held_object_moves_with_the_gripper_and_hits_the_table() {
    let (scene, mut c) = setup();
    let mut rng = SeededRng::seed_from_u64(5);
    let robot = scene.robot.clone();
    let h = 0.15;
    // Over the goal table centre, pointing down, holding the cylinder with its
    // centre at the tool point (object +Z up = tool −Z).
    let grasp = Iso3::new(Vec3::new(0.0, 0.0, 0.5 * h), Vec3::new(PI, 0.0, 0.0));
    let goal = scene.tables[GOAL_TABLE].pose.translation.vector;
    let mut state = scene.initial_state();
    let home = robot.home();
    let q_high = robot.ik(&down_at(goal.x, goal.y, 0.5 * h + 0.10), &IkOptions::default(), Some(&home), &mut rng).unwrap();
    state.q = q_high.clone();
    state.held = Some(Held { object: 0, grasp });
    c.set_state(&state);
    assert!(c.is_valid(&q_high), "{:?}", c.why_invalid(&q_high));
    // The held object is where the gripper is, not where it was.
    let d_goal = c.signed_distance(&q_high, BodyId::Held(0), BodyId::Table(GOAL_TABLE)).unwrap();
    assert!((d_goal - 0.10).abs() < 1e-3, "held cylinder should be 10 cm above the goal table, got {d_goal}");
    // Resting exactly on the table top: valid (contact tolerance).
    let q_rest = robot.ik(&down_at(goal.x, goal.y, 0.5 * h), &IkOptions::default(), Some(&q_high), &mut rng).unwrap();
    assert!(c.is_valid(&q_rest), "{:?}", c.why_invalid(&q_rest));
    // Lowered 2 cm into the table: invalid, and the culprit is the held object.
    let q_low = robot.ik(&down_at(goal.x, goal.y, 0.5 * h - 0.02), &IkOptions::default(), Some(&q_high), &mut rng).unwrap();
    let hit = c.first_collision(&q_low).expect("held object in the table");
    assert_eq!((hit.a, hit.b), (BodyId::Held(0), BodyId::Table(GOAL_TABLE)));
    assert_eq!(c.body_name(hit.a), "held object cylinder_1");
    assert!((hit.depth - 0.02).abs() < 2e-3, "depth {}", hit.depth);
    assert!(!c.is_valid(&q_low));
    // The same arm configuration without the object is valid: the gripper
    // itself (its finger tips at the tool point) stays 5 cm above.
    state.held = None;
    c.set_state(&state);
    assert!(c.is_valid(&q_low), "{:?}", c.why_invalid(&q_low));
}

#[test]
fn held_object_does_not_collide_with_the_gripper_but_does_with_the_arm() {
    let (scene, mut c) = setup();
    let robot = scene.robot.clone();
    let home = robot.home();
    let mut state = scene.initial_state();
    // Held at the tool point: overlaps the fingers and palm (by design).
    state.held = Some(Held { object: 0, grasp: Iso3::new(Vec3::new(0.0, 0.0, 0.075), Vec3::new(PI, 0.0, 0.0)) });
    c.set_state(&state);
    assert!(c.is_valid(&home), "{:?}", c.why_invalid(&home));
    // Held 0.5 m back along the approach axis, i.e. through the forearm.
    state.held = Some(Held { object: 0, grasp: Iso3::translation(0.0, 0.0, -0.45) });
    c.set_state(&state);
    let hit = c.first_collision(&home).expect("held object through the arm");
    let names = [c.body_name(hit.a), c.body_name(hit.b)];
    assert!(names.iter().any(|n| n == "held object cylinder_1") && names.iter().any(|n| n.starts_with("link ")), "{names:?}");
}

#[test]
fn signed_distance_matches_analytic_cases() {
    // Two spheres: centre distance minus radii, negative when overlapping.
    let s = |r: f64| Shape::Sphere { radius: r };
    let at = |x: f64| Iso3::translation(x, 0.0, 0.0);
    for (x, expected) in [(1.0, 0.5), (0.3, -0.2), (0.5, 0.0)] {
        let d = shape_signed_distance(&at(0.0), &s(0.2), &at(x), &s(0.3)).unwrap();
        assert!((d - expected).abs() < 1e-9, "spheres at {x}: {d} vs {expected}");
    }
    // Two unit boxes, one shifted along x by 1.5 then 0.8: gap 0.5, overlap 0.2.
    let b = Shape::Box { half_extents: Vec3::new(0.5, 0.5, 0.5) };
    let d = shape_signed_distance(&at(0.0), &b, &at(1.5), &b).unwrap();
    assert!((d - 0.5).abs() < 1e-9, "{d}");
    let d = shape_signed_distance(&at(0.0), &b, &at(0.8), &b).unwrap();
    assert!((d + 0.2).abs() < 1e-6, "{d}");
    // Rotated box corner towards a sphere: √3/2·edge... corner at distance √0.75.
    let rot = Iso3::rotation(Vec3::new(0.0, 0.0, FRAC_PI_4));
    let d = shape_signed_distance(&rot, &b, &at(1.0), &s(0.1)).unwrap();
    assert!((d - (1.0 - 0.5 * 2f64.sqrt() - 0.1)).abs() < 1e-9, "{d}");
    // Cylinder (along Z) vs sphere above and beside.
    let cyl = Shape::Cylinder { radius: 0.1, half_height: 0.2 };
    let d = shape_signed_distance(&Iso3::identity(), &cyl, &Iso3::translation(0.0, 0.0, 0.5), &s(0.1)).unwrap();
    assert!((d - 0.2).abs() < 1e-9, "cylinder runs along Z: {d}");
    let d = shape_signed_distance(&Iso3::identity(), &cyl, &Iso3::translation(0.3, 0.0, 0.0), &s(0.1)).unwrap();
    assert!((d - 0.1).abs() < 1e-6, "{d}");
}

#[test]
fn capsule_near_contact_is_exact() {
    // The f32 trap: two capsules 1 µm apart, and 1 µm overlapping. f64 parry
    // and the native segment path must both get the sign and size right.
    let cap = Shape::Capsule { radius: 0.05, half_length: 0.2 };
    let pcap = to_parry(&cap).unwrap();
    for gap in [1e-6, -1e-6, 1e-4, -1e-4] {
        // Crossed capsules: one along Z at the origin, one along X above... at
        // x-offset 0.1 + gap with both along Z (parallel), and crossed.
        let a = Iso3::identity();
        let b_par = Iso3::translation(0.1 + gap, 0.0, 0.05);
        let b_cross = Iso3::new(Vec3::new(0.0, 0.1 + gap, 0.0), Vec3::new(0.0, PI / 2.0, 0.0));
        for b in [b_par, b_cross] {
            let d = signed_distance(&to_pose(&a), pcap.as_ref(), &to_pose(&b), pcap.as_ref()).unwrap();
            // parry's GJK stops at a relative tolerance: right sign, ~1e-8 size.
            assert!(d.signum() == gap.signum() && (d - gap).abs() < 1e-7, "parry f64 capsule distance {d} vs {gap}");
            let seg = |iso: &Iso3| ((iso * nalgebra::Point3::new(0.0, 0.0, -0.2)).coords, (iso * nalgebra::Point3::new(0.0, 0.0, 0.2)).coords);
            let (p1, q1) = seg(&a);
            let (p2, q2) = seg(&b);
            let d = segment_segment_distance(&p1, &q1, &p2, &q2) - 0.1;
            assert!((d - gap).abs() < 1e-12, "native capsule distance {d} vs {gap}");
        }
    }
}

#[test]
fn validate_path_catches_a_collision_between_valid_waypoints() {
    let (scene, mut c) = setup_empty();
    let robot = scene.robot.clone();
    // Two valid configurations on either side of the start table (behind it,
    // and straight ahead between the tables): the arm, reaching out and down,
    // swings through the table from one to the other.
    let a = vec![-FRAC_PI_4 - 1.2, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let b = vec![0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(c.is_valid(&a), "{:?}", c.why_invalid(&a));
    assert!(c.is_valid(&b), "{:?}", c.why_invalid(&b));
    let mut path = Path::new(robot.dof());
    path.push(&robot.home());
    path.push(&a);
    path.push(&b);
    let err = validate_path(&mut c, &path, MotionCheck::Discrete { resolution: 0.01 }).unwrap_err();
    match &err {
        PathViolation::Segment { segment, t, invalidity, reason, .. } => {
            assert_eq!(*segment, 1);
            assert!(*t > 0.0 && *t < 1.0);
            assert!(matches!(invalidity, Invalidity::Collision(_)));
            assert!(reason.contains("table start"), "{reason}");
        }
        other => panic!("expected a segment violation, got {other:?}"),
    }
    assert!(err.to_string().contains("segment 1"), "{err}");
    // The space's own motion check agrees, and a collision-free path passes.
    let mut space = ArmSpace::new(&mut c);
    assert!(!space.check_motion(&a, &b));
    assert!(space.check_motion(&robot.home(), &a));
    assert!(space.checks() > 0);
    drop(space);
    let mut ok = Path::new(robot.dof());
    ok.push(&robot.home());
    ok.push(&a);
    assert_eq!(validate_path(&mut c, &ok, MotionCheck::Discrete { resolution: 0.01 }), Ok(()));
    // A bad waypoint is reported as such.
    let mut bad = Path::new(robot.dof());
    bad.push(&into_start_table());
    assert!(matches!(validate_path(&mut c, &bad, MotionCheck::Discrete { resolution: 0.01 }), Err(PathViolation::Waypoint { index: 0, .. })));
    assert!(matches!(validate_path(&mut c, &Path::new(7), MotionCheck::Discrete { resolution: 0.01 }), Err(PathViolation::Empty)));
    assert!(matches!(validate_path(&mut c, &ok, MotionCheck::Discrete { resolution: 0.0 }), Err(PathViolation::BadCheck(_))));
}

#[test]
fn arm_space_checks_at_its_resolution() {
    let (scene, mut c) = setup();
    let home = scene.robot.home();
    let mut far = home.clone();
    far[0] += 0.2;
    let mut space = ArmSpace::new(&mut c).with_motion_check(MotionCheck::Discrete { resolution: 0.05 });
    assert_eq!(space.dimension(), 7);
    assert_eq!(space.resolution(), 0.05);
    assert!(space.check_motion(&home, &far));
    // 0.2 rad at 0.05 → 4 states (end + 3 interior).
    assert_eq!(space.checks(), 4);
}

#[test]
fn random_valid_configs_are_valid_and_seeded() {
    let (_, mut c) = setup();
    let mut r1 = SeededRng::seed_from_u64(11);
    let mut r2 = SeededRng::seed_from_u64(11);
    let q1 = random_valid_config(&mut c, &mut r1).unwrap();
    let q2 = random_valid_config(&mut c, &mut r2).unwrap();
    assert_eq!(q1, q2);
    assert!(c.is_valid(&q1));
}

/// The geometry a scene prepared is reused by later checkers (same answers,
/// same cost counters from zero), and an edited scene or an edited clone is
/// never checked against the geometry of what it was before.
#[test]
fn prepared_geometry_is_reused_and_never_stale() {
    let (mut scene, mut first) = setup();
    let state = scene.initial_state();
    let mut rng = SeededRng::seed_from_u64(3);
    let p = state.object_poses[0].translation.vector;
    let q = scene.robot.ik(&down_at(p.x, p.y, 0.15 - 0.09), &IkOptions::default(), Some(&scene.robot.home()), &mut rng).expect("ik");
    let d_first = first.signed_distance(&q, BodyId::Link(first.robot().link_index("gripper_palm").unwrap()), BodyId::Object(0)).unwrap();
    let mut again = CollisionChecker::new(&scene).unwrap();
    assert_eq!(again.checks(), 0, "a reused checker starts its counters at zero");
    let palm = BodyId::Link(again.robot().link_index("gripper_palm").unwrap());
    assert_eq!(again.signed_distance(&q, palm, BodyId::Object(0)).unwrap().to_bits(), d_first.to_bits());
    assert!(again.first_collision(&q).is_some());
    // A clone that was edited: the cylinder is now 5 cm tall, so the palm
    // (3 cm into the 15 cm one) is 7 cm above it and the pose is free.
    let mut short = scene.clone();
    short.objects[0].kind = ObjectKind::Cylinder { radius: 0.025, height: 0.05 };
    let mut c = CollisionChecker::new(&short).unwrap();
    let d = c.signed_distance(&q, palm, BodyId::Object(0)).unwrap();
    assert!((d - 0.07).abs() < 2e-3, "the edited clone's cylinder: palm 7 cm above, got {d}");
    // The original in place, too.
    scene.objects[0].kind = ObjectKind::Cylinder { radius: 0.025, height: 0.05 };
    let mut c = CollisionChecker::new(&scene).unwrap();
    assert_eq!(c.signed_distance(&q, palm, BodyId::Object(0)).unwrap().to_bits(), d.to_bits());
    // A deserialised scene builds its own.
    let back: Scene = serde_json::from_str(&serde_json::to_string(&scene).unwrap()).unwrap();
    let mut c = CollisionChecker::new(&back).unwrap();
    assert_eq!(c.signed_distance(&q, palm, BodyId::Object(0)).unwrap().to_bits(), d.to_bits());
}

#[test]
fn bad_geometry_is_an_error_not_a_panic() {
    let scene = Scene::tabletop(vec![SceneObject {
        name: "flat".into(),
        kind: ObjectKind::Cylinder { radius: 0.0, height: 0.1 },
    }]);
    let err = CollisionChecker::new(&scene).unwrap_err();
    assert!(err.to_string().contains("flat") && err.to_string().contains("radius"), "{err}");
    // A bad table names the table.
    let mut scene = Scene::tabletop(vec![]);
    scene.tables[GOAL_TABLE].half_extents[0] = -1.0;
    let err = CollisionChecker::new(&scene).unwrap_err();
    assert!(err.to_string().contains("table `goal`"), "{err}");
}

/// Time per full check, printed (not asserted). Run with
/// `cargo test -p metatamp-world --release --test collision -- --ignored --nocapture`.
#[test]
#[ignore]
fn measure_check_time() {
    let (_, mut c) = setup();
    let mut rng = SeededRng::seed_from_u64(1);
    let configs: Vec<Vec<f64>> = (0..2000).filter_map(|_| random_valid_config(&mut c, &mut rng)).collect();
    let lower = c.robot().lower_limits().to_vec();
    let upper = c.robot().upper_limits().to_vec();
    use rand::RngExt;
    let random: Vec<Vec<f64>> =
        (0..2000).map(|_| lower.iter().zip(&upper).map(|(l, u)| rng.random_range(*l..=*u)).collect()).collect();
    for (label, set) in [("valid configurations", &configs), ("uniform random configurations", &random)] {
        let n = 200;
        let t = std::time::Instant::now();
        let mut valid = 0;
        for _ in 0..n {
            for q in set.iter() {
                valid += c.is_valid(q) as usize;
            }
        }
        let per = t.elapsed().as_secs_f64() / (n * set.len()) as f64;
        println!("{label}: {:.2} µs per is_valid ({} of {} valid)", per * 1e6, valid / n, set.len());
    }
}

/// The layout's documented property: a row of tall objects along the FRONT
/// of the goal table (nearest the robot) blocks side grasps at its back.
#[test]
fn objects_at_the_front_of_the_goal_table_block_its_back() {
    let blockers: Vec<SceneObject> = (0..6)
        .map(|i| SceneObject {
            name: format!("blocker_{i}"),
            kind: ObjectKind::Cylinder { radius: 0.025, height: 0.25 },
        })
        .collect();
    let n = blockers.len();
    let scene = Scene::tabletop(blockers);
    let goal = &scene.tables[GOAL_TABLE];
    let mut state = scene.initial_state();
    for i in 0..n {
        state.object_poses[i] = goal.place(-0.11, -0.15 + 0.06 * i as f64, 0.0);
    }
    // Side grasp at the back centre, 10 cm up (a horizontal approach needs
    // the tool at least ~7 cm up: the wrist's capsule, 0.216 m behind the
    // tool point, has radius 0.065): approach radially outwards (table +x),
    // fingers closing along the table's y.
    let d = goal.pose.rotation * Vec3::x();
    let t = goal.pose.rotation * Vec3::y();
    let rot = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[t.cross(&d), t, d]));
    let p = goal.pose * nalgebra::Point3::new(0.10, 0.0, 0.10);
    let target = Iso3::from_parts(p.coords.into(), nalgebra::UnitQuaternion::from_rotation_matrix(&rot));

    let mut clear = CollisionChecker::new(&Scene::tabletop(vec![])).unwrap();
    let mut blocked = CollisionChecker::new(&scene).unwrap();
    blocked.set_state(&state);
    let (mut free_without, mut free_with, mut solved) = (0, 0, 0);
    for seed in 0..20 {
        let mut rng = SeededRng::seed_from_u64(seed);
        let Some(q) = scene.robot.ik(&target, &IkOptions::default(), None, &mut rng) else { continue };
        solved += 1;
        free_without += clear.is_valid(&q) as usize;
        free_with += blocked.is_valid(&q) as usize;
    }
    assert!(solved > 0, "the back of the goal table is reachable by IK");
    assert!(free_without > 0, "without blockers some side grasp at the back is collision-free");
    assert_eq!(free_with, 0, "the front row blocks every side grasp at the back");
}

/// The native capsule path agrees with parry (f64) on random capsule pairs,
/// separated and overlapping (while the core segments stay apart, where the
/// penetration depth is exactly the radii minus the segment distance).
#[test]
fn native_capsule_distance_agrees_with_parry() {
    use rand::RngExt;
    let mut rng = SeededRng::seed_from_u64(21);
    let mut compared = (0, 0);
    for _ in 0..500 {
        let capsule = |rng: &mut SeededRng| {
            let r = rng.random_range(0.02..0.1);
            let h = rng.random_range(0.0..0.2);
            let pose = Iso3::new(
                Vec3::new(rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2)),
                Vec3::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)),
            );
            let a = (pose * nalgebra::Point3::new(0.0, 0.0, -h)).coords;
            let b = (pose * nalgebra::Point3::new(0.0, 0.0, h)).coords;
            (pose, Shape::Capsule { radius: r, half_length: h }, a, b, r)
        };
        let (p1, s1, a1, b1, r1) = capsule(&mut rng);
        let (p2, s2, a2, b2, r2) = capsule(&mut rng);
        let seg = segment_segment_distance(&a1, &b1, &a2, &b2);
        if seg < 1e-3 {
            continue;
        }
        let native = seg - r1 - r2;
        let parry = shape_signed_distance(&p1, &s1, &p2, &s2).unwrap();
        // An independent oracle: the squared distance between points of the
        // segments is jointly convex in (s, t): nested ternary search.
        let at = |s: f64, t: f64| ((a1 + (b1 - a1) * s) - (a2 + (b2 - a2) * t)).norm();
        let ternary = |f: &dyn Fn(f64) -> f64| {
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..100 {
                let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
                if f(m1) < f(m2) { hi = m2 } else { lo = m1 }
            }
            f(0.5 * (lo + hi))
        };
        let oracle = ternary(&|s| ternary(&|t| at(s, t)));
        assert!((seg - oracle).abs() < 1e-9, "closed form {seg} vs search {oracle}");
        // parry's GJK stops within ~1e-5 (from above: its distance is an
        // upper bound) and its EPA depth within ~1e-4; the closed form is exact.
        let tolerance = if native > 0.0 { 5e-5 } else { 1e-4 };
        assert!((native - parry).abs() < tolerance, "native {native} vs parry {parry}");
        if native > 0.0 {
            assert!(native <= parry + 1e-9, "exact distance above GJK's upper bound: {native} vs {parry}");
        }
        if native < 0.0 { compared.1 += 1 } else { compared.0 += 1 }
    }
    assert!(compared.0 > 50 && compared.1 > 50, "both cases covered: {compared:?}");
}

/// IK that prefers a self-clear arm: seeded at a configuration that folds
/// the arm into itself, plain IK returns that configuration (the first
/// attempt converges at once), while `solve_preferring` with the self-collision
/// test spends its restarts on another configuration that reaches the same
/// tool pose with the links clear of each other. With every solution
/// rejected it falls back to the first, so no reachable pose is lost.
#[test]
fn ik_prefers_a_configuration_clear_of_itself() {
    use metatamp_world::robot::IkSolver;
    use rand::RngExt;
    let (scene, mut checker) = setup_empty();
    let robot = scene.robot.clone();
    let mut rng = SeededRng::seed_from_u64(11);
    let opts = IkOptions { max_restarts: 30, ..IkOptions::default() };
    let mut found = 0;
    for _ in 0..2000 {
        let q: Vec<f64> = robot.lower_limits().iter().zip(robot.upper_limits()).map(|(&lo, &hi)| rng.random_range(lo..=hi)).collect();
        let Some(c) = checker.self_collision(&q) else { continue };
        assert!(matches!((c.a, c.b), (BodyId::Link(_), BodyId::Link(_))), "{c:?}");
        let target = robot.ee_pose(&q);
        let plain = robot.ik(&target, &opts, Some(&q), &mut SeededRng::seed_from_u64(1)).unwrap();
        assert!(checker.self_collision(&plain).is_some(), "the seeded attempt converges where it starts");
        let mut solver = IkSolver::new(&robot);
        let Some(clear) = solver.solve_preferring(&robot, &target, &opts, Some(&q), &mut SeededRng::seed_from_u64(1), &mut |x| checker.clone().self_collision(x).is_none()).map(<[f64]>::to_vec) else {
            panic!("a reachable pose became unreachable");
        };
        let reached = robot.ee_pose(&clear);
        assert!((reached.translation.vector - target.translation.vector).norm() < 1e-3);
        if checker.self_collision(&clear).is_none() {
            found += 1;
        }
        // Rejecting everything falls back to the first solution.
        let first = solver.solve_preferring(&robot, &target, &opts, Some(&q), &mut SeededRng::seed_from_u64(1), &mut |_| false).map(<[f64]>::to_vec);
        assert_eq!(first.as_deref(), Some(&plain[..]));
        if found >= 3 {
            break;
        }
    }
    assert!(found >= 3, "only {found} self-colliding poses had a self-clear configuration");
}

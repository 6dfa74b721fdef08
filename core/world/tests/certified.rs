//! The certified motion check (conservative advancement): what it accepts is
//! collision-free at every state of the segment, which discrete checking
//! cannot promise; it refuses a graze that discrete checking steps over.

use metatamp_plugin_api::{Path, SpaceInformation, interpolate};
use metatamp_world::SeededRng;
use metatamp_world::collision::{CollisionChecker, Invalidity};
use metatamp_world::geometry::{Iso3, Vec3};
use metatamp_world::motion::{ArmSpace, MotionCheck, PathViolation, random_valid_config, validate_path};
use metatamp_world::scene::*;
use rand::{RngExt, SeedableRng};

const TOL: f64 = 1e-4;

fn objects() -> Vec<SceneObject> {
    vec![
        SceneObject { name: "cylinder_1".into(), kind: ObjectKind::Cylinder { radius: 0.025, height: 0.15 } },
        SceneObject { name: "bowl_2".into(), kind: ObjectKind::Bowl { radius: 0.08, height: 0.06, thickness: 0.01 } },
        SceneObject { name: "cylinder_3".into(), kind: ObjectKind::Cylinder { radius: 0.03, height: 0.12 } },
    ]
}

/// Every state 0.5 mm apart (for every point of the arm) is valid.
fn densely_valid(c: &mut CollisionChecker, a: &[f64], b: &[f64]) -> Result<(), (f64, Invalidity)> {
    let n = ((c.displacement_bound(a, b) / 5e-4).ceil() as usize).max(1);
    let mut q = vec![0.0; a.len()];
    for i in 0..=n {
        let t = i as f64 / n as f64;
        interpolate(a, b, t, &mut q);
        if let Some(inv) = c.why_invalid(&q) {
            return Err((t, inv));
        }
    }
    Ok(())
}

/// A small box ("post", a table of the scene) where the tip of link `link` is at the
/// quarter point of `a → b`: the discrete check at half the segment's length
/// samples t = 0, 0.5 and 1 and misses it.
fn scene_with_post(a: &[f64], b: &[f64], link: &str) -> Scene {
    let mut scene = Scene::tabletop(vec![]);
    let robot = scene.robot.clone();
    let l = robot.link_index(link).expect("link");
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    let mut q = vec![0.0; a.len()];
    interpolate(a, b, 0.25, &mut q);
    robot.link_poses(&q, &mut poses);
    // Near the finger's tip (its box runs 7 cm along the finger's z).
    let p = (poses[l] * nalgebra::Point3::new(0.0, 0.0, 0.068)).coords;
    scene.tables.push(Table { name: "post".into(), pose: Iso3::translation(p.x, p.y, p.z + 0.001), half_extents: [0.001, 0.001], height: 0.002 });
    scene
}

#[test]
fn a_graze_between_discrete_samples_is_refused_by_the_certified_check_only() {
    let home = Scene::tabletop(vec![]).robot.home();
    let a = home.clone();
    let mut b = home.clone();
    b[0] += 0.12; // the wrist sweeps about 6 cm
    let scene = scene_with_post(&a, &b, "gripper_finger_left");
    let mut c = CollisionChecker::new(&scene).unwrap();
    let resolution = 0.0601; // two steps: t = 0.5 and the end
    // The discrete check's states are all valid, so it accepts the motion.
    for t in [0.0, 0.5, 1.0] {
        let mut q = vec![0.0; 7];
        interpolate(&a, &b, t, &mut q);
        assert!(c.is_valid(&q), "t = {t}: {:?}", c.why_invalid(&q));
    }
    let mut path = Path::new(7);
    path.push(&a);
    path.push(&b);
    assert_eq!(validate_path(&mut c, &path, MotionCheck::Discrete { resolution }), Ok(()));
    let mut discrete = ArmSpace::new(&mut c).with_motion_check(MotionCheck::Discrete { resolution });
    assert!(discrete.check_motion(&a, &b), "the discrete check should step over the post");
    drop(discrete);
    // But the link passes through the post at t = 0.25 ...
    let (t, inv) = densely_valid(&mut c, &a, &b).expect_err("the post is in the way");
    assert!((0.1..0.4).contains(&t), "first contact at t = {t}");
    assert!(matches!(inv, Invalidity::Collision(_)), "{inv:?}");
    // ... and the certified check refuses it, naming the post.
    let err = c.certify_motion(&a, &b, TOL).expect_err("certified check accepted a graze");
    assert!(err.t < 0.3, "refused at t = {}", err.t);
    match err.invalidity {
        Invalidity::Clearance { a: x, b: y, clearance, tolerance } => {
            let names = format!("{} {}", c.body_name(x), c.body_name(y));
            assert!(names.contains("table post"), "{names}");
            assert!(clearance < tolerance);
        }
        other => panic!("expected a clearance refusal, got {other:?}"),
    }
    let v = validate_path(&mut c, &path, MotionCheck::Certified { tolerance: TOL }).unwrap_err();
    assert!(matches!(v, PathViolation::Segment { segment: 0, .. }), "{v:?}");
    assert!(v.to_string().contains("post"), "{v}");
    let mut certified = ArmSpace::new(&mut c);
    assert!(!certified.check_motion(&a, &b));
    // Without the post the same motion is certified, in a few states.
    let mut free = CollisionChecker::new(&Scene::tabletop(vec![])).unwrap();
    let states = free.certify_motion(&a, &b, TOL).expect("free motion");
    assert!(states < 20, "{states} states for a short motion in free space");
}

/// Random segments in a cluttered scene, with and without a held object:
/// every segment the certified check accepts is valid when sampled densely;
/// and it accepts most segments that dense sampling finds valid (it is not
/// refusing everything).
#[test]
fn certified_segments_are_densely_collision_free() {
    let scene = Scene::tabletop(objects());
    let mut c = CollisionChecker::new(&scene).unwrap();
    let mut rng = SeededRng::seed_from_u64(5);
    let mut held_state = scene.initial_state();
    held_state.held = Some(Held { object: 0, grasp: Iso3::translation(0.0, 0.0, 0.02) });
    let (mut accepted, mut dense_ok, mut both) = (0, 0, 0);
    for (round, state) in [scene.initial_state(), held_state].iter().enumerate() {
        c.set_state(state);
        for _ in 0..150 {
            let Some(a) = random_valid_config(&mut c, &mut rng) else { continue };
            // Short and long segments, towards a random valid configuration.
            let Some(far) = random_valid_config(&mut c, &mut rng) else { continue };
            let s: f64 = rng.random_range(0.05..1.0);
            let b: Vec<f64> = a.iter().zip(&far).map(|(x, y)| x + s * (y - x)).collect();
            if !c.is_valid(&b) {
                continue;
            }
            let certified = c.certify_motion(&a, &b, TOL).is_ok();
            let dense = densely_valid(&mut c, &a, &b);
            if certified {
                assert!(dense.is_ok(), "round {round}: certified segment collides densely: {dense:?}\na = {a:?}\nb = {b:?}");
                accepted += 1;
            }
            if dense.is_ok() {
                dense_ok += 1;
                both += usize::from(certified);
            }
        }
    }
    eprintln!("certified {accepted}, densely valid {dense_ok}, both {both}");
    assert!(accepted >= 50, "only {accepted} segments certified");
    assert!(both * 10 >= dense_ok * 9, "the certified check refused {} of {dense_ok} densely valid segments", dense_ok - both);
}

/// The bound the advancement steps by is a bound: no link point moves
/// farther than `displacement_bound` along a segment.
#[test]
fn displacement_bound_bounds_every_link_origin() {
    let scene = Scene::tabletop(vec![]);
    let mut c = CollisionChecker::new(&scene).unwrap();
    let robot = scene.robot.clone();
    let mut rng = SeededRng::seed_from_u64(9);
    let (mut pa, mut pb) = (vec![Iso3::identity(); robot.links().len()], vec![Iso3::identity(); robot.links().len()]);
    for _ in 0..200 {
        let a = random_valid_config(&mut c, &mut rng).unwrap();
        let b = random_valid_config(&mut c, &mut rng).unwrap();
        let bound = c.displacement_bound(&a, &b);
        robot.link_poses(&a, &mut pa);
        robot.link_poses(&b, &mut pb);
        for (x, y) in pa.iter().zip(&pb) {
            let moved: Vec3 = y.translation.vector - x.translation.vector;
            assert!(moved.norm() <= bound + 1e-12, "a link moved {} > bound {bound}", moved.norm());
        }
    }
}

/// Both-ends proofs (a pair is clear between a checked state and the
/// segment's end when their clearances add up to its motion bound) never
/// accept a colliding segment: segments that end, start, or both, within a
/// few millimetres of contact (backed off from the first contact towards a
/// colliding configuration), and segments between two such states, with and without
/// a held object, checked densely. Seeded.
#[test]
fn both_ends_proofs_never_accept_a_segment_that_collides_densely() {
    let scene = Scene::tabletop(objects());
    let mut c = CollisionChecker::new(&scene).unwrap();
    let mut rng = SeededRng::seed_from_u64(21);
    let mut held_state = scene.initial_state();
    held_state.held = Some(Held { object: 2, grasp: Iso3::translation(0.0, 0.0, 0.03) });
    let (lo, hi) = (scene.robot.lower_limits().to_vec(), scene.robot.upper_limits().to_vec());
    let (mut tried, mut accepted, mut near_ends) = (0, 0, 0);
    for state in [scene.initial_state(), held_state] {
        c.set_state(&state);
        let mut last_near: Option<Vec<f64>> = None;
        for _ in 0..150 {
            let Some(a) = random_valid_config(&mut c, &mut rng) else { continue };
            // A configuration towards which the straight line collides.
            let target: Vec<f64> = (0..a.len()).map(|j| rng.random_range(lo[j]..=hi[j])).collect();
            let Err((t_hit, _)) = densely_valid(&mut c, &a, &target) else { continue };
            // Back from the first contact by 0.5 to 5 mm of motion (dense
            // samples are 0.5 mm apart).
            let n = ((c.displacement_bound(&a, &target) / 5e-4).ceil()).max(1.0);
            let back = rng.random_range(1..=10) as f64 / n;
            if t_hit - back <= 0.0 {
                continue;
            }
            let mut near = vec![0.0; a.len()];
            interpolate(&a, &target, t_hit - back, &mut near);
            if !c.is_valid(&near) {
                continue;
            }
            near_ends += 1;
            let mut segments = vec![(a.clone(), near.clone()), (near.clone(), a.clone())];
            // Past the contact: the line from the near state through it.
            segments.push((near.clone(), target.clone()));
            if let Some(prev) = last_near.replace(near.clone()) {
                segments.push((prev.clone(), near.clone()));
            }
            if let Some(far) = random_valid_config(&mut c, &mut rng) {
                segments.push((near.clone(), far));
            }
            for (x, y) in segments {
                if !c.is_valid(&x) || !c.is_valid(&y) {
                    continue;
                }
                tried += 1;
                if c.certify_motion(&x, &y, TOL).is_ok() {
                    accepted += 1;
                    let dense = densely_valid(&mut c, &x, &y);
                    assert!(dense.is_ok(), "certified segment collides densely: {dense:?}\na = {x:?}\nb = {y:?}");
                }
            }
        }
    }
    eprintln!("{near_ends} near-contact states, {tried} segments, {accepted} certified");
    assert!(near_ends >= 40 && accepted >= 50, "too few cases: {near_ends} near-contact states, {accepted} certified segments");
}

/// The scene with a 2 cm post whose top is under the left finger's tip at
/// `q` and as close to the arm as `gap` (m) by bisection on its height.
fn scene_with_post_below(q: &[f64], gap: f64) -> (Scene, f64) {
    let robot = Scene::tabletop(vec![]).robot.clone();
    let l = robot.link_index("gripper_finger_left").expect("link");
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    robot.link_poses(q, &mut poses);
    let tip = (poses[l] * nalgebra::Point3::new(0.0, 0.0, 0.068)).coords;
    let scene_at = |z: f64| {
        let mut s = Scene::tabletop(vec![]);
        s.tables.push(Table { name: "post".into(), pose: Iso3::translation(tip.x, tip.y, z), half_extents: [0.01, 0.01], height: 0.01 });
        s
    };
    let clearance = |z: f64| CollisionChecker::new(&scene_at(z)).unwrap().min_distance_to_obstacles(q);
    let (mut lo, mut hi) = (tip.z - 0.1, tip.z + 0.005);
    assert!(clearance(lo) > 0.01 && clearance(hi) < 0.0, "{} {}", clearance(lo), clearance(hi));
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if clearance(mid) > gap {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (scene_at(lo), clearance(lo))
}

/// A state closer to contact than the tolerance, though not in contact, is
/// valid to the state check but refused as a query's start or goal under
/// the certified check (no certified motion could start there, and only a
/// segment short enough to be proven from its other end could reach it), and
/// accepted under the discrete one: the end check agrees with the motion
/// validator, as the planner adapter needs.
#[test]
fn a_state_within_the_tolerance_is_refused_as_an_end_by_the_certified_space_only() {
    let home = Scene::tabletop(vec![]).robot.home();
    let (scene, d) = scene_with_post_below(&home, 0.4 * TOL);
    assert!(d > 0.0 && d < TOL, "clearance {d}");
    let mut c = CollisionChecker::new(&scene).unwrap();
    assert!(c.is_valid(&home), "{:?}", c.why_invalid(&home));
    match c.certify_state(&home, TOL) {
        Some(Invalidity::Clearance { a, b, clearance, tolerance }) => {
            let names = format!("{} {}", c.body_name(a), c.body_name(b));
            assert!(names.contains("table post"), "{names}");
            assert!((clearance - d).abs() < 1e-9 && tolerance == TOL, "{clearance} vs {d}");
        }
        other => panic!("expected a clearance refusal, got {other:?}"),
    }
    // A certified motion from it is refused too: the end check only says it first.
    let mut b = home.clone();
    b[0] += 0.05;
    assert!(c.certify_motion(&home, &b, TOL).is_err());
    let mut certified = ArmSpace::new(&mut c);
    let why = certified.end_violation(&home).expect("certified space accepted a state within its tolerance");
    assert!(why.contains("post") && why.contains("tolerance"), "{why}");
    let mut discrete = ArmSpace::new(&mut c).with_motion_check(MotionCheck::Discrete { resolution: 0.02 });
    assert_eq!(discrete.end_violation(&home), None);
    // Three tolerances away, the certified space accepts it.
    let (scene, d) = scene_with_post_below(&home, 3.0 * TOL);
    assert!(d > 2.0 * TOL, "clearance {d}");
    let mut c = CollisionChecker::new(&scene).unwrap();
    assert_eq!(c.certify_state(&home, TOL), None);
    assert_eq!(ArmSpace::new(&mut c).end_violation(&home), None);
}

//! Scene model: object geometry (volumes, extents, hollowness, grasp
//! geometry), validation, the default tabletop layout, and serialisation.

use std::f64::consts::PI;

use metatamp_world::geometry::parry::{shape_signed_distance, to_parry};
use metatamp_world::geometry::{Iso3, Pt3, Shape, Vec3};
use metatamp_world::scene::*;

fn cylinder() -> ObjectKind {
    ObjectKind::Cylinder { radius: 0.03, height: 0.15 }
}
fn bowl() -> ObjectKind {
    ObjectKind::Bowl { radius: 0.08, height: 0.06, thickness: 0.01 }
}
fn vase() -> ObjectKind {
    ObjectKind::Vase {
        body_radius: 0.06,
        body_height: 0.14,
        neck_radius: 0.03,
        neck_height: 0.05,
        lip_radius: 0.04,
        lip_height: 0.015,
        thickness: 0.006,
    }
}

fn parry_volume(kind: &ObjectKind) -> f64 {
    to_parry(&kind.shape()).unwrap().mass_properties(1.0).mass()
}

#[test]
fn volumes_match_closed_forms() {
    for kind in [cylinder(), bowl(), vase()] {
        kind.validate("k").unwrap();
        let (analytic, from_parry) = (kind.volume(), parry_volume(&kind));
        assert!(
            (analytic - from_parry).abs() < 1e-6 * analytic,
            "{}: volume() {analytic} vs parry {from_parry}",
            kind.kind_name()
        );
    }
    // Against the round shapes they approximate (16-gon rims: within 3%).
    assert!((cylinder().volume() - PI * 0.03f64.powi(2) * 0.15).abs() < 1e-12);
    let round_bowl = PI * 0.07f64.powi(2) * 0.01 + PI * (0.08f64.powi(2) - 0.07f64.powi(2)) * 0.06;
    let rel = (bowl().volume() - round_bowl).abs() / round_bowl;
    assert!(rel < 0.03, "bowl volume off the round bowl by {rel}");
    // A bowl is mostly empty: far less than the solid cylinder it fills.
    assert!(bowl().volume() < 0.4 * PI * 0.08f64.powi(2) * 0.06);
}

#[test]
fn extents_match_sizes() {
    for kind in [cylinder(), bowl(), vase()] {
        let aabb = to_parry(&kind.shape()).unwrap().compute_local_aabb();
        let name = kind.kind_name();
        assert!(aabb.mins.z.abs() < 1e-9, "{name}: bottom face at z = 0, got {}", aabb.mins.z);
        assert!((aabb.maxs.z - kind.height()).abs() < 1e-9, "{name}: top at height()");
        let r = kind.footprint_radius();
        for v in [aabb.maxs.x, -aabb.mins.x, aabb.maxs.y, -aabb.mins.y] {
            assert!(v <= r + 1e-9 && v >= 0.97 * r, "{name}: horizontal extent {v} vs footprint {r}");
        }
    }
    assert!((vase().height() - 0.205).abs() < 1e-12);
}

fn ball_distance(kind: &ObjectKind, at: Vec3, radius: f64) -> f64 {
    shape_signed_distance(&Iso3::identity(), &kind.shape(), &Iso3::translation(at.x, at.y, at.z), &Shape::Sphere {
        radius,
    })
    .unwrap()
}

#[test]
fn bowl_is_hollow() {
    let b = bowl();
    // A 2 cm ball resting inside, above the 1 cm base, clears the bowl.
    let d = ball_distance(&b, Vec3::new(0.0, 0.0, 0.01 + 0.02 + 0.001), 0.02);
    assert!(d > 0.0 && d < 0.002, "ball inside the bowl should be free (just above the base), got {d}");
    // Off-centre inside, still free.
    assert!(ball_distance(&b, Vec3::new(0.04, 0.0, 0.04), 0.02) > 0.0);
    // Centred in the wall: collides, by about the ball radius plus half the wall.
    // (At the middle angle of a wall piece, not on the seam between two.)
    let a = PI / RIM_SEGMENTS as f64;
    let d = ball_distance(&b, Vec3::new(0.075 * a.cos(), 0.075 * a.sin(), 0.03), 0.005);
    assert!(d < -0.004, "ball in the wall must collide, got {d}");
    // In the base: collides.
    assert!(ball_distance(&b, Vec3::new(0.0, 0.0, 0.005), 0.004) < 0.0);
    // Mouth geometry agrees with the shape: a cylinder of the mouth radius fits.
    let mouth = b.mouth_radius().unwrap();
    let probe = Shape::Cylinder { radius: mouth - 1e-4, half_height: 0.02 };
    let d = shape_signed_distance(&Iso3::identity(), &b.shape(), &Iso3::translation(0.0, 0.0, 0.035), &probe).unwrap();
    assert!(d > 0.0, "a cylinder narrower than the mouth fits inside, got {d}");
}

#[test]
fn vase_has_open_neck_and_wider_lip() {
    let v = vase();
    // A finger-sized ball inside the neck is free.
    assert!(ball_distance(&v, Vec3::new(0.0, 0.0, 0.17), 0.015) > 0.0);
    // The body is solid.
    assert!(ball_distance(&v, Vec3::new(0.0, 0.0, 0.07), 0.01) < 0.0);
    // The lip sticks out past the neck: a ball just outside the neck at lip
    // height hits the lip, the same ball lower (at the neck) does not.
    assert!(ball_distance(&v, Vec3::new(0.037, 0.0, 0.198), 0.003) < 0.0);
    assert!(ball_distance(&v, Vec3::new(0.037, 0.0, 0.165), 0.003) > 0.0);
    // Lip geometry: the rim centre line lies inside the lip wall.
    let (r, t) = (v.lip_radius().unwrap(), v.lip_thickness().unwrap());
    assert!((r - 0.5 * (0.024 + 0.04)).abs() < 1e-12 && (t - 0.016).abs() < 1e-12);
    let z = v.lip_height().unwrap() - 0.005;
    assert!(ball_distance(&v, Vec3::new(0.0, r, z), 0.002) < 0.0, "rim centre line is in the wall");
    assert!(v.mouth_depth().unwrap() > 0.06);
}

#[test]
fn grasp_geometry_by_kind() {
    let (lo, hi) = cylinder().side_grasp_height_range().unwrap();
    assert!(lo > 0.0 && hi < 0.15 && lo < hi);
    assert_eq!(cylinder().side_grasp_width(), Some(0.06));
    assert_eq!(cylinder().lip_radius(), None);
    assert_eq!(bowl().side_grasp_height_range(), None);
    assert_eq!(bowl().lip_radius(), Some(0.075));
    assert_eq!(bowl().lip_height(), Some(0.06));
    assert_eq!(vase().side_grasp_height_range(), None);
}

#[test]
fn bad_sizes_are_rejected_with_the_object_name() {
    let e = ObjectKind::Bowl { radius: 0.05, height: 0.06, thickness: 0.05 }.validate("bowl_1").unwrap_err();
    assert!(e.to_string().contains("bowl_1") && e.to_string().contains("thickness"), "{e}");
    assert!(ObjectKind::Cylinder { radius: -0.01, height: 0.1 }.validate("c").is_err());
    assert!(ObjectKind::Cylinder { radius: f64::NAN, height: 0.1 }.validate("c").is_err());
    let mut v = vase();
    if let ObjectKind::Vase { lip_radius, .. } = &mut v {
        *lip_radius = 0.01;
    }
    assert!(v.validate("v").is_err());
    let scene = Scene::tabletop(vec![SceneObject { name: "x".into(), kind: ObjectKind::Cylinder { radius: 0.0, height: 0.1 } }]);
    assert!(scene.validate().is_err());
}

fn objects() -> Vec<SceneObject> {
    vec![
        SceneObject { name: "cylinder_1".into(), kind: cylinder() },
        SceneObject { name: "bowl_1".into(), kind: bowl() },
        SceneObject { name: "vase_1".into(), kind: vase() },
        SceneObject { name: "cylinder_2".into(), kind: cylinder() },
    ]
}

#[test]
fn tabletop_layout() {
    let scene = Scene::tabletop(objects());
    scene.validate().unwrap();
    assert_eq!(scene.tables[START_TABLE].name, "start");
    assert_eq!(scene.tables[GOAL_TABLE].name, "goal");
    assert_eq!(scene.table_index("goal"), Some(GOAL_TABLE));
    assert_eq!(scene.object_index("vase_1"), Some(2));
    let state = scene.initial_state();
    state.validate(&scene).unwrap();
    let start = &scene.tables[START_TABLE];
    for (o, pose) in scene.objects.iter().zip(&state.object_poses) {
        let p = Pt3::from(pose.translation.vector);
        assert!(start.contains_footprint(&p, o.kind.footprint_radius()), "{} not on the start table", o.name);
        assert!((p.z - TABLE_TOP_Z).abs() < 1e-12, "objects stand on the table top");
    }
    // Footprints do not overlap.
    for i in 0..scene.objects.len() {
        for j in i + 1..scene.objects.len() {
            let d = (state.object_poses[i].translation.vector - state.object_poses[j].translation.vector).norm();
            let r = scene.objects[i].kind.footprint_radius() + scene.objects[j].kind.footprint_radius();
            assert!(d > r, "objects {i} and {j} overlap");
        }
    }
}

#[test]
fn tables_are_reachable_from_above() {
    use metatamp_world::SeededRng;
    use metatamp_world::robot::IkOptions;
    use rand::SeedableRng;
    let scene = Scene::tabletop(vec![]);
    let mut rng = SeededRng::seed_from_u64(7);
    // Tool pointing down (+Z of the tool = world −Z) 10 cm above each table's
    // centre and its far corner region.
    let down = Iso3::rotation(Vec3::new(PI, 0.0, 0.0));
    for t in &scene.tables {
        for (dx, dy) in [(0.0, 0.0), (0.12, 0.0), (-0.12, 0.0)] {
            let p = t.pose * Pt3::new(dx, dy, 0.1);
            let target = Iso3::translation(p.x, p.y, p.z) * down;
            let q = scene.robot.ik(&target, &IkOptions::default(), None, &mut rng);
            assert!(q.is_some(), "table {} unreachable from above at ({dx}, {dy})", t.name);
        }
    }
    // Every object of the default start layout can be grasped from above at
    // its top (the tool at the object's height).
    let scene = Scene::tabletop(objects());
    let state = scene.initial_state();
    for (o, pose) in scene.objects.iter().zip(&state.object_poses) {
        let p = pose * Pt3::new(0.0, 0.0, o.kind.height());
        let target = Iso3::translation(p.x, p.y, p.z) * down;
        let q = scene.robot.ik(&target, &IkOptions::default(), None, &mut rng);
        assert!(q.is_some(), "{} at {p} unreachable from above", o.name);
    }
}

/// A scene records its robot by its spec and loads it back; `null` and a
/// scene written before robots were recorded are the bundled iiwa14; a
/// robot built in code (no spec) is refused, never silently swapped.
#[test]
fn serde_keeps_the_scenes_robot() {
    use std::sync::Arc;
    use metatamp_world::robot::{Robot, RobotSpec};
    let assets = std::path::Path::new(metatamp_world::robot::ASSETS_DIR);
    let spec = RobotSpec { tool: Some("panda_tool".into()), base: [0.1, 0.0, 0.0, 0.3], ..RobotSpec::urdf(&assets.join("panda.urdf")) };
    let panda = spec.load_shared().unwrap();
    assert_eq!(panda.spec(), Some(&spec));
    let scene = Scene::tabletop_with_robot(panda.clone(), objects());
    let json = serde_json::to_string(&scene).unwrap();
    let back: Scene = serde_json::from_str(&json).unwrap();
    assert!(Arc::ptr_eq(&back.robot, &panda), "the same spec gives the same shared robot");
    assert!((back.robot.base_pose().translation.vector.x - 0.1).abs() < 1e-12);

    let iiwa = Scene::tabletop(objects());
    let mut v: serde_json::Value = serde_json::to_value(&iiwa).unwrap();
    assert!(v["robot"].is_null());
    v.as_object_mut().unwrap().remove("robot");
    let old: Scene = serde_json::from_value(v).unwrap();
    assert!(Arc::ptr_eq(&old.robot, &iiwa.robot), "a scene without `robot` gets the bundled iiwa14");

    let built = Robot::from_urdf_str(metatamp_world::robot::IIWA14_URDF, std::path::Path::new("."), "iiwa14.urdf").unwrap();
    let e = serde_json::to_string(&Scene::tabletop_with_robot(Arc::new(built), objects())).unwrap_err().to_string();
    assert!(e.contains("built in code"), "{e}");

    let mut v: serde_json::Value = serde_json::to_value(&scene).unwrap();
    v["robot"]["urdf"] = serde_json::json!("/no/such/arm.urdf");
    let e = serde_json::from_value::<Scene>(v).unwrap_err().to_string();
    assert!(e.contains("the scene's robot") && e.contains("/no/such/arm.urdf"), "{e}");
}

#[test]
fn serde_round_trip() {
    let scene = Scene::tabletop(objects());
    let json = serde_json::to_string(&scene).unwrap();
    let back: Scene = serde_json::from_str(&json).unwrap();
    for (a, b) in back.tables.iter().zip(&scene.tables) {
        assert_eq!((&a.name, a.half_extents, a.height), (&b.name, b.half_extents, b.height));
        assert!((a.pose.translation.vector - b.pose.translation.vector).norm() < 1e-12);
        assert!(a.pose.rotation.angle_to(&b.pose.rotation) < 1e-12);
    }
    assert_eq!(back.objects, scene.objects);
    assert_eq!(back.robot.dof(), 7);

    let mut state = scene.initial_state();
    state.grasp(&scene.robot, 1);
    let json = serde_json::to_string(&state).unwrap();
    let back: WorldState = serde_json::from_str(&json).unwrap();
    assert_eq!(back.q, state.q);
    assert_eq!(back.held.unwrap().object, 1);
    let (a, b) = (back.held.unwrap().grasp, state.held.unwrap().grasp);
    assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
}

#[test]
fn grasp_and_release_keep_the_object_in_place() {
    let scene = Scene::tabletop(objects());
    let mut state = scene.initial_state();
    let before = state.object_poses[0];
    state.grasp(&scene.robot, 0);
    let now = state.object_pose(&scene.robot, 0);
    assert!((now.translation.vector - before.translation.vector).norm() < 1e-9);
    // Move the arm: the object follows the tool.
    state.q[0] += 0.3;
    let moved = state.object_pose(&scene.robot, 0);
    let expected = scene.robot.ee_pose(&state.q) * state.held.unwrap().grasp;
    assert!((moved.translation.vector - expected.translation.vector).norm() < 1e-12);
    assert!((moved.translation.vector - before.translation.vector).norm() > 0.05);
    state.release(&scene.robot);
    assert!(state.held.is_none());
    assert!((state.object_poses[0].translation.vector - moved.translation.vector).norm() < 1e-12);
}

//! Object kinds are the domain's (issue 17 item 1): boxes and convex meshes
//! beside the paper's cylinders, bowls and vases. A box is grasped from the
//! side on two faces (`box_grasp_legal`, the domain's thresholds), a mesh is
//! its hull; `kind_onehot` and `object_yaw` let a domain's features and rules
//! see them. The test domain is tabletop.rhai with a box task and a mesh
//! task written in (its grasp rules told that boxes and meshes are grasped
//! from the side).

mod common;

use std::path::{Path, PathBuf};

use metatamp_tamp::{Domain, generate};
use metatamp_world::scene::ObjectKind;

fn tabletop_src() -> String {
    std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai")).unwrap()
}

/// A 2 × 2 × 10 block standing on (5, 5, 4), as an OBJ file (the object
/// frame moves it onto its bottom face's centre).
const CUBE_OBJ: &str = "v 4 4 4\nv 6 4 4\nv 6 6 4\nv 4 6 4\nv 4 4 14\nv 6 4 14\nv 6 6 14\nv 4 6 14\n\
f 1 2 3 4\nf 5 8 7 6\nf 1 5 6 2\nf 2 6 7 3\nf 3 7 8 4\nf 4 8 5 1\n";

/// tabletop.rhai with boxes and meshes: `initial_state` turns the kinds
/// `box` and `mesh` of a task into those objects (a box of footprint radius
/// r facing the robot, a 2r-wide cube mesh), and every cylinder-only rule
/// also takes them.
fn kinds_domain(dir: &Path) -> Domain {
    let src = d_source(dir);
    Domain::load_str(&src, "kinds.rhai", dir).unwrap_or_else(|e| panic!("{e}"))
}

/// The source of [`kinds_domain`] (writing its cube.obj into `dir`).
fn d_source(dir: &Path) -> String {
    std::fs::write(dir.join("cube.obj"), CUBE_OBJ).unwrap();
    let mut src = tabletop_src();
    let mut rep = |from: &str, to: &str| {
        assert!(src.contains(from), "tabletop.rhai no longer contains `{from}`");
        src = src.replace(from, to);
    };
    rep("s.object_kind(o) == \"cylinder\"", "side_grasped(s.object_kind(o))");
    rep(
        "if w.object_kind(o) == \"cylinder\" { w.side_grasp_legal(o, SIDE_GRASP) }",
        "if w.object_kind(o) == \"box\" { let r = SIDE_GRASP; r.square = 0.15; r.gap = FINGER_GAP; w.box_grasp_legal(o, r) } \
         else if side_grasped(w.object_kind(o)) { w.side_grasp_legal(o, SIDE_GRASP) }",
    );
    rep(
        "objs.push(#{ name: kind + \"_\" + i, kind: kind, radius: r, height: h, x: p[0], y: p[1] });",
        "let b = s.base_position();\n\
         objs.push(if kind == \"box\" { #{ name: kind + \"_\" + i, kind: kind, half_x: r / sqrt(2.0), half_y: r / sqrt(2.0), height: h, x: p[0], y: p[1], yaw: atan2(p[1] - b[1], p[0] - b[0]) } } \
         else if kind == \"mesh\" { #{ name: kind + \"_\" + i, kind: kind, file: \"cube.obj\", scale: r / sqrt(2.0), x: p[0], y: p[1] } } \
         else { #{ name: kind + \"_\" + i, kind: kind, radius: r, height: h, x: p[0], y: p[1] } });",
    );
    rep(
        "task(\"train_cyl_thin\"",
        "task(\"eval_box\", \"eval\", #{ box: #{ radius: [0.021, 0.025], height: [0.16, 0.20] } });\n\
         task(\"eval_mesh\", \"eval\", #{ mesh: #{ radius: [0.021, 0.025], height: [0.16, 0.16] } });\n\
         task(\"train_cyl_thin\"",
    );
    src.push_str("\nfn side_grasped(k) { k == \"cylinder\" || k == \"box\" || k == \"mesh\" }\n");
    src
}

use common::solve_handcrafted as solve;

#[test]
fn boxes_face_the_robot_and_the_handcrafted_rules_move_them_with_face_on_grasps() {
    let dir = tempfile::tempdir().unwrap();
    let d = kinds_domain(dir.path());
    let mut solved = 0;
    for seed in 0..6 {
        let p = generate(&d, "eval_box", 2, seed).unwrap_or_else(|e| panic!("{e}"));
        for (o, pose) in p.scene.objects.iter().zip(&p.init.object_poses) {
            let ObjectKind::Box { half_x, half_y, height } = o.kind else { panic!("{} is a {}", o.name, o.kind.kind_name()) };
            assert!((half_x - half_y).abs() < 1e-15 && (0.16..=0.20).contains(&height));
            let t = pose.translation.vector;
            assert!((pose.rotation.euler_angles().2 - t.y.atan2(t.x)).abs() < 1e-12, "{}: faces the robot", o.name);
        }
        if let Some(plan) = solve(&d, &p, seed) {
            solved += 1;
            let last = plan.states.last().unwrap();
            for i in 0..2 {
                assert!(!p.on_start_table(last, i), "seed {seed}: box {i} left the start table");
            }
            // Every grasp that took a box approached one of its faces.
            for (k, step) in plan.steps.iter().enumerate().filter(|(_, s)| s.operator == "moveToGrasp") {
                let i = p.scene.object_index(&step.args[0]).unwrap();
                let rel = (step.theta[3] - plan.states[k].object_poses[i].rotation.euler_angles().2).rem_euclid(std::f64::consts::FRAC_PI_2);
                assert!(rel.min(std::f64::consts::FRAC_PI_2 - rel) <= 0.15, "seed {seed}, step {k}: {rel}");
            }
        }
    }
    // (the hand-crafted rules move cylinders of these sizes in about half of
    // two-object problems; their grasps from the left and right are not face-on)
    assert!(solved >= 2, "the hand-crafted rules moved the boxes in {solved} of 6 problems");
}

#[test]
fn a_box_grasp_must_face_a_face_and_span_the_box() {
    use metatamp_tamp::script_api::{BoxGrasp, SideGrasp};
    use metatamp_world::geometry::{Iso3, Vec3};
    let side = SideGrasp { offset: 0.01, low: 0.25, high: 0.8, pitch: 0.1 };
    let rule = BoxGrasp { side, square: 0.15, gap: 0.06 };
    // A 4 × 8 cm box turned by 0.3 rad, 10 cm tall, at (0.6, 0, 0).
    let kind = ObjectKind::Box { half_x: 0.02, half_y: 0.04, height: 0.1 };
    let object = Iso3::new(Vec3::new(0.6, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.3));
    let tool = |yaw: f64, z: f64| metatamp_tamp::script_api::pose_from_theta(&[0.6, 0.0, z, yaw, 0.0]);
    // Approaching along the box's long axis (local y): the fingers close
    // across its 4 cm side, which fits the 6 cm gripper.
    let y_axis = 0.3 + std::f64::consts::FRAC_PI_2;
    assert_eq!(rule.holds(&kind, &object, &tool(y_axis, 0.05)), Some(true));
    assert_eq!(rule.holds(&kind, &object, &tool(y_axis - std::f64::consts::PI, 0.05)), Some(true), "either face of a pair");
    assert_eq!(rule.holds(&kind, &object, &tool(y_axis + 0.14, 0.05)), Some(true), "within `square`");
    assert_eq!(rule.holds(&kind, &object, &tool(y_axis + 0.3, 0.05)), Some(false), "off the face");
    // Along local x the fingers would have to span 8 cm.
    assert_eq!(rule.holds(&kind, &object, &tool(0.3, 0.05)), Some(false));
    assert_eq!(rule.holds(&kind, &object, &tool(y_axis, 0.09)), Some(false), "too near the top");
    assert_eq!(rule.holds(&ObjectKind::Cylinder { radius: 0.02, height: 0.1 }, &object, &tool(y_axis, 0.05)), None);
}

#[test]
fn a_mesh_object_is_its_hull_on_its_bottom_face_and_is_planned_with() {
    let dir = tempfile::tempdir().unwrap();
    let d = kinds_domain(dir.path());
    let p = generate(&d, "eval_mesh", 2, 1).unwrap_or_else(|e| panic!("{e}"));
    for o in &p.scene.objects {
        let ObjectKind::Mesh { ref points, scale, .. } = o.kind else { panic!("{} is a {}", o.name, o.kind.kind_name()) };
        assert_eq!(points.len(), 8);
        // The block (2 × 2 × 10 · scale) moved onto its bottom face's centre.
        assert!((o.kind.height() - 10.0 * scale).abs() < 1e-6, "{}", o.kind.height());
        assert!((o.kind.footprint_radius() - scale * 2f64.sqrt()).abs() < 1e-6);
        assert!((o.kind.volume() - 40.0 * scale.powi(3)).abs() < 1e-9, "{}", o.kind.volume());
        assert!(points.iter().all(|q| q.z >= -1e-9));
    }
    let mut c = metatamp_world::collision::CollisionChecker::new(&p.scene).unwrap();
    assert!(c.first_collision(&p.scene.robot.home()).is_none());
    let solved = (0..6).filter(|&seed| solve(&d, &generate(&d, "eval_mesh", 2, seed).unwrap(), seed).is_some()).count();
    assert!(solved >= 2, "the hand-crafted rules moved two block meshes in {solved} of 6 problems");
    // A missing mesh file is an error of the problem, naming where it looked.
    let other = tempfile::tempdir().unwrap();
    let src = d_source(dir.path()).replace("file: \"cube.obj\"", "file: \"nope.obj\"");
    let bad = Domain::load_str(&src, "kinds.rhai", other.path()).unwrap_or_else(|e| panic!("{e}"));
    let e = generate(&bad, "eval_mesh", 1, 1).err().expect("a missing mesh file is an error").to_string();
    assert!(e.contains("mesh file `nope.obj` not found (looked for"), "{e}");
}

#[test]
fn kind_onehot_and_object_yaw_are_the_domains_view_of_kinds() {
    let dir = tempfile::tempdir().unwrap();
    let mut src = tabletop_src();
    let f = "fn features(s, args, step) {\n    let f = s.ee_theta();";
    assert!(src.contains(f));
    src = src.replace(f, "fn features(s, args, step) {\n    let f = s.ee_theta();\n    f += s.kind_onehot(args[0], [\"bowl\", \"cylinder\", \"vase\"]);\n    f += [s.object_yaw(args[0])];");
    let d = Domain::load_str(&src, "k.rhai", dir.path()).unwrap_or_else(|e| panic!("{e}"));
    let p = generate(&d, "eval_mix_all", 3, 2).unwrap();
    let state = p.view();
    for (i, o) in p.scene.objects.iter().enumerate() {
        let f = metatamp_tamp::learn::specializers::script_features(&d, &state, &[o.name.clone()], 0).unwrap_or_else(|e| panic!("{e}"));
        let want = match o.kind.kind_name() { "bowl" => [1.0, 0.0, 0.0], "cylinder" => [0.0, 1.0, 0.0], _ => [0.0, 0.0, 1.0] };
        assert_eq!(f[5..8], want, "object {i}");
        assert_eq!(f[8], 0.0, "objects start unturned");
    }
    // A kind outside the list is an error with the script's position.
    let bad = Domain::load_str(&src.replace("[\"bowl\", \"cylinder\", \"vase\"]", "[\"bowl\"]"), "k.rhai", dir.path()).unwrap();
    let p = generate(&bad, "eval_mix_all", 3, 2).unwrap();
    let cyl = p.scene.objects.iter().find(|o| o.kind.kind_name() != "bowl").unwrap();
    let e = metatamp_tamp::learn::specializers::script_features(&bad, &p.view(), &[cyl.name.clone()], 0).unwrap_err().to_string();
    assert!(e.contains("kind_onehot: `") && e.contains("not one of [\"bowl\"]") && e.contains("k.rhai:"), "{e}");
}

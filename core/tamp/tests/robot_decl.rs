//! `robot("file.urdf", #{ .. })`: the robot is the domain's. A declared
//! robot is loaded at the declaration (errors at its `file:line:col`), is the
//! robot of every scene the domain builds, and comes back when a scene is
//! read from JSON; a domain without the declaration keeps the bundled iiwa14.
//! Domain variants (`extends("base.rhai")`) add a robot to a whole domain
//! without copying it.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use metatamp_tamp::{Domain, generate};
use metatamp_world::scene::Scene;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tabletop_src() -> String {
    std::fs::read_to_string(repo().join("domains/tabletop.rhai")).expect("tabletop.rhai")
}

/// Tabletop with `decl` inserted after its `domain(..)` line, loaded as
/// `bad.rhai` from `dir`; the line of the inserted text.
fn load_with(decl: &str, dir: &Path) -> (Result<Domain, String>, usize) {
    let src = tabletop_src();
    let at = "domain(\"tabletop\");";
    assert!(src.contains(at));
    let src = src.replacen(at, &format!("{at}\n{decl}"), 1);
    let line = src.lines().position(|l| l.contains(decl.lines().next().unwrap())).unwrap() + 1;
    (Domain::load_str(&src, "bad.rhai", dir).map_err(|e| e.to_string()), line)
}

/// `decl` is refused at its last line (the call at fault), the message
/// holding every needle.
fn refused(decl: &str, dir: &Path, needles: &[&str]) {
    let (r, first) = load_with(decl, dir);
    let line = first + decl.lines().count() - 1;
    let e = match r {
        Ok(_) => panic!("`{decl}` was accepted"),
        Err(e) => e,
    };
    assert!(e.starts_with(&format!("bad.rhai:{line}:")), "the error is not at the declaration (line {line}): {e}");
    for n in needles {
        assert!(e.contains(n), "`{n}` not in: {e}");
    }
}

const PANDA: &str = r#"robot("panda.urdf", #{ tool: "panda_tool", home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785] });"#;

#[test]
fn without_a_declaration_the_robot_is_the_bundled_iiwa14() {
    let d = Domain::load(&repo().join("domains/tabletop.rhai")).unwrap_or_else(|e| panic!("{e}"));
    assert!(d.robot.is_none());
    let p = generate(&d, "eval_cyl_mid", 2, 1).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.scene.robot.name(), "iiwa14");
    assert!(Arc::ptr_eq(&p.scene.robot, &metatamp_world::scene::default_robot()));
    // A scene written and read back keeps the shared iiwa14 (`robot: null`).
    let json = serde_json::to_string(&*p.scene).unwrap();
    assert!(json.contains("\"robot\":null"), "{json}");
    let back: Scene = serde_json::from_str(&json).unwrap();
    assert!(Arc::ptr_eq(&back.robot, &p.scene.robot));
}

#[test]
fn a_declared_robot_is_every_scenes_robot_and_survives_json() {
    let (d, _) = load_with(PANDA, &repo().join("domains"));
    let d = d.unwrap_or_else(|e| panic!("{e}"));
    let decl = d.robot.as_ref().expect("the declaration is recorded");
    assert_eq!(decl.robot.name(), "panda");
    assert_eq!(decl.robot.dof(), 7);
    assert_eq!(decl.robot.tool_link_name(), "panda_tool");
    // Resolved in assets/ (the domain's folder has no panda.urdf).
    assert!(decl.spec.urdf.ends_with("assets/panda.urdf"), "{}", decl.spec.urdf.display());
    let p = generate(&d, "eval_cyl_mid", 2, 1).unwrap_or_else(|e| panic!("{e}"));
    assert!(Arc::ptr_eq(&p.scene.robot, &decl.robot), "the problem's scene has the declared robot");
    assert_eq!(p.init.q, decl.robot.home(), "the problem starts at the declared home");
    let json = serde_json::to_string(&*p.scene).unwrap();
    let back: Scene = serde_json::from_str(&json).unwrap();
    assert_eq!(back.robot.name(), "panda");
    assert!(Arc::ptr_eq(&back.robot, &decl.robot), "a scene read back shares the declared robot");
}

#[test]
fn base_and_tool_offset_move_the_tool() {
    let decl = r#"robot("panda.urdf", #{ base: [0.1, -0.2, 0.05, 1.5707963267948966], tool: "panda_hand", tool_offset: [0.0, 0.0, 0.1034] });"#;
    let (d, _) = load_with(decl, &repo().join("domains"));
    let d = d.unwrap_or_else(|e| panic!("{e}"));
    let moved = &d.robot.as_ref().unwrap().robot;
    let plain = metatamp_world::robot::RobotSpec { tool: Some("panda_tool".into()), ..metatamp_world::robot::RobotSpec::urdf(&repo().join("assets/panda.urdf")) }.load().unwrap();
    let q = [0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.5];
    let a = moved.ee_pose(&q);
    let b = plain.ee_pose(&q);
    let base = metatamp_world::geometry::Iso3::new(
        metatamp_world::geometry::Vec3::new(0.1, -0.2, 0.05),
        metatamp_world::geometry::Vec3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
    );
    let want = base * b;
    assert!((a.translation.vector - want.translation.vector).norm() < 1e-9, "{a} vs {want}");
    assert!(a.rotation.angle_to(&want.rotation) < 1e-9);
}

#[test]
fn a_missing_file_is_refused_naming_where_it_was_looked_for() {
    refused(r#"robot("no_such_arm.urdf", #{});"#, &repo().join("domains"), &["no_such_arm.urdf", "not found", "assets"]);
}

#[test]
fn a_file_that_does_not_parse_is_refused_with_the_parsers_reason() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("broken.urdf"), "<robot name=\"x\"><link name=\"a\"></robot>").unwrap();
    refused(r#"robot("broken.urdf", #{});"#, dir.path(), &["broken.urdf", "not a valid URDF"]);
}

#[test]
fn a_chain_without_actuated_joints_is_refused() {
    refused(r#"robot("panda.urdf", #{ tool: "panda_link0" });"#, &repo().join("domains"), &["no actuated joint", "panda_link0"]);
}

#[test]
fn an_unknown_tool_link_is_refused_listing_the_links() {
    refused(r#"robot("panda.urdf", #{ tool: "panda_wrist" });"#, &repo().join("domains"), &["unknown `tool` link `panda_wrist`", "panda_hand"]);
}

#[test]
fn a_base_of_the_wrong_length_is_refused() {
    refused(r#"robot("panda.urdf", #{ base: [0.1, 0.2, 0.0] });"#, &repo().join("domains"), &["base", "[x, y, z, yaw]", "3"]);
}

#[test]
fn a_home_of_the_wrong_length_or_outside_the_limits_is_refused() {
    refused(r#"robot("panda.urdf", #{ home: [0.0, 0.0] });"#, &repo().join("domains"), &["home has 2 values", "7 joints"]);
    refused(r#"robot("panda.urdf", #{ home: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] });"#, &repo().join("domains"), &["outside the joint limits", "panda_joint4"]);
}

#[test]
fn an_unknown_option_is_refused_listing_the_options() {
    refused(r#"robot("panda.urdf", #{ tool_link: "panda_tool" });"#, &repo().join("domains"), &["unknown option `tool_link`", "base", "tool_offset"]);
}

#[test]
fn a_second_declaration_is_refused() {
    refused("robot(\"panda.urdf\", #{});\nrobot(\"panda.urdf\", #{});", &repo().join("domains"), &["declared twice"]);
}

#[test]
fn the_declaration_is_top_level_only() {
    let src = tabletop_src().replacen("fn initial_facts(objs) {", "fn initial_facts(objs) {\n    robot(\"panda.urdf\", #{});", 1);
    assert!(src != tabletop_src());
    let d = Domain::load_str(&src, "bad.rhai", &repo().join("domains")).unwrap_or_else(|e| panic!("{e}"));
    let e = generate(&d, "eval_cyl_mid", 2, 1).err().expect("a declaration inside a function is refused").to_string();
    assert!(e.contains("top level"), "{e}");
}

#[test]
fn the_shipped_variants_extend_tabletop_with_their_robot() {
    let base = Domain::load(&repo().join("domains/tabletop.rhai")).unwrap_or_else(|e| panic!("{e}"));
    let v = Domain::load(&repo().join("domains/examples/tabletop_panda.rhai")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v.name, "tabletop_panda");
    assert_eq!(v.robot.as_ref().unwrap().robot.name(), "panda");
    let names = |d: &Domain| d.operators.iter().map(|o| o.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&v), names(&base));
    assert_eq!(v.tasks.len(), base.tasks.len());
    assert_ne!(v.source_hash, base.source_hash, "the variant's text is part of its hash");
    // Errors in the base's functions name the base; reloading goes through the variant.
    assert!(v.file.ends_with("tabletop.rhai") && !v.file.ends_with("tabletop_panda.rhai"), "{}", v.file);
    assert!(v.loaded_from.ends_with("examples/tabletop_panda.rhai"), "{}", v.loaded_from);
    let again = Domain::load(Path::new(&v.loaded_from)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(again.source_hash, v.source_hash);
    assert!(Arc::ptr_eq(&again.robot.unwrap().robot, &v.robot.as_ref().unwrap().robot));
}

#[test]
fn a_variant_may_only_declare_its_name_and_robot() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(repo().join("domains/tabletop.rhai"), dir.path().join("tabletop.rhai")).unwrap();
    let variant = "extends(\"tabletop.rhai\");\ndomain(\"v\");\ninfeasibility(\"Obstructs\");\n";
    let e = Domain::load_str(variant, "v.rhai", dir.path()).err().expect("refused").to_string();
    assert!(e.starts_with("v.rhai:3:"), "{e}");
    assert!(e.contains("extends"), "{e}");
    let variant = "extends(\"tabletop.rhai\");\nfn features(s, a, k) { [] }\n";
    let e = Domain::load_str(variant, "v.rhai", dir.path()).err().expect("refused").to_string();
    assert!(e.contains("v.rhai") && e.contains("function"), "{e}");
    let e = Domain::load_str("extends(\"nope.rhai\");", "v.rhai", dir.path()).err().expect("refused").to_string();
    assert!(e.starts_with("v.rhai:1:") && e.contains("nope.rhai"), "{e}");
}

/// pybullet's `kuka_iiwa/model.urdf` (STL/OBJ meshes): found through the
/// installed `pybullet_data` (`pip install pybullet==3.2.7`). Not in the
/// repository; without it the test prints SKIP, unless
/// `METATAMP_REQUIRE_PYBULLET=1`.
fn pybullet_kuka() -> Option<PathBuf> {
    let out = std::process::Command::new("python3")
        .args(["-c", "import pybullet_data; print(pybullet_data.getDataPath())"])
        .output()
        .ok()
        .filter(|o| o.status.success());
    let found = out.map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()).join("kuka_iiwa/model.urdf")).filter(|p| p.is_file());
    if found.is_none() {
        if std::env::var("METATAMP_REQUIRE_PYBULLET").is_ok_and(|v| v == "1") {
            panic!("METATAMP_REQUIRE_PYBULLET=1 but pybullet_data's kuka_iiwa/model.urdf was not found (pip install pybullet==3.2.7)");
        }
        println!("SKIP: pybullet_data's kuka_iiwa/model.urdf not found (pip install pybullet==3.2.7; METATAMP_REQUIRE_PYBULLET=1 makes this a failure)");
    }
    found
}

#[test]
fn pybullets_kuka_plans_a_tabletop_problem() {
    let Some(urdf) = pybullet_kuka() else { return };
    let decl = format!(
        "robot(\"{}\", #{{ tool: \"lbr_iiwa_link_7\", tool_offset: [0.0, 0.0, 0.135], home: [0.0, 0.5, 0.0, -1.6, 0.0, 1.0416, 0.0] }});",
        urdf.display()
    );
    let (d, _) = load_with(&decl, &repo().join("domains"));
    let d = d.unwrap_or_else(|e| panic!("{e}"));
    let robot = &d.robot.as_ref().unwrap().robot;
    assert_eq!(robot.name(), "lbr_iiwa");
    assert!(robot.links().iter().any(|l| l.collision.iter().any(|(_, s)| matches!(s, metatamp_world::geometry::Shape::ConvexHull { .. }))), "mesh collision geometry");
    // Its frames are pybullet's own (the fixture core/world/tests/robot_data/
    // pybullet_kuka_iiwa_fk.json, recorded with pybullet_fk.py on this file),
    // moved by the declared base.
    let moved = metatamp_world::robot::RobotSpec { base: [0.3, -0.2, 0.1, 0.5], ..d.robot.as_ref().unwrap().spec.clone() }.load().unwrap();
    let base = metatamp_world::geometry::Iso3::new(metatamp_world::geometry::Vec3::new(0.3, -0.2, 0.1), metatamp_world::geometry::Vec3::new(0.0, 0.0, 0.5));
    let data: serde_json::Value = serde_json::from_str(include_str!("../../world/tests/robot_data/pybullet_kuka_iiwa_fk.json")).unwrap();
    let mut poses = vec![metatamp_world::geometry::Iso3::identity(); moved.links().len()];
    let mut worst = 0.0f64;
    for c in data["configs"].as_array().unwrap() {
        let q: Vec<f64> = c["q"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        moved.link_poses(&q, &mut poses);
        for k in 1..=7 {
            let name = format!("lbr_iiwa_link_{k}");
            let r = &c["links"][&name];
            let f = |key: &str| -> Vec<f64> { r[key].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
            let (pos, quat) = (f("position"), f("quaternion_xyzw"));
            let want = base
                * metatamp_world::geometry::Iso3::from_parts(
                    nalgebra::Translation3::new(pos[0], pos[1], pos[2]),
                    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(quat[3], quat[0], quat[1], quat[2])),
                );
            let ours = &poses[moved.link_index(&name).unwrap()];
            worst = worst.max((ours.translation.vector - want.translation.vector).norm() + ours.rotation.angle_to(&want.rotation));
        }
    }
    assert!(worst < 2e-6, "the declared kuka's frames are {worst} from pybullet's");
    let p = generate(&d, "eval_cyl_mid", 2, 1).unwrap_or_else(|e| panic!("{e}"));
    assert!(Arc::ptr_eq(&p.scene.robot, robot));
    let json = serde_json::to_string(&*p.scene).unwrap();
    let back: Scene = serde_json::from_str(&json).unwrap();
    assert!(Arc::ptr_eq(&back.robot, robot));
    let mut planner = metatamp_rrt_connect::RrtConnect::new(1);
    let mut strategy = metatamp_tamp::Handcrafted;
    let config = metatamp_tamp::SearchConfig { timeout: std::time::Duration::from_secs(60), seed: 1, ..Default::default() };
    let mut s = metatamp_tamp::Searcher { domain: &d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    let out = s.run().unwrap_or_else(|e| panic!("{e}"));
    let plan = out.plan.expect("the kuka solves a two-cylinder problem");
    let report = metatamp_tamp::validate_plan(&d, &p, &plan, metatamp_tamp::validate::validator_check(&config, config.motion_resolution / 8.0), 1e-9);
    assert!(report.valid, "{:?}", report.errors);
}

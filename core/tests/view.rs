//! The plan page: self-contained, its animation follows the plan (first and
//! last frames are the first and last states, the held object rides with the
//! gripper, released objects stay), the failed attempts point at the right
//! bodies, and a robot with meshes is drawn with its visual meshes.

mod view_support;

use std::collections::HashMap;
use std::sync::Arc;

use metatamp_tamp::Problem;
use metatamp_tamp::search::FailureReason;
use metatamp::view::{FRAMES_PER_SECOND, plan_html, write_plan_html};
use metatamp_world::geometry::Iso3;
use metatamp_world::robot::Robot;
use metatamp_world::scene::{Scene, WorldState};
use view_support::*;

fn close(a: &[f64; 7], p: &Iso3, what: &str) {
    let t = p.translation.vector;
    for (k, v) in [t.x, t.y, t.z].iter().enumerate() {
        assert!((a[k] - v).abs() < 2e-3, "{what}: position {a:?} vs {t:?}");
    }
    let q = p.rotation.coords;
    let dot: f64 = (0..4).map(|k| a[3 + k] * q[k]).sum();
    assert!(dot.abs() > 0.9999, "{what}: rotation {a:?} vs {q:?}");
}

#[test]
fn page_is_self_contained_and_follows_the_plan() {
    let d = domain();
    let (p, out) = solve(&d, 5, 2);
    let plan = out.plan.as_ref().expect("eval_mix_all, 5 objects, seed 2 is solved");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plan.html");
    let st = write_plan_html(&path, &d, &p, Some(plan), None, "seed 2 <test>").unwrap();
    let html = std::fs::read_to_string(&path).unwrap();
    assert_eq!(st.bytes as usize, html.len());
    eprintln!("page: {st:?}");
    assert!(html.starts_with("<!DOCTYPE html>"));
    // No network and no external files: no URL and no src/href attributes.
    for bad in ["http:", "https:", " src=", " href=", "<link", "@import"] {
        assert!(!html.contains(bad), "the page references {bad}");
    }
    assert!(html.contains("<title>seed 2 &lt;test&gt;</title>"), "the title is not escaped");
    assert!(st.bytes < 2_000_000, "page of {} bytes", st.bytes);

    let data = page_data(&html);
    // Each step's θ is named by its operator's parameters (the step table).
    for (k, step) in data["steps"].as_array().unwrap().iter().enumerate() {
        let op = d.operators.iter().find(|o| o.name == step["op"].as_str().unwrap()).unwrap();
        let names: Vec<&str> = step["names"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
        assert_eq!(names, op.params.names.iter().map(String::as_str).collect::<Vec<_>>(), "step {k}");
        assert_eq!(names.len(), step["theta"].as_array().unwrap().len(), "step {k}");
    }
    let robot = &p.scene.robot;
    let (nl, no, nt) = (robot.links().len(), p.scene.objects.len(), p.scene.tables.len());
    assert_eq!(st.bodies, nl + nt + no + 1);
    assert_eq!(data["bodies"].as_array().unwrap().len(), st.bodies);
    assert_eq!(data["dynamic"].as_array().unwrap().len(), nl + no);
    assert_eq!(st.frames, (st.duration_s * FRAMES_PER_SECOND).ceil() as usize + 1);
    assert_eq!(data["frames"].as_u64().unwrap() as usize, st.frames);
    assert_eq!(st.shapes_skipped, 0);
    // Plan time: path length at 1 rad/s, plus 0.3 s per step without a motion.
    let expect: f64 = plan
        .steps
        .iter()
        .map(|s| match &s.path {
            Some(path) if path.len() >= 2 => path.windows(2).map(|w| w[0].iter().zip(&w[1]).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt()).sum(),
            _ => 0.3,
        })
        .sum();
    assert!((st.duration_s - expect).abs() < 1e-9, "{} vs {expect}", st.duration_s);
    // Steps start in order, the first at 0, and each carries its operator and θ.
    let steps = data["steps"].as_array().unwrap();
    assert_eq!(steps.len(), plan.steps.len());
    assert_eq!(steps[0]["t"].as_f64(), Some(0.0));
    assert!(steps.windows(2).all(|w| w[0]["t"].as_f64() <= w[1]["t"].as_f64()));
    assert_eq!(steps[2]["op"].as_str(), Some(plan.steps[2].operator.as_str()));
    assert_eq!(steps[2]["label"].as_str(), Some(plan.steps[2].label.as_str()));

    // First and last frames are the first and last states.
    let mut links = vec![Iso3::identity(); nl];
    for (f, state) in [(0, &plan.states[0]), (st.frames - 1, plan.states.last().unwrap())] {
        let poses = frame_poses(&data, f);
        robot.link_poses(&state.q, &mut links);
        for (i, l) in links.iter().enumerate() {
            close(&poses[i], l, &format!("frame {f} link {i}"));
        }
        for o in 0..no {
            close(&poses[nl + o], &state.object_pose(robot, o), &format!("frame {f} object {o}"));
        }
    }
    // During a moveToPlace the held object moves rigidly with the end-effector
    // link, and objects already placed stay where they were put.
    let j = plan.steps.iter().position(|s| s.operator == "moveToPlace").unwrap();
    let held = plan.states[j + 1].held.expect("an object is held while moving to place").object;
    let t0 = steps[j]["t"].as_f64().unwrap();
    let t1 = steps[j + 1]["t"].as_f64().unwrap();
    let (fa, fb) = ((t0 * FRAMES_PER_SECOND).ceil() as usize + 1, (t1 * FRAMES_PER_SECOND).floor() as usize - 1);
    assert!(fb > fa + 5, "moveToPlace lasts a few frames");
    let (pa, pb) = (frame_poses(&data, fa), frame_poses(&data, fb));
    let ee = robot.ee_link();
    let rel = |p: &[[f64; 7]]| {
        let iso = |a: &[f64; 7]| {
            Iso3::from_parts(
                nalgebra::Translation3::new(a[0], a[1], a[2]),
                nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(a[6], a[3], a[4], a[5])),
            )
        };
        iso(&p[ee]).inverse() * iso(&p[nl + held])
    };
    let moved = ((pa[nl + held][0] - pb[nl + held][0]).powi(2) + (pa[nl + held][1] - pb[nl + held][1]).powi(2)).sqrt();
    assert!(moved > 0.1, "the held object moved only {moved} m");
    let (ra, rb) = (rel(&pa), rel(&pb));
    assert!((ra.translation.vector - rb.translation.vector).norm() < 3e-3, "the held object slides in the gripper");
    for o in 0..no {
        if o != held {
            assert!((pa[nl + o][0] - pb[nl + o][0]).abs() < 1e-3 && (pa[nl + o][1] - pb[nl + o][1]).abs() < 1e-3, "object {o} moved while not held");
        }
    }
}

#[test]
fn failed_attempts_name_the_colliding_bodies() {
    let d = domain();
    let (p, out) = solve(&d, 5, 9);
    let collisions: Vec<_> = out.attempts.iter().filter(|a| matches!(a.reason, FailureReason::EndPoseCollision { .. })).collect();
    assert!(!collisions.is_empty(), "the 5-object seed-9 search had no end-pose collision to show");
    let (html, st) = plan_html(&d, &p, out.plan.as_ref(), Some(&out.attempts), "attempts").unwrap();
    assert_eq!(st.attempts_shown, collisions.len().min(metatamp::view::MAX_ATTEMPTS));
    let data = page_data(&html);
    let bodies = data["bodies"].as_array().unwrap();
    let nd = data["dynamic"].as_array().unwrap().len();
    let robot = &p.scene.robot;
    let mut links = vec![Iso3::identity(); robot.links().len()];
    for (a, shown) in collisions.iter().zip(data["attempts"].as_array().unwrap()) {
        let FailureReason::EndPoseCollision { body_a, body_b, q, world: Some(world), .. } = &a.reason else { panic!("an end-pose collision recorded without its world") };
        assert_eq!(&world.q, q);
        // The red bodies are the ones the collision names ("held object x" is object x).
        let red: Vec<&str> = shown["red"].as_array().unwrap().iter().map(|i| bodies[i.as_u64().unwrap() as usize]["name"].as_str().unwrap()).collect();
        let names = [body_a.trim_start_matches("held "), body_b.trim_start_matches("held ")];
        assert_eq!(red, names, "{}", shown["text"]);
        // The arm is drawn at the attempt's configuration.
        let poses = shown["poses"].as_array().unwrap();
        assert_eq!(poses.len(), nd);
        robot.link_poses(q, &mut links);
        let ee = robot.ee_link();
        let drawn: Vec<f64> = poses[ee].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let t = links[ee].translation.vector;
        assert!((drawn[0] - t.x).abs() < 1e-3 && (drawn[1] - t.y).abs() < 1e-3 && (drawn[2] - t.z).abs() < 1e-3);
    }
    // Without attempts, the page lists none and hides the list.
    let (html, st) = plan_html(&d, &p, out.plan.as_ref(), None, "no attempts").unwrap();
    assert_eq!(st.attempts_shown, 0);
    assert_eq!(page_data(&html)["attemptsGiven"], serde_json::Value::Bool(false));
}

/// Two disjoint tetrahedra in one OBJ: 8 triangles, concave as a whole (its
/// hull, which collision uses, has other faces).
const TWO_TETRA_OBJ: &str = "o two\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nv 0.3 0 0\nv 0.4 0 0\nv 0.3 0.1 0\nv 0.3 0 0.1\n\
f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\nf 5 7 6\nf 5 6 8\nf 5 8 7\nf 6 7 8\n";

const MESH_URDF: &str = r#"<?xml version="1.0"?>
<robot name="meshbot">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual>
    <collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <joint name="turn" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="arm">
    <visual><geometry><mesh filename="two.obj"/></geometry></visual>
    <collision><geometry><mesh filename="two.obj"/></geometry></collision>
  </link>
  <joint name="tool" type="fixed"><parent link="arm"/><child link="tool_frame"/><origin xyz="0.4 0 0"/></joint>
  <link name="tool_frame"/>
</robot>
"#;

#[test]
fn mesh_robot_is_drawn_with_its_visual_mesh() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("two.obj"), TWO_TETRA_OBJ).unwrap();
    std::fs::write(dir.path().join("meshbot.urdf"), MESH_URDF).unwrap();
    let robot = Robot::from_urdf_file(&dir.path().join("meshbot.urdf")).unwrap_or_else(|e| panic!("{e}"));
    let arm = robot.link_index("arm").unwrap();
    let scene = Arc::new(Scene::tabletop_with_robot(Arc::new(robot), Vec::new()));
    let init = WorldState { q: vec![0.5], object_poses: Vec::new(), held: None };
    let problem = Problem { task: "mesh".into(), n_objects: 0, seed: 0, scene, names: Arc::new(HashMap::new()), init, init_facts: Vec::new(), goal: Vec::new(), start_tables: Vec::new(), goal_table: None };
    let (html, st) = plan_html(&domain(), &problem, None, None, "mesh robot").unwrap();
    assert_eq!(st.frames, 1);
    let data = page_data(&html);
    let body = &data["bodies"][arm];
    assert_eq!(body["name"].as_str(), Some("link arm"));
    let all = blob(&data);
    let idx = section(&all, &body["mesh"]["i"]);
    assert_eq!(idx.len() / 6, 8, "the arm is drawn with the 8 triangles of its mesh, not its hull");
    let pos = section(&all, &body["mesh"]["p"]);
    let xs: Vec<f32> = pos.chunks(12).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    assert!(xs.iter().any(|&x| x > 0.35) && xs.iter().any(|&x| x < 0.05), "both tetrahedra are there");
}

#[test]
fn inconsistent_plan_is_an_error() {
    let d = domain();
    let (p, out) = solve(&d, 2, 0);
    let mut plan = out.plan.expect("a 2-object problem is solved");
    plan.states.pop();
    let e = plan_html(&d, &p, Some(&plan), None, "bad").unwrap_err();
    assert!(e.to_string().contains("states"), "{e}");
    let e = write_plan_html(std::path::Path::new("/nonexistent-dir/x.html"), &d, &p, None, None, "t").unwrap_err();
    assert!(e.to_string().contains("/nonexistent-dir/x.html"), "{e}");
}

#[test]
fn the_page_draws_the_domains_regions_and_fixed_bodies() {
    // tabletop.rhai's three regions of the goal table, centred on their
    // rectangles in the table's frame.
    let d = domain();
    let p = metatamp_tamp::generate(&d, "eval_mix_all", 2, 1).unwrap();
    let (html, _) = plan_html(&d, &p, None, None, "regions").unwrap();
    let data = page_data(&html);
    let regions = data["regions"].as_array().unwrap();
    let names: Vec<&str> = regions.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["goal_front", "goal_middle", "goal_back"]);
    let goal = &p.scene.tables[p.scene.table_index("goal").unwrap()];
    for (r, decl) in regions.iter().zip(&d.regions) {
        let pose: Vec<f64> = r["pose"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let centre = goal.pose * metatamp_world::geometry::Pt3::new(0.5 * (decl.x[0] + decl.x[1]), 0.5 * (decl.y[0] + decl.y[1]), 0.0);
        for k in 0..3 {
            assert!((pose[k] - centre[k]).abs() < 1e-3, "{}: {pose:?} vs {centre:?}", decl.name);
        }
        assert_eq!(r["half"][0].as_f64().unwrap(), 0.05, "{}", decl.name);
        assert_eq!(r["half"][1].as_f64().unwrap(), 0.2, "{}", decl.name);
    }
    // A declared body is a static body of kind "body", after the tables and
    // before the objects; the failed attempts' indices account for it.
    let src = std::fs::read_to_string(std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../domains/tabletop.rhai")).unwrap();
    let anchor = "region(\"goal_front\"";
    let src = src.replacen(anchor, &format!("body(\"post\", #{{ shape: \"cylinder\", x: 0.0, y: -0.9, z: 0.3, radius: 0.03, half_height: 0.3 }});\n{anchor}"), 1);
    let d = metatamp_tamp::Domain::load_str(&src, "post.rhai", std::path::Path::new("../domains")).unwrap_or_else(|e| panic!("{e}"));
    let p = metatamp_tamp::generate(&d, "eval_mix_all", 2, 1).unwrap();
    let (html, st) = plan_html(&d, &p, None, None, "post").unwrap();
    let data = page_data(&html);
    let bodies = data["bodies"].as_array().unwrap();
    let (nl, nt) = (p.scene.robot.links().len(), p.scene.tables.len());
    assert_eq!(st.bodies, nl + nt + 1 + 2 + 1);
    assert_eq!(bodies[nl + nt]["kind"], "body");
    assert_eq!(bodies[nl + nt]["name"], "body post");
    assert!(bodies[nl + nt]["pose"].is_array(), "a fixed body is posed once");
    assert_eq!(bodies[nl + nt + 1]["kind"], "object");
    let dynamic: Vec<u64> = data["dynamic"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(dynamic[nl..], [(nl + nt + 1) as u64, (nl + nt + 2) as u64]);
}

//! `metatamp robot`: a user's broken URDF or missing mesh is a one-paragraph
//! error with a non-zero exit, never a panic.

use std::process::Command;

fn metatamp(args: &[&str]) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_metatamp")).args(args).env_remove("RUST_LOG").output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn one_paragraph_error(err: &str) {
    assert!(err.starts_with("error: "), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one paragraph: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn the_bundled_robot_prints() {
    let (ok, out, err) = metatamp(&["robot"]);
    assert!(ok, "{err}");
    assert!(out.contains("7 joints") && out.contains("capsule") && out.contains("tool frame at home"), "{out}");
}

#[test]
fn a_broken_urdf_is_one_paragraph_and_a_nonzero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("broken.urdf");
    std::fs::write(&p, "<robot name=\"r\"><link name=\"a\"></robot>").unwrap();
    let (ok, _, err) = metatamp(&["robot", p.to_str().unwrap()]);
    assert!(!ok);
    one_paragraph_error(&err);
    assert!(err.contains("broken.urdf"), "{err}");
}

#[test]
fn a_missing_mesh_names_the_file_the_link_and_the_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("meshy.urdf");
    std::fs::write(
        &p,
        r#"<robot name="r">
  <link name="base"><collision><geometry><mesh filename="meshes/base.stl"/></geometry></collision></link>
  <link name="arm"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#,
    )
    .unwrap();
    let (ok, _, err) = metatamp(&["robot", p.to_str().unwrap()]);
    assert!(!ok);
    one_paragraph_error(&err);
    assert!(err.contains("meshy.urdf") && err.contains("base") && err.contains("base.stl"), "{err}");
}

/// `metatamp robot --domain D`: the robot the domain declares (the Panda
/// variant), its declared home; a bad declaration is a one-paragraph error
/// at its position.
#[test]
fn a_domains_declared_robot_prints_and_a_bad_one_is_refused_at_its_line() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let variant = root.join("domains/examples/tabletop_panda.rhai");
    let (ok, out, err) = metatamp(&["robot", "--domain", variant.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.starts_with("robot panda: 7 joints"), "{out}");
    assert!(out.contains("panda_finger_left"), "{out}");
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("v.rhai");
    std::fs::write(&bad, format!("extends({:?});\nrobot(\"panda.urdf\", #{{ base: [0.0, 0.0] }});\n", root.join("domains/tabletop.rhai").display().to_string())).unwrap();
    let (ok, _, err) = metatamp(&["robot", "--domain", bad.to_str().unwrap()]);
    assert!(!ok);
    one_paragraph_error(&err);
    assert!(err.contains("v.rhai:2:1:") && err.contains("`base` must be [x, y, z, yaw]"), "{err}");
}

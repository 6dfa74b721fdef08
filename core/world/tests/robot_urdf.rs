//! URDF loading: meshes (STL, OBJ, scale, package://), joint kinds, the
//! self-collision exclusion rule, and clear errors (never panics) for broken
//! input.

use std::path::Path;

use metatamp_world::geometry::{Iso3, Shape, Vec3};
use metatamp_world::robot::urdf::{self, UrdfOptions};
use metatamp_world::robot::{Robot, RobotError};
use nalgebra::Matrix6xX;

/// A unit cube centred at the origin as ASCII STL.
fn cube_stl() -> String {
    let corners = |i: usize| -> [f64; 3] {
        [
            if i & 1 == 0 { -0.5 } else { 0.5 },
            if i & 2 == 0 { -0.5 } else { 0.5 },
            if i & 4 == 0 { -0.5 } else { 0.5 },
        ]
    };
    // Two triangles per face, as corner indices.
    let faces = [
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    let mut s = String::from("solid cube\n");
    for f in faces {
        s.push_str("facet normal 0 0 0\nouter loop\n");
        for &c in &f {
            let p = corners(c);
            s.push_str(&format!("vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        s.push_str("endloop\nendfacet\n");
    }
    s.push_str("endsolid cube\n");
    s
}

const TETRA_OBJ: &str = "# a tetrahedron\no tetra\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

const MESHY_URDF: &str = r#"<?xml version="1.0"?>
<robot name="meshy">
  <link name="base">
    <collision><geometry><mesh filename="meshes/cube.stl" scale="0.1 0.2 0.3"/></geometry></collision>
    <visual><geometry><mesh filename="meshes/cube.stl" scale="0.1 0.2 0.3"/></geometry></visual>
  </link>
  <joint name="turn" type="continuous">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/>
  </joint>
  <link name="arm">
    <collision><origin xyz="0.25 0 0"/><geometry><mesh filename="package://meshy/meshes/tetra.obj"/></geometry></collision>
    <visual><origin xyz="0.25 0 0"/><geometry><mesh filename="package://meshy/meshes/tetra.obj"/></geometry></visual>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="arm"/><child link="tip"/>
    <origin xyz="0.5 0 0"/><axis xyz="2 0 0"/>
    <limit lower="0" upper="0.2" effort="1" velocity="0.5"/>
  </joint>
  <link name="tip">
    <collision name="capsule"><geometry><cylinder radius="0.02" length="0.1"/></geometry></collision>
  </link>
  <joint name="tool" type="fixed">
    <parent link="tip"/><child link="tool_frame"/><origin xyz="0.05 0 0"/>
  </joint>
  <link name="tool_frame"/>
</robot>
"#;

fn write_meshy(dir: &Path) -> std::path::PathBuf {
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    std::fs::write(dir.join("meshes/cube.stl"), cube_stl()).unwrap();
    std::fs::write(dir.join("meshes/tetra.obj"), TETRA_OBJ).unwrap();
    let path = dir.join("meshy.urdf");
    std::fs::write(&path, MESHY_URDF).unwrap();
    path
}

#[test]
fn mesh_urdf_loads_with_hulls_and_fk_works() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_meshy(dir.path());
    let robot = Robot::from_urdf_file(&path).unwrap();
    assert_eq!(robot.name(), "meshy");
    assert_eq!(robot.dof(), 2);
    assert_eq!(robot.joint_names(), ["turn", "slide"]);
    assert_eq!(robot.tool_link_name(), "tool_frame");
    let tau = 2.0 * std::f64::consts::PI;
    assert_eq!(robot.lower_limits(), [-tau, 0.0]);
    assert_eq!(robot.upper_limits(), [tau, 0.2]);
    assert_eq!(robot.velocity_limits()[1], 0.5);

    let base = &robot.links()[0];
    let Shape::ConvexHull { points } = &base.collision[0].1 else {
        panic!("base collision is {:?}", base.collision[0].1)
    };
    let max = points.iter().fold(Vec3::zeros(), |m, p| m.sup(&p.coords));
    assert!(
        (max - Vec3::new(0.05, 0.1, 0.15)).norm() < 1e-6,
        "scale not applied: {max}"
    );
    let Shape::TriMesh { vertices, indices } = &base.visual[0].1 else {
        panic!("base visual is not a TriMesh")
    };
    assert_eq!(indices.len(), 12);
    assert_eq!(vertices.len(), 8);

    let arm = &robot.links()[1];
    let Shape::ConvexHull { points } = &arm.collision[0].1 else {
        panic!("arm collision is not a hull")
    };
    assert_eq!(points.len(), 4);
    assert!(matches!(&arm.visual[0].1, Shape::TriMesh { indices, .. } if indices.len() == 4));
    assert!((arm.collision[0].0.translation.vector - Vec3::new(0.25, 0.0, 0.0)).norm() < 1e-12);
    assert!(
        matches!(robot.links()[2].collision[0].1, Shape::Capsule { radius, half_length }
        if radius == 0.02 && half_length == 0.05)
    );

    // FK: turn a quarter to +Y, slide out 0.1 (the axis is normalised).
    let q = [std::f64::consts::FRAC_PI_2, 0.1];
    let tool = robot.ee_pose(&q);
    assert!(
        (tool.translation.vector - Vec3::new(0.0, 0.65, 0.5)).norm() < 1e-12,
        "{tool}"
    );
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    robot.link_poses(&q, &mut poses);
    assert!((poses[2].translation.vector - Vec3::new(0.0, 0.6, 0.5)).norm() < 1e-12);
    assert_eq!(robot.ee_link(), 2);

    // Jacobian with a prismatic column, against finite differences.
    let mut jac = Matrix6xX::zeros(2);
    robot.jacobian(&q, &mut jac);
    let h = 1e-6;
    for k in 0..2 {
        let (mut a, mut b) = (q, q);
        a[k] += h;
        b[k] -= h;
        let lin = (robot.ee_pose(&a).translation.vector - robot.ee_pose(&b).translation.vector)
            / (2.0 * h);
        let ang = (robot.ee_pose(&a).rotation * robot.ee_pose(&b).rotation.inverse()).scaled_axis()
            / (2.0 * h);
        assert!((jac.fixed_view::<3, 1>(0, k) - lin).norm() < 1e-7);
        assert!((jac.fixed_view::<3, 1>(3, k) - ang).norm() < 1e-7);
    }

    // Loading from a string with an explicit base directory gives the same robot.
    let again = Robot::from_urdf_str(MESHY_URDF, dir.path(), "meshy").unwrap();
    assert_eq!(again.links(), robot.links());
}

#[test]
fn binary_stl_and_explicit_end_link() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_meshy(dir.path());
    // Replace the ASCII cube by a binary STL tetrahedron.
    let v = |x: f32, y: f32, z: f32| stl_io::Vertex::new([x, y, z]);
    let corners = [
        v(0.0, 0.0, 0.0),
        v(1.0, 0.0, 0.0),
        v(0.0, 1.0, 0.0),
        v(0.0, 0.0, 1.0),
    ];
    let triangles: Vec<stl_io::Triangle> = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
        .iter()
        .map(|f| stl_io::Triangle {
            normal: stl_io::Normal::new([0.0, 0.0, 0.0]),
            vertices: [corners[f[0]], corners[f[1]], corners[f[2]]],
        })
        .collect();
    let mut file = std::fs::File::create(dir.path().join("meshes/cube.stl")).unwrap();
    stl_io::write_stl(&mut file, triangles.iter()).unwrap();
    drop(file);
    let options = UrdfOptions {
        end_link: Some("arm".to_string()),
        ..UrdfOptions::default()
    };
    let robot = urdf::load_file(&path, &options).unwrap();
    assert_eq!(robot.dof(), 1);
    assert_eq!(robot.links().len(), 2);
    assert!(
        matches!(&robot.links()[0].collision[0].1, Shape::ConvexHull { points } if points.len() == 4)
    );
    assert!(
        matches!(&robot.links()[0].visual[0].1, Shape::TriMesh { indices, .. } if indices.len() == 4)
    );
}

/// A flat collision mesh has no convex volume: a clear error at load time
/// naming the file, link and mesh, not a failure later when a scene is built.
#[test]
fn flat_collision_mesh_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    write_meshy(dir.path());
    let flat = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n";
    std::fs::write(dir.path().join("meshes/flat.obj"), flat).unwrap();
    let m = error_of(
        &MESHY_URDF.replace("meshes/cube.stl", "meshes/flat.obj"),
        dir.path(),
    );
    assert!(
        m.contains("test.urdf") && m.contains("link `base`") && m.contains("flat.obj"),
        "{m}"
    );
    assert!(m.contains("plane"), "{m}");
}

fn error_of(xml: &str, dir: &Path) -> String {
    match Robot::from_urdf_str(xml, dir, "test.urdf") {
        Ok(_) => panic!("expected an error for:\n{xml}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn broken_urdf_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("broken.urdf");
    std::fs::write(&path, "<robot name=\"x\"><link name=\"a\"></robot>").unwrap();
    let err = Robot::from_urdf_file(&path).unwrap_err();
    assert!(matches!(err, RobotError::Parse { .. }), "{err:?}");
    assert!(
        err.to_string().contains(&path.display().to_string()),
        "{err}"
    );
    let missing = Robot::from_urdf_file(&dir.path().join("nope.urdf")).unwrap_err();
    assert!(
        matches!(missing, RobotError::Io { .. }) && missing.to_string().contains("nope.urdf"),
        "{missing}"
    );
    assert!(error_of("not xml at all", dir.path()).starts_with("test.urdf: "));
}

#[test]
fn missing_mesh_names_file_link_and_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_meshy(dir.path());
    std::fs::remove_file(dir.path().join("meshes/cube.stl")).unwrap();
    let err = Robot::from_urdf_file(&path).unwrap_err();
    let message = err.to_string();
    assert!(matches!(err, RobotError::Mesh { .. }), "{err:?}");
    assert!(message.contains("meshy.urdf"), "{message}");
    assert!(message.contains("link `base`"), "{message}");
    assert!(
        message.contains(&dir.path().join("meshes/cube.stl").display().to_string()),
        "{message}"
    );

    // An unresolvable package:// path lists where it looked.
    std::fs::remove_file(dir.path().join("meshes/tetra.obj")).unwrap();
    let xml = MESHY_URDF.replace("meshes/cube.stl", "meshes/tetra.obj");
    let message = error_of(&xml, dir.path());
    assert!(
        message.contains("link `base`") && message.contains("tetra.obj"),
        "{message}"
    );
    let xml = MESHY_URDF.replace("meshes/cube.stl", "package://meshy/meshes/none.stl");
    let message = error_of(&xml, dir.path());
    assert!(
        message.contains("package://meshy/meshes/none.stl") && message.contains("link `base`"),
        "{message}"
    );
}

#[test]
fn bad_mesh_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    write_meshy(dir.path());
    std::fs::write(
        dir.path().join("meshes/cube.stl"),
        "solid x\nfacet normal oops\n",
    )
    .unwrap();
    let message = error_of(MESHY_URDF, dir.path());
    assert!(
        message.contains("STL") && message.contains("cube.stl"),
        "{message}"
    );
    std::fs::write(dir.path().join("meshes/thing.dae"), "<COLLADA/>").unwrap();
    let message = error_of(
        &MESHY_URDF.replace("meshes/cube.stl", "meshes/thing.dae"),
        dir.path(),
    );
    assert!(message.contains("unsupported format"), "{message}");
    std::fs::write(dir.path().join("meshes/empty.obj"), "# nothing\n").unwrap();
    let message = error_of(
        &MESHY_URDF.replace("meshes/cube.stl", "meshes/empty.obj"),
        dir.path(),
    );
    assert!(message.contains("no triangles"), "{message}");
    let message = error_of(
        &MESHY_URDF.replace("scale=\"0.1 0.2 0.3\"", "scale=\"0 1 1\""),
        dir.path(),
    );
    assert!(message.contains("scale"), "{message}");
}

const TWO_LINKS: &str = r#"<robot name="r">
  <link name="a"><collision><geometry><sphere radius="0.1"/></geometry></collision></link>
  <joint name="j" type="JOINT_TYPE"><parent link="a"/><child link="b"/><axis xyz="AXIS"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="b"><collision><geometry><sphere radius="RADIUS"/></geometry></collision></link>
</robot>"#;

fn two_links(joint_type: &str, axis: &str, radius: &str) -> String {
    TWO_LINKS
        .replace("JOINT_TYPE", joint_type)
        .replace("AXIS", axis)
        .replace("RADIUS", radius)
}

#[test]
fn invalid_structures_are_clear_errors() {
    let dir = Path::new(".");
    assert!(Robot::from_urdf_str(&two_links("revolute", "0 0 1", "0.1"), dir, "t").is_ok());
    let m = error_of(&two_links("floating", "0 0 1", "0.1"), dir);
    assert!(
        m.contains("joint `j`") && m.contains("floating") && m.contains("not supported"),
        "{m}"
    );
    let m = error_of(&two_links("planar", "0 0 1", "0.1"), dir);
    assert!(m.contains("planar"), "{m}");
    let m = error_of(&two_links("revolute", "0 0 0", "0.1"), dir);
    assert!(m.contains("joint `j`") && m.contains("axis"), "{m}");
    let m = error_of(&two_links("revolute", "0 0 1", "-0.1"), dir);
    assert!(m.contains("link `b`") && m.contains("radius"), "{m}");
    let m = error_of(
        &two_links("revolute", "0 0 1", "0.1")
            .replace("<child link=\"b\"/>", "<child link=\"zz\"/>"),
        dir,
    );
    assert!(m.contains("`zz`"), "{m}");
    let m = error_of(
        &two_links("revolute", "0 0 1", "0.1").replace("lower=\"-1\"", "lower=\"2\""),
        dir,
    );
    assert!(m.contains("limits"), "{m}");
    // Two roots.
    let m = error_of(
        &two_links("revolute", "0 0 1", "0.1").replace("</robot>", "<link name=\"c\"/></robot>"),
        dir,
    );
    assert!(m.contains("root") && m.contains("\"c\""), "{m}");
    let err = urdf::load_str(
        &two_links("revolute", "0 0 1", "0.1"),
        dir,
        "t",
        &UrdfOptions {
            end_link: Some("nope".into()),
            ..UrdfOptions::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(err, RobotError::UnknownEndLink { .. }) && err.to_string().contains("nope"),
        "{err}"
    );
}

/// Truncated or mangled versions of the bundled URDF give errors, not panics.
#[test]
fn mangled_urdf_never_panics() {
    let xml = metatamp_world::robot::IIWA14_URDF;
    let dir = Path::new(".");
    let mut errors = 0;
    for cut in (0..xml.len()).step_by(97) {
        if !xml.is_char_boundary(cut) {
            continue;
        }
        if Robot::from_urdf_str(&xml[..cut], dir, "cut.urdf").is_err() {
            errors += 1;
        }
    }
    assert!(errors > 50);
    for (from, to) in [
        ("0.2025", "abc"),
        ("revolute", "spherical"),
        ("0.075", "nan"),
        ("lbr_iiwa_link_3\"/>", "x\"/>"),
    ] {
        let mangled = xml.replacen(from, to, 1);
        assert!(
            Robot::from_urdf_str(&mangled, dir, "m.urdf").is_err(),
            "{from} -> {to} accepted"
        );
    }
}

/// Rule 3 of `adjacent_pairs`: links two joints apart that overlap at home are
/// excluded; ones that do not are checked.
#[test]
fn adjacency_rule_touching_at_home() {
    let xml = r#"<robot name="r">
      <link name="a"><collision><geometry><sphere radius="0.1"/></geometry></collision></link>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="b"><collision><origin xyz="0 0 1"/><geometry><sphere radius="0.1"/></geometry></collision></link>
      <joint name="j2" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="c"><collision><geometry><sphere radius="0.1"/></geometry></collision></link>
      <joint name="j3" type="revolute"><parent link="c"/><child link="d"/><origin xyz="0 0 2"/><axis xyz="0 1 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="d"><collision><geometry><sphere radius="0.1"/></geometry></collision></link>
    </robot>"#;
    let robot = Robot::from_urdf_str(xml, Path::new("."), "r").unwrap();
    assert_eq!(robot.home(), vec![0.0; 3]);
    // a–b, b–c, c–d: one joint apart; a–c: overlapping at home; a–d, b–d: checked.
    assert_eq!(robot.adjacent_pairs(), vec![(0, 1), (0, 2), (1, 2), (2, 3)]);
}

/// An OBJ with two objects: one hull by default, a compound of two hulls with
/// `MeshCollision::HullPerObject`.
#[test]
fn hull_per_object_option() {
    use metatamp_world::robot::urdf::MeshCollision;
    let dir = tempfile::tempdir().unwrap();
    let obj = "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n\
               o b\nv 5 0 0\nv 6 0 0\nv 5 1 0\nv 5 0 1\nf 5 6 7\nf 5 6 8\n";
    std::fs::write(dir.path().join("two.obj"), obj).unwrap();
    let xml = r#"<robot name="r">
      <link name="a"><collision><geometry><mesh filename="two.obj"/></geometry></collision></link>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="b"/>
    </robot>"#;
    let one = Robot::from_urdf_str(xml, dir.path(), "r").unwrap();
    // One hull over both objects: points on its edges or inside are dropped.
    assert!(matches!(&one.links()[0].collision[0].1,
        Shape::ConvexHull { points } if (4..8).contains(&points.len())));
    let options = UrdfOptions {
        mesh_collision: MeshCollision::HullPerObject,
        ..UrdfOptions::default()
    };
    let split = urdf::load_str(xml, dir.path(), "r", &options).unwrap();
    let Shape::Compound { parts } = &split.links()[0].collision[0].1 else {
        panic!("not a compound")
    };
    assert_eq!(parts.len(), 2);
    assert!(matches!(&parts[1].1,
        Shape::ConvexHull { points } if points.len() == 4 && points.iter().all(|p| p.x >= 5.0)));
}

/// Deeply nested or enormous XML is refused before the (recursive) XML
/// reader sees it: 20 000 nested elements used to overflow the stack.
#[test]
fn deeply_nested_or_huge_xml_is_refused_quickly() {
    let t0 = std::time::Instant::now();
    let nested = format!("{}{}", "<a>".repeat(20_000), "</a>".repeat(20_000));
    let e = Robot::from_urdf_str(&nested, Path::new("."), "n.urdf").unwrap_err().to_string();
    assert!(e.contains("n.urdf") && e.contains("nested more than 64 deep") && e.contains("line 1"), "{e}");
    let mut flat = String::from("<robot name=\"r\">\n");
    for i in 0..200_000 {
        flat.push_str(&format!("<link name=\"l{i}\"/>\n"));
    }
    flat.push_str("</robot>\n");
    let e = Robot::from_urdf_str(&flat, Path::new("."), "f.urdf").unwrap_err().to_string();
    assert!(e.contains("more than 100000 elements") && e.contains("line 100001"), "{e}");
    assert!(t0.elapsed().as_secs_f64() < 5.0, "took {:?}", t0.elapsed());
    // Comments, declarations and self-closing tags do not count as nesting.
    let ok = format!("<?xml version=\"1.0\"?>\n<!-- <a><a><a> -->\n<robot name=\"r\">{}<link name=\"base\"/></robot>", "<!-- x -->".repeat(100));
    if let Err(e) = Robot::from_urdf_str(&ok, Path::new("."), "ok.urdf") {
        let e = e.to_string();
        assert!(!e.contains("nested") && !e.contains("elements"), "{e}");
    }
}

/// A revolute joint without `<limit>` (read by the XML layer as [0, 0]) is
/// an error naming the joint, not an arm frozen at zero.
#[test]
fn a_revolute_joint_without_limits_is_an_error() {
    let dir = Path::new(".");
    let no_limit = two_links("revolute", "0 0 1", "0.1").replace("<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>", "");
    let m = error_of(&no_limit, dir);
    assert!(m.contains("joint `j`") && m.contains("cannot move") && m.contains("<limit"), "{m}");
    let zero = two_links("prismatic", "0 0 1", "0.1").replace("lower=\"-1\" upper=\"1\"", "lower=\"0.2\" upper=\"0.2\"");
    let m = error_of(&zero, dir);
    assert!(m.contains("joint `j`") && m.contains("[0.2, 0.2]"), "{m}");
    // Continuous joints need none.
    let cont = no_limit.replace("type=\"revolute\"", "type=\"continuous\"");
    assert!(Robot::from_urdf_str(&cont, dir, "t").is_ok());
}

/// "missing field `parent`" from the XML layer names the joint (and its
/// line) that lacks it.
#[test]
fn a_joint_without_its_parent_is_named() {
    let dir = Path::new(".");
    let ok = two_links("revolute", "0 0 1", "0.1");
    let start = ok.find("<parent").unwrap();
    let end = start + ok[start..].find("/>").unwrap() + 2;
    let bad = format!("{}{}", &ok[..start], &ok[end..]);
    let m = error_of(&bad, dir);
    assert!(m.contains("joint `j`") && m.contains("has no `parent`") && m.contains("line "), "{m}");
}

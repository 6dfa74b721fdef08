//! The scene is the domain's (issue 17, first slice): `table(...)`
//! declarations make the scene, objects start on a named table at its
//! height, `release()` settles onto the top under the object, and the
//! second shipped domain, `domains/shelf.rhai`, plans and validates.

mod common;

use std::path::{Path, PathBuf};

use metatamp_tamp::{Domain, generate};

fn shelf_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/shelf.rhai")
}

fn shelf_src() -> String {
    std::fs::read_to_string(shelf_path()).expect("shelf.rhai")
}

fn shelf() -> Domain {
    Domain::load(&shelf_path()).unwrap_or_else(|e| panic!("{e}"))
}

fn load(src: &str) -> Result<Domain, String> {
    Domain::load_str(src, "bad.rhai", Path::new(".")).map_err(|e| e.to_string())
}

fn line_of(src: &str, needle: &str) -> usize {
    src.lines().position(|l| l.contains(needle)).map(|i| i + 1).unwrap_or_else(|| panic!("`{needle}` not in script"))
}

use common::solve_handcrafted as solve;

#[test]
fn declared_tables_are_the_scene_with_their_poses() {
    let d = shelf();
    let names: Vec<&str> = d.tables.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["bench", "shelf_low", "shelf_high"]);
    let p = generate(&d, "eval_mix_all", 2, 0).unwrap_or_else(|e| panic!("{e}"));
    let scene_names: Vec<&str> = p.scene.tables.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(scene_names, names, "the scene holds exactly the declared tables");
    let high = &p.scene.tables[p.scene.table_index("shelf_high").unwrap()];
    let yaw = std::f64::consts::FRAC_PI_4;
    let c = high.pose.translation.vector;
    assert!((c.x - 0.77 * yaw.cos()).abs() < 1e-12 && (c.y - 0.77 * yaw.sin()).abs() < 1e-12, "{c:?}");
    assert_eq!(c.z, 0.25);
    assert!((high.pose.rotation.angle() - yaw).abs() < 1e-12);
    assert_eq!(high.half_extents, [0.09, 0.2]);
    // `height` left out: the box reaches the floor (z = -0.7).
    assert!((high.height - 0.95).abs() < 1e-12, "{}", high.height);
    // Every object starts on the bench, at its top, and the bench is where
    // the search looks for objects to blame.
    let bench = p.scene.table_index("bench").unwrap();
    assert_eq!(p.start_tables, vec![bench; 2]);
    for (i, pose) in p.init.object_poses.iter().enumerate() {
        assert_eq!(pose.translation.vector.z, 0.0);
        assert!(p.on_start_table(&p.init, i));
    }
    // The engine's goal table is the first table the goal names.
    assert_eq!(p.goal_table, p.scene.table_index("shelf_high"));

    // Tabletop declares its two tables like any domain: the paper's scene,
    // bit for bit the world crate's `Scene::tabletop` (the scene benches and
    // world tests build without a script).
    let tabletop = Domain::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai")).unwrap();
    let q = generate(&tabletop, "eval_mix_all", 2, 0).unwrap();
    assert_eq!(q.scene.tables, metatamp_world::scene::Scene::tabletop(vec![]).tables);
    assert_eq!(q.start_tables, vec![metatamp_world::scene::START_TABLE; 2]);
    assert_eq!(q.goal_table, Some(metatamp_world::scene::GOAL_TABLE));
    let regions: Vec<(&str, &str)> = tabletop.regions.iter().map(|r| (r.name.as_str(), r.table.as_str())).collect();
    assert_eq!(regions, [("goal_front", "goal"), ("goal_middle", "goal"), ("goal_back", "goal")]);
}

#[test]
fn objects_start_on_the_table_they_name_at_its_height() {
    let src = shelf_src()
        .replace("s.table(\"bench\")", "s.table(\"shelf_high\")")
        .replace("s.table_point(\"bench\"", "s.table_point(\"shelf_high\"")
        .replace("on: \"bench\"", "on: \"shelf_high\"");
    let d = load(&src).unwrap_or_else(|e| panic!("{e}"));
    let p = generate(&d, "eval_mix_all", 2, 3).unwrap_or_else(|e| panic!("{e}"));
    let high = p.scene.table_index("shelf_high").unwrap();
    assert_eq!(p.start_tables, vec![high; 2]);
    for pose in &p.init.object_poses {
        assert_eq!(pose.translation.vector.z, 0.25);
    }
    // `on` naming no table is refused with the table names.
    let bad = load(&src.replace("on: \"shelf_high\"", "on: \"attic\"")).unwrap();
    let e = generate(&bad, "eval_mix_all", 2, 3).err().expect("an unknown `on` table is an error").to_string();
    assert!(e.contains("`attic`, which is not a table (tables: bench, shelf_low, shelf_high)"), "{e}");
    // ... and so is an object that is not over the table it names.
    let bad = load(&shelf_src().replace("on: \"bench\"", "on: \"shelf_low\"")).unwrap();
    let e = generate(&bad, "eval_mix_all", 2, 3).err().expect("an object off its table is an error").to_string();
    assert!(e.contains("is not over table `shelf_low`"), "{e}");
}

#[test]
fn release_over_the_high_level_leaves_the_object_at_its_height() {
    let d = shelf();
    let p = generate(&d, "eval_high", 2, 1).unwrap_or_else(|e| panic!("{e}"));
    let plan = solve(&d, &p, 1).expect("the hand-crafted rules solve eval_high, 2 objects, seed 1");
    let last = plan.states.last().unwrap();
    let on_high = metatamp_tamp::script_api::objects_on(&p.scene, last, "shelf_high").count();
    assert_eq!(on_high, 2);
    for i in 0..2 {
        // released 7 mm above the level and settled exactly onto its top
        assert_eq!(last.object_poses[i].translation.vector.z, 0.25, "object {i}");
        assert!(!p.on_start_table(last, i));
    }
}

#[test]
fn bad_table_declarations_get_positioned_errors() {
    let src = shelf_src();
    let decl = "table(\"shelf_high\", #{ x: HIGH_R * cos(SHELF_YAW), y: HIGH_R * sin(SHELF_YAW), z: HIGH_Z, yaw: SHELF_YAW, half_x: LEVEL_HX, half_y: 0.2 });";
    assert!(src.contains(decl), "the test expects `{decl}` in domains/shelf.rhai");
    let cases: [(&str, &str, &str); 7] = [
        ("half_x: LEVEL_HX, half_y: 0.2 });", "half_x: -0.09, half_y: 0.2 });", "table `shelf_high`: `half_x` must be positive (a half extent in m), got -0.09"),
        ("half_y: 0.2 });", "half_y: 0.2, height: 0.0 });", "table `shelf_high`: `height` (the thickness below the top, m) must be positive, got 0"),
        ("z: HIGH_Z,", "z: HIGH_Z, depth: 0.1,", "table `shelf_high`: unknown field `depth`"),
        ("z: HIGH_Z,", "", "table `shelf_high`: missing field `z`"),
        ("table(\"shelf_high\"", "table(\"shelf_low\"", "table `shelf_low` is declared twice"),
        ("table(\"shelf_high\"", "table(\"attic\"", "table `attic`: no constant of that name; declare it with `constant(\"attic\", \"<type>\")`"),
        ("x: HIGH_R * cos(SHELF_YAW)", "x: \"far\"", "table `shelf_high`: `x` must be a finite number, got far"),
    ];
    let line = line_of(&src, decl);
    for (from, to, want) in cases {
        let bad = src.replace(decl, &decl.replacen(from, to, 1));
        assert_ne!(bad, src, "{from} → {to}");
        let e = load(&bad).unwrap_err();
        assert!(e.starts_with(&format!("bad.rhai:{line}:")), "{want}: {e}");
        assert!(e.contains(want), "wanted `{want}`, got {e}");
    }
    // A table whose constant is not a table, and a table constant with no table.
    let bad = src.replace("constant(\"shelf_high\", \"level\");", "constant(\"shelf_high\", \"object\");");
    let e = load(&bad).unwrap_err();
    assert!(e.starts_with(&format!("bad.rhai:{line}:")), "{e}");
    assert!(e.contains("table `shelf_high`: the constant `shelf_high` has type `object`, the type of the movable objects"), "{e}");
    let bad = src.replace(decl, "");
    let e = load(&bad).unwrap_err();
    assert!(e.starts_with(&format!("bad.rhai:{}:", line_of(&bad, "table(\"bench\""))), "{e}");
    assert!(e.contains("the constant `shelf_high` has type `level`, as declared tables do, but is not declared as a table"), "{e}");
    // A domain with no table at all is refused: the engine has none built in.
    let mut none = src.clone();
    for name in ["bench", "shelf_low", "shelf_high"] {
        let at = none.find(&format!("table(\"{name}\", #{{")).unwrap();
        let end = at + none[at..].find(");").unwrap() + 2;
        none.replace_range(at..end, "");
    }
    let e = load(&none).unwrap_err();
    assert!(e.contains("the domain declares no table: objects stand on tables"), "{e}");
}

#[test]
fn handcrafted_solves_and_validates_shelf_problems() {
    let d = shelf();
    let mut solved = 0;
    for seed in 0..4 {
        let p = generate(&d, "eval_mix_all", 2, seed).unwrap_or_else(|e| panic!("{e}"));
        if solve(&d, &p, seed).is_some() {
            solved += 1;
        }
    }
    assert_eq!(solved, 4, "the hand-crafted rules solved {solved} of 4 two-object eval_mix_all problems");
}


/// `domains/shelf.rhai` with `extra` declared after its tables, loaded from
/// a fresh folder holding `files` (name, text), so a mesh is found beside
/// the script.
fn shelf_with(extra: &str, files: &[(&str, &str)]) -> Result<Domain, String> {
    let dir = std::env::temp_dir().join(format!("metatamp-scene-{}-{}", std::process::id(), files.len() + extra.len()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, text) in files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let src = shelf_src();
    let anchor = "\n// ---------------------------------------------------------------- predicates";
    assert!(src.contains(anchor), "the test expects the predicates section in shelf.rhai");
    let src = src.replacen(anchor, &format!("\n{extra}{anchor}"), 1);
    Domain::load_str(&src, "scene.rhai", &dir).map_err(|e| e.to_string())
}

/// A unit cube centred at the origin, as an OBJ file.
const CUBE_OBJ: &str = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
f 1 2 3 4\nf 5 8 7 6\nf 1 5 6 2\nf 2 6 7 3\nf 3 7 8 4\nf 4 8 5 1\n";

#[test]
fn declared_bodies_are_obstacles_the_checker_names() {
    use metatamp_world::collision::{BodyId, CollisionChecker};
    use metatamp_world::geometry::Shape;
    // Where the tool is at home: a box there collides with the hand.
    let home_tool = metatamp_world::scene::default_robot().ee_pose(&metatamp_world::scene::default_robot().home()).translation.vector;
    let extra = format!(
        "body(\"wall\", #{{ shape: \"box\", x: {:.6}, y: {:.6}, z: {:.6}, yaw: 0.3, half_x: 0.05, half_y: 0.06, half_z: 0.07 }});\n\
         body(\"post\", #{{ shape: \"cylinder\", x: 0.0, y: -0.9, z: 0.3, radius: 0.03, half_height: 0.3 }});\n\
         body(\"rock\", #{{ shape: \"mesh\", file: \"cube.obj\", x: -0.6, y: 0.0, z: 0.2, yaw: 0.5, scale: 0.05 }});\n",
        home_tool.x, home_tool.y, home_tool.z
    );
    let d = shelf_with(&extra, &[("cube.obj", CUBE_OBJ)]).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<(&str, &str)> = d.bodies.iter().map(|b| (b.name.as_str(), b.shape.as_str())).collect();
    assert_eq!(names, [("wall", "box"), ("post", "cylinder"), ("rock", "mesh")]);
    let p = generate(&d, "eval_mix_all", 2, 0).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.scene.bodies.len(), 3);
    assert!((p.scene.bodies[0].pose.rotation.angle() - 0.3).abs() < 1e-12);
    // The mesh is its hull, scaled: the cube's 8 corners at ±5 cm.
    match &p.scene.bodies[2].shapes[0].1 {
        Shape::ConvexHull { points } => {
            assert_eq!(points.len(), 8);
            assert!(points.iter().all(|q| q.coords.iter().all(|c| (c.abs() - 0.05).abs() < 1e-7)), "{points:?}");
        }
        other => panic!("a mesh body is a hull, got {other:?}"),
    }
    let mut c = CollisionChecker::new(&p.scene).unwrap();
    let home = p.scene.robot.home();
    let hit = c.first_collision(&home).expect("the wall around the tool collides at home");
    let (link, body) = match (hit.a, hit.b) {
        (BodyId::Link(l), BodyId::Fixed(b)) | (BodyId::Fixed(b), BodyId::Link(l)) => (l, b),
        other => panic!("expected a link against the wall, got {other:?}"),
    };
    assert!(link < p.scene.robot.links().len());
    assert_eq!(c.body_name(BodyId::Fixed(body)), "body wall");
    // Without the wall, home is free, and the post and the rock are where
    // they were declared (their boxes around their centres).
    let d2 = shelf_with(&extra.lines().skip(1).collect::<Vec<_>>().join("\n"), &[("cube.obj", CUBE_OBJ)]).unwrap_or_else(|e| panic!("{e}"));
    let p2 = generate(&d2, "eval_mix_all", 2, 0).unwrap();
    let mut c2 = CollisionChecker::new(&p2.scene).unwrap();
    assert_eq!(c2.first_collision(&home), None);
    let (lo, hi) = c2.body_aabb(BodyId::Fixed(0)).unwrap();
    assert!((lo.z - 0.0).abs() < 1e-9 && (hi.z - 0.6).abs() < 1e-9 && (lo.y + 0.93).abs() < 1e-9, "{lo:?} {hi:?}");
    let (lo, hi) = c2.body_aabb(BodyId::Fixed(1)).unwrap();
    assert!(lo.z > 0.12 && hi.z < 0.28 && lo.x > -0.7 && hi.x < -0.5, "{lo:?} {hi:?}");
}

#[test]
fn a_plan_beside_a_declared_post_keeps_clear_of_it_and_validates() {
    // A post at the front corner of the high level, between the arm and part
    // of the shelf: plans still validate (the validator checks every body).
    let extra = "body(\"post\", #{ shape: \"cylinder\", x: 0.36, y: 0.52, z: 0.2, radius: 0.015, half_height: 0.2 });\n";
    let d = shelf_with(extra, &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut solved = 0;
    for seed in 0..3 {
        let p = generate(&d, "eval_mix_all", 2, seed).unwrap_or_else(|e| panic!("{e}"));
        if let Some(plan) = solve(&d, &p, seed) {
            solved += 1;
            let mut c = metatamp_world::collision::CollisionChecker::new(&p.scene).unwrap();
            for s in &plan.states {
                c.set_state(s);
                assert!(c.first_collision(&s.q).is_none_or(|h| !matches!((h.a, h.b), (metatamp_world::collision::BodyId::Fixed(_), _) | (_, metatamp_world::collision::BodyId::Fixed(_)))));
            }
        }
    }
    assert!(solved >= 2, "the hand-crafted rules solved {solved} of 3 with the post");
}

#[test]
fn bad_body_and_region_declarations_get_positioned_errors() {
    let cases: [(&str, &str); 12] = [
        ("body(\"w\", #{ shape: \"cone\", x: 0.0, y: 0.0, z: 0.0 });", "body `w`: unknown shape \"cone\""),
        ("body(\"w\", #{ x: 0.0, y: 0.0, z: 0.0 });", "body `w`: missing field `shape`"),
        ("body(\"w\", #{ shape: \"box\", x: 0.0, y: 0.0, z: 0.0, half_x: 0.1, half_y: 0.1 });", "body `w`: missing field `half_z`"),
        ("body(\"w\", #{ shape: \"box\", x: 0.0, y: 0.0, z: 0.0, half_x: 0.1, half_y: -0.1, half_z: 0.1 });", "body `w`: `half_y` must be positive (m), got -0.1"),
        ("body(\"w\", #{ shape: \"cylinder\", x: 0.0, y: 0.0, z: 0.0, radius: 0.1, height: 0.1 });", "body `w`: unknown field `height`"),
        ("body(\"w\", #{ shape: \"mesh\", x: 0.0, y: 0.0, z: 0.0 });", "body `w`: a mesh needs `file`"),
        ("body(\"w\", #{ shape: \"mesh\", file: \"nope.obj\", x: 0.0, y: 0.0, z: 0.0 });", "body `w`: mesh file `nope.obj` not found"),
        ("body(\"w\", #{ shape: \"mesh\", file: \"flat.obj\", x: 0.0, y: 0.0, z: 0.0 });", "body `w`: mesh"),
        ("body(\"bench\", #{ shape: \"box\", x: 0.0, y: 0.0, z: 0.0, half_x: 0.1, half_y: 0.1, half_z: 0.1 });", "body `bench` is declared twice (bodies and tables share names)"),
        ("region(\"r\", #{ table: \"attic\", x: [0.0, 0.1], y: [0.0, 0.1] });", "region `r`: no table `attic` declared before it (tables: bench, shelf_low, shelf_high)"),
        ("region(\"r\", #{ table: \"bench\", x: [0.0, 0.2], y: [0.0, 0.1] });", "region `r`: `x` must be [low, high] with low < high inside table `bench`'s top (±0.15 m)"),
        ("region(\"r\", #{ table: \"bench\", x: [0.0, 0.1] });", "region `r`: missing field `y`"),
    ];
    let flat = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    for (decl, want) in cases {
        let e = shelf_with(decl, &[("flat.obj", flat)]).err().unwrap_or_else(|| panic!("`{decl}` must be refused"));
        let line = line_of(&shelf_src(), "// ---------------------------------------------------------------- predicates");
        assert!(e.starts_with(&format!("scene.rhai:{line}:")), "{want}: {e}");
        assert!(e.contains(want), "wanted `{want}`, got {e}");
    }
}

#[test]
fn objects_start_at_a_declared_height_on_a_table_or_stacked_on_an_earlier_object() {
    let end = "    objs\n}\n\nfn initial_facts";
    assert!(shelf_src().contains(end), "the test expects initial_state's end in shelf.rhai");
    let with = |code: &str| load(&shelf_src().replacen(end, &format!("    {code}\n{end}"), 1)).unwrap_or_else(|e| panic!("{e}"));
    // Object 1 stacked on object 0: it rests on 0's top, starts "on" the bench.
    let d = with("objs[1].x = objs[0].x; objs[1].y = objs[0].y; objs[1].z = objs[0].height;");
    let p = generate(&d, "eval_mix_all", 2, 4).unwrap_or_else(|e| panic!("{e}"));
    let h0 = p.scene.objects[0].kind.height();
    assert_eq!(p.init.object_poses[0].translation.vector.z, 0.0);
    assert_eq!(p.init.object_poses[1].translation.vector.z, h0);
    assert_eq!(p.start_tables, vec![p.scene.table_index("bench").unwrap(); 2]);
    // A z within a millimetre of the table's top is put on it exactly.
    let d = with("objs[0].z = 0.0004;");
    let p = generate(&d, "eval_mix_all", 2, 4).unwrap();
    assert_eq!(p.init.object_poses[0].translation.vector.z, 0.0);
    // A z that rests on nothing is an error naming the object and the table.
    let d = with("objs[1].z = 0.5;");
    let e = generate(&d, "eval_mix_all", 2, 4).err().expect("an object in mid-air is refused").to_string();
    assert!(e.contains("object `") && e.contains("at z = 0.5000 rests on nothing: table `bench`'s top is at z = 0.0000"), "{e}");
    let d = with("objs[1].z = \"high\";");
    let e = generate(&d, "eval_mix_all", 2, 4).err().expect("a z that is not a number is refused").to_string();
    assert!(e.contains("`z` (its bottom's height, m) must be a finite number"), "{e}");
}

#[test]
fn the_floor_is_the_domains_and_catches_what_falls_past_the_tables() {
    use metatamp_world::geometry::Iso3;
    let anchor = "table(\"bench\"";
    let src = shelf_src().replacen(anchor, &format!("floor_at(-0.3);\n{anchor}"), 1);
    let d = load(&src).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.floor_z, -0.3);
    let p = generate(&d, "eval_mix_all", 2, 0).unwrap();
    assert_eq!(p.scene.floor_z, -0.3);
    // A table without `height` reaches down to the declared floor.
    let bench = &p.scene.tables[p.scene.table_index("bench").unwrap()];
    assert!((bench.height - 0.3).abs() < 1e-12, "{}", bench.height);
    // Released over no table, an object rests on the floor, turned as it was.
    let away = Iso3::new(metatamp_world::geometry::Vec3::new(-0.6, 0.0, 0.1), metatamp_world::geometry::Vec3::new(0.0, 0.0, 0.4));
    let rest = metatamp_tamp::script_api::drop_pose(&p.scene, &p.init, 0, &away);
    assert_eq!(rest.translation.vector.z, -0.3);
    assert!((rest.rotation.euler_angles().2 - 0.4).abs() < 1e-12);
    // Without the declaration, the paper's floor.
    assert_eq!(shelf().floor_z, metatamp_world::scene::DEFAULT_FLOOR_Z);
    // After a table, or twice: refused where it is written.
    let late = shelf_src().replacen("table(\"shelf_low\"", "floor_at(-0.3);\ntable(\"shelf_low\"", 1);
    let e = load(&late).unwrap_err();
    assert!(e.starts_with(&format!("bad.rhai:{}:", line_of(&late, "floor_at(-0.3);"))) && e.contains("floor_at(...) after table `bench`: declare the floor first"), "{e}");
    let twice = src.replacen("floor_at(-0.3);", "floor_at(-0.3);\nfloor_at(-0.2);", 1);
    assert!(load(&twice).unwrap_err().contains("the floor is declared twice"));
    let bad = src.replacen("floor_at(-0.3);", "floor_at(\"low\");", 1);
    assert!(load(&bad).unwrap_err().contains("floor_at: the height must be a finite number (m), got low"));
}

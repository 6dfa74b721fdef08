//! The scene is the domain's (issue 17, first slice): `table(...)`
//! declarations make the scene, objects start on a named table at its
//! height, `release()` settles onto the top under the object, and the
//! second shipped domain, `domains/shelf.rhai`, plans and validates.

use std::path::{Path, PathBuf};
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_tamp::validate::validator_check;
use metatamp_tamp::{Domain, Handcrafted, SearchConfig, Searcher, generate, validate_plan};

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

/// Searches one problem with the hand-crafted specializers; the plan, if
/// found, must pass the validator.
fn solve(d: &Domain, p: &metatamp_tamp::Problem, seed: u64) -> Option<metatamp_tamp::search::SolvedPlan> {
    let mut planner = RrtConnect::new(seed);
    let mut strategy = Handcrafted;
    let config = SearchConfig { timeout: Duration::from_secs(20), seed, ..SearchConfig::default() };
    let mut s = Searcher { domain: d, problem: p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    let out = s.run().unwrap_or_else(|e| panic!("{e}"));
    let plan = out.plan?;
    let report = validate_plan(d, p, &plan, validator_check(&config, config.motion_resolution / 8.0), 1e-9);
    assert!(report.valid, "seed {seed}: {:?}", report.errors);
    Some(plan)
}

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

    // A domain that declares no tables keeps the built-in two.
    let tabletop = Domain::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai")).unwrap();
    assert!(tabletop.tables.is_empty());
    let q = generate(&tabletop, "eval_mix_all", 2, 0).unwrap();
    let names: Vec<&str> = q.scene.tables.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["start", "goal"]);
    assert_eq!(q.start_tables, vec![metatamp_world::scene::START_TABLE; 2]);
    assert_eq!(q.goal_table, Some(metatamp_world::scene::GOAL_TABLE));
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
        ("table(\"shelf_high\"", "table(\"attic\"", "table `attic`: no constant of that name; declare it with `constant(\"attic\", \"table\")`"),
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
    assert!(e.contains("the constant `shelf_high` has type `object`, not `table` or a subtype of it"), "{e}");
    let bad = src.replace(decl, "");
    let e = load(&bad).unwrap_err();
    assert!(e.starts_with(&format!("bad.rhai:{}:", line_of(&bad, "table(\"bench\""))), "{e}");
    assert!(e.contains("not the `level` constant `shelf_high`"), "{e}");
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

#[test]
fn declaring_tabletops_two_tables_gives_the_built_in_scene_and_the_same_plans() {
    // tabletop.rhai with its two tables written out as declarations, at the
    // built-in poses (scene.rs: 0.67 m from the base at ∓π/4, 30 × 40 cm,
    // 0.7 m thick): the declared path must be the built-in one exactly.
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    let src = std::fs::read_to_string(&path).unwrap();
    let anchor = "constant(\"goal\", \"table\");";
    assert!(src.contains(anchor));
    let decls = "\ntable(\"start\", #{ x: 0.67 * cos(-0.7853981633974483), y: 0.67 * sin(-0.7853981633974483), z: 0.0, yaw: -0.7853981633974483, half_x: 0.15, half_y: 0.2, height: 0.7 });\n\
                 table(\"goal\", #{ x: 0.67 * cos(0.7853981633974483), y: 0.67 * sin(0.7853981633974483), z: 0.0, yaw: 0.7853981633974483, half_x: 0.15, half_y: 0.2, height: 0.7 });";
    let declared = Domain::load_str(&src.replacen(anchor, &format!("{anchor}{decls}"), 1), "tabletop_declared.rhai", path.parent().unwrap())
        .unwrap_or_else(|e| panic!("{e}"));
    let built_in = Domain::load(&path).unwrap();
    assert_eq!(declared.tables.len(), 2);
    // (seeds whose plans take the hand-crafted search a few dozen candidates:
    // far from the time limit, so the comparison cannot depend on the load)
    for seed in [1, 2, 5] {
        let a = generate(&built_in, "eval_mix_all", 3, seed).unwrap();
        let b = generate(&declared, "eval_mix_all", 3, seed).unwrap();
        assert_eq!(a.scene.tables, b.scene.tables, "seed {seed}");
        assert_eq!(a.init, b.init, "seed {seed}");
        assert_eq!((&a.start_tables, a.goal_table), (&b.start_tables, b.goal_table), "seed {seed}");
        let (pa, pb) = (solve(&built_in, &a, seed), solve(&declared, &b, seed));
        let json = |p: &Option<metatamp_tamp::search::SolvedPlan>| p.as_ref().map(|p| serde_json::to_string(&p.steps).unwrap());
        assert!(pa.is_some(), "seed {seed}: the built-in tabletop solves it");
        assert_eq!(json(&pa), json(&pb), "seed {seed}: the same plan");
    }
}

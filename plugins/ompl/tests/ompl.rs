//! The OMPL plugin through its C vtable, on synthetic spaces. Tests that need
//! OMPL skip with a printed notice when the fallback was built, and fail
//! instead under `METATAMP_REQUIRE_OMPL=1`.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use common::{BoxSpace, create, ompl_or_skip, vtable};
use metatamp_plugin_api::{MotionPlanner, PlannerStatus, PlanningProblem, PluginPlanner, SolveOutcome, Termination};
use metatamp_ompl::{BUILT_WITH_OMPL, NOT_BUILT_MESSAGE, VARIANTS};

fn solve(p: &mut dyn MotionPlanner, space: &mut BoxSpace, term: &Termination<'_>) -> SolveOutcome {
    let (start, goal) = (space.start.clone(), space.goal.clone());
    p.solve(space, &PlanningProblem { start: &start, goal: &goal }, term)
}

fn assert_exact_and_valid(what: &str, out: &SolveOutcome, space: &BoxSpace) {
    assert_eq!(out.status, PlannerStatus::Exact, "{what}: {:?} ({:?})", out.status, out.message);
    assert_eq!(out.path.state(0), space.start.as_slice(), "{what}: path must begin at the start");
    assert_eq!(out.path.state(out.path.len() - 1), space.goal.as_slice(), "{what}: path must end at the goal");
    if let Err(e) = space.path_valid_fine(&out.path) {
        panic!("{what}: {e}");
    }
}

#[test]
fn declaration_and_describe_agree_with_the_build() {
    // SAFETY: a static of the plugin.
    let decl = unsafe { &*metatamp_ompl::metatamp_plugin_declaration() };
    assert_eq!(unsafe { metatamp_plugin_api::cstr(decl.name) }, Some("ompl"));
    let json: serde_json::Value = serde_json::from_str(&PluginPlanner::describe(vtable())).unwrap();
    assert_eq!(json["built_with_ompl"], serde_json::Value::Bool(BUILT_WITH_OMPL));
    assert_eq!(json["default_variant"], "RRTConnect");
    if !ompl_or_skip("declaration_and_describe_agree_with_the_build (OMPL part)") {
        return;
    }
    assert_eq!(json["ompl_version"], "1.5.2");
    assert_eq!(metatamp_ompl::shim_variants(), VARIANTS, "the Rust variant list must match the shim's");
    let variants = json["variants"].as_array().unwrap();
    let names: Vec<&str> = variants.iter().map(|v| v["name"].as_str().unwrap()).collect();
    assert_eq!(names, VARIANTS);
    let params_of = |name: &str| -> Vec<String> {
        let v = variants.iter().find(|v| v["name"] == name).unwrap();
        v["params"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap().to_string()).collect()
    };
    assert!(params_of("RRTConnect").contains(&"range".to_string()));
    assert!(params_of("RRT").contains(&"goal_bias".to_string()));
    assert!(params_of("PRM").contains(&"max_nearest_neighbors".to_string()));
    assert!(params_of("KPIECE1").contains(&"simplify".to_string()), "plugin parameters are listed too");
}

#[test]
fn without_ompl_create_says_how_to_install_it() {
    let r = create("RRTConnect", "", 1);
    if BUILT_WITH_OMPL {
        assert!(r.is_ok(), "{:?}", r.err());
    } else {
        let e = r.err().expect("a build without OMPL must refuse to create planners");
        assert!(e.starts_with(NOT_BUILT_MESSAGE), "{e}");
        assert!(e.contains("apt-get install -y libompl-dev"), "{e}");
    }
}

#[test]
fn every_variant_solves_easy_queries_with_paths_valid_at_finer_resolution() {
    if !ompl_or_skip("every_variant_solves_easy_queries_with_paths_valid_at_finer_resolution") {
        return;
    }
    let term = Termination::with_time(Duration::from_secs(20));
    for (space_name, space) in [("walls_2d", BoxSpace::walls_2d()), ("boxes_7d", BoxSpace::boxes_7d())] {
        let line_blocked = !space.segment_valid(&space.start, &space.goal, space.resolution);
        assert!(line_blocked, "{space_name}: the straight line must be blocked for the test to mean anything");
        for v in VARIANTS {
            let mut space = space.clone();
            let mut p = create(v, "", 3).unwrap();
            let out = solve(p.as_mut(), &mut space, &term);
            assert_exact_and_valid(&format!("{v} on {space_name}"), &out, &space);
        }
    }
}

#[test]
fn paths_stay_valid_over_many_seeds() {
    if !ompl_or_skip("paths_stay_valid_over_many_seeds") {
        return;
    }
    // Roadmap planners traverse undirected edges in either direction; a rare
    // edge direction problem only shows over many seeds.
    let term = Termination::with_time(Duration::from_secs(20));
    for v in VARIANTS {
        let seeds = if v.contains("PRM") { 150 } else { 15 };
        for seed in 0..seeds {
            let mut space = BoxSpace::walls_2d();
            let out = solve(create(v, "", seed).unwrap().as_mut(), &mut space, &term);
            assert_exact_and_valid(&format!("{v} seed {seed}"), &out, &space);
        }
    }
}

#[test]
fn one_planner_serves_spaces_of_different_shapes() {
    if !ompl_or_skip("one_planner_serves_spaces_of_different_shapes") {
        return;
    }
    // The shim rebuilds OMPL's space when dimension, bounds or resolution change.
    let term = Termination::with_time(Duration::from_secs(10));
    for v in ["RRTConnect", "KPIECE1", "LazyPRM"] {
        let mut p = create(v, "", 8).unwrap();
        let mut shifted = BoxSpace::walls_2d();
        shifted.upper = vec![1.2, 1.0];
        for mut space in [BoxSpace::walls_2d(), BoxSpace::boxes_7d(), shifted, BoxSpace::walls_2d()] {
            let out = solve(p.as_mut(), &mut space, &term);
            assert_exact_and_valid(&format!("{v} in {}-D", space.lower.len()), &out, &space);
        }
    }
}

#[test]
fn simplify_keeps_paths_valid_and_no_longer() {
    if !ompl_or_skip("simplify_keeps_paths_valid_and_no_longer") {
        return;
    }
    let term = Termination::with_time(Duration::from_secs(10));
    for v in ["RRTConnect", "RRT", "PRM"] {
        let mut space = BoxSpace::boxes_7d();
        let raw = solve(create(v, "", 11).unwrap().as_mut(), &mut space, &term);
        let simple = solve(create(v, "simplify=true", 11).unwrap().as_mut(), &mut space, &term);
        assert_exact_and_valid(&format!("{v} raw"), &raw, &space);
        assert_exact_and_valid(&format!("{v} simplified"), &simple, &space);
        assert!(
            simple.path.length() <= raw.path.length() * (1.0 + 1e-9),
            "{v}: simplified length {} > raw {}",
            simple.path.length(),
            raw.path.length()
        );
    }
}

#[test]
fn invalid_start_or_goal_is_reported_as_such() {
    if !ompl_or_skip("invalid_start_or_goal_is_reported_as_such") {
        return;
    }
    let term = Termination::with_time(Duration::from_secs(1));
    for v in ["RRTConnect", "PRM", "KPIECE1"] {
        let mut p = create(v, "", 1).unwrap();
        let mut space = BoxSpace::walls_2d();
        space.start = vec![0.5, 0.3]; // inside the wall
        assert_eq!(solve(p.as_mut(), &mut space, &term).status, PlannerStatus::InvalidStart, "{v}");
        let mut space = BoxSpace::walls_2d();
        space.goal = vec![0.5, 0.9]; // inside the upper wall
        assert_eq!(solve(p.as_mut(), &mut space, &term).status, PlannerStatus::InvalidGoal, "{v}");
        let mut space = BoxSpace::walls_2d();
        space.start = vec![1.5, 0.2]; // out of bounds
        assert_eq!(solve(p.as_mut(), &mut space, &term).status, PlannerStatus::InvalidStart, "{v}");
        // The same planner still solves a good query afterwards.
        let mut space = BoxSpace::walls_2d();
        let out = solve(p.as_mut(), &mut space, &Termination::with_time(Duration::from_secs(10)));
        assert_exact_and_valid(v, &out, &space);
    }
}

#[test]
fn enclosed_goal_is_never_exact_infeasible_on_restarts_timeout_on_time() {
    if !ompl_or_skip("enclosed_goal_is_never_exact_infeasible_on_restarts_timeout_on_time") {
        return;
    }
    for v in VARIANTS {
        let mut p = create(v, "", 5).unwrap();
        let mut space = BoxSpace::enclosed_goal_2d();
        // Restart allotment: 2 restarts (3 attempts) of 2000 iterations each.
        let term = Termination {
            max_restarts: Some(2),
            max_iterations: Some(2000),
            time_limit: Some(Duration::from_secs(60)),
            ..Termination::default()
        };
        let out = solve(p.as_mut(), &mut space, &term);
        assert_eq!(out.status, PlannerStatus::Infeasible, "{v}: {:?}", out.message);
        assert_eq!(out.restarts, 3, "{v}: three failed attempts");
        assert_eq!(out.path.len(), 2, "{v}: infeasible reports the straight line");
        assert_eq!(out.path.state(0), space.start.as_slice());
        assert_eq!(out.path.state(1), space.goal.as_slice());

        let out = solve(p.as_mut(), &mut space, &Termination::with_time(Duration::from_millis(200)));
        assert_eq!(out.status, PlannerStatus::Timeout, "{v}: {:?}", out.message);
    }
}

#[test]
fn restarts_share_the_time_limit() {
    if !ompl_or_skip("restarts_share_the_time_limit") {
        return;
    }
    // Attempts limited only by time: 4 attempts share 0.4 s, then infeasible.
    let mut p = create("RRTConnect", "", 5).unwrap();
    let mut space = BoxSpace::enclosed_goal_2d();
    let term = Termination { max_restarts: Some(3), time_limit: Some(Duration::from_millis(400)), ..Default::default() };
    let t = std::time::Instant::now();
    let out = solve(p.as_mut(), &mut space, &term);
    assert_eq!(out.status, PlannerStatus::Infeasible, "{:?}", out.message);
    assert_eq!(out.restarts, 4);
    assert!(t.elapsed() < Duration::from_secs(5), "the time limit bounds the attempts");
    // The plugin-level `restarts` parameter stands in when the termination has none.
    let mut p = create("RRTConnect", "restarts=1,attempt_iterations=500", 5).unwrap();
    let out = solve(p.as_mut(), &mut space, &Termination::default());
    assert_eq!(out.status, PlannerStatus::Infeasible, "{:?}", out.message);
    assert_eq!(out.restarts, 2);
}

#[test]
fn same_seed_gives_the_same_path_within_one_process() {
    if !ompl_or_skip("same_seed_gives_the_same_path_within_one_process") {
        return;
    }
    let term = Termination::with_time(Duration::from_secs(20));
    let run = |seed: u64| {
        let mut space = BoxSpace::boxes_7d();
        let out = solve(create("RRTConnect", "", seed).unwrap().as_mut(), &mut space, &term);
        assert_exact_and_valid("RRTConnect", &out, &space);
        out.path
    };
    let a = run(42);
    // Other planners in between advance OMPL's process-wide seed generator.
    let _ = run(7);
    let b = run(42);
    assert_eq!(a, b, "same seed, same path");
    assert_ne!(a, run(43), "another seed gives another path (else this test could not fail)");

    // set_seed restarts the stream; without it a second solve continues it.
    let mut p = create("RRTConnect", "", 42).unwrap();
    let mut space = BoxSpace::boxes_7d();
    let first = solve(p.as_mut(), &mut space, &term).path;
    let second = solve(p.as_mut(), &mut space, &term).path;
    p.set_seed(42);
    let third = solve(p.as_mut(), &mut space, &term).path;
    assert_eq!(first, a);
    assert_ne!(first, second);
    assert_eq!(first, third);
}

#[test]
fn seeded_variants_are_reproducible() {
    if !ompl_or_skip("seeded_variants_are_reproducible") {
        return;
    }
    let term = Termination::with_time(Duration::from_secs(20));
    let reproducible: Vec<&str> = VARIANTS.iter().copied().filter(|v| metatamp_ompl::is_reproducible(v)).collect();
    assert!(reproducible.len() >= VARIANTS.len() - 2, "only the PRM family depends on timing");
    for v in reproducible {
        for space in [BoxSpace::walls_2d(), BoxSpace::boxes_7d()] {
            let run = |seed: u64| {
                let mut space = space.clone();
                let out = solve(create(v, "", seed).unwrap().as_mut(), &mut space, &term);
                assert_exact_and_valid(v, &out, &space);
                out.path
            };
            let a = run(9);
            // Other planners in between draw from OMPL's process-wide seed
            // generator (PRM even from a helper thread).
            let _ = run(10);
            let mut other = space.clone();
            let _ = solve(create("PRM", "", 10).unwrap().as_mut(), &mut other, &term);
            assert_eq!(a, run(9), "{v} in {}-D: same seed, same path", space.lower.len());
        }
    }
}

#[test]
fn unknown_variant_or_parameter_lists_what_exists() {
    if !ompl_or_skip("unknown_variant_or_parameter_lists_what_exists") {
        return;
    }
    let e = create("RRTFoo", "", 1).err().unwrap();
    for v in VARIANTS {
        assert!(e.contains(v), "the error lists {v}: {e}");
    }
    let e = create("rrtconnect", "", 1).err().unwrap();
    assert!(e.contains("did you mean `RRTConnect`"), "{e}");

    let e = create("RRTConnect", "rnage=0.3", 1).err().unwrap();
    assert!(e.contains("unknown parameter `rnage`"), "{e}");
    assert!(e.contains("range"), "lists OMPL's parameters: {e}");
    assert!(e.contains("simplify"), "lists the plugin's parameters: {e}");
    let e = create("RRT", "goal_bias=lots", 1).err().unwrap();
    assert!(e.contains("goal_bias") && e.contains("lots"), "{e}");
    let e = create("RRT", "simplify=perhaps", 1).err().unwrap();
    assert!(e.contains("simplify") && e.contains("perhaps"), "{e}");

    // Known parameters are accepted and planning still works.
    let mut p = create("RRT", "range=0.3,goal_bias=0.1,simplify=true", 1).unwrap();
    let mut space = BoxSpace::walls_2d();
    let out = solve(p.as_mut(), &mut space, &Termination::with_time(Duration::from_secs(10)));
    assert_exact_and_valid("RRT with parameters", &out, &space);
    // Empty variant: the default.
    assert!(create("", "range=0.2", 1).is_ok());
}

#[test]
fn range_parameter_changes_the_search() {
    if !ompl_or_skip("range_parameter_changes_the_search") {
        return;
    }
    let term = Termination::with_time(Duration::from_secs(10));
    let mut space = BoxSpace::walls_2d();
    let short = solve(create("RRTConnect", "range=0.02", 4).unwrap().as_mut(), &mut space, &term);
    let long = solve(create("RRTConnect", "range=0.5", 4).unwrap().as_mut(), &mut space, &term);
    assert_exact_and_valid("short range", &short, &space);
    assert_exact_and_valid("long range", &long, &space);
    let longest_edge = |o: &SolveOutcome| {
        (1..o.path.len()).map(|i| metatamp_plugin_api::distance(o.path.state(i - 1), o.path.state(i))).fold(0.0, f64::max)
    };
    assert!(longest_edge(&short) <= 0.02 + 1e-9, "range bounds the edges: {}", longest_edge(&short));
    assert!(longest_edge(&long) > 0.02);
}

#[test]
fn a_panicking_validity_checker_is_a_crash_not_an_abort() {
    if !ompl_or_skip("a_panicking_validity_checker_is_a_crash_not_an_abort") {
        return;
    }
    let term = Termination::with_time(Duration::from_secs(10));
    for v in VARIANTS {
        // Call 1 is the start check, 2 the goal check, later ones inside OMPL;
        // the goal is unreachable so every call number is reached.
        for panic_at in [1, 2, 3, 500] {
            let mut p = create(v, "", 1).unwrap();
            let mut space = BoxSpace::enclosed_goal_2d();
            space.panic_at_call = Some(panic_at);
            let out = solve(p.as_mut(), &mut space, &term);
            assert_eq!(out.status, PlannerStatus::Crash, "{v}, panic at call {panic_at}");
            let msg = out.message.unwrap_or_default();
            assert!(msg.contains("synthetic validity checker failure"), "{v}: {msg}");
            // The planner survives and solves the next query.
            let mut space = BoxSpace::boxes_7d();
            let out = solve(p.as_mut(), &mut space, &term);
            assert_exact_and_valid(&format!("{v} after a crash"), &out, &space);
        }
    }
    // Directly through the Rust type (no vtable): same outcome.
    let mut p = metatamp_ompl::create_planner("RRTConnect", &Default::default(), 1).unwrap();
    let mut space = BoxSpace::enclosed_goal_2d();
    space.panic_at_call = Some(300);
    let out = solve(p.as_mut(), &mut space, &term);
    assert_eq!(out.status, PlannerStatus::Crash);
    assert!(out.message.unwrap_or_default().contains("synthetic validity checker failure"));
}

#[test]
fn the_stop_flag_ends_a_solve() {
    if !ompl_or_skip("the_stop_flag_ends_a_solve") {
        return;
    }
    let stop = AtomicBool::new(false);
    for v in ["RRTConnect", "PRM", "KPIECE1"] {
        stop.store(false, Ordering::Relaxed);
        let mut p = create(v, "", 1).unwrap();
        let mut space = BoxSpace::enclosed_goal_2d();
        let term = Termination::with_time(Duration::from_secs(30)).with_stop(&stop);
        let t = std::time::Instant::now();
        let out = std::thread::scope(|s| {
            s.spawn(|| {
                std::thread::sleep(Duration::from_millis(100));
                stop.store(true, Ordering::Relaxed);
            });
            solve(p.as_mut(), &mut space, &term)
        });
        assert_eq!(out.status, PlannerStatus::Stopped, "{v}: {:?}", out.message);
        assert!(t.elapsed() < Duration::from_secs(5), "{v}: stopped promptly ({:?})", t.elapsed());
    }
}

#[test]
fn approximate_is_never_reported_as_success() {
    if !ompl_or_skip("approximate_is_never_reported_as_success") {
        return;
    }
    // RRT (single tree) returns OMPL's APPROXIMATE on timeout; the plugin
    // must turn it into a failure status with no path.
    let mut p = create("RRT", "", 2).unwrap();
    let mut space = BoxSpace::enclosed_goal_2d();
    let out = solve(p.as_mut(), &mut space, &Termination::with_time(Duration::from_millis(100)));
    assert_eq!(out.status, PlannerStatus::Timeout);
    assert!(!out.status.is_solved());
    assert!(out.path.is_empty());
}

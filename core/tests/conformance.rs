//! The planner conformance suite against the rrt-connect plugin, loaded as a
//! dynamic library through `metatamp::plugin` (not linked as a Rust crate).
//! `cargo test -p metatamp-core` builds the cdylib (a dev-dependency) into
//! `target/<profile>/deps/`, next to this test binary, where the loader looks.

use metatamp_conformance::{format_results, run_conformance};
use metatamp::plugin::{find_planner_plugin, open_planner};
use metatamp_plugin_api::PlannerParams;

#[test]
fn rrt_connect_plugin_passes_the_conformance_suite() {
    let plugin = find_planner_plugin("rrt-connect", &[]).unwrap_or_else(|e| panic!("{e}"));
    let make = |seed: u64| plugin.create_planner("", &PlannerParams::default(), seed).unwrap_or_else(|e| panic!("{e}"));
    let results = run_conformance(&make);
    let table = format_results(&results);
    println!("{table}");
    assert!(results.len() >= 12, "{table}");
    assert!(results.iter().all(|r| r.passed), "conformance failures:\n{table}");
}

#[test]
fn rrt_connect_without_shortcutting_also_conforms() {
    let params = PlannerParams::parse("shortcut=false,range=0.5").unwrap();
    let make = |seed: u64| open_planner("rrt-connect:RRTConnect", &params, seed, &[]).unwrap_or_else(|e| panic!("{e}"));
    let results = run_conformance(&make);
    let table = format_results(&results);
    println!("{table}");
    assert!(results.iter().all(|r| r.passed), "conformance failures:\n{table}");
}

#[test]
fn the_suite_catches_a_planner_that_skips_edge_checks() {
    // An in-process planner that returns the straight line without checking it:
    // the suite must fail it, or the suite tests nothing.
    struct Liar;
    impl metatamp_plugin_api::MotionPlanner for Liar {
        fn plan(
            &mut self,
            si: &mut dyn metatamp_plugin_api::SpaceInformation,
            p: &metatamp_plugin_api::PlanningProblem<'_>,
            _t: &metatamp_plugin_api::Termination<'_>,
        ) -> metatamp_plugin_api::SolveOutcome {
            let mut o = metatamp_plugin_api::SolveOutcome::failed(metatamp_plugin_api::PlannerStatus::Exact, si.dimension());
            o.path.push(p.start);
            o.path.push(p.goal);
            o
        }
        fn set_seed(&mut self, _seed: u64) {}
    }
    let results = run_conformance(&|_| Box::new(Liar));
    let failed: Vec<&str> = results.iter().filter(|r| !r.passed).map(|r| r.name).collect();
    for name in ["feasible_2d_narrow_gap", "feasible_7d_joint_boxes", "unreachable_goal_not_exact", "stop_flag_preset"] {
        assert!(failed.contains(&name), "{name} did not fail for a lying planner:\n{}", format_results(&results));
    }
    // The ends are checked once for every planner, before it plans
    // (`MotionPlanner::solve` → `check_query`): even this planner, which
    // checks nothing, reports an invalid start, goal or a panicking checker
    // at the start as such.
    for name in ["invalid_start_in_wall", "invalid_goal_in_wall", "invalid_start_out_of_bounds", "panicking_checker_at_start"] {
        assert!(!failed.contains(&name), "{name} failed for a planner that does not check ends:\n{}", format_results(&results));
    }
}

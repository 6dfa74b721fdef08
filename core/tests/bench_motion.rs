//! `bench motion` as a library call against the rrt-connect plugin, loaded as
//! a dynamic library (built into `target/<profile>/deps/` as a dev-dependency).
//! Structure only: classes, statuses, re-validation, determinism, JSON keys;
//! no timing assertions (benchmarks are not timed tests).

use metatamp::bench::*;
use metatamp::plugin::open_planner;
use metatamp_plugin_api::{MotionPlanner, Path, PlannerParams};
use metatamp_world::SeededRng;
use metatamp_world::motion::MotionCheck;
use rand::{RngExt, SeedableRng};

fn cfg(queries: usize, seed: u64) -> BenchConfig {
    BenchConfig { queries, seed, time_limit_s: 0.3, resolution: 0.02, micro_samples: 1000, ..BenchConfig::default() }
}

fn planner(params: &str, seed: u64) -> Box<dyn MotionPlanner> {
    open_planner("rrt-connect", &PlannerParams::parse(params).unwrap(), seed, &[]).unwrap_or_else(|e| panic!("{e}"))
}

fn planners() -> Vec<(String, Box<dyn MotionPlanner>)> {
    vec![("rrt-connect".into(), planner("", 1)), ("rrt-connect[shortcut=false]".into(), planner("shortcut=false", 1))]
}

#[test]
fn the_cage_band_is_invalid_everywhere_and_both_sides_have_valid_configurations() {
    let (mut caged, _) = bench_checker(BenchScene::Caged).unwrap();
    let robot = caged.robot().clone();
    let (lo, hi) = (robot.lower_limits().to_vec(), robot.upper_limits().to_vec());
    let mut rng = SeededRng::seed_from_u64(7);
    let mut q = vec![0.0; lo.len()];
    for _ in 0..20_000 {
        for j in 0..q.len() {
            q[j] = rng.random_range(lo[j]..=hi[j]);
        }
        q[1] = rng.random_range(CAGE_SHOULDER_ANGLE - CAGE_BAND..=CAGE_SHOULDER_ANGLE + CAGE_BAND);
        assert!(!caged.is_valid(&q), "q = {q:?} in the cage band is valid: the disconnected construction is broken");
    }
    // The ring must not make everything invalid: home is valid (below it).
    assert!(caged.is_valid(&robot.home()));
    assert!(robot.home()[1] < CAGE_SHOULDER_ANGLE - CAGE_BAND);
}

#[test]
fn a_straight_line_across_the_cage_fails_revalidation() {
    let set = generate_queries(&cfg(10, 3)).unwrap();
    let q = set.queries.iter().find(|q| q.class == QueryClass::Disconnected).expect("10 queries include a disconnected one");
    let goal = q.goal.as_ref().unwrap();
    let (mut caged, _) = bench_checker(BenchScene::Caged).unwrap();
    assert!(caged.is_valid(&q.start) && caged.is_valid(goal), "both ends of a disconnected query are valid");
    let mut path = Path::new(q.start.len());
    path.push(&q.start);
    path.push(goal);
    let why = revalidate(&mut caged, &path, &q.start, goal, MotionCheck::Discrete { resolution: 0.005 });
    assert!(why.is_some(), "a path from below the cage to above it cannot be valid");
    // A path that does not end at the goal is refused even if collision-free.
    let mut stay = Path::new(q.start.len());
    stay.push(&q.start);
    assert_eq!(revalidate(&mut caged, &stay, &q.start, goal, MotionCheck::Discrete { resolution: 0.005 }).as_deref(), Some("the path does not end at the goal"));
}

#[test]
fn queries_are_seeded_and_classified() {
    let a = generate_queries(&cfg(12, 5)).unwrap();
    let b = generate_queries(&cfg(12, 5)).unwrap();
    let c = generate_queries(&cfg(12, 6)).unwrap();
    assert_eq!(a.queries, b.queries, "same seed, same queries");
    assert_ne!(a.queries, c.queries, "another seed, other queries");
    assert_eq!(a.queries.len(), 12);
    let (mut plain, _) = bench_checker(BenchScene::Tabletop).unwrap();
    for q in &a.queries {
        assert_eq!(q.class, QueryClass::of_index(q.index));
        assert!(plain.is_valid(&q.start) || q.scene == BenchScene::Caged);
        match q.class {
            QueryClass::Feasible => assert!(plain.is_valid(q.goal.as_ref().unwrap())),
            QueryClass::InvalidGoal => assert!(!plain.is_valid(q.goal.as_ref().unwrap()), "{}", q.goal_target),
            QueryClass::Unreachable => assert!(q.goal.is_none(), "IK reached {}", q.goal_target),
            QueryClass::Disconnected => {
                assert_eq!(q.scene, BenchScene::Caged);
                assert!(q.start[1].abs() < CAGE_SHOULDER_ANGLE - CAGE_BAND);
                assert!(q.goal.as_ref().unwrap()[1] > CAGE_SHOULDER_ANGLE + CAGE_BAND);
            }
        }
    }
    assert_eq!(a.unreachable_ik_failures, a.unreachable_ik_calls);
    assert!(a.unreachable_ik_calls >= 1);
}

#[test]
fn bench_runs_planners_in_alternation_and_every_success_revalidates() {
    let config = cfg(10, 11);
    let mut ps = planners();
    let done = std::cell::Cell::new(0);
    let report = run_motion_bench(&config, &mut ps, &|k, n| {
        assert_eq!(n, 10);
        done.set(k);
    })
    .unwrap();
    assert_eq!(done.get(), 10, "progress reaches the end");
    println!("{}", format_report(&report));

    // Alternation: each planned query appears once per planner and motion
    // check, in planner order, each planner under every check in turn.
    use metatamp_tamp::search::MotionCheckKind::{Certified, Discrete};
    for four in report.runs.chunks(4) {
        assert!(four.iter().all(|r| r.query == four[0].query));
        let order: Vec<(&str, _)> = four.iter().map(|r| (r.planner.as_str(), r.check)).collect();
        assert_eq!(order, [("rrt-connect", Certified), ("rrt-connect", Discrete), ("rrt-connect[shortcut=false]", Certified), ("rrt-connect[shortcut=false]", Discrete)]);
    }
    let planned = report.queries.queries.iter().filter(|q| q.class != QueryClass::Unreachable).count();
    assert_eq!(report.runs.len(), 4 * planned);

    // Certified paths never fail either re-validation; a discrete one may
    // (a graze between its states) and then is not a success.
    for r in &report.runs {
        if r.check == Certified {
            assert!(r.revalidation_error.is_none() && r.dense_error.is_none(), "query {} {}: {:?} {:?}", r.query, r.planner, r.revalidation_error, r.dense_error);
        }
        if r.status == "exact" {
            assert!(r.dense_states > 0, "query {}: no dense re-validation", r.query);
        }
        assert_eq!(r.success, r.status == "exact" && r.revalidation_error.is_none() && r.dense_error.is_none());
        match r.class {
            QueryClass::InvalidGoal => assert_eq!(r.status, "invalid goal", "query {}", r.query),
            QueryClass::Disconnected => assert!(!r.success && r.status != "exact", "query {}: {}", r.query, r.status),
            _ => {}
        }
    }
    for s in report.summaries.iter().filter(|s| s.check == Certified) {
        assert_eq!(s.revalidation_failures + s.dense_failures, 0);
        if s.class == QueryClass::Feasible {
            assert!(s.success_rate >= 0.8, "{}: feasible success {}", s.planner, s.success_rate);
        } else {
            assert_eq!(s.successes, 0);
        }
    }
    let m = &report.micro;
    assert_eq!(m.samples, 1000);
    assert!(m.ik_success_rate >= 0.95, "IK success on reachable targets {}", m.ik_success_rate);
    assert!(m.collision_valid_fraction > 0.0 && m.collision_valid_fraction < 1.0);
}

#[test]
fn same_seed_gives_the_same_per_query_statuses() {
    // A generous limit: only the disconnected queries may time out, so the
    // statuses do not depend on machine load.
    let config = BenchConfig { time_limit_s: 1.0, ..cfg(10, 21) };
    let set = generate_queries(&config).unwrap();
    let statuses = || -> Vec<(usize, String, String)> {
        let mut ps = planners();
        run_queries(&config, &set, &mut ps, &|_, _| {}).unwrap().into_iter().map(|r| (r.query, r.planner, r.status)).collect()
    };
    assert_eq!(statuses(), statuses());
}

#[test]
fn json_round_trip_has_the_documented_keys() {
    let mut ps = vec![("rrt-connect".to_string(), planner("", 2))];
    let report = run_motion_bench(&cfg(5, 2), &mut ps, &|_, _| {}).unwrap();
    let text = serde_json::to_string_pretty(&report).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for k in ["config", "planners", "queries", "runs", "summaries", "micro", "disconnected_construction"] {
        assert!(v.get(k).is_some(), "missing key {k}");
    }
    for k in ["fk_median_us", "collision_median_us", "ik_median_us", "ik_success_rate"] {
        assert!(v["micro"].get(k).is_some(), "missing micro key {k}");
    }
    for k in ["planner", "class", "success_rate", "median_ms", "p90_ms", "mean_validity_checks", "statuses", "revalidation_failures"] {
        assert!(v["summaries"][0].get(k).is_some(), "missing summary key {k}");
    }
    let back: MotionBenchReport = serde_json::from_str(&text).unwrap();
    assert_eq!(back.queries.queries.len(), report.queries.queries.len());
    assert_eq!(back.runs.iter().map(|r| &r.status).collect::<Vec<_>>(), report.runs.iter().map(|r| &r.status).collect::<Vec<_>>());
    assert_eq!(back.planners, report.planners);
}

#[test]
fn bad_settings_are_refused_with_the_setting_named() {
    let mut c = cfg(0, 0);
    assert!(matches!(c.validate(), Err(BenchError::BadConfig { what: "queries", .. })));
    c.queries = 3;
    c.resolution = 0.5;
    let e = c.validate().unwrap_err();
    assert!(e.to_string().contains("resolution"), "{e}");
    c.resolution = 0.02;
    c.time_limit_s = f64::NAN;
    assert!(matches!(c.validate(), Err(BenchError::BadConfig { what: "time-limit", .. })));
    assert!(matches!(run_motion_bench(&cfg(3, 0), &mut [], &|_, _| {}), Err(BenchError::NoPlanners)));
}

/// The plugin adapter checks a query's ends once, by the space's end check,
/// before the planner runs: under the certified check a goal (or start) that
/// is not in contact but closer to it than the tolerance is refused at once,
/// naming the bodies, where the planner would otherwise search until its
/// limit for a motion no certified check accepts; under the discrete check
/// the same query is planned.
#[test]
fn the_adapter_refuses_ends_within_the_certified_tolerance_before_planning() {
    use metatamp_plugin_api::{PlannerStatus, PlanningProblem, Termination};
    use metatamp_world::collision::CollisionChecker;
    use metatamp_world::geometry::Iso3;
    use metatamp_world::motion::ArmSpace;
    use metatamp_world::scene::{Scene, Table};
    let robot = Scene::tabletop(vec![]).robot.clone();
    let goal = robot.home();
    let mut start = goal.clone();
    start[0] -= 0.4;
    // A post under the left finger's tip at the goal, 0.04 mm below it
    // (bisection on its height; the tolerance is 0.1 mm).
    let l = robot.link_index("gripper_finger_left").unwrap();
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    robot.link_poses(&goal, &mut poses);
    let tip = (poses[l] * nalgebra::Point3::new(0.0, 0.0, 0.068)).coords;
    let scene_at = |z: f64| {
        let mut s = Scene::tabletop(vec![]);
        s.tables.push(Table { name: "post".into(), pose: Iso3::translation(tip.x, tip.y, z), half_extents: [0.01, 0.01], height: 0.01 });
        s
    };
    let (mut lo, mut hi) = (tip.z - 0.1, tip.z + 0.005);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if CollisionChecker::new(&scene_at(mid)).unwrap().min_distance_to_obstacles(&goal) > 4e-5 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let mut c = CollisionChecker::new(&scene_at(lo)).unwrap();
    assert!(c.is_valid(&goal) && c.is_valid(&start));
    let term = Termination::with_time(std::time::Duration::from_secs(5));
    let mut p = planner("", 3);
    let t0 = std::time::Instant::now();
    let out = p.solve(&mut ArmSpace::new(&mut c), &PlanningProblem { start: &start, goal: &goal }, &term);
    assert_eq!(out.status, PlannerStatus::InvalidGoal, "{:?}", out.message);
    let msg = out.message.unwrap_or_default();
    assert!(msg.contains("the goal is not valid") && msg.contains("post") && msg.contains("tolerance"), "{msg}");
    assert!(t0.elapsed().as_secs_f64() < 1.0, "refused after {:?}", t0.elapsed());
    let out = p.solve(&mut ArmSpace::new(&mut c), &PlanningProblem { start: &goal, goal: &start }, &term);
    assert_eq!(out.status, PlannerStatus::InvalidStart, "{:?}", out.message);
    p.clear();
    let discrete = MotionCheck::Discrete { resolution: 0.02 };
    let out = p.solve(&mut ArmSpace::new(&mut c).with_motion_check(discrete), &PlanningProblem { start: &start, goal: &goal }, &term);
    assert_eq!(out.status, PlannerStatus::Exact, "{:?}", out.message);
}

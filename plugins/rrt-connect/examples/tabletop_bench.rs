//! Solve-time benchmark of RRT-Connect on the tabletop arm (iiwa14 + gripper,
//! tables and three objects), through the world crate's `ArmSpace`.
//! Seeded random valid start/goal pairs; prints a table, asserts nothing.
//!
//! `cargo run --release -p metatamp-rrt-connect --example tabletop_bench [-- QUERIES [PARAMS]]`

use std::time::{Duration, Instant};

use metatamp_plugin_api::{MotionPlanner, PlannerParams, PlannerStatus, PlanningProblem, SpaceInformation, Termination};
use metatamp_rrt_connect::RrtConnect;
use metatamp_world::SeededRng;
use metatamp_world::collision::CollisionChecker;
use metatamp_world::motion::{ArmSpace, random_valid_config, validate_path};
use metatamp_world::scene::{ObjectKind, Scene, SceneObject};
use rand::SeedableRng;

fn main() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let queries: usize = args.next().map(|s| s.parse().map_err(|_| format!("bad query count `{s}`"))).transpose()?.unwrap_or(200);
    let params = PlannerParams::parse(&args.next().unwrap_or_default())?;
    let scene = Scene::tabletop(vec![
        SceneObject { name: "cylinder_1".into(), kind: ObjectKind::Cylinder { radius: 0.03, height: 0.15 } },
        SceneObject { name: "bowl_2".into(), kind: ObjectKind::Bowl { radius: 0.08, height: 0.06, thickness: 0.01 } },
        SceneObject { name: "cylinder_3".into(), kind: ObjectKind::Cylinder { radius: 0.04, height: 0.2 } },
    ]);
    let mut checker = CollisionChecker::new(&scene).map_err(|e| e.to_string())?;
    checker.set_state(&scene.initial_state());
    let mut rng = SeededRng::seed_from_u64(2026);
    // Random valid pairs are mostly joined by a free straight line; keep
    // drawing until `queries` pairs whose straight line is blocked are found,
    // plus the free ones met on the way (capped at `queries`).
    let (mut pairs, mut free) = (Vec::new(), 0usize);
    for _ in 0..queries * 200 {
        if pairs.len() - free.min(pairs.len()) >= queries {
            break;
        }
        let (Some(s), Some(g)) = (random_valid_config(&mut checker, &mut rng), random_valid_config(&mut checker, &mut rng)) else {
            continue;
        };
        let blocked = !ArmSpace::new(&mut checker).check_motion(&s, &g);
        if blocked {
            pairs.push((s, g));
        } else if free < queries {
            free += 1;
            pairs.push((s, g));
        }
    }

    let mut planner = RrtConnect::from_params(&params, 0)?;
    let term = Termination { time_limit: Some(Duration::from_secs(5)), max_restarts: Some(4), ..Termination::default() };
    let (mut times, mut trivial_times) = (Vec::new(), Vec::new());
    let (mut exact, mut invalid_paths, mut checks) = (0usize, 0usize, 0u64);
    let (mut length_blocked, mut states_blocked) = (0.0f64, 0usize);
    let mut statuses = std::collections::BTreeMap::<&str, usize>::new();
    for (i, (s, g)) in pairs.iter().enumerate() {
        planner.set_seed(i as u64);
        let mut space = ArmSpace::new(&mut checker);
        let trivial = space.check_motion(s, g);
        let before = space.checks();
        let t = Instant::now();
        let out = planner.solve(&mut space, &PlanningProblem { start: s, goal: g }, &term);
        let dt = t.elapsed().as_secs_f64() * 1e3;
        checks += space.checks() - before;
        *statuses.entry(out.status.as_str()).or_default() += 1;
        if out.status == PlannerStatus::Exact {
            exact += 1;
            if trivial {
                trivial_times.push(dt)
            } else {
                times.push(dt);
                length_blocked += out.path.length();
                states_blocked += out.path.len();
            }
            if validate_path(&mut checker, &out.path, metatamp_world::motion::MotionCheck::Discrete { resolution: 0.002 }).is_err() {
                invalid_paths += 1;
            }
        }
    }
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * p).round() as usize] }
    };
    println!("queries {}  exact {exact}  statuses {statuses:?}", pairs.len());
    println!("paths failing re-validation at 0.002 rad: {invalid_paths}");
    println!("mean state checks per query: {:.0}", checks as f64 / pairs.len().max(1) as f64);
    let nb = times.len().max(1) as f64;
    println!(
        "needs search: mean path length {:.2} rad, mean {:.1} states",
        length_blocked / nb,
        states_blocked as f64 / nb
    );
    for (label, v) in [("straight line free", &mut trivial_times), ("needs search", &mut times)] {
        let n = v.len();
        println!(
            "{label:<20} n={n:<4} median {:.2} ms  p90 {:.2} ms  max {:.2} ms",
            pct(v, 0.5),
            pct(v, 0.9),
            pct(v, 1.0)
        );
    }
    Ok(())
}

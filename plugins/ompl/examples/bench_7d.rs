//! Solve-time table for the OMPL plugin on the tests' synthetic spaces (and
//! the core conformance suite's 7-D joint box),
//! through the C vtable as the core calls it. A benchmark, not a test:
//! `cargo run -p metatamp-ompl --example bench_7d [--release] [-- RUNS [VARIANT...]]`.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use common::{BoxSpace, create};
use metatamp_plugin_api::{PlannerStatus, PlanningProblem, Termination};

fn main() {
    let mut args = std::env::args().skip(1);
    let runs: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(100);
    let mut variants: Vec<String> = args.collect();
    if variants.is_empty() {
        variants = vec!["RRTConnect".into()];
    }
    if !metatamp_ompl::BUILT_WITH_OMPL {
        eprintln!("metatamp-ompl was built without OMPL: {}", metatamp_ompl::BUILD_NOTE);
        std::process::exit(1);
    }
    let term = Termination::with_time(Duration::from_secs(10));
    println!(
        "{:<12} {:<9} {:>5} {:>6} {:>10} {:>10} {:>10} {:>8} {:>7} {:>13}",
        "variant", "space", "runs", "exact", "median", "p90", "max", "states", "checks", "median reuse"
    );
    for v in &variants {
        for (name, space) in [("walls_2d", BoxSpace::walls_2d()), ("boxes_7d", BoxSpace::boxes_7d())] {
            let mut times = Vec::with_capacity(runs);
            let mut exact = 0;
            let mut states = 0usize;
            let mut checks = 0u64;
            // One planner per run (fresh seed), as the TAMP search uses them.
            for seed in 0..runs as u64 {
                let mut p = create(v, "", seed).unwrap_or_else(|e| panic!("{e}"));
                let mut s = space.clone();
                let (a, b) = (s.start.clone(), s.goal.clone());
                let t = Instant::now();
                let out = p.solve(&mut s, &PlanningProblem { start: &a, goal: &b }, &term);
                times.push(t.elapsed());
                if out.status == PlannerStatus::Exact {
                    exact += 1;
                    states += out.path.len();
                }
                checks += s.calls;
            }
            // One planner for all runs (its seed stream continues), to show
            // the cost of building OMPL's objects on a fresh planner.
            let mut reused = Vec::with_capacity(runs);
            let mut p = create(v, "", 0).unwrap_or_else(|e| panic!("{e}"));
            for _ in 0..runs {
                let mut s = space.clone();
                let (a, b) = (s.start.clone(), s.goal.clone());
                let t = Instant::now();
                let _ = p.solve(&mut s, &PlanningProblem { start: &a, goal: &b }, &term);
                reused.push(t.elapsed());
            }
            reused.sort();
            times.sort();
            let q = |f: f64| times[((times.len() - 1) as f64 * f).round() as usize];
            println!(
                "{:<12} {:<9} {:>5} {:>6} {:>10.3?} {:>10.3?} {:>10.3?} {:>8.1} {:>7} {:>13.3?}",
                v,
                name,
                runs,
                exact,
                q(0.5),
                q(0.9),
                q(1.0),
                states as f64 / exact.max(1) as f64,
                checks / runs as u64,
                reused[runs / 2]
            );
        }
        // The core conformance suite's 7-D joint box ([-pi, pi]^7, exact
        // segment checks): a harder query than boxes_7d.
        let mut times = Vec::with_capacity(runs);
        let mut exact = 0;
        for seed in 0..runs as u64 {
            let mut p = create(v, "", seed).unwrap_or_else(|e| panic!("{e}"));
            let mut w = metatamp_conformance::BoxWorld::joint_space_7d();
            let (a, b) = (metatamp_conformance::START_7D, metatamp_conformance::GOAL_7D);
            let t = Instant::now();
            let out = p.solve(&mut w, &PlanningProblem { start: &a, goal: &b }, &term);
            times.push(t.elapsed());
            exact += usize::from(out.status == PlannerStatus::Exact);
        }
        times.sort();
        let q = |f: f64| times[((times.len() - 1) as f64 * f).round() as usize];
        println!("{:<12} {:<9} {:>5} {:>6} {:>10.3?} {:>10.3?} {:>10.3?}", v, "joint_7d", runs, exact, q(0.5), q(0.9), q(1.0));
    }
}

//! Times the plan generator on the tabletop pick-and-place domain: first plan and
//! ten plans for 3, 5 and 7 items (3 items have only 3! = 6 plans). Times include
//! grounding inside `PlanGenerator::new`. A measurement, not a test:
//! `cargo run -p metatamp-symbolic --example tabletop_timing [--release]`.

use std::time::Instant;

use metatamp_symbolic::fixtures::{tabletop_domain, tabletop_problem};
use metatamp_symbolic::{EnumerationConfig, GeneratorConfig, PlanGenerator, FfStats, ground};

fn main() {
    println!(
        "{:>9} {:>5} {:>6} {:>7} {:>10} {:>12} {:>10} {:>12} {:>12}",
        "mode",
        "items",
        "facts",
        "actions",
        "ground",
        "new+plan 1",
        "steps",
        "plans 1..10",
        "expanded/plans"
    );
    for (mode, diversify) in [("plain", false), ("diversify", true)] {
        for n in [3, 5, 7] {
            let (domain, problem) = (tabletop_domain(), tabletop_problem(n));
            let t = Instant::now();
            let task = ground(&domain, &problem).expect("fixture grounds");
            let t_ground = t.elapsed();
            let t = Instant::now();
            let config = GeneratorConfig {
                enumeration: EnumerationConfig {
                    diversify_first_step: diversify,
                    ..EnumerationConfig::default()
                },
                ..GeneratorConfig::default()
            };
            let mut g = PlanGenerator::new(domain, problem, config).expect("fixture grounds");
            let first = g.next_plan().expect("solvable");
            let t_first = t.elapsed();
            let mut plans = 1;
            while plans < 10 && g.next_plan().is_some() {
                plans += 1;
            }
            let t_ten = t.elapsed();
            let s: &FfStats = g.total_stats();
            println!(
                "{:>9} {:>5} {:>6} {:>7} {:>10.3?} {:>12.3?} {:>10} {:>12.3?} {:>12}",
                mode,
                n,
                task.num_facts(),
                task.num_actions(),
                t_ground,
                t_first,
                first.len(),
                t_ten,
                format!("{}/{}", s.expanded, plans)
            );
        }
    }
}

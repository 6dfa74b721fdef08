//! Classic benchmarks: gripper and blocksworld are solved with short plans.

mod common;

use common::assert_valid;
use metatamp_symbolic::fixtures::{gripper, sussman};
use metatamp_symbolic::{EnumerationConfig, GeneratorConfig, GeneratorStatus, PlanGenerator};

#[test]
fn gripper_four_balls() {
    let (domain, problem) = gripper(4);
    let mut g = PlanGenerator::new(domain, problem, GeneratorConfig::default()).unwrap();
    let plan = g.next_plan().unwrap();
    assert_valid(g.domain(), g.problem(), &plan);
    assert!(
        plan.len() <= 13,
        "FF plan too long: {} steps: {plan}",
        plan.len()
    );
    // The enumeration finds the optimum (11) among the next plans, and no plan is
    // shorter than the optimum.
    let mut best = plan.len();
    for i in 0..5 {
        let p = g
            .next_plan()
            .unwrap_or_else(|| panic!("plan {i}: {:?} {:?}", g.status(), g.last_stats()));
        assert_valid(g.domain(), g.problem(), &p);
        assert!(p.len() >= 11);
        best = best.min(p.len());
    }
    assert_eq!(best, 11);
}

#[test]
fn sussman_anomaly() {
    let (domain, problem) = sussman();
    let mut g =
        PlanGenerator::new(domain.clone(), problem.clone(), GeneratorConfig::default()).unwrap();
    let plan = g.next_plan().unwrap();
    assert_valid(g.domain(), g.problem(), &plan);
    assert!(plan.len() <= 8, "{plan}");

    let config = GeneratorConfig {
        first_plan_by_ff: false,
        ..GeneratorConfig::default()
    };
    let mut g = PlanGenerator::new(domain, problem, config).unwrap();
    let plan = g.next_plan().unwrap();
    assert_valid(g.domain(), g.problem(), &plan);
    assert_eq!(plan.len(), 6, "{plan}");
    // Detour-free enumeration keeps only shortest paths to each goal state, and
    // this problem has one goal state and one shortest plan.
    assert!(g.next_plan().is_none());
    assert_eq!(*g.status(), GeneratorStatus::Exhausted);

    // The 3-block state graph is a tree (every move is undone only by its inverse),
    // so even without pruning there is exactly one simple plan.
    let config = GeneratorConfig {
        first_plan_by_ff: false,
        enumeration: EnumerationConfig {
            prune_dominated: false,
            ..EnumerationConfig::default()
        },
        ..GeneratorConfig::default()
    };
    let mut g = PlanGenerator::new(g.domain().clone(), g.problem().clone(), config).unwrap();
    assert_eq!(g.next_plan().map(|p| p.len()), Some(6));
    assert!(g.next_plan().is_none());
    assert_eq!(*g.status(), GeneratorStatus::Exhausted);
}

#[test]
fn gripper_two_balls_has_eight_shortest_plans() {
    // 2 pick orders x 2 gripper assignments x 2 drop orders, all of length 5.
    let (domain, problem) = gripper(2);
    let mut g = PlanGenerator::new(domain, problem, GeneratorConfig::default()).unwrap();
    let mut seen = std::collections::HashSet::new();
    while let Some(p) = g.next_plan() {
        assert_valid(g.domain(), g.problem(), &p);
        assert_eq!(p.len(), 5, "{p}");
        assert!(seen.insert(p.to_string()));
    }
    assert_eq!(seen.len(), 8);
    assert_eq!(*g.status(), GeneratorStatus::Exhausted);
}

#[test]
fn without_pruning_detours_follow_the_shortest_plans() {
    let (domain, problem) = gripper(2);
    let config = GeneratorConfig {
        enumeration: EnumerationConfig {
            prune_dominated: false,
            ..EnumerationConfig::default()
        },
        ..GeneratorConfig::default()
    };
    let mut g = PlanGenerator::new(domain, problem, config).unwrap();
    let mut seen = std::collections::HashSet::new();
    let mut lengths = Vec::new();
    for i in 0..20 {
        let p = g
            .next_plan()
            .unwrap_or_else(|| panic!("plan {i}: {:?}", g.status()));
        assert_valid(g.domain(), g.problem(), &p);
        assert!(seen.insert(p.to_string()), "duplicate {p}");
        lengths.push(p.len());
    }
    assert!(lengths.iter().all(|&l| l >= 5), "{lengths:?}");
    assert_eq!(
        lengths.iter().filter(|&&l| l == 5).count(),
        8,
        "{lengths:?}"
    );
    assert!(
        lengths[..8].iter().all(|&l| l == 5),
        "shortest first: {lengths:?}"
    );
}

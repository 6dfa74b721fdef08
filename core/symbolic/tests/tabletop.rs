//! Tabletop pick-and-place (the paper's experimental domain, symbolic part): plans are
//! valid and shortest, the generator yields distinct plans, and infeasibility fluents
//! added by the TAMP layer change the plan.

mod common;

use std::collections::HashSet;

use common::{assert_valid, grasp_order};
use metatamp_symbolic::fixtures::{tabletop_domain, tabletop_problem};
use metatamp_symbolic::{
    EnumerationConfig, FfConfig, FfHeuristic, GeneratorConfig, GeneratorStatus, GroundAtom,
    PlanGenerator, FfOutcome, ff_plan, first_unachievable_goal, ground,
};

fn generator(n: usize) -> PlanGenerator {
    PlanGenerator::new(
        tabletop_domain(),
        tabletop_problem(n),
        GeneratorConfig::default(),
    )
    .unwrap()
}

#[test]
fn first_plan_is_valid_and_shortest_for_3_5_7_objects() {
    for n in [3, 5, 7] {
        let mut g = generator(n);
        let plan = g.next_plan().expect("solvable");
        assert_valid(g.domain(), g.problem(), &plan);
        assert_eq!(plan.len(), 4 * n, "n = {n}: {plan}");
        // EHC should not need the fallback here: h_FF is exact in this domain.
        assert!(!g.last_stats().fell_back_to_best_first);
        assert_eq!(grasp_order(&plan).len(), n);
    }
}

#[test]
fn generator_yields_distinct_valid_plans() {
    let mut g = generator(5);
    let mut seen = HashSet::new();
    for _ in 0..10 {
        let plan = g.next_plan().expect("5 objects have 120 shortest plans");
        assert_valid(g.domain(), g.problem(), &plan);
        assert_eq!(plan.len(), 20, "{plan}");
        assert!(seen.insert(plan.to_string()), "plan returned twice: {plan}");
    }
    assert_eq!(g.plans_returned(), 10);
    assert_eq!(*g.status(), GeneratorStatus::Ready);
}

#[test]
fn three_objects_have_exactly_six_detour_free_plans() {
    // The only freedom is the order of the items: 3! plans, then the enumeration ends.
    let mut g = generator(3);
    let mut orders = HashSet::new();
    while let Some(plan) = g.next_plan() {
        assert_valid(g.domain(), g.problem(), &plan);
        assert_eq!(plan.len(), 12);
        assert!(orders.insert(grasp_order(&plan)));
        assert!(orders.len() <= 6, "more plans than orders");
    }
    assert_eq!(orders.len(), 6);
    assert_eq!(*g.status(), GeneratorStatus::Exhausted);
}

#[test]
fn obstruction_fluent_changes_the_plan() {
    let mut g = generator(3);
    let first = g.next_plan().unwrap();
    let order = grasp_order(&first);
    let (blocked, blocker) = (order[0].clone(), order[2].clone());
    // The TAMP layer found `blocker` in the way of grasping `blocked`.
    g.add_init_facts(&[GroundAtom::new(
        "obstructs",
        [blocker.as_str(), blocked.as_str()],
    )])
    .unwrap();
    assert_eq!(g.grounding(), 1, "an unreachable fact forces a re-ground");
    let plan = g
        .next_plan()
        .expect("still solvable: move the blocker first");
    assert_valid(g.domain(), g.problem(), &plan);
    assert_ne!(plan, first);
    let order = grasp_order(&plan);
    let pos = |o: &str| order.iter().position(|x| x == o).unwrap();
    assert!(
        pos(&blocker) < pos(&blocked),
        "{blocker} must be moved before {blocked}: {plan}"
    );
    assert_eq!(plan.len(), 12);

    // Removing the fluent again allows the blocked item first (the original plan is
    // not handed out twice, but another with `blocked` first is).
    g.remove_init_facts(&[GroundAtom::new(
        "obstructs",
        [blocker.as_str(), blocked.as_str()],
    )])
    .unwrap();
    let plan = g.next_plan().unwrap();
    assert_valid(g.domain(), g.problem(), &plan);
    assert_ne!(plan.to_string(), first.to_string());
}

#[test]
fn reachable_init_fact_is_added_without_regrounding() {
    let mut g = generator(3);
    g.next_plan().unwrap();
    // o1 already on the goal table: nothing to do for it.
    g.add_init_facts(&[GroundAtom::new("OnTable", ["o1", "goal"])])
        .unwrap();
    assert_eq!(g.grounding(), 0);
    let plan = g.next_plan().unwrap();
    assert_valid(g.domain(), g.problem(), &plan);
    assert_eq!(plan.len(), 8, "{plan}");
    assert!(!grasp_order(&plan).contains(&"o1".to_owned()));
}

#[test]
fn cyclic_obstructions_are_reported_unsolvable() {
    // Relaxed reachability ignores negative preconditions, so only the real search
    // can prove this: it must exhaust the reachable space.
    let mut problem = tabletop_problem(3);
    problem
        .init
        .push(GroundAtom::new("obstructs", ["o1", "o2"]));
    problem
        .init
        .push(GroundAtom::new("obstructs", ["o2", "o1"]));
    let task = ground(&tabletop_domain(), &problem).unwrap();
    assert_eq!(first_unachievable_goal(&task), None);
    let (outcome, stats) = ff_plan(&task, &mut FfHeuristic::new(&task), &FfConfig::default());
    assert_eq!(outcome, FfOutcome::Unsolvable);
    assert!(stats.fell_back_to_best_first);
    assert!(stats.expanded > 1);

    let mut g = PlanGenerator::new(tabletop_domain(), problem, GeneratorConfig::default()).unwrap();
    assert!(g.next_plan().is_none());
    assert_eq!(
        *g.status(),
        GeneratorStatus::Unsolvable {
            unachievable_goal: None
        }
    );

    // Same verdict from the enumeration alone.
    let config = GeneratorConfig {
        first_plan_by_ff: false,
        ..GeneratorConfig::default()
    };
    let mut g = PlanGenerator::new(tabletop_domain(), g.problem().clone(), config).unwrap();
    assert!(g.next_plan().is_none());
    assert!(matches!(g.status(), GeneratorStatus::Unsolvable { .. }));
}

#[test]
fn unreachable_goal_fluent_is_named() {
    let mut problem = tabletop_problem(3);
    problem
        .goal
        .insert(1, GroundAtom::new("OnTable", ["o2", "side"]));
    problem
        .goal
        .push(GroundAtom::new("OnTable", ["o3", "side"]));
    let task = ground(&tabletop_domain(), &problem).unwrap();
    assert_eq!(
        first_unachievable_goal(&task).as_deref(),
        Some("OnTable(o2, side)")
    );
    let mut g = PlanGenerator::new(tabletop_domain(), problem, GeneratorConfig::default()).unwrap();
    assert!(g.next_plan().is_none());
    assert_eq!(
        *g.status(),
        GeneratorStatus::Unsolvable {
            unachievable_goal: Some("OnTable(o2, side)".to_owned())
        }
    );
}

#[test]
fn same_input_same_plans() {
    let run = || {
        let mut g = generator(4);
        (0..8)
            .map(|_| g.next_plan().unwrap().to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

#[test]
fn enumeration_only_mode_gives_every_item_order_once() {
    let config = GeneratorConfig {
        first_plan_by_ff: false,
        ..GeneratorConfig::default()
    };
    let mut g = PlanGenerator::new(tabletop_domain(), tabletop_problem(4), config).unwrap();
    let mut orders = HashSet::new();
    while let Some(plan) = g.next_plan() {
        assert_valid(g.domain(), g.problem(), &plan);
        assert_eq!(plan.len(), 16);
        orders.insert(grasp_order(&plan));
    }
    assert_eq!(orders.len(), 24, "one plan per order of the 4 items");
    assert_eq!(*g.status(), GeneratorStatus::Exhausted);
}

#[test]
fn per_call_budget_pauses_and_resumes_the_enumeration() {
    let plans = |budget: u64| {
        let config = GeneratorConfig {
            first_plan_by_ff: false,
            enumeration: EnumerationConfig {
                max_expansions_per_call: budget,
                ..EnumerationConfig::default()
            },
            ..GeneratorConfig::default()
        };
        let mut g = PlanGenerator::new(tabletop_domain(), tabletop_problem(4), config).unwrap();
        let (mut out, mut pauses) = (Vec::new(), 0);
        loop {
            match g.next_plan() {
                Some(p) => out.push(p.to_string()),
                None if *g.status() == GeneratorStatus::CallBudget => pauses += 1,
                None => break,
            }
            assert!(pauses < 10_000, "no progress");
        }
        assert_eq!(*g.status(), GeneratorStatus::Exhausted);
        (out, pauses)
    };
    let (all, none) = plans(u64::MAX);
    let (resumed, pauses) = plans(3);
    assert_eq!(none, 0);
    assert!(pauses > 0);
    assert_eq!(
        all, resumed,
        "pausing must not change the plans or their order"
    );
    assert_eq!(all.len(), 24);
}

#[test]
fn replanning_from_a_plan_prefix() {
    // Srivastava-style: execute a prefix, then replan from the state it reaches.
    let mut g = generator(3);
    let plan = g.next_plan().unwrap();
    assert!(
        g.task()
            .simulate(&plan.action_ids())
            .is_ok_and(|s| g.task().is_goal_state(&s))
    );
    let mid = g.state_after(&plan, 4).unwrap();
    assert!(mid.contains(&GroundAtom::new("OnTable", ["o1", "goal"])));
    g.set_init(mid).unwrap();
    let rest = g.next_plan().unwrap();
    assert_valid(g.domain(), g.problem(), &rest);
    assert_eq!(rest.len(), 8);
    // Plans from an older grounding are refused rather than misread.
    assert!(g.state_after(&plan, 1).is_none());
    // An action id out of range is reported as the failing step, not a panic.
    assert_eq!(g.task().simulate(&[u32::MAX]), Err(0));
}

#[test]
fn diversified_enumeration_alternates_the_first_object() {
    let config = GeneratorConfig {
        enumeration: EnumerationConfig {
            diversify_first_step: true,
            ..EnumerationConfig::default()
        },
        ..GeneratorConfig::default()
    };
    let mut g = PlanGenerator::new(tabletop_domain(), tabletop_problem(5), config).unwrap();
    let mut firsts = Vec::new();
    for _ in 0..10 {
        let plan = g.next_plan().unwrap();
        assert_valid(g.domain(), g.problem(), &plan);
        assert_eq!(plan.len(), 20, "still shortest first: {plan}");
        firsts.push(grasp_order(&plan)[0].clone());
    }
    // Each of the 5 items leads once in the first 5 plans, and again in the next 5.
    for round in firsts.chunks(5) {
        let distinct: HashSet<_> = round.iter().collect();
        assert_eq!(distinct.len(), 5, "{firsts:?}");
    }

    // Same plans overall as the plain enumeration, only in another order.
    let collect = |diversify: bool| {
        let config = GeneratorConfig {
            enumeration: EnumerationConfig {
                diversify_first_step: diversify,
                ..EnumerationConfig::default()
            },
            ..GeneratorConfig::default()
        };
        let g = PlanGenerator::new(tabletop_domain(), tabletop_problem(4), config).unwrap();
        let mut v: Vec<String> = g.map(|p| p.to_string()).collect();
        v.sort();
        v
    };
    let plain = collect(false);
    assert_eq!(plain.len(), 24);
    assert_eq!(plain, collect(true));
}

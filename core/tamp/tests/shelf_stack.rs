//! Stacking on one level in `domains/shelf.rhai`: the `eval_stack` task puts
//! objects onto `shelf_low` in pairs, the second of each pair onto the
//! first's top (`On(a, b)`), with the `moveToStack` / `stack` operators.
//! The hand-crafted rules solve fixed problems, every plan passes the
//! validator, the stacked object ends exactly on the lower one's top, and
//! the `On` loss is 0 there and positive before.

mod common;

use std::path::PathBuf;
use std::sync::Arc;

use metatamp_tamp::domain::args_array as arr;
use metatamp_tamp::script_api::{ScriptState, StateView, theta_from_pose, while_training};
use metatamp_tamp::{Domain, generate};
use metatamp_world::scene::WorldState;

fn shelf_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/shelf.rhai")
}

fn shelf() -> Domain {
    Domain::load(&shelf_path()).unwrap_or_else(|e| panic!("{e}"))
}

use common::solve_handcrafted as solve;

/// The `On(a, b)` loss in world state `ws`, at the hand's own pose there
/// (the goal check, as the validator does it), with `training()` off or on.
fn on_loss(d: &Domain, p: &metatamp_tamp::Problem, ws: &WorldState, a: &str, b: &str, training: bool) -> f64 {
    let view = StateView::new(p.scene.clone(), p.names.clone(), ws.clone(), None);
    let here = theta_from_pose(&view.ee).to_vec();
    let args = vec![a.to_string(), b.to_string()];
    let f = || {
        metatamp_script::eval_loss(&d.engine, &d.ast, "loss_on", (ScriptState(Arc::new(view.clone())), arr(&args)), &here)
            .unwrap_or_else(|e| panic!("loss_on({a}, {b}): {e}"))
            .0
    };
    if training { while_training(f) } else { f() }
}

/// The (top, base) pairs of a problem, read from its goal's `On` facts.
fn stacked_pairs(p: &metatamp_tamp::Problem) -> Vec<(usize, usize)> {
    p.goal.iter().filter(|g| g.predicate == "On").map(|g| (p.names[&g.args[0]], p.names[&g.args[1]])).collect()
}

#[test]
fn eval_stack_problems_are_pairs_of_a_base_on_the_low_level_and_a_top_on_it() {
    let d = shelf();
    let p = generate(&d, "eval_stack", 4, 0).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = p.scene.objects.iter().map(|o| o.name.as_str()).collect();
    let goal: Vec<String> = p.goal.iter().map(|g| g.to_string()).collect();
    assert_eq!(
        goal,
        [
            format!("OnTable({}, shelf_low)", names[0]),
            format!("On({}, {})", names[1], names[0]),
            format!("OnTable({}, shelf_low)", names[2]),
            format!("On({}, {})", names[3], names[2]),
        ]
    );
    // The bases are marked for the stacking operators; the tops are cylinders.
    let init: Vec<String> = p.init_facts.iter().map(|g| g.to_string()).collect();
    for b in [names[0], names[2]] {
        assert!(init.contains(&format!("Stackable({b})")) && init.contains(&format!("BaseWaiting({b})")), "{init:?}");
    }
    for t in [names[1], names[3]] {
        assert!(t.starts_with("cylinder_"), "{t}");
        assert!(!init.contains(&format!("Stackable({t})")), "{init:?}");
    }
    // The other tasks mark nothing: the stacking operators never apply there.
    for task in ["eval_mix_all", "eval_high", "train_mix_split"] {
        let q = generate(&d, task, 4, 0).unwrap_or_else(|e| panic!("{e}"));
        assert!(q.init_facts.iter().all(|g| g.predicate != "Stackable" && g.predicate != "BaseWaiting"), "{task}");
        assert!(q.goal.iter().all(|g| g.predicate == "OnTable"), "{task}");
    }
    // Pairs only.
    let e = generate(&d, "eval_stack", 3, 0).err().expect("an odd number of objects is refused").to_string();
    assert!(e.contains("stacks objects in pairs: ask for an even number of objects, got 3"), "{e}");
}

#[test]
fn handcrafted_rules_stack_and_the_top_rests_exactly_on_the_base() {
    let d = shelf();
    let mut solved = 0;
    let mut tried = 0;
    for (n, seeds) in [(2usize, 0..4u64), (4, 0..2)] {
        for seed in seeds {
            tried += 1;
            let p = generate(&d, "eval_stack", n, seed).unwrap_or_else(|e| panic!("{e}"));
            let pairs = stacked_pairs(&p);
            assert_eq!(pairs.len(), n / 2);
            let Some(plan) = solve(&d, &p, seed) else {
                eprintln!("eval_stack, {n} objects, seed {seed}: not solved");
                continue;
            };
            solved += 1;
            let ops: Vec<&str> = plan.steps.iter().map(|s| s.operator.as_str()).collect();
            assert_eq!(ops.iter().filter(|o| **o == "stack").count(), n / 2, "{ops:?}");
            let last = plan.states.last().unwrap();
            let low = p.scene.tables[p.scene.table_index("shelf_low").unwrap()].pose.translation.vector.z;
            for &(top, base) in &pairs {
                let (a, b) = (&p.scene.objects[top].name, &p.scene.objects[base].name);
                let pb = last.object_poses[base].translation.vector;
                let pt = last.object_poses[top].translation.vector;
                // the base on the low level's top, the top exactly on the base's top
                assert_eq!(pb.z, low, "{n} objects, seed {seed}: {b} is not on shelf_low");
                assert_eq!(pt.z, pb.z + p.scene.objects[base].kind.height(), "{n} objects, seed {seed}: {a} is not on {b}'s top");
                let off = ((pt.x - pb.x).powi(2) + (pt.y - pb.y).powi(2)).sqrt();
                assert!(off <= 0.01 + 1e-9, "{n} objects, seed {seed}: {a} is {off} m off {b}'s axis");
                for training in [false, true] {
                    assert_eq!(on_loss(&d, &p, last, a, b, training), 0.0, "{n} objects, seed {seed}: On({a}, {b}) in the final state (training {training})");
                    let before = on_loss(&d, &p, &p.init, a, b, training);
                    assert!(before > 0.0, "{n} objects, seed {seed}: On({a}, {b}) = {before} in the initial state");
                }
                // Moved 5 mm up, or sideways off the base's top, it no longer rests there.
                for (dx, dz) in [(0.0, 0.005), (p.scene.objects[base].kind.footprint_radius() + 0.002, 0.0)] {
                    let mut moved = last.clone();
                    moved.object_poses[top].translation.vector.x += dx;
                    moved.object_poses[top].translation.vector.z += dz;
                    let v = on_loss(&d, &p, &moved, a, b, false);
                    assert!(v > 0.0, "{n} objects, seed {seed}: On({a}, {b}) = {v} with {a} moved by ({dx}, {dz})");
                }
            }
        }
    }
    assert!(solved >= tried - 1, "the hand-crafted rules solved {solved} of {tried} eval_stack problems");
}

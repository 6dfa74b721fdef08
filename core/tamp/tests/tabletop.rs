//! End-to-end: the tabletop domain script loads, problems are drawn, and the
//! hand-crafted baseline's solved plans pass the independent validator.

use std::path::PathBuf;
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_tamp::{Domain, Handcrafted, RandomSampler, SearchConfig, Searcher, generate, validate_plan};
use metatamp_tamp::validate::validator_check;

mod common;

fn domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    match Domain::load(&p) {
        Ok(d) => d,
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn tabletop_loads_and_declares_the_papers_operators() {
    let d = domain();
    let names: Vec<&str> = d.operators.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["moveToGrasp", "grasp", "moveToPlace", "place"]);
    assert_eq!(d.tasks_of(metatamp_tamp::TaskRole::Train).count(), 6);
    assert_eq!(d.tasks_of(metatamp_tamp::TaskRole::Eval).count(), 3);
}

#[test]
fn handcrafted_solves_and_validates() {
    let d = domain();
    let mut solved = 0;
    for seed in 0..4 {
        let p = generate(&d, "eval_cyl_mid", 2, seed).unwrap_or_else(|e| panic!("{e}"));
        let mut planner = RrtConnect::new(seed);
        let mut strategy = Handcrafted;
        let config = SearchConfig { timeout: Duration::from_secs(20), seed, ..SearchConfig::default() };
        let mut s = Searcher { domain: &d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
        let out = s.run().unwrap_or_else(|e| panic!("{e}"));
        eprintln!("seed {seed}: {:?} {:?}", out.stop, out.stats);
        for a in out.attempts.iter().take(12) {
            eprintln!("   sk{} step{} {}({}) [{}]: {:?}", a.skeleton, a.step, a.operator, a.args.join(","), a.candidate, a.reason);
        }
        eprintln!("   fluents: {:?}", out.infeasibility_fluents);
        if let Some(plan) = &out.plan {
            let report = validate_plan(&d, &p, plan, validator_check(&config, config.motion_resolution / 8.0), 1e-9);
            assert!(report.valid, "seed {seed}: {:?}", report.errors);
            solved += 1;
        }
    }
    // Measured: the fair hand-crafted rules solve all four (docs/results.md).
    assert_eq!(solved, 4, "the hand-crafted baseline solved {solved} of 4 two-cylinder problems");
}

#[test]
fn random_sampler_solves_and_validates() {
    let d = domain();
    let mut solved = 0;
    for seed in [7, 8, 9] {
        let p = generate(&d, "eval_mix_all", 2, seed).unwrap_or_else(|e| panic!("{e}"));
        let mut planner = RrtConnect::new(seed);
        let mut strategy = RandomSampler::new(4, seed);
        let config = SearchConfig { timeout: Duration::from_secs(10), seed, ..SearchConfig::default() };
        let mut s = Searcher { domain: &d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
        let out = s.run().unwrap_or_else(|e| panic!("{e}"));
        eprintln!("random seed {seed}: {:?} {:?}", out.stop, out.stats);
        if let Some(plan) = &out.plan {
            let report = validate_plan(&d, &p, plan, validator_check(&config, config.motion_resolution / 8.0), 1e-9);
            assert!(report.valid, "{:?}", report.errors);
            solved += 1;
        }
    }
    assert!(solved >= 2, "the random sampler solved {solved} of 3 two-object problems in 10 s each");
}

fn solved_plan(d: &Domain, task: &str, n: usize) -> (metatamp_tamp::Problem, metatamp_tamp::search::SolvedPlan) {
    for seed in 0..20 {
        let p = generate(d, task, n, seed).unwrap_or_else(|e| panic!("{e}"));
        let mut planner = RrtConnect::new(seed);
        let mut strategy = Handcrafted;
        let config = SearchConfig { timeout: Duration::from_secs(20), seed, ..SearchConfig::default() };
        let mut s = Searcher { domain: d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
        if let Some(plan) = s.run().unwrap_or_else(|e| panic!("{e}")).plan {
            return (p, plan);
        }
    }
    panic!("no {task} problem with {n} objects solved in 20 seeds");
}

#[test]
fn predicate_loss_gradients_match_central_finite_differences() {
    use metatamp_tamp::script_api::{ScriptState, StateView, theta_from_pose};
    use rand::{RngExt, SeedableRng};
    use rhai::{Array, Dynamic};
    // Exact (dual-number) gradients: the script-written losses only.
    let d = common::script_loss_domain();
    let (p, plan) = solved_plan(&d, "eval_mix_all", 3);
    let mut rng = metatamp_world::SeededRng::seed_from_u64(5);
    let mut grasp_theta = None;
    let mut checked = std::collections::BTreeMap::<String, usize>::new();
    for (j, st) in plan.steps.iter().enumerate() {
        if st.operator == "grasp" {
            grasp_theta = Some(theta_from_pose(&p.scene.robot.ee_pose(&plan.states[j].q)));
        }
        if st.operator == "place" {
            grasp_theta = None;
        }
        let view = StateView::new(p.scene.clone(), p.names.clone(), plan.states[j + 1].clone(), grasp_theta);
        let (_, op) = d.operator(&st.operator).unwrap();
        for lit in &op.add {
            let metatamp_tamp::atoms::LiftedLiteral::Pos(atom) = lit else { continue };
            let Some(loss) = d.predicate(&atom.predicate).and_then(|p| p.loss_fn.clone()) else { continue };
            let args: Vec<String> = metatamp_tamp::skeleton::substitute(&atom.args, &op.args, &st.args);
            let a: Array = args.iter().map(|x| Dynamic::from(x.clone())).collect();
            let eval = |th: &[f64]| {
                metatamp_script::eval_loss(&d.engine, &d.ast, &loss, (ScriptState(std::sync::Arc::new(view.clone())), a.clone()), th)
                    .unwrap_or_else(|e| panic!("{e}"))
            };
            // At the plan's θ the loss is zero; perturb it to where it is not.
            for _ in 0..6 {
                let mut th = st.theta.clone();
                for (i, v) in th.iter_mut().enumerate() {
                    *v += if i < 3 { rng.random_range(-0.04..0.04) } else { rng.random_range(-0.3..0.3) };
                }
                let (v, g) = eval(&th);
                let h = 1e-6;
                for i in 0..th.len() {
                    let (mut a, mut b) = (th.clone(), th.clone());
                    a[i] += h;
                    b[i] -= h;
                    let fd = (eval(&a).0 - eval(&b).0) / (2.0 * h);
                    assert!(
                        (g[i] - fd).abs() <= 1e-6 + 1e-4 * fd.abs(),
                        "{loss} at step {j}: ∂L/∂θ{i} = {} but finite differences give {fd} (L = {v})",
                        g[i]
                    );
                }
                *checked.entry(loss.clone()).or_default() += 1;
            }
        }
    }
    for l in ["loss_at_grasp", "loss_holding", "loss_at_place", "loss_on_table"] {
        assert!(checked.get(l).copied().unwrap_or(0) >= 6, "{l} was not checked: {checked:?}");
    }
}

#[test]
fn the_validator_rejects_corrupted_plans() {
    let d = domain();
    let (p, plan) = solved_plan(&d, "eval_cyl_mid", 2);
    let res = validator_check(&SearchConfig::default(), SearchConfig::default().motion_resolution / 8.0);
    assert!(validate_plan(&d, &p, &plan, res, 1e-9).valid);
    let invalid = |what: &str, bad: &metatamp_tamp::search::SolvedPlan| {
        let r = validate_plan(&d, &p, bad, res, 1e-9);
        assert!(!r.valid, "{what}: the validator accepted a corrupted plan");
        eprintln!("{what}: {}", r.errors[0]);
        r.errors[0].clone()
    };
    // θ no longer matches the recorded configuration.
    let mut bad = plan.clone();
    bad.steps[0].theta[0] += 0.05;
    assert!(invalid("moved θ", &bad).contains("replay refused"));
    // Steps out of order: a precondition fails.
    let mut bad = plan.clone();
    bad.steps.swap(0, 1);
    assert!(invalid("swapped steps", &bad).contains("not applicable"));
    // A waypoint driven into the table.
    let mut bad = plan.clone();
    let path = bad.steps[2].path.as_mut().unwrap();
    let mid = path.len() / 2;
    path.insert(mid.max(1), vec![0.0, 1.9, 0.0, 0.3, 0.0, 0.0, 0.0]);
    assert!(invalid("waypoint in collision", &bad).contains("not collision-free"));
    // Truncated: the goal is not met.
    let mut bad = plan.clone();
    bad.steps.truncate(4);
    assert!(invalid("truncated", &bad).contains("goal"));
}

//! End-to-end: the tabletop domain script loads, problems are drawn, and the
//! hand-crafted baseline's solved plans pass the independent validator.

use std::path::PathBuf;
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_tamp::{Domain, Handcrafted, RandomSampler, SearchConfig, Searcher, generate, validate_plan};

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
    assert_eq!(d.tasks_of(metatamp_tamp::Split::Train).count(), 6);
    assert_eq!(d.tasks_of(metatamp_tamp::Split::Eval).count(), 3);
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
            let report = validate_plan(&d, &p, plan, config.motion_resolution / 8.0, 1e-9);
            assert!(report.valid, "seed {seed}: {:?}", report.errors);
            solved += 1;
        }
    }
    assert!(solved >= 1, "the hand-crafted baseline solved none of 4 two-object problems");
}

#[test]
fn random_sampler_runs() {
    let d = domain();
    let p = generate(&d, "eval_mix_all", 2, 7).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = RrtConnect::new(7);
    let mut strategy = RandomSampler::new(4, 7);
    let config = SearchConfig { timeout: Duration::from_secs(10), seed: 7, ..SearchConfig::default() };
    let mut s = Searcher { domain: &d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    let out = s.run().unwrap_or_else(|e| panic!("{e}"));
    eprintln!("random: {:?} {:?}", out.stop, out.stats);
    if let Some(plan) = &out.plan {
        let report = validate_plan(&d, &p, plan, config.motion_resolution / 8.0, 1e-9);
        assert!(report.valid, "{:?}", report.errors);
    }
}

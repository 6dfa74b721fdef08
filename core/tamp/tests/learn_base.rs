//! `learned.base` as one reference per network and `learned.init_scale`:
//! with `init_scale: 0` an untrained network proposes exactly its own base
//! (tabletop: the hand-crafted rule it corrects), re-initialised networks
//! cycle through the bases, and malformed fields are refused with their
//! position.

use std::path::{Path, PathBuf};

use metatamp_specializer_native::NativeBackend;
use metatamp_tamp::learn::specializers::{LearnedStrategy, SpecializerSet};
use metatamp_tamp::search::{StepContext, ThetaStrategy};
use metatamp_tamp::{Domain, Handcrafted, generate};

fn tabletop() -> (String, PathBuf) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    (std::fs::read_to_string(&p).unwrap(), p.parent().unwrap().to_path_buf())
}

mod common;

/// moveToGrasp's learned map as shipped (the paper's form: one frame).
const SHIPPED: &str = common::RESIDUAL_LEARNED[0].0;
/// The residual form (an option, reported as its own ablation): network i
/// corrects hand-crafted rule i, starting exactly on it.
const GRASP: &str = common::RESIDUAL_LEARNED[0].1;

fn with_grasp_learned(map: &str) -> Result<Domain, metatamp_script::ScriptError> {
    let (src, dir) = tabletop();
    assert!(src.contains(SHIPPED), "the test expects moveToGrasp's learned map in domains/tabletop.rhai");
    Domain::load_str(&src.replacen(SHIPPED, map, 1), "tabletop_base.rhai", Path::new(&dir))
}

/// (learned θ of each network, hand-crafted θ of each specializer) at the
/// first moveToGrasp of a problem.
fn first_grasp(d: &Domain, task: &str, seed: u64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let p = generate(d, task, 3, seed).unwrap();
    let mut set = SpecializerSet::new(d, &p, Box::new(NativeBackend::new()), "native", &[16, 8], seed).unwrap();
    let a = d.operators.iter().position(|o| o.name == "moveToGrasp").unwrap();
    let view = p.view();
    let args = vec![p.scene.objects[0].name.clone()];
    let ctx = StepContext { domain: d, operator: a, args: &args, step: 0, state: &view, memo: None };
    let learned = LearnedStrategy { set: &mut set }.candidates(&ctx).unwrap().into_iter().map(|c| c.theta).collect();
    let hand = Handcrafted.candidates(&ctx).unwrap().into_iter().map(|c| c.theta).collect();
    (learned, hand)
}

#[test]
fn untrained_networks_with_zero_init_scale_propose_their_own_base() {
    let d = with_grasp_learned(GRASP).unwrap_or_else(|e| panic!("{e}"));
    for (task, seed) in [("eval_cyl_mid", 0), ("eval_bowl_large", 1), ("train_mix_bv", 2)] {
        let (learned, hand) = first_grasp(&d, task, seed);
        assert_eq!(learned.len(), 3);
        for (i, (l, h)) in learned.iter().zip(&hand).enumerate() {
            for k in 0..5 {
                assert!((l[k] - h[k]).abs() < 1e-12, "{task}: network {i} θ[{k}] = {} but its base (hand-crafted rule {i}) is {}", l[k], h[k]);
            }
        }
        // the three rules are different proposals
        assert!((learned[0][3] - learned[1][3]).abs() > 0.1, "{task}: networks 0 and 1 should start apart: {learned:?}");
    }
}

#[test]
fn a_nonzero_init_scale_moves_proposals_off_the_base() {
    let d = with_grasp_learned(&GRASP.replace("init_scale: 0.0", "init_scale: 0.5")).unwrap_or_else(|e| panic!("{e}"));
    let (learned, hand) = first_grasp(&d, "eval_cyl_mid", 0);
    let off: f64 = learned.iter().zip(&hand).map(|(l, h)| (0..5).map(|k| (l[k] - h[k]).abs()).sum::<f64>()).sum();
    assert!(off > 1e-4, "init_scale 0.5 should perturb the proposals, moved {off}");
}

#[test]
fn malformed_base_and_init_scale_are_refused_with_their_position() {
    let cases = [
        (GRASP.replace(r#"["grasp_front", "grasp_left", "grasp_right"]"#, r#"["grasp_front", "grasp_left"]"#), "names 2 functions"),
        (GRASP.replace(r#"["grasp_front", "grasp_left", "grasp_right"]"#, "[]"), "empty array"),
        (GRASP.replace(r#"["grasp_front", "grasp_left", "grasp_right"]"#, r#"["grasp_front", 3, "grasp_right"]"#), "array of them"),
        (GRASP.replace(r#""grasp_left""#, r#""no_such_fn""#), "no_such_fn"),
        (GRASP.replace("init_scale: 0.0", "init_scale: -1.0"), "init_scale"),
        (GRASP.replace("init_scale: 0.0", r#"init_scale: "big""#), "init_scale"),
    ];
    for (map, why) in cases {
        let e = match with_grasp_learned(&map) {
            Ok(_) => panic!("`{map}` should be refused"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(why), "error for `{map}` should say `{why}`: {e}");
        assert!(e.contains("tabletop_base.rhai:"), "error should name the file and position: {e}");
    }
}

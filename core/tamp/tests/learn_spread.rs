//! `learned.spread`: sibling networks of an operator start at different θ
//! (seeded), and a malformed spread is refused with its position.

use std::path::{Path, PathBuf};

use metatamp_specializer_native::NativeBackend;
use metatamp_tamp::learn::specializers::{LearnedStrategy, SpecializerSet};
use metatamp_tamp::search::{StepContext, ThetaStrategy};
use metatamp_tamp::{Domain, generate};

mod common;

fn tabletop_src() -> (String, PathBuf) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    (std::fs::read_to_string(&p).unwrap(), p.parent().unwrap().to_path_buf())
}

/// The tabletop domain with moveToGrasp's networks around one reference
/// (`frame_grasp`, the default output scale) and `extra` fields.
fn with_grasp_spread(extra: &str) -> Result<Domain, metatamp_script::ScriptError> {
    let (src, dir) = tabletop_src();
    let old = common::RESIDUAL_LEARNED[0].0;
    assert!(src.contains(old), "the test expects moveToGrasp's learned map in domains/tabletop.rhai");
    let new = format!(r#"learned: #{{ count: 3, base: "frame_grasp", scale: [0.06, 0.06, 0.12, 3.1416, 1.6]{extra} }},"#);
    Domain::load_str(&src.replacen(old, &new, 1), "tabletop_spread.rhai", Path::new(&dir))
}

/// θ of each of moveToGrasp's networks at the first step of a problem.
fn grasp_thetas(d: &Domain, seed: u64) -> Vec<Vec<f64>> {
    let p = generate(d, "train_cyl_wide", 1, 0).unwrap();
    let mut set = SpecializerSet::new(d, &p, Box::new(NativeBackend::new()), "native", &[16, 8], seed).unwrap();
    let a = d.operators.iter().position(|o| o.name == "moveToGrasp").unwrap();
    let view = p.view();
    let args = vec![p.scene.objects[0].name.clone()];
    let ctx = StepContext { domain: d, operator: a, args: &args, step: 0, state: &view, memo: None };
    LearnedStrategy { set: &mut set }.candidates(&ctx).unwrap().into_iter().map(|c| c.theta).collect()
}

fn max_yaw_gap(th: &[Vec<f64>]) -> f64 {
    let mut gap: f64 = 0.0;
    for a in th {
        for b in th {
            gap = gap.max((a[3] - b[3]).abs());
        }
    }
    gap
}

#[test]
fn spread_starts_sibling_networks_apart_reproducibly() {
    let plain = with_grasp_spread("").unwrap_or_else(|e| panic!("{e}"));
    let spread = with_grasp_spread(", spread: [0.0, 0.0, 0.0, 0.3, 0.0]").unwrap_or_else(|e| panic!("{e}"));
    let a = grasp_thetas(&spread, 3);
    // yaw = base + π · y, bias drawn from ±0.3: three draws almost surely differ by > 0.1 rad.
    assert!(max_yaw_gap(&a) > 0.1, "spread networks should propose different yaws: {a:?}");
    assert!(max_yaw_gap(&grasp_thetas(&plain, 3)) < max_yaw_gap(&a), "without spread the networks start closer together");
    assert_eq!(a, grasp_thetas(&spread, 3), "same seed, same initial proposals");
    assert_ne!(a, grasp_thetas(&spread, 4), "another seed, other proposals");
}

#[test]
fn malformed_spread_is_refused_with_its_position() {
    for (extra, why) in [(", spread: [0.1, 0.1]", "has 2 values"), (", spread: [0.0, 0.0, 0.0, -0.3, 0.0]", ">= 0")] {
        let e = with_grasp_spread(extra).err().unwrap_or_else(|| panic!("spread `{extra}` should be refused"));
        let msg = e.to_string();
        assert!(msg.contains("learned.spread") && msg.contains(why), "{msg}");
        assert!(msg.contains("tabletop_spread.rhai:") && e.line > 0, "no position in: {msg}");
    }
}

/// A checkpoint restored into another backend is named after the backend it
/// now lives in (so a checkpoint written from it says so).
#[test]
fn restore_as_names_the_set_after_the_backend_used() {
    use metatamp_tamp::learn::checkpoint::Checkpoint;
    use metatamp_tamp::learn::meta::Learner;
    let d = with_grasp_spread("").unwrap_or_else(|e| panic!("{e}"));
    let p = generate(&d, "train_cyl_wide", 1, 0).unwrap();
    let set = SpecializerSet::new(&d, &p, Box::new(NativeBackend::new()), "native", &[8], 1).unwrap();
    let ck = Checkpoint::capture(&d, &set, Learner::ad(), 0, serde_json::Value::Null).unwrap();
    let path = Path::new("in-memory.json");
    assert_eq!(ck.restore(path, &d, Box::new(NativeBackend::new())).unwrap().backend_name, "native");
    let moved = ck.restore_as(path, &d, Box::new(NativeBackend::new()), "tch").unwrap();
    assert_eq!(moved.backend_name, "tch");
    assert_eq!(Checkpoint::capture(&d, &moved, Learner::ad(), 0, serde_json::Value::Null).unwrap().backend, "tch");
}

//! The paper's specializers on the shipped tabletop domain: networks start at
//! random (seeded, distinct per network and per re-initialisation), and
//! deployment moves them, reproducibly.

use std::path::PathBuf;

use metatamp_learner_ad::AdLearn;
use metatamp_rrt_connect::RrtConnect;
use metatamp_specializer_native::NativeBackend;
use metatamp_tamp::learn::ad::AdConfig;
use metatamp_tamp::learn::meta::{AdaptConfig, Learner, adapt};
use metatamp_tamp::learn::specializers::SpecializerSet;
use metatamp_tamp::learn::subset::SubsetConfig;
use metatamp_tamp::{Domain, generate};

fn domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../domains/tabletop.rhai");
    Domain::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn set(d: &Domain, seed: u64) -> SpecializerSet {
    let probe = generate(d, "train_cyl_wide", 1, 0).unwrap_or_else(|e| panic!("{e}"));
    SpecializerSet::new(d, &probe, Box::new(NativeBackend::new()), "native", &[16, 8], seed).unwrap_or_else(|e| panic!("{e}"))
}

/// θ of every network of operator `a` at the first step of a problem.
fn thetas(d: &Domain, s: &mut SpecializerSet, a: usize) -> Vec<Vec<f64>> {
    let p = generate(d, "eval_mix_all", 1, 3).unwrap();
    let view = p.view();
    let args = vec![p.scene.objects[0].name.clone()];
    let x = s.features(d, a, &view, &args, 0).unwrap();
    (0..s.count(a))
        .map(|i| {
            let base = s.base(d, a, i, &view, &args, 0).unwrap();
            s.theta_from(d, a, i, &x, &base).unwrap()
        })
        .collect()
}

fn far(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) > 1e-3
}

#[test]
fn sibling_and_reinitialised_networks_propose_different_theta() {
    let d = domain();
    let mut s = set(&d, 11);
    for (a, op) in d.operators.iter().enumerate() {
        let th = thetas(&d, &mut s, a);
        for i in 0..th.len() {
            for j in 0..i {
                assert!(far(&th[i], &th[j]), "{}: networks {j} and {i} propose the same θ {:?}", op.name, th[i]);
            }
        }
        // The paper's "randomly initialise more specializers": new θ each time.
        let mut seen = vec![th[0].clone()];
        for _ in 0..3 {
            s.reinitialize(a, 0).unwrap();
            let now = thetas(&d, &mut s, a)[0].clone();
            assert!(seen.iter().all(|t| far(t, &now)), "{}: a re-initialised network proposes an old θ {now:?}", op.name);
            seen.push(now);
        }
    }
    // Seeded: the same seed gives the same networks bit for bit.
    let (mut a, mut b) = (set(&d, 5), set(&d, 5));
    assert_eq!(thetas(&d, &mut a, 0), thetas(&d, &mut b, 0));
    let mut c = set(&d, 6);
    assert!(far(&thetas(&d, &mut a, 0)[0], &thetas(&d, &mut c, 0)[0]));
}

#[test]
fn deployment_moves_the_networks_reproducibly() {
    let d = domain();
    let params = |s: &SpecializerSet| -> Vec<Vec<f64>> { s.all_nets().into_iter().map(|(a, i)| s.params(a, i).unwrap()).collect() };
    let deploy = || {
        let mut s = set(&d, 2);
        let cfg = AdaptConfig { learner: Learner::ad(), batches: 2, batch_samples: 4, ss_batch: 1, ad: AdConfig { batch: 4, ..AdConfig::default() }, subset: SubsetConfig::default(), seed: 4, keep_optimizer: false };
        let before = params(&s);
        let report = adapt(&d, "eval_cyl_mid", &mut s, &cfg, &mut AdLearn, &mut RrtConnect::new(0)).unwrap_or_else(|e| panic!("{e}"));
        (before, params(&s), report.stats)
    };
    let (before, after, stats) = deploy();
    assert!(stats.adam_steps > 0, "deployment took no optimiser step: {stats:?}");
    let moved = before.iter().zip(&after).filter(|(b, a)| b != a).count();
    assert!(moved >= 2, "deployment moved {moved} networks ({stats:?})");
    let (_, again, _) = deploy();
    assert_eq!(after, again, "same seed, same deployed weights bit for bit");
}

/// `learned.turn`: moveToGrasp's x, y offsets turn with the final yaw, and
/// the Jacobian ∂θ/∂y that L_τ's gradient goes through matches central
/// finite differences of θ in the network output (moved through the output
/// layer's biases, the last values of the flat layout: ∂y_c/∂b_c = 1).
#[test]
fn turned_offsets_have_the_jacobian_of_their_theta() {
    let d = domain();
    let (a, op) = d.operator("moveToGrasp").unwrap();
    assert!(op.learned_turn.is_some(), "tabletop's moveToGrasp takes its x, y offsets in the hand's frame");
    let mut s = set(&d, 5);
    let p = generate(&d, "eval_mix_all", 1, 3).unwrap();
    let view = p.view();
    let args = vec![p.scene.objects[0].name.clone()];
    let x = s.features(&d, a, &view, &args, 0).unwrap();
    let base = s.base(&d, a, 0, &view, &args, 0).unwrap();
    let (th, jac) = s.theta_and_jacobian(&d, a, 0, &x, &base).unwrap();
    assert_eq!(th, s.theta_from(&d, a, 0, &x, &base).unwrap());
    let k = th.len();
    let inside = |r: usize| th[r] > op.params.lower[r] + 1e-3 && th[r] < op.params.upper[r] - 1e-3;
    assert!(inside(0) && inside(1) && inside(3), "the test wants an unclamped θ: {th:?}");
    let w = s.params(a, 0).unwrap();
    let n = w.len();
    let h = 1e-6;
    let mut theta_at = |c: usize, dy: f64| {
        let mut wc = w.clone();
        wc[n - k + c] += dy;
        s.set_params(a, 0, &wc).unwrap();
        s.theta_from(&d, a, 0, &x, &base).unwrap()
    };
    let mut coupled = 0;
    for c in 0..k {
        let (plus, minus) = (theta_at(c, h), theta_at(c, -h));
        for r in (0..k).filter(|&r| inside(r)) {
            let fd = (plus[r] - minus[r]) / (2.0 * h);
            let an = jac[r * k + c];
            assert!((fd - an).abs() <= 1e-5 * (1.0 + an.abs()), "∂θ_{r}/∂y_{c}: finite difference {fd}, Jacobian {an}");
            if r != c && an.abs() > 1e-6 {
                coupled += 1;
            }
        }
    }
    // x and y depend on each other's offsets and on the yaw
    assert_eq!(coupled, 4, "off-diagonal terms of the turned offsets");
}

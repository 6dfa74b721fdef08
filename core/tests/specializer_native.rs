//! The native specializer backend, exercised through the LOADED plugin (the
//! C-ABI vtable and the core-side adapter), as the learning loop uses it.
//!
//! `cargo test -p metatamp-core` builds the plugin (a dev-dependency) into
//! `target/<profile>/deps/`, where the loader looks next to test binaries.

use std::time::Instant;

use metatamp::plugin::PluginError;
use metatamp::specializer::open_backend;
use metatamp_plugin_api::{AdamConfig, NetSpec, SpecializerBackend, optimizer_state_len};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn backend() -> Box<dyn SpecializerBackend> {
    open_backend("native", &[]).unwrap_or_else(|e| panic!("{e}"))
}

fn small() -> NetSpec {
    NetSpec { inputs: 5, outputs: 3, hidden: vec![6, 5] }
}

fn random_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn params(b: &dyn SpecializerBackend, net: usize) -> Vec<f64> {
    let mut p = vec![0.0; b.num_params(net).unwrap()];
    b.get_params(net, &mut p).unwrap();
    p
}

fn grad(b: &dyn SpecializerBackend, net: usize) -> Vec<f64> {
    let mut g = vec![0.0; b.num_params(net).unwrap()];
    b.get_grad(net, &mut g).unwrap();
    g
}

/// L = Σ_rows Σ_i c_i y_i² for the test's fixed weights c.
fn loss(b: &mut dyn SpecializerBackend, net: usize, x: &[f64], batch: usize, c: &[f64]) -> f64 {
    let n_out = c.len();
    let mut y = vec![0.0; batch * n_out];
    b.forward(net, x, batch, &mut y).unwrap();
    y.chunks(n_out).map(|r| r.iter().zip(c).map(|(y, c)| c * y * y).sum::<f64>()).sum()
}

#[test]
fn backward_matches_central_finite_differences_for_every_parameter() {
    let mut b = backend();
    let spec = small();
    let net = b.add_network(&spec, 7).unwrap();
    assert_eq!(b.spec(net).unwrap(), spec);
    assert_eq!(b.num_params(net).unwrap(), spec.num_params());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let c = [0.7, -1.3, 2.1];
    // A larger batch first, so the gradient below runs on reused, partly stale buffers.
    let x_big = random_vec(&mut rng, 9 * spec.inputs);
    let mut y_big = vec![0.0; 9 * spec.outputs];
    b.forward(net, &x_big, 9, &mut y_big).unwrap();

    // Generic parameters: with the initial zero biases, a row whose previous
    // layer is all dead sits exactly on a ReLU kink, where differences are one-sided.
    let p_generic = random_vec(&mut rng, spec.num_params());
    b.set_params(net, &p_generic).unwrap();

    let batch = 4;
    let x = random_vec(&mut rng, batch * spec.inputs);
    let mut y = vec![0.0; batch * spec.outputs];
    b.zero_grad();
    b.forward(net, &x, batch, &mut y).unwrap();
    let gy: Vec<f64> = y.iter().enumerate().map(|(k, y)| 2.0 * c[k % 3] * y).collect();
    b.backward(net, &gy).unwrap();
    let analytic = grad(&*b, net);

    let p0 = params(&*b, net);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for j in 0..p0.len() {
        let mut p = p0.clone();
        p[j] = p0[j] + h;
        b.set_params(net, &p).unwrap();
        let lp = loss(&mut *b, net, &x, batch, &c);
        p[j] = p0[j] - h;
        b.set_params(net, &p).unwrap();
        let lm = loss(&mut *b, net, &x, batch, &c);
        let numeric = (lp - lm) / (2.0 * h);
        let err = (numeric - analytic[j]).abs() / analytic[j].abs().max(numeric.abs()).max(1.0);
        assert!(err < 1e-7, "parameter {j}: backward {} vs finite difference {numeric}", analytic[j]);
        worst = worst.max(err);
    }
    // The check means something only if the gradient does not vanish.
    let norm: f64 = analytic.iter().map(|g| g * g).sum::<f64>().sqrt();
    assert!(norm > 1e-2, "gradient norm {norm}");
    let nonzero = analytic.iter().filter(|g| g.abs() > 1e-9).count();
    assert!(nonzero > p0.len() / 2, "only {nonzero} of {} gradient entries are non-zero", p0.len());
    eprintln!("worst relative error {worst:e}");

    // Backward accumulates; zero_grad clears.
    b.set_params(net, &p0).unwrap();
    b.forward(net, &x, batch, &mut y).unwrap();
    b.backward(net, &gy).unwrap();
    let twice = grad(&*b, net);
    for (t, a) in twice.iter().zip(&analytic) {
        assert!((t - 2.0 * a).abs() <= 1e-12 * a.abs().max(1.0));
    }
    b.zero_grad();
    assert!(grad(&*b, net).iter().all(|&g| g == 0.0));
}

#[test]
fn single_row_forward_agrees_with_the_batched_pass() {
    // Batch 1 takes its own (dot-product) path; it must compute the same function.
    let mut b = backend();
    let spec = NetSpec::paper(60, 5);
    let net = b.add_network(&spec, 21).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let x = random_vec(&mut rng, 32 * 60);
    let mut y = vec![0.0; 32 * 5];
    b.forward(net, &x, 32, &mut y).unwrap();
    assert!(y.iter().any(|v| v.abs() > 1e-3), "outputs all ~0: {y:?}");
    let mut y1 = [0.0; 5];
    for (row, yb) in x.chunks(60).zip(y.chunks(5)) {
        b.forward(net, row, 1, &mut y1).unwrap();
        for (a, c) in y1.iter().zip(yb) {
            assert!((a - c).abs() <= 1e-12 * c.abs().max(1.0), "{a} vs {c}");
        }
    }
    // The batch-1 pass also leaves activations a backward pass can use.
    b.backward(net, &[1.0; 5]).unwrap();
    assert!(grad(&*b, net).iter().any(|&g| g != 0.0));
}

#[test]
fn adam_step_follows_the_formula_and_the_decay_schedule() {
    let mut b = backend();
    // y = w x + b: with x = 1 and output gradient g, dL/dw = dL/db = g.
    let net = b.add_network(&NetSpec { inputs: 1, outputs: 1, hidden: vec![] }, 0).unwrap();
    let adam = AdamConfig::default();
    b.set_params(net, &[0.5, -0.25]).unwrap();
    let mut y = [0.0];
    b.forward(net, &[1.0], 1, &mut y).unwrap();
    assert_eq!(y[0], 0.25);
    let g = 0.3;
    b.backward(net, &[g]).unwrap();
    b.step(&[net], &adam).unwrap();
    // First step: bias-corrected m̂ = g, v̂ = g², so each parameter moves by lr · g / (|g| + eps).
    let d = adam.lr * g / (g + adam.eps);
    let p = params(&*b, net);
    assert!((p[0] - (0.5 - d)).abs() < 1e-15 && (p[1] - (-0.25 - d)).abs() < 1e-15, "{p:?}");

    // From step 1000 on the rate is 0.9 · lr; bias correction uses t = 1001.
    let mut s = vec![0.0; optimizer_state_len(2)];
    s[0] = 1000.0;
    b.set_optimizer_state(net, &s).unwrap();
    b.step(&[net], &adam).unwrap();
    let (m, v) = ((1.0 - adam.beta1) * g, (1.0 - adam.beta2) * g * g);
    let (m_hat, v_hat) = (m / (1.0 - adam.beta1.powi(1001)), v / (1.0 - adam.beta2.powi(1001)));
    let d2 = 0.9 * adam.lr * m_hat / (v_hat.sqrt() + adam.eps);
    let q = params(&*b, net);
    assert!((q[0] - (p[0] - d2)).abs() < 1e-15, "{q:?} vs {}", p[0] - d2);
    assert_eq!(b.get_optimizer_state(net).unwrap()[0], 1001.0);
}

#[test]
fn adam_reduces_a_regression_loss_over_200_steps() {
    let mut b = backend();
    let spec = NetSpec { inputs: 4, outputs: 2, hidden: vec![16, 8] };
    let net = b.add_network(&spec, 3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let target = |x: &[f64]| [x[0] - 2.0 * x[1] + 0.5 * x[2] * x[3], (x[0] + x[3]).abs() - 0.3];
    let batch = 32;
    let eval_x = random_vec(&mut rng, 256 * spec.inputs);
    let eval_mse = |b: &mut dyn SpecializerBackend| {
        let mut y = vec![0.0; 256 * 2];
        b.forward(net, &eval_x, 256, &mut y).unwrap();
        let mut s = 0.0;
        for (x, y) in eval_x.chunks(4).zip(y.chunks(2)) {
            let t = target(x);
            s += (y[0] - t[0]).powi(2) + (y[1] - t[1]).powi(2);
        }
        s / 256.0
    };
    let before = eval_mse(&mut *b);
    let adam = AdamConfig::default();
    let mut y = vec![0.0; batch * 2];
    let mut gy = vec![0.0; batch * 2];
    for _ in 0..200 {
        let x = random_vec(&mut rng, batch * spec.inputs);
        b.zero_grad();
        b.forward(net, &x, batch, &mut y).unwrap();
        for ((g, y), x) in gy.chunks_mut(2).zip(y.chunks(2)).zip(x.chunks(4)) {
            let t = target(x);
            g[0] = 2.0 * (y[0] - t[0]) / batch as f64;
            g[1] = 2.0 * (y[1] - t[1]) / batch as f64;
        }
        b.backward(net, &gy).unwrap();
        b.step(&[net], &adam).unwrap();
    }
    let after = eval_mse(&mut *b);
    eprintln!("held-out MSE {before:.4} -> {after:.4}");
    assert!(after < 0.25 * before, "MSE {before} -> {after}");
}

#[test]
fn same_seed_gives_identical_weights_in_separate_backends() {
    let spec = NetSpec::paper(60, 5);
    let mut a = backend();
    let mut b = backend();
    let ia = a.add_network(&spec, 42).unwrap();
    b.add_network(&small(), 1).unwrap();
    let ib = b.add_network(&spec, 42).unwrap();
    let ic = b.add_network(&spec, 43).unwrap();
    let (pa, pb, pc) = (params(&*a, ia), params(&*b, ib), params(&*b, ic));
    assert_eq!(pa.len(), spec.num_params());
    assert!(pa.iter().zip(&pb).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_ne!(pa, pc);
    // Biases start at zero, weights within the He bound of the first layer.
    let bound = (6.0f64 / 60.0).sqrt();
    assert!(pa[..6000].iter().all(|w| w.abs() < bound) && pa[6000..6100].iter().all(|&b| b == 0.0));
}

#[test]
fn params_round_trip_and_change_the_output() {
    let mut b = backend();
    let net = b.add_network(&small(), 9).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let x = random_vec(&mut rng, 5);
    let mut y0 = [0.0; 3];
    b.forward(net, &x, 1, &mut y0).unwrap();
    let p = random_vec(&mut rng, b.num_params(net).unwrap());
    b.set_params(net, &p).unwrap();
    assert_eq!(params(&*b, net), p);
    let mut y1 = [0.0; 3];
    b.forward(net, &x, 1, &mut y1).unwrap();
    assert_ne!(y0, y1);
}

#[test]
fn only_the_listed_networks_are_stepped() {
    let mut b = backend();
    let n0 = b.add_network(&small(), 1).unwrap();
    let n1 = b.add_network(&small(), 2).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let x = random_vec(&mut rng, 2 * 5);
    let mut y = [0.0; 6];
    for n in [n0, n1] {
        b.forward(n, &x, 2, &mut y).unwrap();
        b.backward(n, &[1.0; 6]).unwrap();
    }
    let (p0, p1) = (params(&*b, n0), params(&*b, n1));
    b.step(&[n1], &AdamConfig::default()).unwrap();
    assert_eq!(params(&*b, n0), p0);
    assert_ne!(params(&*b, n1), p1);
    assert_eq!(b.get_optimizer_state(n0).unwrap()[0], 0.0);
    assert_eq!(b.get_optimizer_state(n1).unwrap()[0], 1.0);
}

#[test]
fn clone_is_deep_and_outlives_the_original() {
    let mut a = backend();
    let net = a.add_network(&small(), 4).unwrap();
    let p = params(&*a, net);
    let mut c = a.clone_backend().unwrap();
    assert_eq!(c.num_networks(), 1);
    assert_eq!(params(&*c, net), p);
    let x = [0.1, -0.2, 0.3, 0.4, -0.5];
    let mut y = [0.0; 3];
    c.forward(net, &x, 1, &mut y).unwrap();
    c.backward(net, &[1.0, 1.0, 1.0]).unwrap();
    c.step(&[net], &AdamConfig::default()).unwrap();
    c.add_network(&small(), 5).unwrap();
    assert_ne!(params(&*c, net), p);
    assert_eq!(params(&*a, net), p, "stepping the clone changed the original");
    assert!(grad(&*a, net).iter().all(|&g| g == 0.0));
    assert_eq!(a.num_networks(), 1);
    assert_eq!(a.get_optimizer_state(net).unwrap()[0], 0.0);
    // The clone keeps the plugin library loaded on its own.
    drop(a);
    c.forward(net, &x, 1, &mut y).unwrap();
    assert!(y.iter().all(|v| v.is_finite()));
}

#[test]
fn optimizer_state_round_trip_gives_identical_subsequent_steps() {
    let spec = small();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let batches: Vec<Vec<f64>> = (0..6).map(|_| random_vec(&mut rng, 8 * spec.inputs)).collect();
    let adam = AdamConfig { decay_every: 2, ..AdamConfig::default() };
    let train = |b: &mut dyn SpecializerBackend, net: usize, x: &[f64]| {
        let mut y = vec![0.0; 8 * 3];
        b.zero_grad();
        b.forward(net, x, 8, &mut y).unwrap();
        let gy: Vec<f64> = y.iter().map(|v| v - 0.5).collect();
        b.backward(net, &gy).unwrap();
        b.step(&[net], &adam).unwrap();
    };
    let mut a = backend();
    let na = a.add_network(&spec, 1).unwrap();
    for x in &batches[..3] {
        train(&mut *a, na, x);
    }
    let (p, s) = (params(&*a, na), a.get_optimizer_state(na).unwrap());
    assert_eq!(s.len(), optimizer_state_len(spec.num_params()));
    assert_eq!(s[0], 3.0);

    let mut b = backend();
    let nb = b.add_network(&spec, 999).unwrap();
    b.set_params(nb, &p).unwrap();
    b.set_optimizer_state(nb, &s).unwrap();
    assert_eq!(b.get_optimizer_state(nb).unwrap(), s);
    for x in &batches[3..] {
        train(&mut *a, na, x);
        train(&mut *b, nb, x);
    }
    let (pa, pb) = (params(&*a, na), params(&*b, nb));
    assert!(pa.iter().zip(&pb).all(|(x, y)| x.to_bits() == y.to_bits()));

    // Without the restored state the steps differ (the test can fail).
    let mut fresh = backend();
    let nf = fresh.add_network(&spec, 1).unwrap();
    fresh.set_params(nf, &p).unwrap();
    for x in &batches[3..] {
        train(&mut *fresh, nf, x);
    }
    assert_ne!(params(&*fresh, nf), pa);
}

#[test]
fn wrong_calls_are_errors_not_panics() {
    let mut b = backend();
    let msg = |r: Result<(), metatamp_plugin_api::BackendError>| r.unwrap_err().message;
    assert!(msg(b.forward(0, &[0.0; 5], 1, &mut [0.0; 3])).contains("no networks yet"));
    assert!(b.add_network(&NetSpec { inputs: 5, outputs: 0, hidden: vec![] }, 0).unwrap_err().message.contains("outputs"));
    assert!(b.add_network(&NetSpec { inputs: usize::MAX / 2, outputs: 3, hidden: vec![] }, 0).is_err());
    assert_eq!(b.num_networks(), 0);
    let net = b.add_network(&small(), 0).unwrap();
    let n = b.num_params(net).unwrap();

    assert!(msg(b.backward(net, &[0.0; 3])).contains("call forward first"));
    assert!(msg(b.forward(net, &[0.0; 4], 1, &mut [0.0; 3])).contains("input values"));
    assert!(msg(b.forward(net, &[0.0; 10], 2, &mut [0.0; 3])).contains("outputs"));
    assert!(msg(b.forward(net, &[], 0, &mut [])).contains("at least 1"));
    assert!(msg(b.forward(3, &[0.0; 5], 1, &mut [0.0; 3])).contains("networks 0..0"));
    b.forward(net, &[0.1; 10], 2, &mut [0.0; 6]).unwrap();
    assert!(msg(b.backward(net, &[0.0; 3])).contains("batch 2"));
    assert!(msg(b.get_params(net, &mut vec![0.0; n - 1])).contains(&n.to_string()));
    assert!(msg(b.set_params(net, &vec![0.0; n + 1])).contains("set_params"));
    let mut bad = vec![0.0; n];
    bad[3] = f64::NAN;
    assert!(msg(b.set_params(net, &bad)).contains("parameter 3"));
    assert!(msg(b.get_grad(net, &mut [])).contains("get_grad"));
    assert!(b.spec(1).is_err() && b.num_params(1).is_err() && b.get_optimizer_state(1).is_err());
    assert!(msg(b.set_optimizer_state(net, &vec![0.0; n])).contains("set_optimizer_state"));
    let mut s = vec![0.0; optimizer_state_len(n)];
    s[0] = 1.5;
    assert!(msg(b.set_optimizer_state(net, &s)).contains("step count"));
    s[0] = 1.0;
    s[n + 1] = -1.0;
    assert!(msg(b.set_optimizer_state(net, &s)).contains("second moment"));
    let adam = AdamConfig::default();
    assert!(msg(b.step(&[net, net], &adam)).contains("listed twice"));
    assert!(msg(b.step(&[net, 7], &adam)).contains("no network 7"));
    assert!(msg(b.step(&[net], &AdamConfig { beta2: 1.5, ..adam })).contains("Adam"));
    // A non-finite output gradient poisons the gradient; step refuses it.
    b.forward(net, &[0.1; 5], 1, &mut [0.0; 3]).unwrap();
    b.backward(net, &[f64::INFINITY, 0.0, 0.0]).unwrap();
    let p = params(&*b, net);
    assert!(msg(b.step(&[net], &adam)).contains("not finite"));
    assert_eq!(params(&*b, net), p, "a failed step changed parameters");
    assert_eq!(b.get_optimizer_state(net).unwrap()[0], 0.0);
    // The backend still works after all that.
    b.zero_grad();
    b.forward(net, &[0.1; 5], 1, &mut [0.0; 3]).unwrap();
    b.backward(net, &[1.0, 0.0, 0.0]).unwrap();
    b.step(&[net], &adam).unwrap();
}

#[test]
fn unknown_backends_are_clear_errors() {
    let e = match open_backend("tch", &[]) {
        Err(e) => e,
        Ok(_) => return, // a tch backend was built and found: nothing to check
    };
    assert!(matches!(e, PluginError::UnknownBackend { .. }), "{e:?}");
    let m = e.to_string();
    assert!(m.contains("the tch backend is not built") && m.contains("README") && m.contains("`native`"), "{m}");
    let m = open_backend("nosuch", &[]).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(m.contains("no specializer-backend plugin named `nosuch`") && m.contains("`native`"), "{m}");
    // A planner plugin is not a backend (rrt-connect is built by this crate's tests too).
    assert!(open_backend("rrt-connect", &[]).is_err());
}

fn median_us(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// Not a timed test: prints a table. Run with
/// `cargo test -p metatamp-core --release --test specializer_native -- --ignored --nocapture`.
#[test]
#[ignore]
fn bench_paper_sized_network() {
    let (f, p) = (60, 5);
    let spec = NetSpec::paper(f, p);
    let mut b = backend();
    let net = b.add_network(&spec, 1).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let x32 = random_vec(&mut rng, 32 * f);
    let g32 = random_vec(&mut rng, 32 * p);
    let mut y32 = vec![0.0; 32 * p];
    let mut y1 = vec![0.0; p];
    let adam = AdamConfig::default();
    let reps = 3000;
    let time = |mut f: Box<dyn FnMut() + '_>| {
        for _ in 0..200 {
            f();
        }
        median_us(
            (0..reps)
                .map(|_| {
                    let t = Instant::now();
                    f();
                    t.elapsed().as_secs_f64() * 1e6
                })
                .collect(),
        )
    };
    let fwd1 = {
        let b = &mut *b;
        let x = &x32[..f];
        let y = &mut y1;
        time(Box::new(move || b.forward(net, x, 1, y).unwrap()))
    };
    let fwd32 = {
        let b = &mut *b;
        let (x, y) = (&x32, &mut y32);
        time(Box::new(move || b.forward(net, x, 32, y).unwrap()))
    };
    let train = {
        let b = &mut *b;
        let (x, y, g, adam) = (&x32, &mut y32, &g32, &adam);
        time(Box::new(move || {
            b.zero_grad();
            b.forward(net, x, 32, y).unwrap();
            b.backward(net, g).unwrap();
            b.step(&[net], adam).unwrap();
        }))
    };
    println!("native backend, [{f} -> 100, 50, 20 -> {p}], {} params, median of {reps}:", spec.num_params());
    println!("  forward batch 1                      {fwd1:8.2} µs");
    println!("  forward batch 32                     {fwd32:8.2} µs");
    println!("  train step batch 32 (fwd+bwd+Adam)   {train:8.2} µs");
}

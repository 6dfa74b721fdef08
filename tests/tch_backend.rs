//! The tch (libtorch) specializer backend against the native one, both opened
//! by name through the plugin loader as the CLI opens them: the same
//! training (five Adam steps from the same weights), checkpoints moving
//! between the backends, errors on bad calls, and the advice given where the
//! tch backend is not installed.
//!
//! The tch plugin is not built by `cargo build --workspace` (it needs
//! libtorch); `bash tools/setup-libtorch.sh` builds it into `target/<profile>/`.
//! Where it is absent these tests print a skip line and pass, unless
//! `METATAMP_REQUIRE_TCH=1` (CI sets it), where they fail.

use std::path::{Path, PathBuf};
use std::process::Command;

use metatamp::plugin::PluginError;
use metatamp::specializer::open_backend;
use metatamp_plugin_api::{AdamConfig, NetSpec, SpecializerBackend};
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::meta::Learner;
use metatamp_tamp::learn::specializers::{PAPER_HIDDEN, SpecializerSet};
use metatamp_tamp::{Domain, TaskRole, generate};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const INSTALL: &str = "install libtorch and build the plugin with `bash tools/setup-libtorch.sh`";

/// Agreement asked of the two backends (they differ only in summation order).
const TOL: f64 = 1e-5;

fn native() -> Box<dyn SpecializerBackend> {
    open_backend("native", &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// Whether a missing tch backend fails the tests (CI) instead of skipping them.
fn required() -> bool {
    std::env::var("METATAMP_REQUIRE_TCH").is_ok_and(|v| v == "1")
}

/// The tch backend, or `None` (after a skip line) where it is not installed.
fn tch(test: &str) -> Option<Box<dyn SpecializerBackend>> {
    match open_backend("tch", &[]) {
        Ok(b) => Some(b),
        Err(e) => {
            if required() {
                panic!("METATAMP_REQUIRE_TCH=1 but the tch backend cannot be opened: {e}\n{INSTALL}");
            }
            eprintln!("skipped {test}: the tch backend is not installed ({INSTALL}; set METATAMP_REQUIRE_TCH=1 to make this a failure)");
            None
        }
    }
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

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn forward(b: &mut dyn SpecializerBackend, net: usize, x: &[f64], batch: usize) -> Vec<f64> {
    let mut y = vec![0.0; batch * b.spec(net).unwrap().outputs];
    b.forward(net, x, batch, &mut y).unwrap_or_else(|e| panic!("{e}"));
    y
}

/// One MSE step on `(x, target)`: forward, `dL/dy = 2 (y - target) / batch`
/// (computed here from the backend's own outputs), backward, Adam on `nets`.
/// Returns the outputs.
fn mse_step(
    b: &mut dyn SpecializerBackend,
    net: usize,
    x: &[f64],
    target: &[f64],
    batch: usize,
    adam: &AdamConfig,
) -> Vec<f64> {
    b.zero_grad();
    let y = forward(b, net, x, batch);
    let gy: Vec<f64> = y.iter().zip(target).map(|(y, t)| 2.0 * (y - t) / batch as f64).collect();
    b.backward(net, &gy).unwrap_or_else(|e| panic!("{e}"));
    b.step(&[net], adam).unwrap_or_else(|e| panic!("{e}"));
    y
}

#[test]
fn same_weights_and_data_give_the_same_five_adam_steps() {
    let Some(mut t) = tch("same_weights_and_data_give_the_same_five_adam_steps") else { return };
    let mut n = native();
    let spec = NetSpec::paper(14, 5);
    // Two networks each, so that stepping one must leave the other alone.
    for b in [&mut n, &mut t] {
        assert_eq!(b.add_network(&spec, 41).unwrap(), 0);
        assert_eq!(b.add_network(&spec, 42).unwrap(), 1);
    }
    // Same seed, same initialisation in both backends (bit for bit).
    assert_eq!(params(&*n, 0), params(&*t, 0), "the backends initialise differently from one seed");
    // The test's premise all the same: tch starts from the native weights.
    let p0 = params(&*n, 0);
    t.set_params(0, &p0).unwrap();
    let untouched = params(&*t, 1);

    let batch = 32;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // A decay every 2 steps, so that five steps cross two decays.
    let adam = AdamConfig { decay_every: 2, ..AdamConfig::default() };
    let mut worst: f64 = 0.0;
    for k in 0..5 {
        let x = random_vec(&mut rng, batch * spec.inputs);
        let target = random_vec(&mut rng, batch * spec.outputs);
        let yn = mse_step(&mut *n, 0, &x, &target, batch, &adam);
        let yt = mse_step(&mut *t, 0, &x, &target, batch, &adam);
        let (dy, dg, dp) = (max_diff(&yn, &yt), max_diff(&grad(&*n, 0), &grad(&*t, 0)), max_diff(&params(&*n, 0), &params(&*t, 0)));
        eprintln!("step {k}: max |Δ| outputs {dy:.2e}, gradients {dg:.2e}, parameters {dp:.2e}");
        assert!(dy < TOL && dg < TOL && dp < TOL, "step {k}: outputs {dy:e}, gradients {dg:e}, parameters {dp:e}");
        worst = worst.max(dy).max(dp);
    }
    // The steps moved the weights (else agreement would be trivial) ...
    assert!(max_diff(&params(&*t, 0), &p0) > 1e-3, "five steps did not move the parameters");
    // ... and the same outputs after training, batch 1 included.
    let x = random_vec(&mut rng, 3 * spec.inputs);
    assert!(max_diff(&forward(&mut *n, 0, &x, 3), &forward(&mut *t, 0, &x, 3)) < TOL);
    assert!(max_diff(&forward(&mut *n, 0, &x[..14], 1), &forward(&mut *t, 0, &x[..14], 1)) < TOL);
    // Same Adam state, in the documented layout [t, m.., v..].
    let (sn, st) = (n.get_optimizer_state(0).unwrap(), t.get_optimizer_state(0).unwrap());
    assert_eq!(st[0], 5.0);
    assert!(max_diff(&sn, &st) < TOL, "optimiser states differ by {:e}", max_diff(&sn, &st));
    assert_eq!(params(&*t, 1), untouched, "network 1 was stepped");
    assert_eq!(t.get_optimizer_state(1).unwrap()[0], 0.0);
    eprintln!("worst difference over five steps: {worst:.2e}");

    // backward adds; zero_grad clears; a clone is deep.
    t.zero_grad();
    let x = random_vec(&mut rng, 4 * spec.inputs);
    let gy = random_vec(&mut rng, 4 * spec.outputs);
    forward(&mut *t, 0, &x, 4);
    t.backward(0, &gy).unwrap();
    let once = grad(&*t, 0);
    let mut c = t.clone_backend().unwrap();
    forward(&mut *t, 0, &x, 4);
    t.backward(0, &gy).unwrap();
    assert!(max_diff(&grad(&*t, 0), &once.iter().map(|g| 2.0 * g).collect::<Vec<_>>()) < 1e-12);
    assert_eq!(grad(&*c, 0), once, "the clone shares the gradient buffer");
    c.step(&[0], &adam).unwrap();
    assert_ne!(params(&*c, 0), params(&*t, 0));
    t.zero_grad();
    assert!(grad(&*t, 0).iter().all(|&g| g == 0.0));
}

/// The tabletop domain as shipped (random initialisation: nonzero outputs).
fn domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../domains/tabletop.rhai");
    Domain::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn new_set(d: &Domain, backend: Box<dyn SpecializerBackend>, name: &str, seed: u64) -> SpecializerSet {
    let task = d.tasks_of(TaskRole::Train).next().expect("tabletop has training tasks");
    let probe = generate(d, &task.name, 2, 0).unwrap_or_else(|e| panic!("{e}"));
    SpecializerSet::new(d, &probe, backend, name, &PAPER_HIDDEN, seed).unwrap_or_else(|e| panic!("{e}"))
}

/// A few Adam steps on every network of the set (synthetic pull towards 0.3),
/// so that checkpoints carry trained weights and non-trivial Adam state.
fn train(set: &mut SpecializerSet, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nets = set.all_nets();
    for _ in 0..3 {
        set.backend_mut().zero_grad();
        let mut ids = Vec::new();
        for &(a, i) in &nets {
            let spec = set.spec(a).clone();
            let id = set.net_id(a, i);
            let x = random_vec(&mut rng, 8 * spec.inputs);
            let y = forward(set.backend_mut(), id, &x, 8);
            let gy: Vec<f64> = y.iter().map(|y| (y - 0.3) / 8.0).collect();
            set.backend_mut().backward(id, &gy).unwrap();
            ids.push(id);
        }
        set.backend_mut().step(&ids, &AdamConfig::default()).unwrap();
    }
}

/// Outputs of every network of `set` on the same random features.
fn outputs(set: &mut SpecializerSet, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    set.all_nets()
        .into_iter()
        .map(|(a, i)| {
            let x = random_vec(&mut rng, set.spec(a).inputs);
            set.forward(a, i, &x).unwrap_or_else(|e| panic!("{e}"))
        })
        .collect()
}

fn assert_same_sets(a: &mut SpecializerSet, b: &mut SpecializerSet, what: &str) {
    let nets = a.all_nets();
    assert_eq!(nets, b.all_nets());
    for &(op, i) in &nets {
        assert_eq!(a.params(op, i).unwrap(), b.params(op, i).unwrap(), "{what}: parameters of {op}[{i}]");
        assert_eq!(a.optimizer_state(op, i).unwrap(), b.optimizer_state(op, i).unwrap(), "{what}: Adam state of {op}[{i}]");
        assert_eq!(a.active(op), b.active(op));
    }
    let (ya, yb) = (outputs(a, 9), outputs(b, 9));
    let worst = ya.iter().zip(&yb).map(|(x, y)| max_diff(x, y)).fold(0.0, f64::max);
    eprintln!("{what}: {} networks, max |Δ| outputs {worst:.2e}", nets.len());
    assert!(worst < TOL, "{what}: outputs differ by {worst:e}");
    assert!(ya.iter().flatten().any(|v| v.abs() > 1e-6), "{what}: outputs all zero");
}

fn save(d: &Domain, set: &SpecializerSet, path: &Path) -> Checkpoint {
    Checkpoint::capture(d, set, Learner::ad(), 3, serde_json::json!({ "test": "tch_backend" }))
        .unwrap_or_else(|e| panic!("{e}"))
        .save(path)
        .unwrap_or_else(|e| panic!("{e}"));
    Checkpoint::load(path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn checkpoints_move_between_the_native_and_tch_backends() {
    let Some(t) = tch("checkpoints_move_between_the_native_and_tch_backends") else { return };
    let d = domain();
    let dir = tempfile::tempdir().unwrap();

    // Trained with native, written, restored into tch.
    let path = dir.path().join("native.json");
    let mut trained = new_set(&d, native(), "native", 17);
    train(&mut trained, 1);
    let ck = save(&d, &trained, &path);
    assert_eq!(ck.backend, "native");
    let mut in_tch = ck.restore(&path, &d, t).unwrap_or_else(|e| panic!("{e}"));
    assert_same_sets(&mut trained, &mut in_tch, "native checkpoint in tch");

    // Trained with tch, written, restored into native.
    let path = dir.path().join("tch.json");
    let mut trained = new_set(&d, open_backend("tch", &[]).unwrap(), "tch", 23);
    // Same seed, same fresh networks in either backend.
    let mut fresh_native = new_set(&d, native(), "native", 23);
    assert_same_sets(&mut fresh_native, &mut trained, "fresh sets from one seed");
    train(&mut trained, 2);
    let ck = save(&d, &trained, &path);
    assert_eq!(ck.backend, "tch");
    let mut in_native = ck.restore(&path, &d, native()).unwrap_or_else(|e| panic!("{e}"));
    assert_same_sets(&mut trained, &mut in_native, "tch checkpoint in native");
}

#[test]
fn bad_calls_are_errors_not_panics() {
    let Some(mut t) = tch("bad_calls_are_errors_not_panics") else { return };
    let spec = NetSpec { inputs: 3, outputs: 2, hidden: vec![4] };
    let net = t.add_network(&spec, 1).unwrap();
    let n = spec.num_params();
    let expect = |r: Result<(), metatamp_plugin_api::BackendError>, words: &str| {
        let e = r.expect_err(&format!("expected an error mentioning `{words}`"));
        assert!(e.message.contains(words), "`{e}` does not mention `{words}`");
        assert!(!e.message.contains("panicked"), "a panic, not an error: {e}");
    };
    let mut y = [0.0; 2];
    expect(t.forward(net, &[1.0, 2.0], 1, &mut y), "input values");
    expect(t.forward(net, &[1.0, 2.0, 3.0], 1, &mut [0.0; 3]), "outputs");
    expect(t.forward(net, &[], 0, &mut []), "batch");
    expect(t.forward(7, &[1.0, 2.0, 3.0], 1, &mut y), "no network 7");
    expect(t.backward(net, &[1.0, 1.0]), "no forward pass");
    t.forward(net, &[1.0, 2.0, 3.0], 1, &mut y).unwrap();
    expect(t.backward(net, &[1.0, 1.0, 1.0, 1.0]), "batch 1");
    expect(t.set_params(net, &vec![0.0; n - 1]), "buffer holds");
    let mut nan = vec![0.0; n];
    nan[3] = f64::NAN;
    expect(t.set_params(net, &nan), "parameter 3");
    expect(t.get_params(net, &mut vec![0.0; n + 1]), "buffer holds");
    expect(t.get_grad(3, &mut vec![0.0; n]), "no network 3");
    expect(t.step(&[net, net], &AdamConfig::default()), "listed twice");
    expect(t.step(&[net, 5], &AdamConfig::default()), "no network 5");
    expect(t.step(&[net], &AdamConfig { lr: -1.0, ..AdamConfig::default() }), "invalid Adam");
    expect(t.set_optimizer_state(net, &vec![0.0; 2 * n]), "buffer holds");
    let mut bad_t = vec![0.0; 1 + 2 * n];
    bad_t[0] = 1.5;
    expect(t.set_optimizer_state(net, &bad_t), "step count");
    expect(t.add_network(&NetSpec { inputs: 3, outputs: 2, hidden: vec![0] }, 1).map(drop), "width 0");
    expect(t.spec(9).map(drop), "no network 9");
    // Nothing above changed the network (a failed call leaves it as it was).
    assert_eq!(t.num_networks(), 1);
    assert_eq!(t.get_optimizer_state(net).unwrap()[0], 0.0);
    // A non-finite gradient refuses the step.
    t.zero_grad();
    t.forward(net, &[1.0, 2.0, 3.0], 1, &mut y).unwrap();
    t.backward(net, &[f64::INFINITY, 0.0]).unwrap();
    expect(t.step(&[net], &AdamConfig::default()), "not finite");
}

#[test]
fn asking_for_tch_where_it_is_not_installed_says_how_to_install_it() {
    // A copy of the CLI and of every other plugin in a directory of its own:
    // its plugin search path (the executable's directory and parent) holds
    // no tch plugin, as on a machine without libtorch.
    let dir = tempfile::tempdir().unwrap();
    let bin_dir = dir.path().join("bin");
    std::fs::create_dir(&bin_dir).unwrap();
    let exe = bin_dir.join("metatamp");
    let built = Path::new(env!("CARGO_BIN_EXE_metatamp"));
    std::fs::copy(built, &exe).unwrap();
    let built_dir = built.parent().unwrap();
    for d in [built_dir.join("deps"), built_dir.to_path_buf()] {
        for f in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let name = f.file_name().to_string_lossy().into_owned();
            if name.starts_with("libmetatamp_") && name.ends_with(".so") && !name.contains("_tch") {
                std::fs::copy(f.path(), bin_dir.join(&name)).unwrap();
            }
        }
    }
    let domain = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../domains/tabletop.rhai");
    let out = Command::new(&exe)
        .args(["meta-train", "--backend", "tch", "--iters", "1", "--quiet", "--domain"])
        .arg(&domain)
        .arg("--out")
        .arg(dir.path().join("ck.json"))
        .env_remove("METATAMP_PLUGIN_PATH")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "meta-train --backend tch succeeded without the plugin: {stderr}");
    assert!(stderr.contains("no specializer-backend plugin named `tch`"), "{stderr}");
    assert!(stderr.contains("tools/setup-libtorch.sh"), "the error does not say how to install it: {stderr}");
    assert!(stderr.contains("docs/tch.md"), "the error does not point at the docs: {stderr}");

    // In this process, where the plugin may be installed: either it opens, or
    // the error is the same advice.
    match open_backend("tch", &[]) {
        Ok(_) => {}
        Err(e @ PluginError::UnknownBackend { .. }) => assert!(e.to_string().contains("tools/setup-libtorch.sh"), "{e}"),
        Err(e) if required() => panic!("a tch plugin is present but does not load: {e}\n{INSTALL}"),
        Err(e) => eprintln!("note: a tch plugin is present but does not load ({e}); {INSTALL}"),
    }
}

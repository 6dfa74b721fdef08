//! Native vs tch backend on the paper's network ([60 → 100, 50, 20 → 5]):
//! forward at batch 1 (a specializer evaluated while planning) and 32, and a
//! train step at batch 32 (zero_grad + forward + backward + Adam step), as
//! medians in µs; for the breakdown also forward + backward at batch 32
//! (named "backward") and the Adam step alone. Both backends are opened from their plugin libraries and
//! called through the C-ABI vtable, as the core calls them.
//!
//! Run: `bash tools/test-tch.sh --bench`, or with LIBTORCH set,
//! `cargo bench --bench backends` in plugins/specializer-tch after
//! `cargo build --release -p metatamp-specializer-native` at the root.
//! Environment: BENCH_REPS (default 2000), BENCH_INPUTS (default 60),
//! BENCH_NATIVE / BENCH_TCH (library paths; default: the build outputs).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use metatamp_plugin_api::{
    ABI_VERSION, AdamConfig, DECLARATION_SYMBOL, NetSpec, PluginBackend, PluginDeclaration, PluginKind,
    SPECIALIZER_API_VERSION, SpecializerBackend, SpecializerBackendVTable,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Opens the specializer backend in the plugin library `path`.
fn open(path: &Path) -> Box<dyn SpecializerBackend> {
    // SAFETY: a benchmark over our own build outputs; the declaration is
    // checked (ABI, kind, API version) before the vtable is used, and the
    // library is leaked, so the vtable stays mapped for the whole run.
    unsafe {
        let lib = libloading::Library::new(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let lib: &'static libloading::Library = Box::leak(Box::new(lib));
        let decl = lib
            .get::<unsafe extern "C" fn() -> *const PluginDeclaration>(DECLARATION_SYMBOL)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))();
        let d = &*decl;
        assert!(
            d.abi_version == ABI_VERSION
                && d.kind == PluginKind::SpecializerBackend as u32
                && d.api_version == SPECIALIZER_API_VERSION,
            "{}: not a specializer backend of this ABI/API version (rebuild it)",
            path.display()
        );
        let vtable = &*(d.vtable as *const SpecializerBackendVTable);
        Box::new(PluginBackend::create(vtable, Arc::new(())).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
    }
}

/// `var`, else the first of `candidates` that exists.
fn library(var: &str, candidates: &[PathBuf]) -> PathBuf {
    if let Some(p) = std::env::var_os(var) {
        return PathBuf::from(p);
    }
    candidates.iter().find(|p| p.is_file()).cloned().unwrap_or_else(|| {
        panic!("no library at {candidates:?}; build it (see the header of benches/backends.rs) or set {var}")
    })
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).filter(|&v| v > 0).unwrap_or(default)
}

/// Median (and 10th/90th percentiles) of `reps` timings of `f`, in µs, after a warm-up.
fn time(reps: usize, mut f: impl FnMut()) -> [f64; 3] {
    for _ in 0..reps / 10 + 10 {
        f();
    }
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    let q = |p: f64| t[((t.len() - 1) as f64 * p).round() as usize];
    [q(0.5), q(0.1), q(0.9)]
}

fn bench(name: &str, b: &mut dyn SpecializerBackend, spec: &NetSpec, reps: usize) -> Vec<(String, [f64; 3])> {
    let net = b.add_network(spec, 1).expect("add_network");
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let x: Vec<f64> = (0..32 * spec.inputs).map(|_| rng.random_range(-1.0..1.0)).collect();
    let gy: Vec<f64> = (0..32 * spec.outputs).map(|_| rng.random_range(-0.1..0.1)).collect();
    let mut y = vec![0.0; 32 * spec.outputs];
    let adam = AdamConfig::default();
    let mut out = Vec::new();
    out.push((
        format!("{name} forward batch 1"),
        time(reps, || b.forward(net, &x[..spec.inputs], 1, &mut y[..spec.outputs]).expect("forward")),
    ));
    out.push((format!("{name} forward batch 32"), time(reps, || b.forward(net, &x, 32, &mut y).expect("forward"))));
    out.push((format!("{name} backward batch 32"), time(reps, || {
        b.forward(net, &x, 32, &mut y).expect("forward");
        b.backward(net, &gy).expect("backward");
    })));
    out.push((format!("{name} Adam step alone"), time(reps, || b.step(&[net], &adam).expect("step"))));
    out.push((
        format!("{name} train step batch 32"),
        time(reps, || {
            b.zero_grad();
            b.forward(net, &x, 32, &mut y).expect("forward");
            b.backward(net, &gy).expect("backward");
            b.step(&[net], &adam).expect("step");
        }),
    ));
    out
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else to parse.
    let reps = env_usize("BENCH_REPS", 2000);
    let spec = NetSpec::paper(env_usize("BENCH_INPUTS", 60), 5);
    // This binary is target/tch/<profile>/deps/backends-*; the root workspace's target is two levels up.
    let exe = std::env::current_exe().expect("current_exe");
    let profile_dir = exe.parent().and_then(Path::parent).expect("target/tch/<profile>/deps").to_path_buf();
    let root_target = profile_dir.parent().and_then(Path::parent).expect("target/").to_path_buf();
    let native_path = library(
        "BENCH_NATIVE",
        &["release", "debug"].map(|p| root_target.join(p).join("libmetatamp_specializer_native.so")),
    );
    let tch_path = library("BENCH_TCH", &[profile_dir.join("libmetatamp_specializer_tch.so")]);
    let mut native = open(&native_path);
    let mut tch = open(&tch_path);
    println!(
        "network {:?} ({} parameters), {reps} repetitions\nnative: {}\ntch:    {} (METATAMP_TCH_THREADS={})",
        spec.widths(),
        spec.num_params(),
        native_path.display(),
        tch_path.display(),
        std::env::var("METATAMP_TCH_THREADS").unwrap_or_else(|_| "unset: 1 thread".into())
    );
    let n = bench("native", native.as_mut(), &spec, reps);
    let t = bench("tch", tch.as_mut(), &spec, reps);
    println!("{:<28} {:>12} {:>12} {:>8}", "operation (median µs)", "native", "tch", "tch/nat");
    for ((name, a), (_, b)) in n.iter().zip(&t) {
        let op = name.trim_start_matches("native ");
        println!("{op:<28} {:>12.1} {:>12.1} {:>8.1}", a[0], b[0], b[0] / a[0]);
    }
    println!("(10th-90th percentiles)");
    for ((name, a), (_, b)) in n.iter().zip(&t) {
        let op = name.trim_start_matches("native ");
        println!("{op:<28} {:>5.1}-{:<6.1} {:>5.1}-{:<6.1}", a[1], a[2], b[1], b[2]);
    }
}

//! Native vs tch backend on the paper's network ([60 → 100, 50, 20 → 5]):
//! forward at batch 1 (a specializer evaluated while planning) and 32, and a
//! train step at batch 32 (zero_grad + forward + backward + Adam step), as
//! medians in µs. Both backends are called in-process (as rlibs): the plugin
//! boundary adds well under a microsecond per call.
//!
//! Run: `bash tools/test-tch.sh --bench` or, with LIBTORCH set,
//! `cargo bench --bench backends` in plugins/specializer-tch.
//! Options (environment): BENCH_REPS (default 2000), BENCH_INPUTS (default 60).

use std::time::Instant;

use metatamp_plugin_api::{AdamConfig, NetSpec, SpecializerBackend};
use metatamp_specializer_native::NativeBackend;
use metatamp_specializer_tch::TchBackend;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
    let mut native = NativeBackend::new();
    let mut tch = TchBackend::new();
    println!(
        "network {:?} ({} parameters), {reps} repetitions, libtorch threads {}",
        spec.widths(),
        spec.num_params(),
        tch::get_num_threads()
    );
    let n = bench("native", &mut native, &spec, reps);
    let t = bench("tch", &mut tch, &spec, reps);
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

//! Micro-benchmark of the native backend on the paper's network
//! ([F = 60 → 100, 50, 20 → P = 5]), called directly (no plugin boundary).
//! Prints median microseconds; run with
//! `cargo run -p metatamp-specializer-native --release --example bench`.

use std::time::Instant;

use metatamp_plugin_api::{AdamConfig, NetSpec, SpecializerBackend};
use metatamp_specializer_native::NativeBackend;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn median_us(reps: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..200 {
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
    t[reps / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (f, p) = (60, 5);
    let spec = NetSpec::paper(f, p);
    let mut b = NativeBackend::new();
    let net = b.add_network(&spec, 1)?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let x: Vec<f64> = (0..32 * f).map(|_| rng.random_range(-1.0..1.0)).collect();
    let g: Vec<f64> = (0..32 * p).map(|_| rng.random_range(-1.0..1.0)).collect();
    let (mut y1, mut y32) = (vec![0.0; p], vec![0.0; 32 * p]);
    let adam = AdamConfig::default();
    let reps = 5000;
    let fwd1 = median_us(reps, || b.forward(net, &x[..f], 1, &mut y1).expect("shapes match"));
    let fwd32 = median_us(reps, || b.forward(net, &x, 32, &mut y32).expect("shapes match"));
    let bwd32 = median_us(reps, || {
        b.forward(net, &x, 32, &mut y32).expect("shapes match");
        b.backward(net, &g).expect("shapes match");
    });
    let step = median_us(reps, || b.step(&[net], &adam).expect("finite gradient"));
    let train = median_us(reps, || {
        b.zero_grad();
        b.forward(net, &x, 32, &mut y32).expect("shapes match");
        b.backward(net, &g).expect("shapes match");
        b.step(&[net], &adam).expect("finite gradient");
    });
    println!("native backend (direct), [{f} -> 100, 50, 20 -> {p}], {} params, median of {reps}:", spec.num_params());
    println!("  forward batch 1                      {fwd1:8.2} µs");
    println!("  forward batch 32                     {fwd32:8.2} µs");
    println!("  forward + backward batch 32          {bwd32:8.2} µs");
    println!("  Adam step                            {step:8.2} µs");
    println!("  train step batch 32 (fwd+bwd+Adam)   {train:8.2} µs");
    Ok(())
}

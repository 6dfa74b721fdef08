//! The native specializer backend: fully connected networks (ReLU hidden
//! layers, linear output) trained by Adam, in plain Rust with `f64`
//! throughout, so that gradient checks against finite differences are tight
//! and weights are bit-identical for a seed.
//!
//! Why this shape: the paper's specializers are small ([F → 100, 50, 20 → 5]),
//! trained one batch of 32 at a time by a loop that also plans; a libtorch
//! round trip per batch would cost more than the arithmetic. Matrix products
//! go through `matrixmultiply` (compiled optimised even in dev builds); the
//! rest is simple loops over buffers that are allocated once per network and
//! grown only when a larger batch arrives, so forward, backward and step
//! allocate nothing in this crate after the first call with a given batch
//! size. (`matrixmultiply` takes a small packing buffer from the allocator
//! inside each product; `tests/allocations.rs` pins the counts.) A batch of
//! one row, the planner's case, skips the products for plain dot products:
//! no packing, no allocation, about half the time.
//!
//! Why `f64` rather than `f32`: exact gradient checks and bit-stable
//! checkpoints matter more here than the ~2x a wider SIMD lane would give;
//! the paper's networks are small enough that a train step stays well under
//! a planning call either way.
//!
//! Parameter and optimiser-state layouts are those documented in
//! `metatamp_plugin_api::specializer` (per layer: weights `[out][in]`
//! row-major, then bias; state `[t, m.., v..]`).
//!
//! Initialisation: hidden layers He-uniform (`±sqrt(6 / fan_in)`, for ReLU),
//! the output layer Glorot-uniform (`±sqrt(6 / (fan_in + fan_out))`), biases
//! zero; drawn from `ChaCha8Rng::seed_from_u64(seed)` layer by layer in
//! parameter order.

use metatamp_plugin_api::{
    AdamConfig, BackendError, NetSpec, SpecializerBackend, export_specializer_backend, optimizer_state_len,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

export_specializer_backend!(
    NativeBackend,
    name = "native",
    description = "Native f64 fully connected ReLU networks with Adam (matrixmultiply products)"
);

/// Adam moments smaller than this are flushed to zero. Dead ReLU units give
/// exactly-zero gradients, and their moments then decay geometrically into
/// subnormal numbers, on which x86 arithmetic is ~100x slower: without the
/// flush a long training run becomes many times slower.
const FLUSH_BELOW: f64 = 1e-30;

/// One network with its gradient, Adam state and forward/backward workspace.
#[derive(Debug, Clone)]
struct Net {
    spec: NetSpec,
    /// `[inputs, hidden.., outputs]`.
    widths: Vec<usize>,
    /// Start of each layer's weights in `params`; its bias follows at
    /// `w_off[l] + widths[l] * widths[l + 1]`.
    w_off: Vec<usize>,
    params: Vec<f64>,
    grad: Vec<f64>,
    m: Vec<f64>,
    v: Vec<f64>,
    t: u64,
    /// Batch of the last forward pass whose activations are still valid for a
    /// backward pass (`None` before any, and after `set_params`).
    fwd_batch: Option<usize>,
    /// Largest batch the workspace holds.
    cap: usize,
    /// `acts[0]`: copy of the inputs; `acts[l]`: post-activation of layer `l`
    /// (`cap × widths[l]`); the last is the output.
    acts: Vec<Vec<f64>>,
    /// Two ping-pong buffers of `cap × max(widths)` for backpropagated deltas.
    delta: [Vec<f64>; 2],
}

impl Net {
    fn new(spec: &NetSpec, seed: u64) -> Result<Self, BackendError> {
        spec.validate()?;
        let widths = spec.widths();
        let layers = widths.len() - 1;
        let n = spec.num_params();
        let mut params = Vec::with_capacity(n);
        let mut w_off = Vec::with_capacity(layers);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for l in 0..layers {
            let (fan_in, fan_out) = (widths[l], widths[l + 1]);
            let bound =
                if l + 1 < layers { (6.0 / fan_in as f64).sqrt() } else { (6.0 / (fan_in + fan_out) as f64).sqrt() };
            w_off.push(params.len());
            for _ in 0..fan_in * fan_out {
                params.push(rng.random_range(-bound..bound));
            }
            params.extend(std::iter::repeat_n(0.0, fan_out));
        }
        debug_assert_eq!(params.len(), n);
        Ok(Self {
            spec: spec.clone(),
            acts: vec![Vec::new(); widths.len()],
            widths,
            w_off,
            params,
            grad: vec![0.0; n],
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
            fwd_batch: None,
            cap: 0,
            delta: [Vec::new(), Vec::new()],
        })
    }

    fn n_params(&self) -> usize {
        self.params.len()
    }

    /// Grows the workspace to hold `batch` rows (the only allocation on the
    /// forward/backward path, once per new largest batch).
    fn reserve(&mut self, batch: usize) {
        if batch <= self.cap {
            return;
        }
        for (a, &w) in self.acts.iter_mut().zip(&self.widths) {
            a.resize(batch * w, 0.0);
        }
        let max_w = self.widths.iter().copied().max().unwrap_or(0);
        for d in &mut self.delta {
            d.resize(batch * max_w, 0.0);
        }
        self.cap = batch;
    }

    fn forward(&mut self, inputs: &[f64], batch: usize, outputs: &mut [f64]) -> Result<(), BackendError> {
        let (n_in, n_out) = (self.spec.inputs, self.spec.outputs);
        if batch == 0 {
            return Err(BackendError::new("forward: batch must be at least 1"));
        }
        if batch.checked_mul(n_in) != Some(inputs.len()) {
            return Err(BackendError::new(format!(
                "forward: expected {batch} × {n_in} = {} input values, got {}",
                batch.saturating_mul(n_in),
                inputs.len()
            )));
        }
        if batch.checked_mul(n_out) != Some(outputs.len()) {
            return Err(BackendError::new(format!(
                "forward: expected room for {batch} × {n_out} = {} outputs, got {}",
                batch.saturating_mul(n_out),
                outputs.len()
            )));
        }
        self.reserve(batch);
        self.fwd_batch = None;
        self.acts[0][..inputs.len()].copy_from_slice(inputs);
        let layers = self.widths.len() - 1;
        for l in 0..layers {
            let (wi, wo) = (self.widths[l], self.widths[l + 1]);
            let w = &self.params[self.w_off[l]..self.w_off[l] + wi * wo];
            let b = &self.params[self.w_off[l] + wi * wo..self.w_off[l] + wi * wo + wo];
            let (lo, hi) = self.acts.split_at_mut(l + 1);
            let x = &lo[l][..batch * wi];
            let z = &mut hi[0][..batch * wo];
            if batch == 1 {
                // One row (a specializer evaluated while planning): dot products
                // straight from W beat packing W for a matrix product.
                for ((zo, wrow), bo) in z.iter_mut().zip(w.chunks_exact(wi)).zip(b) {
                    *zo = bo + dot(wrow, x);
                }
            } else {
                for row in z.chunks_exact_mut(wo) {
                    row.copy_from_slice(b);
                }
                // z (B×wo) += x (B×wi) · Wᵀ, with W stored [wo][wi] row-major.
                // SAFETY: the strides describe exactly the slices above.
                unsafe {
                    matrixmultiply::dgemm(
                        batch,
                        wi,
                        wo,
                        1.0,
                        x.as_ptr(),
                        wi as isize,
                        1,
                        w.as_ptr(),
                        1,
                        wi as isize,
                        1.0,
                        z.as_mut_ptr(),
                        wo as isize,
                        1,
                    );
                }
            }
            if l + 1 < layers {
                for v in z.iter_mut() {
                    *v = v.max(0.0);
                }
            }
        }
        outputs.copy_from_slice(&self.acts[layers][..batch * n_out]);
        self.fwd_batch = Some(batch);
        Ok(())
    }

    fn backward(&mut self, grad_outputs: &[f64]) -> Result<(), BackendError> {
        let Some(batch) = self.fwd_batch else {
            return Err(BackendError::new(
                "backward: no forward pass to backpropagate through (call forward first; set_params invalidates it)",
            ));
        };
        let n_out = self.spec.outputs;
        if grad_outputs.len() != batch * n_out {
            return Err(BackendError::new(format!(
                "backward: the last forward had batch {batch}, so expected {batch} × {n_out} = {} output gradients, got {}",
                batch * n_out,
                grad_outputs.len()
            )));
        }
        let Net { widths, w_off, params, grad, acts, delta, .. } = self;
        let layers = widths.len() - 1;
        let [d0, d1] = delta;
        let (mut cur, mut next) = (d0, d1);
        cur[..grad_outputs.len()].copy_from_slice(grad_outputs);
        for l in (0..layers).rev() {
            let (wi, wo) = (widths[l], widths[l + 1]);
            let dz = &cur[..batch * wo];
            let x = &acts[l][..batch * wi];
            let (gw, gb) = grad[w_off[l]..w_off[l] + wi * wo + wo].split_at_mut(wi * wo);
            // gW (wo×wi) += dzᵀ (wo×B) · x (B×wi).
            // SAFETY: the strides describe exactly the slices above.
            unsafe {
                matrixmultiply::dgemm(
                    wo,
                    batch,
                    wi,
                    1.0,
                    dz.as_ptr(),
                    1,
                    wo as isize,
                    x.as_ptr(),
                    wi as isize,
                    1,
                    1.0,
                    gw.as_mut_ptr(),
                    wi as isize,
                    1,
                );
            }
            for row in dz.chunks_exact(wo) {
                for (g, d) in gb.iter_mut().zip(row) {
                    *g += d;
                }
            }
            if l == 0 {
                break;
            }
            let w = &params[w_off[l]..w_off[l] + wi * wo];
            let dx = &mut next[..batch * wi];
            // dx (B×wi) = dz (B×wo) · W (wo×wi); beta 0, so dx is not read.
            // SAFETY: as above.
            unsafe {
                matrixmultiply::dgemm(
                    batch,
                    wo,
                    wi,
                    1.0,
                    dz.as_ptr(),
                    wo as isize,
                    1,
                    w.as_ptr(),
                    wi as isize,
                    1,
                    0.0,
                    dx.as_mut_ptr(),
                    wi as isize,
                    1,
                );
            }
            // Through the ReLU of layer l: its derivative is 1 where the output was positive.
            for (d, &a) in dx.iter_mut().zip(&acts[l][..batch * wi]) {
                if a <= 0.0 {
                    *d = 0.0;
                }
            }
            std::mem::swap(&mut cur, &mut next);
        }
        Ok(())
    }

    fn adam_step(&mut self, adam: &AdamConfig) {
        let lr = adam.lr_at(self.t);
        self.t += 1;
        let t = self.t.min(i32::MAX as u64) as i32;
        // p -= lr · m̂ / (sqrt(v̂) + eps) with m̂ = m / bc1, v̂ = v / bc2, the
        // corrections folded into two scalars.
        let step = lr / (1.0 - adam.beta1.powi(t));
        let inv_sqrt_bc2 = 1.0 / (1.0 - adam.beta2.powi(t)).sqrt();
        let (b1, b2, eps) = (adam.beta1, adam.beta2, adam.eps);
        let n = self.params.len();
        let (p, g, m, v) = (&mut self.params[..n], &self.grad[..n], &mut self.m[..n], &mut self.v[..n]);
        // Indexing equal-length slices, branch-free, so the loop vectorises.
        for i in 0..n {
            let gi = g[i];
            let mi = b1 * m[i] + (1.0 - b1) * gi;
            let vi = b2 * v[i] + (1.0 - b2) * gi * gi;
            let mi = if mi.abs() < FLUSH_BELOW { 0.0 } else { mi };
            let vi = if vi < FLUSH_BELOW { 0.0 } else { vi };
            m[i] = mi;
            v[i] = vi;
            p[i] -= step * mi / (vi.sqrt() * inv_sqrt_bc2 + eps);
        }
    }
}

/// `Σ a_i b_i` with four independent sums (the ILP a single running sum lacks).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ac.remainder().iter().zip(bc.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ac.zip(bc) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// A set of networks; see the crate docs.
#[derive(Debug, Clone, Default)]
pub struct NativeBackend {
    nets: Vec<Net>,
}

impl NativeBackend {
    pub fn new() -> Self {
        Self::default()
    }

    fn net(&self, net: usize) -> Result<&Net, BackendError> {
        self.nets.get(net).ok_or_else(|| self.unknown(net))
    }

    fn net_mut(&mut self, net: usize) -> Result<&mut Net, BackendError> {
        let n = self.nets.len();
        self.nets.get_mut(net).ok_or_else(|| unknown(net, n))
    }

    fn unknown(&self, net: usize) -> BackendError {
        unknown(net, self.nets.len())
    }
}

fn unknown(net: usize, n: usize) -> BackendError {
    BackendError::new(if n == 0 {
        format!("no network {net}: the backend has no networks yet (add_network creates them)")
    } else {
        format!("no network {net}: the backend has networks 0..{}", n - 1)
    })
}

fn check_len(what: &str, net: usize, expected: usize, got: usize) -> Result<(), BackendError> {
    if expected == got {
        Ok(())
    } else {
        Err(BackendError::new(format!("{what}: network {net} has {expected} values, the buffer holds {got}")))
    }
}

impl SpecializerBackend for NativeBackend {
    fn add_network(&mut self, spec: &NetSpec, seed: u64) -> Result<usize, BackendError> {
        self.nets.push(Net::new(spec, seed)?);
        Ok(self.nets.len() - 1)
    }

    fn num_networks(&self) -> usize {
        self.nets.len()
    }

    fn spec(&self, net: usize) -> Result<NetSpec, BackendError> {
        Ok(self.net(net)?.spec.clone())
    }

    fn forward(
        &mut self,
        net: usize,
        inputs: &[f64],
        batch: usize,
        outputs: &mut [f64],
    ) -> Result<(), BackendError> {
        self.net_mut(net)?.forward(inputs, batch, outputs)
    }

    fn backward(&mut self, net: usize, grad_outputs: &[f64]) -> Result<(), BackendError> {
        self.net_mut(net)?.backward(grad_outputs)
    }

    fn zero_grad(&mut self) {
        for n in &mut self.nets {
            n.grad.fill(0.0);
        }
    }

    fn step(&mut self, nets: &[usize], adam: &AdamConfig) -> Result<(), BackendError> {
        adam.validate()?;
        // Check everything before changing anything: a failed step steps nothing.
        for (k, &i) in nets.iter().enumerate() {
            let n = self.net(i)?;
            if nets[..k].contains(&i) {
                return Err(BackendError::new(format!("step: network {i} is listed twice")));
            }
            if let Some(j) = n.grad.iter().position(|g| !g.is_finite()) {
                return Err(BackendError::new(format!(
                    "step: the gradient of network {i} is not finite (parameter {j} is {}); nothing was stepped",
                    n.grad[j]
                )));
            }
        }
        for &i in nets {
            self.nets[i].adam_step(adam);
        }
        Ok(())
    }

    fn num_params(&self, net: usize) -> Result<usize, BackendError> {
        Ok(self.net(net)?.n_params())
    }

    fn get_params(&self, net: usize, out: &mut [f64]) -> Result<(), BackendError> {
        let n = self.net(net)?;
        check_len("get_params", net, n.n_params(), out.len())?;
        out.copy_from_slice(&n.params);
        Ok(())
    }

    fn set_params(&mut self, net: usize, p: &[f64]) -> Result<(), BackendError> {
        let n = self.net_mut(net)?;
        check_len("set_params", net, n.n_params(), p.len())?;
        if let Some(j) = p.iter().position(|x| !x.is_finite()) {
            return Err(BackendError::new(format!("set_params: parameter {j} is {}, not a finite number", p[j])));
        }
        n.params.copy_from_slice(p);
        n.fwd_batch = None;
        Ok(())
    }

    fn get_grad(&self, net: usize, out: &mut [f64]) -> Result<(), BackendError> {
        let n = self.net(net)?;
        check_len("get_grad", net, n.n_params(), out.len())?;
        out.copy_from_slice(&n.grad);
        Ok(())
    }

    fn get_optimizer_state(&self, net: usize) -> Result<Vec<f64>, BackendError> {
        let n = self.net(net)?;
        let mut s = Vec::with_capacity(optimizer_state_len(n.n_params()));
        s.push(n.t as f64);
        s.extend_from_slice(&n.m);
        s.extend_from_slice(&n.v);
        Ok(s)
    }

    fn set_optimizer_state(&mut self, net: usize, s: &[f64]) -> Result<(), BackendError> {
        let n = self.net_mut(net)?;
        let p = n.n_params();
        check_len("set_optimizer_state", net, optimizer_state_len(p), s.len())?;
        let t = s[0];
        if !(t.is_finite() && t >= 0.0 && t.fract() == 0.0 && t <= (1u64 << 53) as f64) {
            return Err(BackendError::new(format!(
                "set_optimizer_state: the step count (first value) must be a non-negative integer, got {t}"
            )));
        }
        let (m, v) = s[1..].split_at(p);
        if let Some(j) = m.iter().position(|x| !x.is_finite()) {
            return Err(BackendError::new(format!("set_optimizer_state: first moment {j} is {}", m[j])));
        }
        if let Some(j) = v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(BackendError::new(format!(
                "set_optimizer_state: second moment {j} is {}, must be finite and non-negative",
                v[j]
            )));
        }
        n.t = t as u64;
        n.m.copy_from_slice(m);
        n.v.copy_from_slice(v);
        Ok(())
    }

    fn clone_backend(&self) -> Result<Box<dyn SpecializerBackend>, BackendError> {
        Ok(Box::new(self.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_matches_a_hand_computed_net() {
        let mut b = NativeBackend::new();
        let spec = NetSpec { inputs: 2, outputs: 1, hidden: vec![2] };
        let i = b.add_network(&spec, 0).unwrap();
        // Layer 0: W = [[1, -1], [2, 0.5]], b = [0.5, -10]; layer 1: W = [[3, 4]], b = [1].
        let p = [1.0, -1.0, 2.0, 0.5, 0.5, -10.0, 3.0, 4.0, 1.0];
        b.set_params(i, &p).unwrap();
        let mut y = [0.0; 2];
        b.forward(i, &[1.0, 2.0, 3.0, 1.0], 2, &mut y).unwrap();
        // Row 1: h = relu([1-2+0.5, 2+1-10]) = [0, 0] → y = 1.
        // Row 2: h = relu([3-1+0.5, 6+0.5-10]) = [2.5, 0] → y = 7.5 + 1.
        assert_eq!(y, [1.0, 8.5]);
    }

    #[test]
    fn subnormal_moments_are_flushed() {
        let mut b = NativeBackend::new();
        let i = b.add_network(&NetSpec { inputs: 1, outputs: 1, hidden: vec![] }, 1).unwrap();
        let n = 2;
        let mut s = vec![0.0; optimizer_state_len(n)];
        s[0] = 5.0;
        s[1] = 1e-31; // m of the weight: below the flush threshold after decay
        s[3] = 1e-29; // v of the weight: decays to 0.999e-29, kept
        b.set_optimizer_state(i, &s).unwrap();
        b.step(&[i], &AdamConfig::default()).unwrap();
        let s = b.get_optimizer_state(i).unwrap();
        assert_eq!(s[0], 6.0);
        assert_eq!(s[1], 0.0);
        assert!(s[3] > 0.0);
    }
}

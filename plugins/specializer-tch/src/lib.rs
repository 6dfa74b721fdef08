//! The tch (libtorch) specializer backend: the same networks as the native
//! backend (fully connected, ReLU hidden layers, linear output, Adam with the
//! paper's step decay), computed by libtorch, so that specializers live in
//! PyTorch's world: weights are torch tensors, export as `safetensors`
//! ([`export_safetensors`]) and move to and from the native backend through
//! the backend-independent flat layout (see `metatamp_plugin_api::specializer`).
//!
//! Why not a default workspace member: torch-sys needs libtorch at build time.
//! This crate is its own workspace, built by `tools/setup-libtorch.sh`; the
//! core finds the library as `libmetatamp_specializer_tch.so` on the plugin path.
//!
//! Design choices:
//! - `f64` tensors (`Kind::Double`), so the two backends agree to ~1e-12 and
//!   checkpoints move between them without loss.
//! - Backpropagation is written out (addmm/mm/ReLU-mask on preallocated
//!   buffers), not libtorch's autograd: the trait hands us the output
//!   gradient, asks that `backward` ADD into a gradient buffer we own in the
//!   flat layout, and that a forward be backpropagated once; explicit passes
//!   give exactly that with no graph bookkeeping, and every buffer is a view
//!   into one flat tensor, so parameter and state copies are single memcpys.
//! - Adam is written with in-place tensor ops on the flat tensors (libtorch's
//!   optimisers keep their state opaque, and checkpoints need `[t, m.., v..]`).
//!   Moments below 1e-30 are flushed to zero as in the native backend (dead
//!   ReLU units otherwise decay into slow subnormals).
//! - One libtorch thread by default (`METATAMP_TCH_THREADS` overrides): the
//!   networks are small, and the learners run several searches in parallel.
//! - Initialisation draws exactly the native backend's numbers
//!   (`ChaCha8Rng::seed_from_u64(seed)`, He-uniform hidden layers,
//!   Glorot-uniform output, zero biases), so a seed gives the same network in
//!   either backend.
//! - Every libtorch call uses tch's fallible `f_` variants: a C++ exception
//!   becomes a [`BackendError`] naming the operation, never a panic.

use std::path::Path;
use std::sync::Once;

use metatamp_plugin_api::{
    AdamConfig, BackendError, NetSpec, SpecializerBackend, export_specializer_backend, optimizer_state_len,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind, Tensor};

export_specializer_backend!(
    TchBackend,
    name = "tch",
    description = "libtorch (tch) f64 fully connected ReLU networks with Adam, one thread by default"
);

/// Environment variable: number of libtorch intra-op threads (default 1).
pub const THREADS_ENV: &str = "METATAMP_TCH_THREADS";

/// Same threshold as the native backend (see its `FLUSH_BELOW`).
const FLUSH_BELOW: f64 = 1e-30;

const OPTS: (Kind, Device) = (Kind::Double, Device::Cpu);

/// Wraps a libtorch error with what we were doing.
fn torch(context: &'static str) -> impl FnOnce(tch::TchError) -> BackendError {
    move |e| BackendError::new(format!("libtorch failed in {context}: {e}"))
}

/// Sets libtorch's thread counts once per process. libtorch refuses a second
/// `set_num_interop_threads` (and any after parallel work started), so this
/// runs before the first backend exists; a refusal is logged, not fatal.
fn init_threads() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let n = std::env::var(THREADS_ENV).ok().and_then(|v| v.trim().parse::<i32>().ok()).filter(|&n| n > 0).unwrap_or(1);
        // tch's setters panic on a C++ error; nothing is left half-done by that.
        let r = std::panic::catch_unwind(|| {
            tch::set_num_threads(n);
            tch::set_num_interop_threads(n);
        });
        if r.is_err() {
            eprintln!("metatamp tch backend: libtorch refused to set {n} thread(s); using its defaults");
        }
    });
}

/// Copies `src` into the first `src.len()` values of `dst`.
///
/// Every tensor passed here was allocated by this crate: contiguous, CPU,
/// `Double`, at least `src.len()` values from its data pointer (views are
/// prefixes of such buffers). The check below guards that invariant.
fn write_into(dst: &Tensor, src: &[f64]) -> Result<(), BackendError> {
    let ok = dst.f_kind().ok() == Some(Kind::Double) && dst.is_contiguous() && dst.numel() >= src.len();
    if !ok {
        return Err(BackendError::new("tch backend: internal buffer is not a contiguous f64 tensor of the right size"));
    }
    if src.is_empty() {
        return Ok(());
    }
    // SAFETY: checked above: `dst` holds at least `src.len()` contiguous f64 values.
    unsafe { std::ptr::copy_nonoverlapping(src.as_ptr(), dst.data_ptr() as *mut f64, src.len()) };
    Ok(())
}

/// Copies the first `dst.len()` values of `src` out.
fn read_from(src: &Tensor, dst: &mut [f64]) -> Result<(), BackendError> {
    src.f_copy_data(dst, dst.len()).map_err(torch("copying values out"))
}

/// One network: flat parameter/gradient/moment tensors and per-layer views.
#[derive(Debug)]
struct Net {
    spec: NetSpec,
    widths: Vec<usize>,
    n_params: usize,
    params: Tensor,
    grad: Tensor,
    m: Tensor,
    v: Tensor,
    /// Adam's temporary (same length as `params`).
    scratch: Tensor,
    t: u64,
    /// Views into `params`: `w[l]` is `[out, in]`, `wt[l]` its transpose, `b[l]` `[out]`.
    w: Vec<Tensor>,
    wt: Vec<Tensor>,
    b: Vec<Tensor>,
    /// Views into `grad`, same shapes.
    gw: Vec<Tensor>,
    gb: Vec<Tensor>,
    /// Batch of the last forward whose activations are still valid.
    fwd_batch: Option<usize>,
    cap: usize,
    /// `acts[0]`: the inputs, `acts[l]`: post-activation of layer `l`, each `[cap, widths[l]]`.
    acts: Vec<Tensor>,
    /// Ping-pong buffers of `cap × max(widths)` for backpropagated deltas.
    delta: [Tensor; 2],
    /// `cap` ones, for the bias gradients (`gb += dzᵀ · 1`).
    ones: Tensor,
    /// Views of the workspace per batch size, most recent last.
    views: Vec<BatchViews>,
}

/// How many batch sizes keep their views (the planner uses 1, training 32).
const VIEW_CACHE: usize = 4;

/// Views of the workspace for one batch size, made once: each view is a
/// libtorch allocation, and the hot calls would otherwise make a dozen each.
#[derive(Debug)]
struct BatchViews {
    batch: usize,
    /// `[batch, widths[l]]`: the first rows of `acts[l]`.
    acts: Vec<Tensor>,
    /// Layer `l`'s output gradient `[batch, widths[l + 1]]`, in
    /// `delta[(layers - 1 - l) % 2]` (the output layer's in `delta[0]`), so
    /// that backpropagating through layer `l` writes layer `l - 1`'s in the
    /// other buffer; and its transpose.
    dz: Vec<Tensor>,
    dzt: Vec<Tensor>,
    ones: Tensor,
}

fn i64s(v: usize) -> i64 {
    // Sizes are bounded by MAX_PARAMS (2^28) and batch × width products that
    // the caller's slices already hold in memory, so they fit in i64.
    v as i64
}

impl Net {
    fn new(spec: &NetSpec, seed: u64) -> Result<Self, BackendError> {
        spec.validate()?;
        let widths = spec.widths();
        let layers = widths.len() - 1;
        let mut p = Vec::with_capacity(spec.num_params());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for l in 0..layers {
            let (fan_in, fan_out) = (widths[l], widths[l + 1]);
            let bound =
                if l + 1 < layers { (6.0 / fan_in as f64).sqrt() } else { (6.0 / (fan_in + fan_out) as f64).sqrt() };
            for _ in 0..fan_in * fan_out {
                p.push(rng.random_range(-bound..bound));
            }
            p.extend(std::iter::repeat_n(0.0, fan_out));
        }
        let net = Self::empty(spec)?;
        write_into(&net.params, &p)?;
        Ok(net)
    }

    /// A network of this shape with all values zero (no workspace yet).
    fn empty(spec: &NetSpec) -> Result<Self, BackendError> {
        spec.validate()?;
        let widths = spec.widths();
        let n = spec.num_params();
        let zeros = || Tensor::f_zeros([i64s(n)], OPTS).map_err(torch("allocating a network"));
        let (params, grad, m, v, scratch) = (zeros()?, zeros()?, zeros()?, zeros()?, zeros()?);
        let (mut w, mut wt, mut b, mut gw, mut gb) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut off = 0usize;
        for l in 0..widths.len() - 1 {
            let (wi, wo) = (widths[l], widths[l + 1]);
            let view = |t: &Tensor, start: usize, len: usize, shape: &[i64]| {
                t.f_narrow(0, i64s(start), i64s(len)).and_then(|x| x.f_view_(shape)).map_err(torch("making layer views"))
            };
            let wl = view(&params, off, wi * wo, &[i64s(wo), i64s(wi)])?;
            wt.push(wl.f_tr().map_err(torch("making layer views"))?);
            w.push(wl);
            gw.push(view(&grad, off, wi * wo, &[i64s(wo), i64s(wi)])?);
            b.push(view(&params, off + wi * wo, wo, &[i64s(wo)])?);
            gb.push(view(&grad, off + wi * wo, wo, &[i64s(wo)])?);
            off += wi * wo + wo;
        }
        let empty = || Tensor::f_zeros([0], OPTS).map_err(torch("allocating a network"));
        Ok(Self {
            spec: spec.clone(),
            acts: (0..widths.len()).map(|_| empty()).collect::<Result<_, _>>()?,
            delta: [empty()?, empty()?],
            ones: empty()?,
            widths,
            n_params: n,
            params,
            grad,
            m,
            v,
            scratch,
            t: 0,
            w,
            wt,
            b,
            gw,
            gb,
            fwd_batch: None,
            cap: 0,
            views: Vec::new(),
        })
    }

    /// A deep copy: values, step count, and the remembered forward pass.
    fn try_clone(&self) -> Result<Self, BackendError> {
        let mut c = Self::empty(&self.spec)?;
        let cp = |dst: &mut Tensor, src: &Tensor| dst.f_copy_(src).map_err(torch("copying a network"));
        cp(&mut c.params, &self.params)?;
        cp(&mut c.grad, &self.grad)?;
        cp(&mut c.m, &self.m)?;
        cp(&mut c.v, &self.v)?;
        c.t = self.t;
        if self.cap > 0 {
            c.reserve(self.cap)?;
            for (d, s) in c.acts.iter_mut().zip(&self.acts) {
                cp(d, s)?;
            }
            c.fwd_batch = self.fwd_batch;
        }
        Ok(c)
    }

    /// Grows the workspace to hold `batch` rows (once per new largest batch;
    /// what the last forward remembered is dropped, the caller runs a new one).
    fn reserve(&mut self, batch: usize) -> Result<(), BackendError> {
        if batch <= self.cap {
            return Ok(());
        }
        let mut acts = Vec::with_capacity(self.widths.len());
        for &w in &self.widths {
            acts.push(Tensor::f_zeros([i64s(batch), i64s(w)], OPTS).map_err(torch("allocating activations"))?);
        }
        let max_w = self.widths.iter().copied().max().unwrap_or(0);
        let delta = [
            Tensor::f_zeros([i64s(batch * max_w)], OPTS).map_err(torch("allocating deltas"))?,
            Tensor::f_zeros([i64s(batch * max_w)], OPTS).map_err(torch("allocating deltas"))?,
        ];
        let ones = Tensor::f_ones([i64s(batch)], OPTS).map_err(torch("allocating the bias-gradient ones"))?;
        self.acts = acts;
        self.delta = delta;
        self.ones = ones;
        self.views.clear();
        self.cap = batch;
        self.fwd_batch = None;
        Ok(())
    }

    /// Index in `views` of the workspace views for `batch` (made on first use).
    fn views_for(&mut self, batch: usize) -> Result<usize, BackendError> {
        if let Some(k) = self.views.iter().position(|v| v.batch == batch) {
            return Ok(k);
        }
        let e = || torch("making batch views");
        let b = i64s(batch);
        let layers = self.widths.len() - 1;
        let acts = self.acts.iter().map(|a| a.f_narrow(0, 0, b).map_err(e())).collect::<Result<Vec<_>, _>>()?;
        let mut dz = Vec::with_capacity(layers);
        let mut dzt = Vec::with_capacity(layers);
        for l in 0..layers {
            let wo = i64s(self.widths[l + 1]);
            let d = self.delta[(layers - 1 - l) % 2].f_narrow(0, 0, b * wo).and_then(|t| t.f_view_([b, wo])).map_err(e())?;
            dzt.push(d.f_tr().map_err(e())?);
            dz.push(d);
        }
        let ones = self.ones.f_narrow(0, 0, b).map_err(e())?;
        if self.views.len() == VIEW_CACHE {
            self.views.remove(0);
        }
        self.views.push(BatchViews { batch, acts, dz, dzt, ones });
        Ok(self.views.len() - 1)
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
        self.reserve(batch)?;
        self.fwd_batch = None;
        write_into(&self.acts[0], inputs)?;
        let k = self.views_for(batch)?;
        let v = &self.views[k];
        let layers = self.widths.len() - 1;
        for l in 0..layers {
            let (x, z) = (&v.acts[l], &v.acts[l + 1]);
            // z = b + x · Wᵀ (the bias broadcast over rows), then ReLU in place.
            self.b[l].f_addmm_out(z, x, &self.wt[l]).map(drop).map_err(torch("forward (addmm)"))?;
            if l + 1 < layers {
                z.f_relu_out(z).map(drop).map_err(torch("forward (relu)"))?;
            }
        }
        read_from(&v.acts[layers], outputs)?;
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
        let k = self.views_for(batch)?;
        // The output layer's delta lives in delta[0] (see `BatchViews::dz`).
        write_into(&self.delta[0], grad_outputs)?;
        let v = &self.views[k];
        for l in (0..self.widths.len() - 1).rev() {
            // gW (wo×wi) += dzᵀ · x; gb += dzᵀ · 1.
            self.gw[l].f_addmm_(&v.dzt[l], &v.acts[l]).map(drop).map_err(torch("backward (weight gradient)"))?;
            self.gb[l].f_addmv_(&v.dzt[l], &v.ones).map(drop).map_err(torch("backward (bias gradient)"))?;
            if l == 0 {
                break;
            }
            // dx = dz · W into the next delta (layer l-1's dz), then through
            // layer l-1's ReLU: kept where its output (acts[l]) was positive;
            // hardshrink's backward with λ = 0 is exactly that mask.
            let dx = &v.dz[l - 1];
            v.dz[l].f_mm_out(dx, &self.w[l]).map(drop).map_err(torch("backward (mm)"))?;
            v.acts[l].f_hardshrink_backward_grad_input(dx, dx, 0.0).map(drop).map_err(torch("backward (relu mask)"))?;
        }
        Ok(())
    }

    /// Fails, naming the first offending parameter, if the gradient is not finite.
    fn check_grad_finite(&self, net: usize) -> Result<(), BackendError> {
        let s = self.grad.f_sum(Kind::Double).and_then(|s| s.f_double_value(&[])).map_err(torch("step (gradient check)"))?;
        if s.is_finite() {
            return Ok(());
        }
        // Rare path: find which value (the sum may also overflow with finite values).
        let mut g = vec![0.0; self.n_params];
        read_from(&self.grad, &mut g)?;
        match g.iter().position(|x| !x.is_finite()) {
            Some(j) => Err(BackendError::new(format!(
                "step: the gradient of network {net} is not finite (parameter {j} is {}); nothing was stepped",
                g[j]
            ))),
            None => Ok(()),
        }
    }

    fn adam_step(&mut self, adam: &AdamConfig) -> Result<(), BackendError> {
        let e = || torch("step (Adam)");
        let lr = adam.lr_at(self.t);
        let t = (self.t + 1).min(i32::MAX as u64) as i32;
        let (b1, b2) = (adam.beta1, adam.beta2);
        let bc1 = 1.0 - b1.powi(t);
        let sqrt_bc2 = (1.0 - b2.powi(t)).sqrt();
        // m = b1 m + (1 - b1) g;  v = b2 v + (1 - b2) g².
        self.m.f_lerp_(&self.grad, 1.0 - b1).map(drop).map_err(e())?;
        self.grad.f_mul_out(&self.scratch, &self.grad).map(drop).map_err(e())?;
        self.v.f_lerp_(&self.scratch, 1.0 - b2).map(drop).map_err(e())?;
        // Flush |x| <= 1e-30 to zero (hardshrink's backward keeps |x| > λ).
        self.m.f_hardshrink_backward_grad_input(&self.m, &self.m, FLUSH_BELOW).map(drop).map_err(e())?;
        self.v.f_hardshrink_backward_grad_input(&self.v, &self.v, FLUSH_BELOW).map(drop).map_err(e())?;
        // p -= lr m̂ / (sqrt(v̂) + eps) = (lr / bc1) m / (sqrt(v) / sqrt(bc2) + eps).
        self.v.f_sqrt_out(&self.scratch).map(drop).map_err(e())?;
        self.scratch.f_mul_scalar_(1.0 / sqrt_bc2).map(drop).map_err(e())?;
        self.scratch.f_add_scalar_(adam.eps).map(drop).map_err(e())?;
        self.m.f_div_out(&self.scratch, &self.scratch).map(drop).map_err(e())?;
        self.scratch.f_mul_scalar_(-lr / bc1).map(drop).map_err(e())?;
        self.params.f_add_(&self.scratch).map(drop).map_err(e())?;
        self.t += 1;
        Ok(())
    }
}

/// A set of networks on libtorch; see the crate docs.
#[derive(Debug)]
pub struct TchBackend {
    nets: Vec<Net>,
}

impl Default for TchBackend {
    fn default() -> Self {
        init_threads();
        Self { nets: Vec::new() }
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

impl TchBackend {
    pub fn new() -> Self {
        Self::default()
    }

    fn net(&self, net: usize) -> Result<&Net, BackendError> {
        self.nets.get(net).ok_or_else(|| unknown(net, self.nets.len()))
    }

    fn net_mut(&mut self, net: usize) -> Result<&mut Net, BackendError> {
        let n = self.nets.len();
        self.nets.get_mut(net).ok_or_else(|| unknown(net, n))
    }

    /// The parameters of network `net` as torch tensors, per layer
    /// `(weight [out, in], bias [out])`, copied (not views).
    pub fn layer_tensors(&self, net: usize) -> Result<Vec<(Tensor, Tensor)>, BackendError> {
        let n = self.net(net)?;
        let copy = |t: &Tensor| t.f_detach_copy().map_err(torch("copying layer tensors"));
        n.w.iter().zip(&n.b).map(|(w, b)| Ok((copy(w)?, copy(b)?))).collect()
    }

    /// Writes every network as `safetensors` (see [`export_safetensors`]).
    pub fn export_safetensors(&self, path: &Path, labels: &[String]) -> Result<(), BackendError> {
        export_safetensors(self, path, labels)
    }
}

impl SpecializerBackend for TchBackend {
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

    fn forward(&mut self, net: usize, inputs: &[f64], batch: usize, outputs: &mut [f64]) -> Result<(), BackendError> {
        self.net_mut(net)?.forward(inputs, batch, outputs)
    }

    fn backward(&mut self, net: usize, grad_outputs: &[f64]) -> Result<(), BackendError> {
        self.net_mut(net)?.backward(grad_outputs)
    }

    fn zero_grad(&mut self) {
        for n in &mut self.nets {
            // zero_ on an allocated CPU tensor cannot fail short of a libtorch
            // bug; the trait gives no error channel, and a failure is caught
            // by the next step's finite-gradient check only if it left NaNs,
            // so report it loudly.
            if let Err(e) = n.grad.f_zero_() {
                eprintln!("metatamp tch backend: zeroing a gradient failed: {e}");
            }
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
            n.check_grad_finite(i)?;
        }
        for &i in nets {
            self.nets[i].adam_step(adam)?;
        }
        Ok(())
    }

    fn num_params(&self, net: usize) -> Result<usize, BackendError> {
        Ok(self.net(net)?.n_params)
    }

    fn get_params(&self, net: usize, out: &mut [f64]) -> Result<(), BackendError> {
        let n = self.net(net)?;
        check_len("get_params", net, n.n_params, out.len())?;
        read_from(&n.params, out)
    }

    fn set_params(&mut self, net: usize, p: &[f64]) -> Result<(), BackendError> {
        let n = self.net_mut(net)?;
        check_len("set_params", net, n.n_params, p.len())?;
        if let Some(j) = p.iter().position(|x| !x.is_finite()) {
            return Err(BackendError::new(format!("set_params: parameter {j} is {}, not a finite number", p[j])));
        }
        write_into(&n.params, p)?;
        n.fwd_batch = None;
        Ok(())
    }

    fn get_grad(&self, net: usize, out: &mut [f64]) -> Result<(), BackendError> {
        let n = self.net(net)?;
        check_len("get_grad", net, n.n_params, out.len())?;
        read_from(&n.grad, out)
    }

    fn get_optimizer_state(&self, net: usize) -> Result<Vec<f64>, BackendError> {
        let n = self.net(net)?;
        let p = n.n_params;
        let mut s = vec![0.0; optimizer_state_len(p)];
        s[0] = n.t as f64;
        read_from(&n.m, &mut s[1..1 + p])?;
        read_from(&n.v, &mut s[1 + p..])?;
        Ok(s)
    }

    fn set_optimizer_state(&mut self, net: usize, s: &[f64]) -> Result<(), BackendError> {
        let n = self.net_mut(net)?;
        let p = n.n_params;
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
        write_into(&n.m, m)?;
        write_into(&n.v, v)?;
        n.t = t as u64;
        Ok(())
    }

    fn clone_backend(&self) -> Result<Box<dyn SpecializerBackend>, BackendError> {
        let nets = self.nets.iter().map(Net::try_clone).collect::<Result<_, _>>()?;
        Ok(Box::new(TchBackend { nets }))
    }
}

mod export;
pub use export::{export_safetensors, tensor_names};

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("metatamp-tch-{}-{name}", std::process::id()))
    }

    #[test]
    fn one_libtorch_thread_by_default() {
        let _b = TchBackend::new();
        if std::env::var(THREADS_ENV).is_err() {
            assert_eq!(tch::get_num_threads(), 1);
        }
    }

    #[test]
    fn forward_matches_a_hand_computed_net() {
        let mut b = TchBackend::new();
        let i = b.add_network(&NetSpec { inputs: 2, outputs: 1, hidden: vec![2] }, 0).unwrap();
        // Layer 0: W = [[1, -1], [2, 0.5]], b = [0.5, -10]; layer 1: W = [[3, 4]], b = [1].
        b.set_params(i, &[1.0, -1.0, 2.0, 0.5, 0.5, -10.0, 3.0, 4.0, 1.0]).unwrap();
        let mut y = [0.0; 2];
        b.forward(i, &[1.0, 2.0, 3.0, 1.0], 2, &mut y).unwrap();
        assert_eq!(y, [1.0, 8.5]);
        // Row 2 only reaches the output through hidden unit 0 (unit 1 is dead).
        b.zero_grad();
        b.backward(i, &[0.0, 1.0]).unwrap();
        let mut g = [0.0; 9];
        b.get_grad(i, &mut g).unwrap();
        assert_eq!(g, [9.0, 3.0, 0.0, 0.0, 3.0, 0.0, 2.5, 0.0, 1.0]);
    }

    #[test]
    fn export_writes_nn_linear_layers_that_libtorch_reads_back() {
        let mut b = TchBackend::new();
        let spec = NetSpec { inputs: 4, outputs: 3, hidden: vec![6, 5] };
        b.add_network(&spec, 3).unwrap();
        b.add_network(&NetSpec { inputs: 2, outputs: 1, hidden: vec![] }, 4).unwrap();
        let path = tmp("export.safetensors");
        let labels = vec!["pick[0]".to_string(), "place[0]".to_string()];
        b.export_safetensors(&path, &labels).unwrap();
        assert!(b.export_safetensors(&path, &labels[..1]).unwrap_err().message.contains("1 labels given for 2"));

        let tensors: std::collections::HashMap<String, Tensor> =
            Tensor::read_safetensors(&path).unwrap().into_iter().collect();
        assert_eq!(tensors.len(), 2 * 3 + 2);
        assert_eq!(tensors["net0.layer0.weight"].size(), [6, 4]);
        assert_eq!(tensors["net0.layer2.bias"].size(), [3]);
        assert_eq!(tensors["net1.layer0.weight"].size(), [1, 2]);
        assert_eq!(tensors["net0.layer1.weight"].kind(), Kind::Double);
        // The file holds what layer_tensors hands Rust users.
        for (k, (w, bias)) in b.layer_tensors(0).unwrap().iter().enumerate() {
            assert!(w.equal(&tensors[&format!("net0.layer{k}.weight")]));
            assert!(bias.equal(&tensors[&format!("net0.layer{k}.bias")]));
        }
        // The same function as nn.Sequential(Linear, ReLU, Linear, ReLU, Linear).
        let x = [0.3, -1.2, 0.8, 2.0, -0.5, 0.1, 0.9, -0.7];
        let xt = Tensor::from_slice(&x).view([2, 4]);
        let mut h = xt;
        for k in 0..3 {
            let (w, bias) = (&tensors[&format!("net0.layer{k}.weight")], &tensors[&format!("net0.layer{k}.bias")]);
            h = h.linear(w, Some(bias));
            if k < 2 {
                h = h.relu();
            }
        }
        let mut from_file = [0.0; 6];
        h.copy_data(&mut from_file, 6);
        let mut y = [0.0; 6];
        b.forward(0, &x, 2, &mut y).unwrap();
        for (a, e) in from_file.iter().zip(&y) {
            assert!((a - e).abs() < 1e-12, "{from_file:?} vs {y:?}");
        }
        // Metadata names the architecture, the widths and the labels.
        let bytes = std::fs::read(&path).unwrap();
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        let meta = meta.metadata().clone().unwrap();
        assert_eq!(meta["net0.widths"], "4,6,5,3");
        assert_eq!(meta["net1.label"], "place[0]");
        assert_eq!(meta["format"], "metatamp-specializers");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn set_params_invalidates_the_forward_and_keeps_adam_state() {
        let mut b = TchBackend::new();
        let spec = NetSpec { inputs: 3, outputs: 2, hidden: vec![4] };
        let i = b.add_network(&spec, 9).unwrap();
        let mut y = [0.0; 2];
        b.forward(i, &[1.0, 2.0, 3.0], 1, &mut y).unwrap();
        b.backward(i, &[1.0, 1.0]).unwrap();
        b.step(&[i], &AdamConfig::default()).unwrap();
        let s = b.get_optimizer_state(i).unwrap();
        let mut p = vec![0.0; spec.num_params()];
        b.get_params(i, &mut p).unwrap();
        b.set_params(i, &p).unwrap();
        assert!(b.backward(i, &[1.0, 1.0]).unwrap_err().message.contains("no forward pass"));
        assert_eq!(b.get_optimizer_state(i).unwrap(), s);
        assert_eq!(s[0], 1.0);
    }
}

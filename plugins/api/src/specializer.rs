//! Specializer-backend extension point: the neural networks behind the paper's
//! learned specializers ("Learning Specializers": fully connected, hidden layers
//! [100, 50, 20] with ReLU, Adam).
//!
//! A backend holds a *set* of networks (one per specializer; the meta-learner
//! deep-copies the whole set as its `W_j`). The loss is not the backend's
//! business: the core computes exact predicate-loss gradients with respect to
//! the network outputs (dual numbers) and hands them to
//! [`SpecializerBackend::backward`], so a backend only needs a batched
//! forward pass, backpropagation of a given output gradient, an Adam step and
//! flat access to parameters and optimiser state.
//!
//! # Parameter layout (backend-independent)
//!
//! So that weights move between backends (native today, libtorch later) and
//! into checkpoints, every backend exposes parameters as one flat `f64`
//! vector: for each layer in order (input → first hidden, …, last hidden →
//! output), the weights row-major `[out][in]` (`w[o * in + i]`), then the bias
//! `[out]`. Gradients ([`SpecializerBackend::get_grad`]) use the same layout.
//! Hidden layers are ReLU, the output layer is linear.
//!
//! # Optimiser state layout
//!
//! `[t, m[0..P], v[0..P]]`: the network's Adam step count `t` (as `f64`, exact
//! up to 2^53), then the first and second moment estimates in the parameter
//! layout. Length `1 + 2 P`.
//!
//! Across the library boundary the trait becomes [`SpecializerBackendVTable`]
//! (pointers plus lengths, a status code and an error buffer per call, panics
//! caught on both sides); [`export_specializer_backend!`] builds it for a
//! plugin and [`PluginBackend`] turns it back into the trait in the core.

use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

use crate::ErrorBufFfi;

// ---------------------------------------------------------------------------
// Rust-side interface
// ---------------------------------------------------------------------------

/// Shape of one fully connected network.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct NetSpec {
    /// Feature dimension (state features plus the operator's object argument).
    pub inputs: usize,
    /// Dimension of θ.
    pub outputs: usize,
    /// Widths of the ReLU hidden layers, input side first.
    pub hidden: Vec<usize>,
}

impl NetSpec {
    /// The paper's architecture: hidden layers [100, 50, 20].
    pub fn paper(inputs: usize, outputs: usize) -> Self {
        Self { inputs, outputs, hidden: vec![100, 50, 20] }
    }

    /// Layer widths from input to output (`[inputs, hidden.., outputs]`).
    pub fn widths(&self) -> Vec<usize> {
        let mut w = Vec::with_capacity(self.hidden.len() + 2);
        w.push(self.inputs);
        w.extend_from_slice(&self.hidden);
        w.push(self.outputs);
        w
    }

    /// Number of parameters in the documented flat layout.
    pub fn num_params(&self) -> usize {
        self.widths().windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }

    /// Checks the shape is usable: every width positive, sizes that do not
    /// overflow. Backends call this in [`SpecializerBackend::add_network`].
    pub fn validate(&self) -> Result<(), BackendError> {
        let widths = self.widths();
        if let Some(pos) = widths.iter().position(|&w| w == 0) {
            let what = if pos == 0 {
                "inputs".to_string()
            } else if pos == widths.len() - 1 {
                "outputs".to_string()
            } else {
                format!("hidden layer {}", pos - 1)
            };
            return Err(BackendError::new(format!(
                "network shape {widths:?} is invalid: {what} has width 0; every layer needs at least one unit"
            )));
        }
        let mut total: usize = 0;
        for w in widths.windows(2) {
            let layer = w[0].checked_mul(w[1]).and_then(|x| x.checked_add(w[1]));
            total = match layer.and_then(|l| total.checked_add(l)) {
                Some(t) if t <= MAX_PARAMS => t,
                _ => {
                    return Err(BackendError::new(format!(
                        "network shape {widths:?} is too large: more than {MAX_PARAMS} parameters"
                    )));
                }
            };
        }
        Ok(())
    }
}

/// Largest network a backend accepts (guards against absurd shapes from a
/// mistyped domain file; the paper's networks have ~12 000 parameters).
pub const MAX_PARAMS: usize = 1 << 28;

/// Adam with the paper's step decay: the learning rate at step `t` (counted
/// per network, from 0) is `lr * decay_factor^(t / decay_every)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    pub lr: f64,
    /// Steps between decays; 0 means never decay.
    pub decay_every: u64,
    pub decay_factor: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Default for AdamConfig {
    /// The paper's settings: lr 1e-2 decaying by 10% every 1000 iterations;
    /// the usual Adam betas and epsilon.
    fn default() -> Self {
        Self { lr: 1e-2, decay_every: 1000, decay_factor: 0.9, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

impl AdamConfig {
    /// The decayed learning rate for a network that has taken `t` steps.
    pub fn lr_at(&self, t: u64) -> f64 {
        if self.decay_every == 0 {
            return self.lr;
        }
        let k = (t / self.decay_every).min(i32::MAX as u64) as i32;
        self.lr * self.decay_factor.powi(k)
    }

    pub fn validate(&self) -> Result<(), BackendError> {
        let ok = self.lr.is_finite()
            && self.lr >= 0.0
            && self.decay_factor.is_finite()
            && self.decay_factor > 0.0
            && (0.0..1.0).contains(&self.beta1)
            && (0.0..1.0).contains(&self.beta2)
            && self.eps.is_finite()
            && self.eps > 0.0;
        if ok {
            Ok(())
        } else {
            Err(BackendError::new(format!(
                "invalid Adam settings {self:?}: need lr >= 0, decay_factor > 0, 0 <= beta1, beta2 < 1 and eps > 0, all finite"
            )))
        }
    }
}

/// Why a backend call failed: a wrong size, an unknown network, a call out of
/// order, or a panic caught at the library boundary. The message says which.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BackendError {
    pub message: String,
}

impl BackendError {
    pub fn new(message: impl Into<String>) -> Self {
        Self { message: message.into() }
    }
}

impl std::fmt::Display for BackendError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for BackendError {}

/// A set of specializer networks with their gradients and Adam state.
///
/// Networks are addressed by the index [`add_network`](Self::add_network)
/// returned. Every fallible call returns a [`BackendError`] and leaves the
/// backend unchanged; none panics on wrong input.
pub trait SpecializerBackend: Send {
    /// Adds a network initialised from `seed` (same seed and spec, same
    /// weights bit for bit); returns its index.
    fn add_network(&mut self, spec: &NetSpec, seed: u64) -> Result<usize, BackendError>;
    fn num_networks(&self) -> usize;
    fn spec(&self, net: usize) -> Result<NetSpec, BackendError>;
    /// Forward pass of `batch` rows (`inputs` is `batch × spec.inputs`
    /// row-major) into `outputs` (`batch × spec.outputs`). Remembers the
    /// activations for one [`backward`](Self::backward).
    fn forward(&mut self, net: usize, inputs: &[f64], batch: usize, outputs: &mut [f64])
    -> Result<(), BackendError>;
    /// Backpropagates `grad_outputs` (`batch × outputs`, the gradient of the
    /// loss with respect to the outputs of the last [`forward`](Self::forward)
    /// on `net`, same batch) and ADDS the parameter gradient to the net's
    /// gradient buffer. The caller chooses the scale (sum or mean over the batch).
    fn backward(&mut self, net: usize, grad_outputs: &[f64]) -> Result<(), BackendError>;
    /// Zeroes the gradient buffers of all networks.
    fn zero_grad(&mut self);
    /// One Adam step on exactly the networks in `nets` (the paper adjusts only
    /// the specializers a plan used); each network counts its own steps for
    /// bias correction and the decay schedule. Gradients are not cleared.
    /// A repeated or unknown index is an error and nothing is stepped.
    fn step(&mut self, nets: &[usize], adam: &AdamConfig) -> Result<(), BackendError>;
    fn num_params(&self, net: usize) -> Result<usize, BackendError>;
    /// Copies the parameters (documented layout) into `out` (length `num_params`).
    fn get_params(&self, net: usize, out: &mut [f64]) -> Result<(), BackendError>;
    /// Replaces the parameters. Optimiser state and gradients are kept.
    fn set_params(&mut self, net: usize, p: &[f64]) -> Result<(), BackendError>;
    /// Copies the accumulated gradient (documented layout) into `out`.
    fn get_grad(&self, net: usize, out: &mut [f64]) -> Result<(), BackendError>;
    /// Adam state `[t, m.., v..]` (length `1 + 2 num_params`), for checkpoints.
    fn get_optimizer_state(&self, net: usize) -> Result<Vec<f64>, BackendError>;
    fn set_optimizer_state(&mut self, net: usize, s: &[f64]) -> Result<(), BackendError>;
    /// A deep copy: networks, gradients, optimiser state (MetaLearn's `W_j`).
    fn clone_backend(&self) -> Result<Box<dyn SpecializerBackend>, BackendError>;
}

/// Length of the optimiser state of a network with `num_params` parameters.
pub fn optimizer_state_len(num_params: usize) -> usize {
    1 + 2 * num_params
}

// ---------------------------------------------------------------------------
// C ABI
// ---------------------------------------------------------------------------

/// Status returned by every fallible vtable call.
pub const SB_OK: u32 = 0;
/// The call failed; the reason is in the error buffer.
pub const SB_ERROR: u32 = 1;
/// The plugin panicked; the panic message is in the error buffer.
pub const SB_PANIC: u32 = 2;

#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AdamConfigFfi {
    pub lr: f64,
    pub decay_every: u64,
    pub decay_factor: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl From<&AdamConfig> for AdamConfigFfi {
    fn from(a: &AdamConfig) -> Self {
        Self {
            lr: a.lr,
            decay_every: a.decay_every,
            decay_factor: a.decay_factor,
            beta1: a.beta1,
            beta2: a.beta2,
            eps: a.eps,
        }
    }
}

impl From<&AdamConfigFfi> for AdamConfig {
    fn from(a: &AdamConfigFfi) -> Self {
        Self {
            lr: a.lr,
            decay_every: a.decay_every,
            decay_factor: a.decay_factor,
            beta1: a.beta1,
            beta2: a.beta2,
            eps: a.eps,
        }
    }
}

type H = *mut c_void;
type E = *mut ErrorBufFfi;

/// The specializer-backend vtable. Every function taking `err` returns one of
/// [`SB_OK`], [`SB_ERROR`], [`SB_PANIC`]; slices cross as pointer plus length
/// and the plugin checks every length against the network's shape.
#[repr(C)]
pub struct SpecializerBackendVTable {
    /// A new, empty backend; null on error (message in `err`).
    pub create: unsafe extern "C" fn(err: E) -> H,
    pub destroy: unsafe extern "C" fn(handle: H),
    /// A deep copy as a new handle; null on error.
    pub clone: unsafe extern "C" fn(handle: H, err: E) -> H,
    pub add_network: unsafe extern "C" fn(
        handle: H,
        inputs: u64,
        outputs: u64,
        hidden: *const u64,
        n_hidden: u64,
        seed: u64,
        index: *mut u64,
        err: E,
    ) -> u32,
    pub num_networks: unsafe extern "C" fn(handle: H) -> u64,
    /// Writes inputs, outputs and the hidden-layer count; the widths go into
    /// `hidden` only when `hidden_cap` is large enough (call again otherwise).
    pub spec: unsafe extern "C" fn(
        handle: H,
        net: u64,
        inputs: *mut u64,
        outputs: *mut u64,
        hidden: *mut u64,
        hidden_cap: u64,
        n_hidden: *mut u64,
        err: E,
    ) -> u32,
    pub forward: unsafe extern "C" fn(
        handle: H,
        net: u64,
        inputs: *const f64,
        inputs_len: u64,
        batch: u64,
        outputs: *mut f64,
        outputs_len: u64,
        err: E,
    ) -> u32,
    pub backward: unsafe extern "C" fn(handle: H, net: u64, grad: *const f64, len: u64, err: E) -> u32,
    pub zero_grad: unsafe extern "C" fn(handle: H, err: E) -> u32,
    pub step:
        unsafe extern "C" fn(handle: H, nets: *const u64, n_nets: u64, adam: *const AdamConfigFfi, err: E) -> u32,
    pub num_params: unsafe extern "C" fn(handle: H, net: u64, out: *mut u64, err: E) -> u32,
    pub get_params: unsafe extern "C" fn(handle: H, net: u64, out: *mut f64, len: u64, err: E) -> u32,
    pub set_params: unsafe extern "C" fn(handle: H, net: u64, p: *const f64, len: u64, err: E) -> u32,
    pub get_grad: unsafe extern "C" fn(handle: H, net: u64, out: *mut f64, len: u64, err: E) -> u32,
    /// `out` must hold exactly `1 + 2 num_params` values.
    pub get_optimizer_state: unsafe extern "C" fn(handle: H, net: u64, out: *mut f64, len: u64, err: E) -> u32,
    pub set_optimizer_state: unsafe extern "C" fn(handle: H, net: u64, s: *const f64, len: u64, err: E) -> u32,
}

use crate::planner::panic_message;

/// `usize` from a `u64` crossing the boundary (saturating: an index or length
/// that does not fit is rejected later as out of range).
fn us(v: u64) -> usize {
    usize::try_from(v).unwrap_or(usize::MAX)
}

/// A slice from a pointer and length; an empty slice for null or zero length
/// (so that `&[]` crossing as a dangling pointer is fine).
///
/// # Safety
/// Unless null, `p` must point to `len` readable values living for `'a`.
unsafe fn slice<'a, T>(p: *const T, len: u64) -> &'a [T] {
    if p.is_null() || len == 0 { &[] } else { unsafe { std::slice::from_raw_parts(p, us(len)) } }
}

/// # Safety
/// Unless null, `p` must point to `len` writable values living for `'a`.
unsafe fn slice_mut<'a, T>(p: *mut T, len: u64) -> &'a mut [T] {
    if p.is_null() || len == 0 { &mut [] } else { unsafe { std::slice::from_raw_parts_mut(p, us(len)) } }
}

// ----- plugin side -----

type BoxedBackend = Box<dyn SpecializerBackend>;

/// Runs `f` on the backend behind `handle`, catching panics; writes the error
/// or panic text into `err`.
///
/// # Safety
/// `handle` must be a live handle from this vtable; `err` null or valid.
unsafe fn guarded(
    handle: H,
    err: E,
    f: impl FnOnce(&mut BoxedBackend) -> Result<(), BackendError>,
) -> u32 {
    let (status, msg) = if handle.is_null() {
        (SB_ERROR, "null specializer-backend handle".to_string())
    } else {
        let b = unsafe { &mut *(handle as *mut BoxedBackend) };
        match catch_unwind(AssertUnwindSafe(|| f(b))) {
            Ok(Ok(())) => return SB_OK,
            Ok(Err(e)) => (SB_ERROR, e.message),
            Err(p) => (SB_PANIC, format!("specializer backend panicked: {}", panic_message(&*p))),
        }
    };
    if !err.is_null() {
        unsafe { (*err).write(&msg) };
    }
    status
}

fn write_err(err: E, msg: &str) {
    if !err.is_null() {
        // SAFETY: a non-null `err` comes from the core's adapter and is valid for the call.
        unsafe { (*err).write(msg) };
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_create<T: SpecializerBackend + Default + 'static>(err: E) -> H {
    match catch_unwind(|| Box::new(Box::new(T::default()) as BoxedBackend)) {
        Ok(b) => Box::into_raw(b) as H,
        Err(p) => {
            write_err(err, &format!("specializer backend panicked while being created: {}", panic_message(&*p)));
            std::ptr::null_mut()
        }
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_destroy(handle: H) {
    if !handle.is_null() {
        let _ = catch_unwind(|| drop(unsafe { Box::from_raw(handle as *mut BoxedBackend) }));
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_clone(handle: H, err: E) -> H {
    let mut out: Option<BoxedBackend> = None;
    let status = unsafe {
        guarded(handle, err, |b| {
            out = Some(b.clone_backend()?);
            Ok(())
        })
    };
    match out {
        Some(b) if status == SB_OK => Box::into_raw(Box::new(b)) as H,
        _ => std::ptr::null_mut(),
    }
}

#[doc(hidden)]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn backend_ffi_add_network(
    handle: H,
    inputs: u64,
    outputs: u64,
    hidden: *const u64,
    n_hidden: u64,
    seed: u64,
    index: *mut u64,
    err: E,
) -> u32 {
    unsafe {
        guarded(handle, err, |b| {
            let hidden = slice(hidden, n_hidden).iter().map(|&h| us(h)).collect();
            let spec = NetSpec { inputs: us(inputs), outputs: us(outputs), hidden };
            let i = b.add_network(&spec, seed)?;
            if !index.is_null() {
                *index = i as u64;
            }
            Ok(())
        })
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_num_networks(handle: H) -> u64 {
    if handle.is_null() {
        return 0;
    }
    let b = unsafe { &*(handle as *const BoxedBackend) };
    catch_unwind(AssertUnwindSafe(|| b.num_networks() as u64)).unwrap_or(0)
}

#[doc(hidden)]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn backend_ffi_spec(
    handle: H,
    net: u64,
    inputs: *mut u64,
    outputs: *mut u64,
    hidden: *mut u64,
    hidden_cap: u64,
    n_hidden: *mut u64,
    err: E,
) -> u32 {
    unsafe {
        guarded(handle, err, |b| {
            let s = b.spec(us(net))?;
            if inputs.is_null() || outputs.is_null() || n_hidden.is_null() {
                return Err(BackendError::new("spec: null output pointer"));
            }
            *inputs = s.inputs as u64;
            *outputs = s.outputs as u64;
            *n_hidden = s.hidden.len() as u64;
            if s.hidden.len() <= us(hidden_cap) {
                let dst = slice_mut(hidden, s.hidden.len() as u64);
                for (d, &h) in dst.iter_mut().zip(&s.hidden) {
                    *d = h as u64;
                }
            }
            Ok(())
        })
    }
}

#[doc(hidden)]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn backend_ffi_forward(
    handle: H,
    net: u64,
    inputs: *const f64,
    inputs_len: u64,
    batch: u64,
    outputs: *mut f64,
    outputs_len: u64,
    err: E,
) -> u32 {
    unsafe {
        guarded(handle, err, |b| {
            b.forward(us(net), slice(inputs, inputs_len), us(batch), slice_mut(outputs, outputs_len))
        })
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_backward(handle: H, net: u64, grad: *const f64, len: u64, err: E) -> u32 {
    unsafe { guarded(handle, err, |b| b.backward(us(net), slice(grad, len))) }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_zero_grad(handle: H, err: E) -> u32 {
    unsafe {
        guarded(handle, err, |b| {
            b.zero_grad();
            Ok(())
        })
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_step(handle: H, nets: *const u64, n_nets: u64, adam: *const AdamConfigFfi, err: E) -> u32 {
    unsafe {
        guarded(handle, err, |b| {
            if adam.is_null() {
                return Err(BackendError::new("step: null Adam settings"));
            }
            let adam = AdamConfig::from(&*adam);
            let nets = slice(nets, n_nets);
            // Indices cross as u64; convert without allocating for the usual few nets.
            let mut small = [0usize; 32];
            if nets.len() <= small.len() {
                for (d, &n) in small.iter_mut().zip(nets) {
                    *d = us(n);
                }
                b.step(&small[..nets.len()], &adam)
            } else {
                let v: Vec<usize> = nets.iter().map(|&n| us(n)).collect();
                b.step(&v, &adam)
            }
        })
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_num_params(handle: H, net: u64, out: *mut u64, err: E) -> u32 {
    unsafe {
        guarded(handle, err, |b| {
            let n = b.num_params(us(net))?;
            if out.is_null() {
                return Err(BackendError::new("num_params: null output pointer"));
            }
            *out = n as u64;
            Ok(())
        })
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_get_params(handle: H, net: u64, out: *mut f64, len: u64, err: E) -> u32 {
    unsafe { guarded(handle, err, |b| b.get_params(us(net), slice_mut(out, len))) }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_set_params(handle: H, net: u64, p: *const f64, len: u64, err: E) -> u32 {
    unsafe { guarded(handle, err, |b| b.set_params(us(net), slice(p, len))) }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_get_grad(handle: H, net: u64, out: *mut f64, len: u64, err: E) -> u32 {
    unsafe { guarded(handle, err, |b| b.get_grad(us(net), slice_mut(out, len))) }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_get_optimizer_state(handle: H, net: u64, out: *mut f64, len: u64, err: E) -> u32 {
    unsafe {
        guarded(handle, err, |b| {
            let s = b.get_optimizer_state(us(net))?;
            let out = slice_mut(out, len);
            if out.len() != s.len() {
                return Err(BackendError::new(format!(
                    "optimizer state of network {net} has {} values, the buffer holds {}",
                    s.len(),
                    out.len()
                )));
            }
            out.copy_from_slice(&s);
            Ok(())
        })
    }
}

#[doc(hidden)]
pub unsafe extern "C" fn backend_ffi_set_optimizer_state(handle: H, net: u64, s: *const f64, len: u64, err: E) -> u32 {
    unsafe { guarded(handle, err, |b| b.set_optimizer_state(us(net), slice(s, len))) }
}

/// Exports a [`SpecializerBackend`] implementation (which must also be
/// `Default`: the core creates an empty backend and adds networks) as a
/// metatamp plugin:
/// `export_specializer_backend!(NativeBackend, name = "native", description = "...");`
#[macro_export]
macro_rules! export_specializer_backend {
    ($ty:ty, name = $name:expr, description = $desc:expr $(,)?) => {
        static __METATAMP_SPECIALIZER_VTABLE: $crate::SpecializerBackendVTable = $crate::SpecializerBackendVTable {
            create: $crate::specializer::backend_ffi_create::<$ty>,
            destroy: $crate::specializer::backend_ffi_destroy,
            clone: $crate::specializer::backend_ffi_clone,
            add_network: $crate::specializer::backend_ffi_add_network,
            num_networks: $crate::specializer::backend_ffi_num_networks,
            spec: $crate::specializer::backend_ffi_spec,
            forward: $crate::specializer::backend_ffi_forward,
            backward: $crate::specializer::backend_ffi_backward,
            zero_grad: $crate::specializer::backend_ffi_zero_grad,
            step: $crate::specializer::backend_ffi_step,
            num_params: $crate::specializer::backend_ffi_num_params,
            get_params: $crate::specializer::backend_ffi_get_params,
            set_params: $crate::specializer::backend_ffi_set_params,
            get_grad: $crate::specializer::backend_ffi_get_grad,
            get_optimizer_state: $crate::specializer::backend_ffi_get_optimizer_state,
            set_optimizer_state: $crate::specializer::backend_ffi_set_optimizer_state,
        };
        static __METATAMP_DECLARATION: $crate::PluginDeclaration = $crate::PluginDeclaration {
            abi_version: $crate::ABI_VERSION,
            kind: $crate::PluginKind::SpecializerBackend as u32,
            api_version: $crate::SPECIALIZER_API_VERSION,
            rustc_version: $crate::RUSTC_VERSION_C.as_ptr() as *const ::std::ffi::c_char,
            name: concat!($name, "\0").as_ptr() as *const ::std::ffi::c_char,
            crate_version: concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const ::std::ffi::c_char,
            description: concat!($desc, "\0").as_ptr() as *const ::std::ffi::c_char,
            vtable: &__METATAMP_SPECIALIZER_VTABLE as *const $crate::SpecializerBackendVTable
                as *const ::std::ffi::c_void,
        };
        /// The plugin declaration, read by the metatamp loader before anything else.
        #[unsafe(no_mangle)]
        pub extern "C" fn metatamp_plugin_declaration() -> *const $crate::PluginDeclaration {
            &__METATAMP_DECLARATION
        }
    };
}

// ----- core side -----

/// Room for an error message from the plugin. On the stack, so that the hot
/// calls (forward, backward, step) allocate nothing on the core side.
const ERR_CAP: usize = 1024;

/// A backend living in a loaded plugin, seen as a [`SpecializerBackend`].
///
/// Holds `keep_alive` (the library handle, type-erased) so that the code the
/// vtable points into stays mapped while the backend or any clone exists.
pub struct PluginBackend {
    vtable: &'static SpecializerBackendVTable,
    handle: H,
    keep_alive: Arc<dyn std::any::Any + Send + Sync>,
}

// SAFETY: a backend handle is used from one thread at a time (`&mut self`, or
// `&self` for read-only calls that the plugin implements on a `Send` type);
// the trait bound on the plugin side requires `Send`.
unsafe impl Send for PluginBackend {}

/// Calls `f` with a stack error buffer; turns a non-OK status into an error.
fn call(f: impl FnOnce(E) -> u32) -> Result<(), BackendError> {
    let mut buf = [0u8; ERR_CAP];
    let mut err = ErrorBufFfi { ptr: buf.as_mut_ptr(), cap: buf.len(), len: 0 };
    let status = catch_unwind(AssertUnwindSafe(|| f(&mut err)));
    let text = |err: &ErrorBufFfi| String::from_utf8_lossy(&buf[..err.len.min(ERR_CAP)]).into_owned();
    match status {
        Ok(SB_OK) => Ok(()),
        Ok(SB_PANIC) => Err(BackendError::new(text(&err))),
        Ok(_) => {
            let t = text(&err);
            Err(BackendError::new(if t.is_empty() { "specializer backend call failed".to_string() } else { t }))
        }
        Err(p) => Err(BackendError::new(format!("specializer backend call panicked: {}", panic_message(&*p)))),
    }
}

impl PluginBackend {
    /// Creates an empty backend through a plugin's vtable.
    ///
    /// # Safety
    /// `vtable` must come from a declaration the loader has checked, and
    /// `keep_alive` must keep its library loaded.
    pub unsafe fn create(
        vtable: &'static SpecializerBackendVTable,
        keep_alive: Arc<dyn std::any::Any + Send + Sync>,
    ) -> Result<Self, BackendError> {
        let mut handle: H = std::ptr::null_mut();
        call(|err| {
            handle = unsafe { (vtable.create)(err) };
            if handle.is_null() { SB_ERROR } else { SB_OK }
        })?;
        Ok(Self { vtable, handle, keep_alive })
    }
}

impl Drop for PluginBackend {
    fn drop(&mut self) {
        unsafe { (self.vtable.destroy)(self.handle) };
    }
}

impl SpecializerBackend for PluginBackend {
    fn add_network(&mut self, spec: &NetSpec, seed: u64) -> Result<usize, BackendError> {
        let hidden: Vec<u64> = spec.hidden.iter().map(|&h| h as u64).collect();
        let mut index = 0u64;
        call(|err| unsafe {
            (self.vtable.add_network)(
                self.handle,
                spec.inputs as u64,
                spec.outputs as u64,
                hidden.as_ptr(),
                hidden.len() as u64,
                seed,
                &mut index,
                err,
            )
        })?;
        Ok(us(index))
    }

    fn num_networks(&self) -> usize {
        us(unsafe { (self.vtable.num_networks)(self.handle) })
    }

    fn spec(&self, net: usize) -> Result<NetSpec, BackendError> {
        let mut hidden = vec![0u64; 8];
        loop {
            let (mut inputs, mut outputs, mut n_hidden) = (0u64, 0u64, 0u64);
            call(|err| unsafe {
                (self.vtable.spec)(
                    self.handle,
                    net as u64,
                    &mut inputs,
                    &mut outputs,
                    hidden.as_mut_ptr(),
                    hidden.len() as u64,
                    &mut n_hidden,
                    err,
                )
            })?;
            let n = us(n_hidden);
            if n <= hidden.len() {
                return Ok(NetSpec {
                    inputs: us(inputs),
                    outputs: us(outputs),
                    hidden: hidden[..n].iter().map(|&h| us(h)).collect(),
                });
            }
            hidden = vec![0u64; n];
        }
    }

    fn forward(
        &mut self,
        net: usize,
        inputs: &[f64],
        batch: usize,
        outputs: &mut [f64],
    ) -> Result<(), BackendError> {
        call(|err| unsafe {
            (self.vtable.forward)(
                self.handle,
                net as u64,
                inputs.as_ptr(),
                inputs.len() as u64,
                batch as u64,
                outputs.as_mut_ptr(),
                outputs.len() as u64,
                err,
            )
        })
    }

    fn backward(&mut self, net: usize, grad_outputs: &[f64]) -> Result<(), BackendError> {
        call(|err| unsafe {
            (self.vtable.backward)(self.handle, net as u64, grad_outputs.as_ptr(), grad_outputs.len() as u64, err)
        })
    }

    fn zero_grad(&mut self) {
        // Zeroing cannot fail for a live handle, so the trait has no error
        // channel here; a plugin panic is still caught (on both sides) and dropped.
        let _ = call(|err| unsafe { (self.vtable.zero_grad)(self.handle, err) });
    }

    fn step(&mut self, nets: &[usize], adam: &AdamConfig) -> Result<(), BackendError> {
        let a = AdamConfigFfi::from(adam);
        // usize and u64 agree on every supported target; convert on the stack
        // for the usual handful of networks.
        let mut small = [0u64; 32];
        let long: Vec<u64>;
        let ids: &[u64] = if nets.len() <= small.len() {
            for (d, &n) in small.iter_mut().zip(nets) {
                *d = n as u64;
            }
            &small[..nets.len()]
        } else {
            long = nets.iter().map(|&n| n as u64).collect();
            &long
        };
        call(|err| unsafe { (self.vtable.step)(self.handle, ids.as_ptr(), ids.len() as u64, &a, err) })
    }

    fn num_params(&self, net: usize) -> Result<usize, BackendError> {
        let mut n = 0u64;
        call(|err| unsafe { (self.vtable.num_params)(self.handle, net as u64, &mut n, err) })?;
        Ok(us(n))
    }

    fn get_params(&self, net: usize, out: &mut [f64]) -> Result<(), BackendError> {
        call(|err| unsafe {
            (self.vtable.get_params)(self.handle, net as u64, out.as_mut_ptr(), out.len() as u64, err)
        })
    }

    fn set_params(&mut self, net: usize, p: &[f64]) -> Result<(), BackendError> {
        call(|err| unsafe { (self.vtable.set_params)(self.handle, net as u64, p.as_ptr(), p.len() as u64, err) })
    }

    fn get_grad(&self, net: usize, out: &mut [f64]) -> Result<(), BackendError> {
        call(|err| unsafe {
            (self.vtable.get_grad)(self.handle, net as u64, out.as_mut_ptr(), out.len() as u64, err)
        })
    }

    fn get_optimizer_state(&self, net: usize) -> Result<Vec<f64>, BackendError> {
        let mut s = vec![0.0; optimizer_state_len(self.num_params(net)?)];
        call(|err| unsafe {
            (self.vtable.get_optimizer_state)(self.handle, net as u64, s.as_mut_ptr(), s.len() as u64, err)
        })?;
        Ok(s)
    }

    fn set_optimizer_state(&mut self, net: usize, s: &[f64]) -> Result<(), BackendError> {
        call(|err| unsafe {
            (self.vtable.set_optimizer_state)(self.handle, net as u64, s.as_ptr(), s.len() as u64, err)
        })
    }

    fn clone_backend(&self) -> Result<Box<dyn SpecializerBackend>, BackendError> {
        let mut handle: H = std::ptr::null_mut();
        call(|err| {
            handle = unsafe { (self.vtable.clone)(self.handle, err) };
            if handle.is_null() { SB_ERROR } else { SB_OK }
        })?;
        Ok(Box::new(Self { vtable: self.vtable, handle, keep_alive: self.keep_alive.clone() }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_spec_has_the_documented_parameter_count() {
        let s = NetSpec::paper(60, 5);
        assert_eq!(s.widths(), vec![60, 100, 50, 20, 5]);
        assert_eq!(s.num_params(), 60 * 100 + 100 + 100 * 50 + 50 + 50 * 20 + 20 + 20 * 5 + 5);
        assert!(s.validate().is_ok());
        let bad = NetSpec { inputs: 3, outputs: 2, hidden: vec![4, 0] };
        assert!(bad.validate().unwrap_err().message.contains("hidden layer 1"));
        let huge = NetSpec { inputs: usize::MAX, outputs: 2, hidden: vec![] };
        assert!(huge.validate().unwrap_err().message.contains("too large"));
    }

    /// A backend whose forward pass panics, to check that the panic becomes
    /// an error on the core side instead of unwinding across `extern "C"`.
    #[derive(Default, Clone)]
    struct Panicky {
        nets: usize,
    }

    impl SpecializerBackend for Panicky {
        fn add_network(&mut self, spec: &NetSpec, _seed: u64) -> Result<usize, BackendError> {
            spec.validate()?;
            self.nets += 1;
            Ok(self.nets - 1)
        }
        fn num_networks(&self) -> usize {
            self.nets
        }
        fn spec(&self, _net: usize) -> Result<NetSpec, BackendError> {
            Ok(NetSpec { inputs: 1, outputs: 1, hidden: (1..=20).collect() })
        }
        fn forward(&mut self, _: usize, _: &[f64], _: usize, _: &mut [f64]) -> Result<(), BackendError> {
            panic!("forward exploded")
        }
        fn backward(&mut self, _: usize, _: &[f64]) -> Result<(), BackendError> {
            Err(BackendError::new("no forward yet"))
        }
        fn zero_grad(&mut self) {
            panic!("zero_grad exploded")
        }
        fn step(&mut self, nets: &[usize], _: &AdamConfig) -> Result<(), BackendError> {
            Err(BackendError::new(format!("asked to step {nets:?}")))
        }
        fn num_params(&self, _: usize) -> Result<usize, BackendError> {
            Ok(2)
        }
        fn get_params(&self, _: usize, out: &mut [f64]) -> Result<(), BackendError> {
            out.fill(1.5);
            Ok(())
        }
        fn set_params(&mut self, _: usize, _: &[f64]) -> Result<(), BackendError> {
            Ok(())
        }
        fn get_grad(&self, _: usize, _: &mut [f64]) -> Result<(), BackendError> {
            Ok(())
        }
        fn get_optimizer_state(&self, _: usize) -> Result<Vec<f64>, BackendError> {
            Ok(vec![7.0; 5])
        }
        fn set_optimizer_state(&mut self, _: usize, _: &[f64]) -> Result<(), BackendError> {
            Ok(())
        }
        fn clone_backend(&self) -> Result<Box<dyn SpecializerBackend>, BackendError> {
            Ok(Box::new(self.clone()))
        }
    }

    static PANICKY: SpecializerBackendVTable = SpecializerBackendVTable {
        create: backend_ffi_create::<Panicky>,
        destroy: backend_ffi_destroy,
        clone: backend_ffi_clone,
        add_network: backend_ffi_add_network,
        num_networks: backend_ffi_num_networks,
        spec: backend_ffi_spec,
        forward: backend_ffi_forward,
        backward: backend_ffi_backward,
        zero_grad: backend_ffi_zero_grad,
        step: backend_ffi_step,
        num_params: backend_ffi_num_params,
        get_params: backend_ffi_get_params,
        set_params: backend_ffi_set_params,
        get_grad: backend_ffi_get_grad,
        get_optimizer_state: backend_ffi_get_optimizer_state,
        set_optimizer_state: backend_ffi_set_optimizer_state,
    };

    #[test]
    fn the_adapter_round_trips_calls_errors_and_panics_through_the_vtable() {
        let keep: Arc<dyn std::any::Any + Send + Sync> = Arc::new(());
        // SAFETY: the vtable is static and in this binary.
        let mut b = unsafe { PluginBackend::create(&PANICKY, keep) }.unwrap();
        assert_eq!(b.add_network(&NetSpec::paper(3, 2), 0).unwrap(), 0);
        assert!(b.add_network(&NetSpec { inputs: 0, outputs: 1, hidden: vec![] }, 0).is_err());
        assert_eq!(b.num_networks(), 1);
        // More hidden layers than the adapter's first buffer holds.
        assert_eq!(b.spec(0).unwrap().hidden, (1..=20).collect::<Vec<_>>());
        let e = b.forward(0, &[1.0], 1, &mut [0.0]).unwrap_err();
        assert!(e.message.contains("panicked") && e.message.contains("forward exploded"), "{e}");
        b.zero_grad(); // panics inside; must not unwind here
        assert_eq!(b.backward(0, &[1.0]).unwrap_err().message, "no forward yet");
        let many: Vec<usize> = (0..40).collect();
        assert!(b.step(&many, &AdamConfig::default()).unwrap_err().message.contains("39]"));
        let mut p = [0.0; 2];
        b.get_params(0, &mut p).unwrap();
        assert_eq!(p, [1.5, 1.5]);
        assert_eq!(b.get_optimizer_state(0).unwrap(), vec![7.0; 5]);
        let c = b.clone_backend().unwrap();
        drop(b);
        assert_eq!(c.num_networks(), 1);
    }

    #[test]
    fn learning_rate_decays_by_ten_percent_every_thousand_steps() {
        let a = AdamConfig::default();
        assert_eq!(a.lr_at(0), 1e-2);
        assert_eq!(a.lr_at(999), 1e-2);
        assert!((a.lr_at(1000) - 9e-3).abs() < 1e-15);
        assert!((a.lr_at(2500) - 8.1e-3).abs() < 1e-15);
        assert_eq!(AdamConfig { decay_every: 0, ..a }.lr_at(10_000), 1e-2);
        assert!(AdamConfig { beta1: 1.0, ..a }.validate().is_err());
    }
}

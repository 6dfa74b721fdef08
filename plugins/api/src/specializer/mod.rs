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
//!
//! The module has four rooms: the Rust interface (this file), the C structs
//! (`ffi.rs`), the plugin side's exporter (`export.rs`) and the host side's
//! adapter (`host.rs`).

mod export;
mod ffi;
mod host;

pub use export::*;
pub use ffi::*;
pub use host::*;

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

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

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


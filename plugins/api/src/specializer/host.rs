//! The host side: the adapter from a loaded plugin's vtable back to the trait.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

use super::*;
use crate::{ErrorBufFfi, panic_message};
use super::ffi::*;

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


//! The C structs of this extension point and the helpers that read them.

use std::ffi::c_void;

use super::*;
use crate::ErrorBufFfi;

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

pub(crate) type H = *mut c_void;
pub(crate) type E = *mut ErrorBufFfi;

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

/// `usize` from a `u64` crossing the boundary (saturating: an index or length
/// that does not fit is rejected later as out of range).
pub(crate) fn us(v: u64) -> usize {
    usize::try_from(v).unwrap_or(usize::MAX)
}

/// A slice from a pointer and length; an empty slice for null or zero length
/// (so that `&[]` crossing as a dangling pointer is fine).
///
/// # Safety
/// Unless null, `p` must point to `len` readable values living for `'a`.
pub(crate) unsafe fn slice<'a, T>(p: *const T, len: u64) -> &'a [T] {
    if p.is_null() || len == 0 { &[] } else { unsafe { std::slice::from_raw_parts(p, us(len)) } }
}

/// # Safety
/// Unless null, `p` must point to `len` writable values living for `'a`.
pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, len: u64) -> &'a mut [T] {
    if p.is_null() || len == 0 { &mut [] } else { unsafe { std::slice::from_raw_parts_mut(p, us(len)) } }
}


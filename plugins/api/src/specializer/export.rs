//! The plugin side: the vtable functions its export macro fills in.

use std::panic::{AssertUnwindSafe, catch_unwind};

use super::*;
use crate::panic_message;
use super::ffi::*;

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


//! Test fixture for the plugin loader's error paths (`core/tests/plugin_errors.rs`).
//!
//! One cdylib serves every case: the declaration it returns is wrong in the way
//! named by the file it was loaded from, so a test copies the library to
//! `bad_abi.so`, `bad_api.so`, … and loads each copy (separate files are
//! separate loaded objects). The file name is found with `dladdr` on the
//! declaration function itself. Under any other name (its own build output
//! included) it declares an honest ABI version with a kind that no metatamp
//! knows, so it can never be mistaken for a working plugin.
//!
//! Modes (by file-name substring): `bad_abi`, `bad_api`, `bad_rustc`,
//! `bad_kind`, `null_decl`, `learner`.

use std::ffi::{CStr, c_char, c_int, c_void};

use metatamp_plugin_api::{ABI_VERSION, LEARNER_API_VERSION, PLANNER_API_VERSION, PluginDeclaration, PluginKind, RUSTC_VERSION_C};

/// A fake vtable address: no loader check may ever get far enough to use it.
static NOT_A_VTABLE: u64 = 0;

const fn decl(abi_version: u32, kind: u32, api_version: u32, rustc: &'static str) -> PluginDeclaration {
    PluginDeclaration {
        abi_version,
        kind,
        api_version,
        rustc_version: rustc.as_ptr() as *const c_char,
        name: c"test-bad-plugin".as_ptr(),
        crate_version: c"0.0.0".as_ptr(),
        description: c"loader test fixture (wrong on purpose)".as_ptr(),
        vtable: &NOT_A_VTABLE as *const u64 as *const c_void,
    }
}

const PLANNER: u32 = PluginKind::MotionPlanner as u32;
static BAD_ABI: PluginDeclaration = decl(ABI_VERSION + 1000, PLANNER, PLANNER_API_VERSION, RUSTC_VERSION_C);
static BAD_API: PluginDeclaration = decl(ABI_VERSION, PLANNER, PLANNER_API_VERSION + 1000, RUSTC_VERSION_C);
static BAD_RUSTC: PluginDeclaration = decl(ABI_VERSION, PLANNER, PLANNER_API_VERSION, "rustc 0.0.0-fixture (not the compiler that built metatamp)\0");
static BAD_KIND: PluginDeclaration = decl(ABI_VERSION, 77, PLANNER_API_VERSION, RUSTC_VERSION_C);
// A learner from a future learner API (learners load since API 1).
static LEARNER: PluginDeclaration = decl(ABI_VERSION, PluginKind::Learner as u32, LEARNER_API_VERSION + 1000, RUSTC_VERSION_C);

#[repr(C)]
struct DlInfo {
    dli_fname: *const c_char,
    dli_fbase: *mut c_void,
    dli_sname: *const c_char,
    dli_saddr: *mut c_void,
}

unsafe extern "C" {
    fn dladdr(addr: *const c_void, info: *mut DlInfo) -> c_int;
}

/// The file this copy of the library was loaded from.
fn own_file_name() -> String {
    let mut info = DlInfo {
        dli_fname: std::ptr::null(),
        dli_fbase: std::ptr::null_mut(),
        dli_sname: std::ptr::null(),
        dli_saddr: std::ptr::null_mut(),
    };
    // SAFETY: dladdr only writes `info`; the address is a function in this object.
    let ok = unsafe { dladdr(metatamp_plugin_declaration as *const c_void, &mut info) };
    if ok == 0 || info.dli_fname.is_null() {
        return String::new();
    }
    // SAFETY: dladdr returns a NUL-terminated path owned by the dynamic loader.
    unsafe { CStr::from_ptr(info.dli_fname) }.to_string_lossy().into_owned()
}

/// The (deliberately wrong) declaration for this file's mode.
#[unsafe(no_mangle)]
pub extern "C" fn metatamp_plugin_declaration() -> *const PluginDeclaration {
    let file = own_file_name();
    let name = file.rsplit('/').next().unwrap_or("");
    if name.contains("null_decl") {
        std::ptr::null()
    } else if name.contains("bad_abi") {
        &BAD_ABI
    } else if name.contains("bad_api") {
        &BAD_API
    } else if name.contains("bad_rustc") {
        &BAD_RUSTC
    } else if name.contains("learner") {
        &LEARNER
    } else {
        &BAD_KIND
    }
}

//! Finds OMPL with pkg-config and compiles the C++ shim (`shim/ompl_shim.cpp`)
//! against it. Without OMPL the crate still builds: the `metatamp_ompl` cfg is
//! left unset and the plugin loads but refuses to create planners, saying how
//! to install OMPL. That keeps `cargo build` of the whole workspace working on
//! machines without libompl-dev (the heavy dependency stays optional).
//!
//! Environment:
//! - `METATAMP_OMPL_DISABLE=1` builds the fallback even where OMPL is installed
//!   (to test the fallback).
//! - `METATAMP_REQUIRE_OMPL=1`, or `tools/setup.sh` having recorded OMPL in
//!   `.metatamp/setup.env` (`metatamp_plugin_api::setup`), turns "OMPL not
//!   found" or "the shim failed to compile" into a build error instead of a
//!   fallback (CI sets the variable; the tests read both too and fail
//!   instead of skipping).

use std::path::Path;

// The same reader the tests use (std only), compiled in by path.
#[path = "../api/src/setup.rs"]
#[allow(dead_code)]
mod setup;

const SHIM: &str = "shim/ompl_shim.cpp";

fn main() {
    println!("cargo::rustc-check-cfg=cfg(metatamp_ompl)");
    println!("cargo:rerun-if-changed={SHIM}");
    println!("cargo:rerun-if-changed=build.rs");
    for var in ["METATAMP_OMPL_DISABLE", "METATAMP_REQUIRE_OMPL", "PKG_CONFIG_PATH", "PKG_CONFIG_LIBDIR"] {
        println!("cargo:rerun-if-env-changed={var}");
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    println!("cargo:rerun-if-changed={}", setup::record_path(&root).display());
    let required = setup::required_in(&root, "ompl");
    let require = required.is_some();

    // An explicit disable wins over METATAMP_REQUIRE_OMPL (then the tests
    // that need OMPL fail at run time, which is how that path is tested).
    if env_flag("METATAMP_OMPL_DISABLE") {
        fallback("METATAMP_OMPL_DISABLE=1 was set at build time");
        return;
    }

    // `cargo_metadata(false)`: Debian's ompl.pc lists `-L_link_dirs-NOTFOUND`
    // and absolute paths to Boost libraries; the shim only needs `-lompl`
    // (libompl.so carries its own dependencies), so we emit the link lines.
    let lib = match pkg_config::Config::new().cargo_metadata(false).probe("ompl") {
        Ok(lib) => lib,
        Err(e) => {
            let detail = one_line(&e.to_string());
            // pkg-config's error repeats itself at length; its gist suffices.
            let gist = match detail.find("Package ompl was not found") {
                Some(_) => "no ompl.pc in the pkg-config search path".to_string(),
                None => detail.chars().take(200).collect(),
            };
            let why = format!("pkg-config could not find OMPL: {gist}");
            if require {
                panic!(
                    "OMPL is required ({}) but {why}. Install it with `apt-get install -y libompl-dev` \
                     and rebuild with `cargo build -p metatamp-ompl` (or remove the set-up record if OMPL was uninstalled on purpose).",
                    required.as_deref().unwrap_or_default()
                );
            }
            fallback(&why);
            return;
        }
    };

    let mut build = cc::Build::new();
    build.cpp(true).std("c++17").file(SHIM).warnings(true).flag_if_supported("-Wno-unused-parameter");
    for inc in &lib.include_paths {
        build.include(inc);
    }
    if let Err(e) = build.try_compile("metatamp_ompl_shim") {
        let why = format!("OMPL {} was found but the C++ shim failed to compile: {}", lib.version, one_line(&e.to_string()));
        if require {
            panic!("OMPL is required ({}) but {why}", required.as_deref().unwrap_or_default());
        }
        fallback(&why);
        return;
    }
    for dir in lib.link_paths.iter().filter(|d| Path::new(d).is_dir()) {
        println!("cargo:rustc-link-search=native={}", dir.display());
    }
    println!("cargo:rustc-link-lib=dylib=ompl");
    // OMPL keeps process-wide pointers into this library (its output handler)
    // and libompl.so itself is never unloaded (it has GNU-unique symbols), so
    // this library must not be unmapped by dlclose either: the loader drops
    // libraries it only inspected, and a later call into OMPL would then jump
    // into unmapped memory.
    println!("cargo:rustc-cdylib-link-arg=-Wl,-z,nodelete");
    println!("cargo:rustc-cfg=metatamp_ompl");
    println!("cargo:rustc-env=METATAMP_OMPL_PKG_VERSION={}", lib.version);
    println!("cargo:rustc-env=METATAMP_OMPL_BUILD_NOTE=built against OMPL {}", lib.version);
}

fn fallback(why: &str) {
    println!("cargo:warning=metatamp-ompl: {why}; building the fallback plugin that reports this at run time");
    println!("cargo:rustc-env=METATAMP_OMPL_PKG_VERSION=");
    println!("cargo:rustc-env=METATAMP_OMPL_BUILD_NOTE={}", one_line(why));
}

fn env_flag(name: &str) -> bool {
    std::env::var(name).is_ok_and(|v| matches!(v.as_str(), "1" | "true" | "yes" | "on"))
}

/// rustc-env values must be a single line.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

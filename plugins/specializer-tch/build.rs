//! Embeds an rpath to libtorch's `lib/` so that the plugin loads without
//! `LD_LIBRARY_PATH`: the core `dlopen`s it from a plugin directory, and
//! nothing else would tell the dynamic loader where libtorch lives.
//! torch-sys only puts the rpath on its own C++ shim, not on our cdylib.

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=LIBTORCH_LIB");
    let lib = std::env::var("LIBTORCH_LIB")
        .ok()
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var("LIBTORCH").ok().map(|d| std::path::PathBuf::from(d).join("lib")));
    if let Some(lib) = lib {
        // Also the examples and benches: they link libtorch the same way.
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}

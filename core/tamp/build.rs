// Test and example binaries link two plugin crates as rlibs (metatamp-rrt-connect and
// metatamp-specializer-native), and each exports the C symbol
// `metatamp_plugin_declaration` for the plugin loader. Tests never call it,
// so letting the linker keep one copy is harmless; the plugins themselves are
// built and loaded as separate libraries, where the symbol is unique. (The
// crate's only other target is its rlib, which takes no link arguments.)
fn main() {
    println!("cargo:rustc-link-arg=-Wl,--allow-multiple-definition");
}

//! Opening a specializer backend (the networks behind learned specializers) by
//! name through the plugin loader.
//!
//! Backends are plugins of kind `specializer-backend`; the workspace builds
//! `native` (crate `metatamp-specializer-native`). A backend crate is named
//! `metatamp-specializer-<name>`, so its library is looked for first under
//! that file name, and only when that fails is the whole search path
//! inspected (as for planners, see [`crate::plugin`]).

use std::path::PathBuf;

use metatamp_plugin_api::{PluginKind, SpecializerBackend};

use crate::plugin::{LoadedPlugin, NamedLookup, PluginError, find_named};

/// The backend the workspace always builds.
pub const DEFAULT_BACKEND: &str = "native";

/// Backends the project knows of, with the advice given when one is missing.
const KNOWN_BACKENDS: &[(&str, &str)] = &[
    ("native", "build it with `cargo build -p metatamp-specializer-native`"),
    (
        "tch",
        "the tch backend is not built (it needs libtorch, so `cargo build --workspace` leaves it out): run `bash tools/setup-libtorch.sh`, which fetches libtorch 2.15 from PyPI (about 550 MB) and builds the plugin into target/debug and target/release, or add the directory holding `libmetatamp_specializer_tch.so` with `--plugin-dir DIR` or `METATAMP_PLUGIN_PATH`; docs/tch.md has the details (the README's build and test commands do not need it)",
    ),
];

fn library_file_name(name: &str) -> String {
    format!(
        "{}metatamp_specializer_{}{}",
        std::env::consts::DLL_PREFIX,
        name.replace('-', "_"),
        std::env::consts::DLL_SUFFIX
    )
}

/// Finds and loads the specializer-backend plugin `name`, searching
/// [`search_path`]`(extra_dirs)`. A broken library file named after the
/// backend gives its own load error (more useful than "not found").
pub fn find_backend_plugin(name: &str, extra_dirs: &[PathBuf]) -> Result<LoadedPlugin, PluginError> {
    let (dirs, infos) = match find_named(PluginKind::SpecializerBackend, name, &library_file_name(name), extra_dirs)? {
        NamedLookup::Found(p) => return Ok(p),
        NamedLookup::Missing { dirs, infos } => (dirs, infos),
    };
    let mut names: Vec<String> = Vec::new();
    for m in infos.iter().filter_map(|i| i.meta()) {
        if m.kind == PluginKind::SpecializerBackend && !names.contains(&m.name) {
            names.push(m.name.clone());
        }
    }
    let found = if names.is_empty() {
        "no specializer-backend plugins".to_string()
    } else {
        names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")
    };
    let advice = match KNOWN_BACKENDS.iter().find(|(n, _)| *n == name) {
        Some((_, advice)) => (*advice).to_string(),
        None => format!(
            "known backends are {}; add a directory holding another with `--plugin-dir DIR` or `{}`",
            KNOWN_BACKENDS.iter().map(|(n, _)| format!("`{n}`")).collect::<Vec<_>>().join(", "),
            crate::plugin::PLUGIN_PATH_ENV
        ),
    };
    let search = dirs.iter().map(|d| d.path.display().to_string()).collect::<Vec<_>>().join(", ");
    Err(PluginError::UnknownBackend {
        name: name.to_string(),
        found,
        search_path: if search.is_empty() { "(empty)".into() } else { search },
        advice,
    })
}

/// Opens an empty backend `name` (`"native"`), searching
/// [`search_path`]`(extra_dirs)`. The backend keeps its library loaded.
pub fn open_backend(name: &str, extra_dirs: &[PathBuf]) -> Result<Box<dyn SpecializerBackend>, PluginError> {
    find_backend_plugin(name.trim(), extra_dirs)?.create_backend()
}

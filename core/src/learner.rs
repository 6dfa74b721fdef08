//! Opening a learner (the paper's single-task `Learn`: `ad`, `ss`) by name
//! through the plugin loader.
//!
//! Learners are plugins of kind `learner` (see
//! `metatamp_plugin_api::learner`); the workspace builds `ad` (crate
//! `metatamp-learner-ad`) and `ss` (`metatamp-learner-ss`). A learner crate is
//! named `metatamp-learner-<name>`, so its library is looked for first under
//! that file name, and only when that fails is the whole search path
//! inspected (as for planners, see [`crate::plugin`]). `--learner` also takes
//! the path of a library, which must then be a learner plugin.

use std::path::{Path, PathBuf};

use metatamp_plugin_api::{LearnRule, PluginKind};

use crate::plugin::{LoadedPlugin, NamedLookup, PLUGIN_PATH_ENV, PluginError, PluginMeta, find_named, load};

/// Learners the workspace builds, with their crates.
pub const KNOWN_LEARNERS: &[(&str, &str)] = &[("ad", "metatamp-learner-ad"), ("ss", "metatamp-learner-ss"), ("greedy_ss", "metatamp-learner-greedy-ss")];

/// Why a learner could not be opened.
#[derive(Debug, Clone, thiserror::Error)]
pub enum LearnerPluginError {
    /// The library was found but failed the loader's checks, or could not
    /// create the learner.
    #[error(transparent)]
    Plugin(#[from] PluginError),

    #[error("no learner plugin named `{name}`: found {found}; searched {search_path}; {advice}")]
    Unknown { name: String, found: String, search_path: String, advice: String },

    #[error(
        "`{}` is a {found} plugin (`{plugin}`), not a learner: expected a learner plugin (kind `learner`, such as `libmetatamp_learner_ad.so`); pass a learner name ({known}) or the path of a learner library",
        file.display()
    )]
    WrongKind { file: PathBuf, plugin: String, found: &'static str, known: String },
}

fn library_file_name(name: &str) -> String {
    format!("{}metatamp_learner_{}{}", std::env::consts::DLL_PREFIX, name.replace('-', "_"), std::env::consts::DLL_SUFFIX)
}

fn known_list() -> String {
    KNOWN_LEARNERS.iter().map(|(n, _)| format!("`{n}`")).collect::<Vec<_>>().join(", ")
}

/// Is `spec` a file path rather than a plugin name?
fn is_path(spec: &str) -> bool {
    spec.contains(std::path::MAIN_SEPARATOR) || spec.contains('/') || spec.ends_with(std::env::consts::DLL_SUFFIX)
}

fn wrong_kind(file: &Path, m: &PluginMeta) -> LearnerPluginError {
    LearnerPluginError::WrongKind { file: file.to_path_buf(), plugin: m.name.clone(), found: m.kind.as_str(), known: known_list() }
}

/// Finds and loads the learner plugin `spec` (a name such as `ad`, or the
/// path of a library), searching [`search_path`]`(extra_dirs)`. A broken
/// library file named after the learner gives its own load error (more
/// useful than "not found"); a plugin of another kind under that name or
/// path is a [`LearnerPluginError::WrongKind`].
pub fn find_learner_plugin(spec: &str, extra_dirs: &[PathBuf]) -> Result<LoadedPlugin, LearnerPluginError> {
    let spec = spec.trim();
    if is_path(spec) {
        let p = load(Path::new(spec))?;
        return if p.meta.kind == PluginKind::Learner { Ok(p) } else { Err(wrong_kind(&p.path, &p.meta)) };
    }
    let name = spec;
    let (dirs, infos) = match find_named(PluginKind::Learner, name, &library_file_name(name), extra_dirs)? {
        NamedLookup::Found(p) => return Ok(p),
        NamedLookup::Missing { dirs, infos } => (dirs, infos),
    };
    if let Some((i, m)) = infos.iter().find_map(|i| i.meta().filter(|m| m.name == name).map(|m| (i, m))) {
        return Err(wrong_kind(&i.path, m));
    }
    let mut found: Vec<String> = Vec::new();
    let mut names: Vec<&str> = Vec::new();
    for (i, m) in infos.iter().filter_map(|i| i.meta().filter(|m| m.kind == PluginKind::Learner).map(|m| (i, m))) {
        // Later files of a name are shadowed by the first; list each name once.
        if !names.contains(&m.name.as_str()) {
            names.push(&m.name);
            found.push(format!("`{}` ({})", m.name, i.path.display()));
        }
    }
    let found = if found.is_empty() { "no learner plugins".to_string() } else { found.join(", ") };
    let advice = match KNOWN_LEARNERS.iter().find(|(n, _)| *n == name) {
        Some((_, krate)) => format!("build it with `cargo build -p {krate}` (or `cargo build --workspace`)"),
        None => format!(
            "the known learners are {} (build them with `cargo build --workspace`); add a directory holding another with `--plugin-dir DIR` or `{PLUGIN_PATH_ENV}`",
            known_list()
        ),
    };
    let search = dirs.iter().map(|d| d.path.display().to_string()).collect::<Vec<_>>().join(", ");
    Err(LearnerPluginError::Unknown {
        name: name.to_string(),
        found,
        search_path: if search.is_empty() { "(empty)".into() } else { search },
        advice,
    })
}

/// Opens the learner `spec` (`ad`, `ss`, or a library path), searching
/// [`search_path`]`(extra_dirs)`. The learner keeps its library loaded.
pub fn open_learner(spec: &str, extra_dirs: &[PathBuf]) -> Result<Box<dyn LearnRule>, LearnerPluginError> {
    Ok(find_learner_plugin(spec, extra_dirs)?.create_learner()?)
}

//! Plugin discovery and loading: the ONLY module that calls `dlopen`.
//!
//! A plugin is a dynamic library exporting `metatamp_plugin_declaration` (see
//! `metatamp_plugin_api`). Before anything else in it is trusted, the loader
//! checks, in order: the symbol exists, `abi_version` (read first, before any
//! other field), the kind, the kind's API version, and that the same rustc
//! built it. Every failure is a [`PluginError`] whose message names the file,
//! what was expected, what was found and the command that rebuilds the plugin.
//!
//! Search path, in priority order (the first plugin of a name wins):
//! 1. directories given with `--plugin-dir` (the `extra_dirs` arguments here),
//! 2. the colon-separated `METATAMP_PLUGIN_PATH`,
//! 3. the directory of the running executable, its parent, and its `deps/` —
//!    cargo puts binaries and cdylibs in `target/<profile>/`, test binaries
//!    and cdylibs built as dependencies in `target/<profile>/deps/`, so both
//!    binaries and tests find the workspace's plugins.
//!
//! In the explicit directories (1, 2) every file with the platform's library
//! suffix is a candidate; in the implicit ones (3), which also hold cargo's
//! build products (proc macros, test fixtures), only `libmetatamp_*` files are.
//!
//! Libraries stay loaded as long as a planner made from them exists: each
//! [`PluginPlanner`] holds an `Arc` of its library. Libraries that pass the
//! checks are also kept for the rest of the process (never `dlclose`d).

use std::ffi::c_char;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use metatamp_plugin_api::{
    ABI_VERSION, DECLARATION_SYMBOL, MotionPlanner, PLANNER_API_VERSION, PluginDeclaration, PluginKind,
    PluginPlanner, PlannerParams, PlannerVTable, RUSTC_VERSION, cstr,
};
use metatamp_plugin_api::{PluginBackend, SPECIALIZER_API_VERSION, SpecializerBackend, SpecializerBackendVTable};
use metatamp_plugin_api::{LEARNER_API_VERSION, LearnRule, LearnerVTable, PluginLearner};

/// Environment variable holding extra plugin directories (colon-separated).
pub const PLUGIN_PATH_ENV: &str = "METATAMP_PLUGIN_PATH";

/// The rebuild advice used when a file name does not reveal its crate.
const REBUILD_WORKSPACE: &str = "cargo build --workspace";

/// Where a search directory came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DirOrigin {
    /// `--plugin-dir`.
    Flag,
    /// `METATAMP_PLUGIN_PATH`.
    Env,
    /// The executable's own directory.
    ExeDir,
    /// The parent of the executable's directory.
    ExeParent,
    /// `deps/` below the executable's directory.
    ExeDeps,
}

impl DirOrigin {
    /// Named by the user (`--plugin-dir`, `METATAMP_PLUGIN_PATH`), not found
    /// next to the executable.
    pub fn user_named(self) -> bool {
        matches!(self, DirOrigin::Flag | DirOrigin::Env)
    }
}

impl DirOrigin {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Flag => "--plugin-dir",
            Self::Env => PLUGIN_PATH_ENV,
            Self::ExeDir => "executable directory",
            Self::ExeParent => "executable's parent directory",
            Self::ExeDeps => "executable directory's deps/",
        }
    }
    /// Implicit directories hold other build products; only `libmetatamp_*` files there are candidates.
    fn is_implicit(self) -> bool {
        matches!(self, Self::ExeDir | Self::ExeParent | Self::ExeDeps)
    }
}

/// One directory of the plugin search path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SearchDir {
    pub path: PathBuf,
    pub origin: DirOrigin,
}

/// The search path for `extra_dirs` (from `--plugin-dir`), in priority order,
/// without duplicates.
pub fn search_path(extra_dirs: &[PathBuf]) -> Vec<SearchDir> {
    let mut out: Vec<SearchDir> = Vec::new();
    let mut add = |path: PathBuf, origin: DirOrigin| {
        let path = std::path::absolute(&path).unwrap_or(path);
        if !out.iter().any(|d| d.path == path) {
            out.push(SearchDir { path, origin });
        }
    };
    for d in extra_dirs {
        add(d.clone(), DirOrigin::Flag);
    }
    if let Some(v) = std::env::var_os(PLUGIN_PATH_ENV) {
        for d in std::env::split_paths(&v).filter(|d| !d.as_os_str().is_empty()) {
            add(d, DirOrigin::Env);
        }
    }
    if let Some(dir) = std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_path_buf)) {
        let parent = dir.parent().map(Path::to_path_buf);
        let deps = dir.join("deps");
        add(dir, DirOrigin::ExeDir);
        if let Some(parent) = parent {
            add(parent, DirOrigin::ExeParent);
        }
        // Where cargo puts cdylibs built as dependencies (by `cargo test`).
        if deps.is_dir() {
            add(deps, DirOrigin::ExeDeps);
        }
    }
    out
}

fn format_search_path(dirs: &[SearchDir]) -> String {
    if dirs.is_empty() {
        return "(empty)".into();
    }
    dirs.iter().map(|d| format!("{} ({})", d.path.display(), d.origin.as_str())).collect::<Vec<_>>().join(", ")
}

/// The command that rebuilds the plugin in `file`, guessed from its name:
/// `libmetatamp_rrt_connect.so` is crate `metatamp-rrt-connect`; otherwise
/// `cargo build --workspace`.
pub fn rebuild_command(file: &Path) -> String {
    match crate_name_from_file(file) {
        Some(krate) => format!("cargo build -p {krate}"),
        None => REBUILD_WORKSPACE.to_string(),
    }
}

/// [`rebuild_command`] as advice in an error message.
fn rebuild_advice(file: &Path) -> String {
    match crate_name_from_file(file) {
        Some(krate) => format!("`cargo build -p {krate}` (or `{REBUILD_WORKSPACE}` in its workspace)"),
        None => format!("`{REBUILD_WORKSPACE}` in the plugin's workspace"),
    }
}

fn crate_name_from_file(file: &Path) -> Option<String> {
    let name = file.file_name()?.to_str()?;
    let stem = name.strip_suffix(std::env::consts::DLL_SUFFIX)?;
    let stem = stem.strip_prefix(std::env::consts::DLL_PREFIX).unwrap_or(stem);
    // Cargo's copies in deps/ carry a `-<hash>` suffix.
    let stem = stem.split('-').next()?;
    stem.starts_with("metatamp_").then(|| stem.replace('_', "-"))
}

/// Plugin name a file is likely to declare, from its crate name (`metatamp-rrt-connect` → `rrt-connect`).
fn plugin_name_from_file(file: &Path) -> Option<String> {
    crate_name_from_file(file).and_then(|c| c.strip_prefix("metatamp-").map(str::to_string))
}

/// Everything that can go wrong finding, checking or using a plugin.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PluginError {
    #[error(
        "cannot load plugin file `{}`: expected a dynamic library loadable on this platform, found a file the system loader rejects ({reason}); remove it from the plugin directory or rebuild it with {rebuild}",
        file.display()
    )]
    NotALibrary { file: PathBuf, reason: String, rebuild: String },

    #[error(
        "`{}` is not a metatamp plugin: expected it to export the symbol `metatamp_plugin_declaration`, found a library without it; remove it from the plugin directory, or if it is a plugin, export one with `metatamp_plugin_api::export_planner!` and rebuild it with {rebuild}",
        file.display()
    )]
    MissingDeclaration { file: PathBuf, rebuild: String },

    #[error(
        "plugin `{}` is broken: expected `metatamp_plugin_declaration` to return a declaration, found a null pointer; rebuild it with {rebuild}",
        file.display()
    )]
    NullDeclaration { file: PathBuf, rebuild: String },

    #[error(
        "plugin `{}` was built for another plugin ABI: expected ABI version {expected}, found ABI version {found}; rebuild it against this metatamp with {rebuild}",
        file.display()
    )]
    AbiMismatch { file: PathBuf, expected: u32, found: u32, rebuild: String },

    #[error(
        "plugin `{}` declares an unknown kind: expected one of motion-planner (1), learner (2), specializer-backend (3), found kind {found}; rebuild it against this metatamp with {rebuild}",
        file.display()
    )]
    UnknownKind { file: PathBuf, found: u32, rebuild: String },

    #[error(
        "plugin `{}` is a {found} plugin, but this metatamp expected a {expected} plugin and cannot load {found} plugins yet; remove it from the plugin path, or rebuild the intended plugin with {rebuild}",
        file.display()
    )]
    UnsupportedKind { file: PathBuf, expected: &'static str, found: &'static str, rebuild: String },

    #[error(
        "plugin `{}` was built for another {kind} API: expected {kind} API version {expected}, found version {found}; rebuild it against this metatamp with {rebuild}",
        file.display()
    )]
    ApiMismatch { file: PathBuf, kind: &'static str, expected: u32, found: u32, rebuild: String },

    #[error(
        "plugin `{}` was built by another compiler: expected `{expected}`, found `{found}`; Rust has no stable ABI, so rebuild it with the same toolchain as metatamp using {rebuild}",
        file.display()
    )]
    RustcMismatch { file: PathBuf, expected: String, found: String, rebuild: String },

    #[error(
        "plugin `{}` has a malformed declaration: expected field `{field}` to be a UTF-8 string, found a null or invalid pointer; rebuild it with {rebuild}",
        file.display()
    )]
    BadDeclaration { file: PathBuf, field: &'static str, rebuild: String },

    #[error("planner spec `{spec}` is malformed: expected `NAME` or `NAME:VARIANT` (for example `rrt-connect` or `ompl:RRTConnect`)")]
    BadSpec { spec: String },

    #[error(
        "no motion-planner plugin named `{name}`: found {found}; searched {search_path}; build the workspace's plugins with `{REBUILD_WORKSPACE}`, or add a directory with `--plugin-dir DIR` or `{PLUGIN_PATH_ENV}`"
    )]
    UnknownPlanner { name: String, found: String, search_path: String },

    #[error("planner plugin `{plugin}` (`{}`) could not create planner `{spec}`: {message}", file.display())]
    CreateFailed { plugin: String, file: PathBuf, spec: String, message: String },

    /// No specializer-backend plugin of this name (see `crate::specializer`).
    #[error("no specializer-backend plugin named `{name}`: found {found}; searched {search_path}; {advice}")]
    UnknownBackend { name: String, found: String, search_path: String, advice: String },
}

impl PluginError {
    /// The file this error is about, if any.
    pub fn file(&self) -> Option<&Path> {
        match self {
            Self::NotALibrary { file, .. }
            | Self::MissingDeclaration { file, .. }
            | Self::NullDeclaration { file, .. }
            | Self::AbiMismatch { file, .. }
            | Self::UnknownKind { file, .. }
            | Self::UnsupportedKind { file, .. }
            | Self::ApiMismatch { file, .. }
            | Self::RustcMismatch { file, .. }
            | Self::BadDeclaration { file, .. }
            | Self::CreateFailed { file, .. } => Some(file),
            Self::BadSpec { .. } | Self::UnknownPlanner { .. } | Self::UnknownBackend { .. } => None,
        }
    }
}

/// What a plugin file declares (all checks passed).
#[derive(Debug, Clone)]
pub struct PluginMeta {
    pub kind: PluginKind,
    pub name: String,
    pub abi_version: u32,
    pub api_version: u32,
    pub rustc_version: String,
    pub crate_version: String,
    pub description: String,
    /// For planners: the static JSON of variants and parameters.
    pub describe: Option<String>,
}

/// One candidate file found on the search path: its declaration, or why it
/// cannot be used.
#[derive(Debug, Clone)]
pub struct PluginInfo {
    pub path: PathBuf,
    pub dir_origin: DirOrigin,
    pub result: Result<PluginMeta, PluginError>,
}

impl PluginInfo {
    pub fn meta(&self) -> Option<&PluginMeta> {
        self.result.as_ref().ok()
    }
}

/// A checked, loaded plugin library.
pub struct LoadedPlugin {
    pub path: PathBuf,
    pub meta: PluginMeta,
    library: Arc<libloading::Library>,
    /// Points into `library`'s static data; valid while `library` is loaded.
    vtable: *const std::ffi::c_void,
}

// SAFETY: `vtable` points to immutable static data in a library that stays
// loaded while `self` (through `library`) exists.
unsafe impl Send for LoadedPlugin {}
unsafe impl Sync for LoadedPlugin {}

impl fmt::Debug for LoadedPlugin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LoadedPlugin").field("path", &self.path).field("meta", &self.meta).finish()
    }
}

type DeclarationFn = unsafe extern "C" fn() -> *const PluginDeclaration;

/// Checks that an ELF file holds every byte its headers point at: the program
/// and section header tables and each loadable segment's file contents.
/// Files that are not ELF (another platform's libraries) are left to the
/// loader. The reason names what is missing.
pub fn check_elf_extent(file: &Path) -> Result<(), String> {
    let Ok(meta) = std::fs::metadata(file) else { return Ok(()) }; // the loader says why
    let size = meta.len();
    let mut head = [0u8; 64];
    {
        use std::io::Read;
        let Ok(mut f) = std::fs::File::open(file) else { return Ok(()) };
        let mut read = 0;
        while read < head.len() {
            match f.read(&mut head[read..]) {
                Ok(0) => break,
                Ok(n) => read += n,
                Err(_) => return Ok(()),
            }
        }
        if read < 4 || &head[..4] != b"\x7fELF" {
            return Ok(());
        }
        if read < 64 {
            return Err(format!("the ELF file is truncated: {size} bytes, shorter than its 64-byte header"));
        }
    }
    if head[4] != 2 || head[5] != 1 {
        return Ok(()); // not 64-bit little-endian: not ours to judge
    }
    let u16_at = |o: usize| u16::from_le_bytes([head[o], head[o + 1]]) as u64;
    let u64_at = |b: &[u8], o: usize| u64::from_le_bytes(b[o..o + 8].try_into().expect("8 bytes"));
    let (phoff, shoff) = (u64_at(&head, 32), u64_at(&head, 40));
    let (phentsize, phnum, shentsize, shnum) = (u16_at(54), u16_at(56), u16_at(58), u16_at(60));
    let truncated = |what: &str, end: u64| format!("the ELF file is truncated: its {what} ends at byte {end}, but the file has {size} bytes (an interrupted copy or build?)");
    let ph_end = phoff.saturating_add(phentsize.saturating_mul(phnum));
    if ph_end > size {
        return Err(truncated("program header table", ph_end));
    }
    let sh_end = shoff.saturating_add(shentsize.saturating_mul(shnum));
    if shnum > 0 && sh_end > size {
        return Err(truncated("section header table", sh_end));
    }
    if phentsize >= 56 && phnum > 0 {
        let table = std::fs::read(file).map_err(|e| format!("cannot read it: {e}"))?;
        for i in 0..phnum {
            let o = (phoff + i * phentsize) as usize;
            let ph = &table[o..o + 56];
            let kind = u32::from_le_bytes(ph[..4].try_into().expect("4 bytes"));
            if kind == 1 {
                // PT_LOAD: p_offset at 8, p_filesz at 32.
                let end = u64_at(ph, 8).saturating_add(u64_at(ph, 32));
                if end > size {
                    return Err(truncated(&format!("loadable segment {i}"), end));
                }
            }
        }
    }
    Ok(())
}

/// Loads `file` and checks its declaration (see the module docs for the order).
pub fn load(file: &Path) -> Result<LoadedPlugin, PluginError> {
    let file = std::path::absolute(file).unwrap_or_else(|_| file.to_path_buf());
    let rebuild = rebuild_advice(&file);
    // SAFETY: loading a library runs its initialisers; that is the contract of
    // a plugin directory. Nothing else in it is called before the checks below.
    let library = match cached_library(&file) {
        Some(l) => l,
        None => Arc::new({
            // A truncated shared object can pass `dlopen` and then fault
            // (SIGBUS) when a page past its end is touched: refuse a file
            // shorter than its own headers say before loading it.
            check_elf_extent(&file).map_err(|reason| PluginError::NotALibrary { file: file.clone(), reason, rebuild: rebuild.clone() })?;
            unsafe { libloading::Library::new(&file) }
        }
        .map_err(|e| PluginError::NotALibrary {
            file: file.clone(),
            reason: e.to_string(),
            rebuild: rebuild.clone(),
        })?),
    };
    // SAFETY: the symbol's type is fixed by the plugin ABI (any version: the
    // function signature never changes).
    let decl_fn: DeclarationFn = unsafe { library.get::<DeclarationFn>(DECLARATION_SYMBOL) }
        .map(|s| *s)
        .map_err(|_| PluginError::MissingDeclaration { file: file.clone(), rebuild: rebuild.clone() })?;
    // SAFETY: the declaration function only returns a pointer to static data.
    let decl = unsafe { decl_fn() };
    if decl.is_null() {
        return Err(PluginError::NullDeclaration { file, rebuild });
    }
    // SAFETY: `abi_version` is the first field in every ABI version; it is the
    // only field read before the version is known to match.
    let abi = unsafe { std::ptr::read(decl as *const u32) };
    if abi != ABI_VERSION {
        return Err(PluginError::AbiMismatch { file, expected: ABI_VERSION, found: abi, rebuild });
    }
    // SAFETY: the ABI matches, so the declaration has this crate's layout.
    let decl: &PluginDeclaration = unsafe { &*decl };
    let kind = PluginKind::from_u32(decl.kind)
        .ok_or(PluginError::UnknownKind { file: file.clone(), found: decl.kind, rebuild: rebuild.clone() })?;
    let expected_api = match kind {
        PluginKind::MotionPlanner => PLANNER_API_VERSION,
        PluginKind::SpecializerBackend => SPECIALIZER_API_VERSION,
        PluginKind::Learner => LEARNER_API_VERSION,
    };
    if decl.api_version != expected_api {
        return Err(PluginError::ApiMismatch {
            file,
            kind: kind.as_str(),
            expected: expected_api,
            found: decl.api_version,
            rebuild,
        });
    }
    let field = |p: *const c_char, field: &'static str| -> Result<String, PluginError> {
        // SAFETY: the ABI matches, so these are null or static NUL-terminated strings.
        unsafe { cstr(p) }
            .map(str::to_string)
            .ok_or_else(|| PluginError::BadDeclaration { file: file.clone(), field, rebuild: rebuild.clone() })
    };
    let rustc_version = field(decl.rustc_version, "rustc_version")?;
    if rustc_version != RUSTC_VERSION {
        return Err(PluginError::RustcMismatch {
            file: file.clone(),
            expected: RUSTC_VERSION.to_string(),
            found: rustc_version,
            rebuild: rebuild.clone(),
        });
    }
    let name = field(decl.name, "name")?;
    let crate_version = field(decl.crate_version, "crate_version")?;
    let description = field(decl.description, "description")?;
    if decl.vtable.is_null() {
        return Err(PluginError::BadDeclaration { file, field: "vtable", rebuild });
    }
    let vtable = decl.vtable;
    let describe = match kind {
        // SAFETY: kind and API version match, so `vtable` is a `PlannerVTable`.
        PluginKind::MotionPlanner => Some(PluginPlanner::describe(unsafe { planner_vtable(vtable) })),
        _ => None,
    };
    let meta = PluginMeta {
        kind,
        name,
        abi_version: abi,
        api_version: decl.api_version,
        rustc_version,
        crate_version,
        description,
        describe,
    };
    cache_library(&file, &library);
    Ok(LoadedPlugin { path: file, meta, library, vtable })
}

/// Libraries that passed every check, kept loaded for the whole process:
/// plugins wrapping C++ libraries (OMPL, boost) do not reliably survive
/// `dlclose` and a later `dlopen`, and discovery followed by opening a planner
/// would otherwise do exactly that.
static LOADED: std::sync::Mutex<Vec<(PathBuf, Arc<libloading::Library>)>> = std::sync::Mutex::new(Vec::new());

fn cached_library(file: &Path) -> Option<Arc<libloading::Library>> {
    let loaded = LOADED.lock().unwrap_or_else(|e| e.into_inner());
    loaded.iter().find(|(p, _)| p == file).map(|(_, l)| l.clone())
}

fn cache_library(file: &Path, library: &Arc<libloading::Library>) {
    let mut loaded = LOADED.lock().unwrap_or_else(|e| e.into_inner());
    if !loaded.iter().any(|(p, _)| p == file) {
        loaded.push((file.to_path_buf(), library.clone()));
    }
}

/// # Safety
/// `vtable` must be a checked motion-planner vtable whose library outlives every use
/// of the returned reference (the loader guarantees it by keeping the library's
/// `Arc` next to every planner).
unsafe fn planner_vtable(vtable: *const std::ffi::c_void) -> &'static PlannerVTable {
    unsafe { &*(vtable as *const PlannerVTable) }
}

impl LoadedPlugin {
    /// Creates a planner of `variant` (empty for the plugin's default).
    pub fn create_planner(
        &self,
        variant: &str,
        params: &PlannerParams,
        seed: u64,
    ) -> Result<Box<dyn MotionPlanner>, PluginError> {
        let spec = if variant.is_empty() { self.meta.name.clone() } else { format!("{}:{variant}", self.meta.name) };
        if self.meta.kind != PluginKind::MotionPlanner {
            return Err(PluginError::CreateFailed {
                plugin: self.meta.name.clone(),
                file: self.path.clone(),
                spec,
                message: format!("it is a {} plugin, not a motion planner", self.meta.kind.as_str()),
            });
        }
        // SAFETY: checked kind/API in `load`; the Arc below keeps the library loaded.
        let vtable = unsafe { planner_vtable(self.vtable) };
        let keep_alive: Arc<dyn std::any::Any + Send + Sync> = self.library.clone();
        // SAFETY: as above.
        let planner = unsafe { PluginPlanner::create(vtable, keep_alive, variant, params, seed) }.map_err(|m| {
            PluginError::CreateFailed {
                plugin: self.meta.name.clone(),
                file: self.path.clone(),
                spec,
                message: one_paragraph(&m),
            }
        })?;
        Ok(Box::new(planner))
    }
}

impl LoadedPlugin {
    /// Creates an empty specializer backend (add networks to it).
    pub fn create_backend(&self) -> Result<Box<dyn SpecializerBackend>, PluginError> {
        let fail = |message: String| PluginError::CreateFailed {
            plugin: self.meta.name.clone(),
            file: self.path.clone(),
            spec: self.meta.name.clone(),
            message,
        };
        if self.meta.kind != PluginKind::SpecializerBackend {
            return Err(fail(format!("it is a {} plugin, not a specializer backend", self.meta.kind.as_str())));
        }
        // SAFETY: `load` checked kind and API version, so `vtable` is a
        // `SpecializerBackendVTable` in static data of `library`, which the Arc
        // handed to the backend keeps loaded.
        let vtable = unsafe { &*(self.vtable as *const SpecializerBackendVTable) };
        let keep_alive: Arc<dyn std::any::Any + Send + Sync> = self.library.clone();
        // SAFETY: as above.
        let backend = unsafe { PluginBackend::create(vtable, keep_alive) }.map_err(|e| fail(one_paragraph(&e.message)))?;
        Ok(Box::new(backend))
    }
}

impl LoadedPlugin {
    /// Creates a learner (see `crate::learner`).
    pub fn create_learner(&self) -> Result<Box<dyn LearnRule>, PluginError> {
        let fail = |message: String| PluginError::CreateFailed {
            plugin: self.meta.name.clone(),
            file: self.path.clone(),
            spec: self.meta.name.clone(),
            message,
        };
        if self.meta.kind != PluginKind::Learner {
            return Err(fail(format!("it is a {} plugin, not a learner", self.meta.kind.as_str())));
        }
        // SAFETY: `load` checked kind and API version, so `vtable` is a
        // `LearnerVTable` in static data of `library`, which the Arc handed to
        // the learner keeps loaded.
        let vtable = unsafe { &*(self.vtable as *const LearnerVTable) };
        let keep_alive: Arc<dyn std::any::Any + Send + Sync> = self.library.clone();
        // SAFETY: as above.
        let learner = unsafe { PluginLearner::create(&self.meta.name, vtable, keep_alive) }.map_err(|e| fail(one_paragraph(&e.message)))?;
        Ok(Box::new(learner))
    }
}

/// Joins a multi-line message into one paragraph (errors are shown as one).
fn one_paragraph(s: &str) -> String {
    s.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
}

fn is_candidate(file: &Path, origin: DirOrigin) -> bool {
    let Some(name) = file.file_name().and_then(|n| n.to_str()) else { return false };
    if !name.ends_with(std::env::consts::DLL_SUFFIX) || !file.is_file() {
        return false;
    }
    !origin.is_implicit() || name.starts_with(&format!("{}metatamp_", std::env::consts::DLL_PREFIX))
}

/// Inspects every candidate file on `dirs`. Files that fail a check are listed
/// with their error; missing directories are skipped (logged).
pub fn discover_in(dirs: &[SearchDir]) -> Vec<PluginInfo> {
    let mut out = Vec::new();
    for dir in dirs {
        let entries = match std::fs::read_dir(&dir.path) {
            Ok(e) => e,
            Err(e) => {
                if !dir.origin.is_implicit() {
                    log::warn!("plugin directory `{}` ({}) cannot be read: {e}", dir.path.display(), dir.origin.as_str());
                }
                continue;
            }
        };
        let mut files: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        // Directory order is arbitrary; sort so that discovery is reproducible.
        files.sort();
        for path in files.into_iter().filter(|p| is_candidate(p, dir.origin)) {
            log::debug!("inspecting plugin candidate `{}`", path.display());
            let result = load(&path).map(|p| p.meta);
            out.push(PluginInfo { path, dir_origin: dir.origin, result });
        }
    }
    out
}

/// [`discover_in`] over [`search_path`]`(extra_dirs)`.
pub fn discover(extra_dirs: &[PathBuf]) -> Vec<PluginInfo> {
    discover_in(&search_path(extra_dirs))
}

/// Splits `name` or `name:variant`.
pub fn parse_planner_spec(spec: &str) -> Result<(&str, &str), PluginError> {
    let (name, variant) = spec.split_once(':').unwrap_or((spec, ""));
    let (name, variant) = (name.trim(), variant.trim());
    if name.is_empty() || variant.contains(':') {
        return Err(PluginError::BadSpec { spec: spec.to_string() });
    }
    Ok((name, variant))
}

/// Finds the planner plugin `name` on the search path and loads it. If the
/// only file for `name` is broken, its error is returned (more useful than
/// "not found").
///
/// Files named after the plugin (`libmetatamp_<name>.so`) are tried first, so
/// that asking for one plugin does not load every other one; only when none of
/// them is it does the loader inspect everything on the path.
///
/// Load once and call [`LoadedPlugin::create_planner`] for each planner:
/// every call here loads (and on drop may unload) libraries.
pub fn find_planner_plugin(name: &str, extra_dirs: &[PathBuf]) -> Result<LoadedPlugin, PluginError> {
    let dirs = search_path(extra_dirs);
    for dir in &dirs {
        let file = dir.path.join(format!(
            "{}metatamp_{}{}",
            std::env::consts::DLL_PREFIX,
            name.replace('-', "_"),
            std::env::consts::DLL_SUFFIX
        ));
        if !file.is_file() {
            continue;
        }
        match load(&file) {
            Ok(p) if p.meta.kind == PluginKind::MotionPlanner && p.meta.name == name => return Ok(p),
            Ok(_) => {}
            // A broken file of that name in a folder the user named is the
            // one they meant: its error, not a bundled copy run silently.
            Err(e) if dir.origin.user_named() => return Err(e),
            Err(_) => {}
        }
    }
    let infos = discover_in(&dirs);
    let is_planner = |m: &PluginMeta| m.kind == PluginKind::MotionPlanner;
    if let Some(info) = infos.iter().find(|i| i.meta().is_some_and(|m| is_planner(m) && m.name == name)) {
        return load(&info.path);
    }
    if let Some(err) = infos.iter().find_map(|i| match &i.result {
        Err(e) if plugin_name_from_file(&i.path).as_deref() == Some(name) => Some(e.clone()),
        _ => None,
    }) {
        return Err(err);
    }
    let mut found: Vec<String> = Vec::new();
    let mut names: Vec<&str> = Vec::new();
    for (i, m) in infos.iter().filter_map(|i| i.meta().filter(|m| is_planner(m)).map(|m| (i, m))) {
        // Later files of a name are shadowed by the first; list each name once.
        if !names.contains(&m.name.as_str()) {
            names.push(&m.name);
            found.push(format!("`{}` ({})", m.name, i.path.display()));
        }
    }
    let broken = infos.iter().filter(|i| i.result.is_err()).count();
    if found.is_empty() {
        found.push("no planner plugins".into());
    }
    let mut found = found.join(", ");
    if broken > 0 {
        found.push_str(&format!(" (and {broken} file(s) that failed checks; run `metatamp plugins` to see why)"));
    }
    Err(PluginError::UnknownPlanner { name: name.to_string(), found, search_path: format_search_path(&dirs) })
}

/// Opens the planner `spec` (`rrt-connect`, `ompl:RRTConnect`) with `params`
/// and `seed`, searching [`search_path`]`(extra_dirs)`.
pub fn open_planner(
    spec: &str,
    params: &PlannerParams,
    seed: u64,
    extra_dirs: &[PathBuf],
) -> Result<Box<dyn MotionPlanner>, PluginError> {
    let (name, variant) = parse_planner_spec(spec)?;
    find_planner_plugin(name, extra_dirs)?.create_planner(variant, params, seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crate_name_is_guessed_from_the_file_name() {
        let so = |s: &str| PathBuf::from(format!("/x/{}{s}{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX));
        assert_eq!(crate_name_from_file(&so("metatamp_rrt_connect")).as_deref(), Some("metatamp-rrt-connect"));
        assert_eq!(crate_name_from_file(&so("metatamp_ompl-0123abcd")).as_deref(), Some("metatamp-ompl"));
        assert_eq!(plugin_name_from_file(&so("metatamp_ompl")).as_deref(), Some("ompl"));
        assert_eq!(crate_name_from_file(&so("other")), None);
        assert_eq!(rebuild_command(&so("other")), REBUILD_WORKSPACE);
    }

    #[test]
    fn planner_specs_parse() {
        assert_eq!(parse_planner_spec("rrt-connect").unwrap(), ("rrt-connect", ""));
        assert_eq!(parse_planner_spec("ompl:RRTConnect").unwrap(), ("ompl", "RRTConnect"));
        assert!(matches!(parse_planner_spec(":x"), Err(PluginError::BadSpec { .. })));
        assert!(matches!(parse_planner_spec("a:b:c"), Err(PluginError::BadSpec { .. })));
    }
}

/// What [`find_named`] found.
pub enum NamedLookup {
    Found(LoadedPlugin),
    /// No plugin of that kind and name: the directories searched and every
    /// plugin in them, for the caller's "not found" message.
    Missing { dirs: Vec<SearchDir>, infos: Vec<PluginInfo> },
}

/// Finds plugin `name` of `kind` on [`search_path`]`(extra_dirs)`: first the
/// library called `file_name` in each directory (the crate's conventional
/// name), then every library on the path. A broken library file of that name
/// gives its own load error (more useful than "not found"), unless another
/// file provides the plugin.
pub fn find_named(kind: PluginKind, name: &str, file_name: &str, extra_dirs: &[PathBuf]) -> Result<NamedLookup, PluginError> {
    let dirs = search_path(extra_dirs);
    let wanted = |m: &PluginMeta| m.kind == kind && m.name == name;
    let mut named_error = None;
    for dir in &dirs {
        let file = dir.path.join(file_name);
        if !file.is_file() {
            continue;
        }
        match load(&file) {
            Ok(p) if wanted(&p.meta) => return Ok(NamedLookup::Found(p)),
            Ok(_) => {}
            // As in `find_planner_plugin`: a user-named folder's broken file wins.
            Err(e) if dir.origin.user_named() => return Err(e),
            Err(e) => {
                named_error.get_or_insert(e);
            }
        }
    }
    let infos = discover_in(&dirs);
    if let Some(info) = infos.iter().find(|i| i.meta().is_some_and(wanted)) {
        return load(&info.path).map(NamedLookup::Found);
    }
    match named_error {
        Some(e) => Err(e),
        None => Ok(NamedLookup::Missing { dirs, infos }),
    }
}

//! The sandboxed rhai engine that runs user-written domain scripts.
//!
//! Domain scripts come from users, so the engine is built to fail safely: no `eval`
//! (it would bypass compile-time checks), no file access except `import` of modules
//! inside the domain's own folder, and explicit limits on operations, call depth,
//! expression depth and data sizes so that a runaway script stops with a message
//! instead of hanging or exhausting memory. An optional cancel flag is polled from
//! `on_progress` so a host (a planner with a deadline, a UI) can stop a script.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use rhai::{AST, Engine, EvalAltResult, Module, ModuleResolver, Position, Scope, Shared};

type SharedModule = Shared<Module>;

use crate::ScriptError;

/// Explicit resource limits for one script run (each `call_fn`/`run` counts alone).
#[derive(Debug, Clone)]
pub struct Limits {
    /// Maximum rhai operations per run; stops infinite loops. A small predicate
    /// loss takes a few hundred operations, a domain declaration a few thousand.
    /// 0 means unlimited (then only `cancel` can stop a loop).
    pub max_operations: u64,
    /// Maximum nesting of function calls (stops runaway recursion before the
    /// native stack does).
    pub max_call_levels: usize,
    /// Maximum expression nesting at top level, checked when compiling.
    pub max_expr_depth: usize,
    /// Maximum expression nesting inside functions, checked when compiling.
    pub max_function_expr_depth: usize,
    /// Maximum string length in bytes.
    pub max_string_size: usize,
    /// Maximum number of array elements.
    pub max_array_size: usize,
    /// Maximum number of object-map entries.
    pub max_map_size: usize,
    /// Maximum number of modules a script may import.
    pub max_modules: usize,
    /// When set and `true`, the running script stops at its next operation with
    /// "script cancelled by the host".
    pub cancel: Option<Arc<AtomicBool>>,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_operations: 1_000_000,
            max_call_levels: 48,
            max_expr_depth: 64,
            max_function_expr_depth: 48,
            max_string_size: 64 * 1024,
            max_array_size: 100_000,
            max_map_size: 10_000,
            max_modules: 32,
            cancel: None,
        }
    }
}

/// What a script stopped by its host's cancel flag reports.
pub(crate) const CANCELLED: &str = "cancelled";
/// What a script stopped at its run's deadline reports.
pub(crate) const DEADLINE_PASSED: &str = "deadline";

thread_local! {
    static DEADLINE: std::cell::Cell<Option<std::time::Instant>> = const { std::cell::Cell::new(None) };
}

/// How long one piece of script work outside a run may take (loading a
/// domain, drawing a problem, sizing the networks): a guard of this length
/// is set around each, so a runaway script there stops too.
pub const SETUP_TIME_LIMIT: std::time::Duration = std::time::Duration::from_secs(30);

/// Scripts run on this thread while the guard lives stop at `deadline`
/// (at most 1024 operations late) with "the run's time limit passed".
/// Guards nest: the earliest deadline wins, and dropping one restores the
/// one before.
pub struct DeadlineGuard(Option<std::time::Instant>);

impl DeadlineGuard {
    /// A guard [`SETUP_TIME_LIMIT`] from now.
    pub fn setup() -> DeadlineGuard {
        Self::set(std::time::Instant::now() + SETUP_TIME_LIMIT)
    }

    pub fn set(deadline: std::time::Instant) -> DeadlineGuard {
        let before = DEADLINE.with(|d| d.get());
        let now = before.map_or(deadline, |b| b.min(deadline));
        DEADLINE.with(|d| d.set(Some(now)));
        DeadlineGuard(before)
    }
}

impl Drop for DeadlineGuard {
    fn drop(&mut self) {
        DEADLINE.with(|d| d.set(self.0));
    }
}

/// Imports deeper than this are refused (they would also exhaust the native stack,
/// since each nested import compiles and runs another module).
const MAX_IMPORT_NESTING: usize = 8;

/// Builds the engine for domain scripts: the standard rhai language, the dual-number
/// and geometry API of this crate, the given limits, `print`/`debug` sent to `log`,
/// and `import` restricted to modules under `root_dir` (refused when `None`).
pub fn sandboxed_engine(limits: &Limits, root_dir: Option<&Path>) -> Engine {
    let mut engine = Engine::new();
    // `eval` would run text that was never seen by the compiler (and its limits on
    // expression depth); domain scripts have no need for it.
    engine.disable_symbol("eval");

    engine.set_max_operations(limits.max_operations);
    engine.set_max_call_levels(limits.max_call_levels);
    engine.set_max_expr_depths(limits.max_expr_depth, limits.max_function_expr_depth);
    engine.set_max_string_size(limits.max_string_size);
    engine.set_max_array_size(limits.max_array_size);
    engine.set_max_map_size(limits.max_map_size);
    engine.set_max_modules(limits.max_modules);
    // The operation limit does not bound wall time (one operation can
    // allocate a large array), so every 1024 operations the script also
    // stops at this thread's deadline ([`DeadlineGuard`]) and at the cancel flag.
    let flag = limits.cancel.clone();
    engine.on_progress(move |ops| {
        if flag.as_ref().is_some_and(|f| f.load(Ordering::Relaxed)) {
            return Some(CANCELLED.into());
        }
        if ops % 1024 == 0 && DEADLINE.with(|d| d.get().is_some_and(|t| std::time::Instant::now() >= t)) {
            return Some(DEADLINE_PASSED.into());
        }
        None
    });

    // Both at `info`: what `-v` shows (docs/domains.md, "Debugging a domain").
    engine.on_print(|text| log::info!(target: "metatamp::script", "{text}"));
    engine.on_debug(|text, source, pos| {
        let file = source.unwrap_or("<script>");
        match (pos.line(), pos.position()) {
            (Some(l), Some(c)) => log::info!(target: "metatamp::script", "{file}:{l}:{c}: {text}"),
            _ => log::info!(target: "metatamp::script", "{file}: {text}"),
        }
    });

    match root_dir {
        Some(root) => {
            engine.set_module_resolver(RootedModuleResolver::new(root));
        }
        None => {
            engine.set_module_resolver(NoImports);
        }
    }

    crate::dual::register_dual_api(&mut engine);
    crate::geometry::register_geometry_api(&mut engine);
    engine
}

/// Compiles a script file; the AST's source is the path as given (so errors read
/// `domains/x.rhai:12:5: ...`).
pub fn compile_file(engine: &Engine, path: &Path) -> Result<AST, ScriptError> {
    let file = path.display().to_string();
    let src = std::fs::read_to_string(path)
        .map_err(|e| ScriptError::in_file(&file, format!("cannot read script file: {e}")))?;
    compile_str(engine, &src, &file)
}

/// Compiles script text; `file_name` names it in error messages and becomes the
/// AST's source.
pub fn compile_str(engine: &Engine, src: &str, file_name: &str) -> Result<AST, ScriptError> {
    let mut ast = engine
        .compile(src)
        .map_err(|e| ScriptError::from_parse(&e, file_name))?;
    ast.set_source(file_name);
    Ok(ast)
}

/// Resolver used when the engine has no domain folder: every import is refused.
struct NoImports;

impl ModuleResolver for NoImports {
    fn resolve(
        &self,
        engine: &Engine,
        source: Option<&str>,
        path: &str,
        pos: Position,
    ) -> Result<SharedModule, Box<EvalAltResult>> {
        let _ = (engine, source);
        Err(Box::new(EvalAltResult::ErrorRuntime(
            format!(
                "cannot import \"{path}\": imports are disabled for this script \
                 (the engine was built without a domain folder)"
            )
            .into(),
            pos,
        )))
    }
}

thread_local! {
    /// Modules being loaded on this thread, outermost first: detects import cycles.
    static LOADING: RefCell<Vec<PathBuf>> = const { RefCell::new(Vec::new()) };
}

/// Serves `import "name"` from `<root>/name.rhai` only. Absolute paths, `..`
/// components and symlinks that lead outside the root are refused by name.
/// Loaded modules are cached per resolved path.
pub struct RootedModuleResolver {
    root: PathBuf,
    cache: Mutex<HashMap<PathBuf, SharedModule>>,
}

impl RootedModuleResolver {
    /// A resolver for modules under `root` (the domain's folder).
    pub fn new(root: &Path) -> Self {
        Self {
            root: root.to_path_buf(),
            cache: Mutex::new(HashMap::new()),
        }
    }

    /// The file `import "<path>"` refers to, or why it is refused.
    fn locate(&self, path: &str) -> Result<PathBuf, String> {
        let rel = Path::new(path);
        if path.is_empty() {
            return Err("empty module path".into());
        }
        for comp in rel.components() {
            match comp {
                Component::Normal(_) | Component::CurDir => {}
                Component::ParentDir => {
                    return Err(format!(
                        "`..` is not allowed: modules must be inside the domain folder {}",
                        self.root.display()
                    ));
                }
                Component::RootDir | Component::Prefix(_) => {
                    return Err(format!(
                        "absolute paths are not allowed: name the module relative to the domain folder {}",
                        self.root.display()
                    ));
                }
            }
        }
        let mut file = self.root.join(rel);
        if file.extension().is_none_or(|e| e != "rhai") {
            let mut name = file.into_os_string();
            name.push(".rhai");
            file = PathBuf::from(name);
        }
        // Lexical checks pass; a symlink could still lead out of the folder.
        let root = self.root.canonicalize().map_err(|e| {
            format!(
                "domain folder {} is not accessible: {e}",
                self.root.display()
            )
        })?;
        let real = file
            .canonicalize()
            .map_err(|_| format!("module file {} not found", file.display()))?;
        if !real.starts_with(&root) {
            return Err(format!(
                "module file {} resolves outside the domain folder {}",
                file.display(),
                self.root.display()
            ));
        }
        Ok(file)
    }
}

impl ModuleResolver for RootedModuleResolver {
    fn resolve(
        &self,
        engine: &Engine,
        _source: Option<&str>,
        path: &str,
        pos: Position,
    ) -> Result<SharedModule, Box<EvalAltResult>> {
        let refuse = |why: String| {
            Box::new(EvalAltResult::ErrorRuntime(
                format!("cannot import \"{path}\": {why}").into(),
                pos,
            ))
        };
        let file = self.locate(path).map_err(refuse)?;
        if let Ok(cache) = self.cache.lock()
            && let Some(m) = cache.get(&file)
        {
            return Ok(m.clone());
        }
        let cycle = LOADING.with(|l| {
            let l = l.borrow();
            if l.contains(&file) {
                let names: Vec<String> = l
                    .iter()
                    .chain(std::iter::once(&file))
                    .map(|p| p.display().to_string())
                    .collect();
                Some(format!("import cycle: {}", names.join(" → ")))
            } else if l.len() >= MAX_IMPORT_NESTING {
                Some(format!(
                    "imports nested deeper than {MAX_IMPORT_NESTING} modules"
                ))
            } else {
                None
            }
        });
        if let Some(why) = cycle {
            return Err(refuse(why));
        }

        let file_name = file.display().to_string();
        let in_module = |inner: Box<EvalAltResult>| {
            Box::new(EvalAltResult::ErrorInModule(file_name.clone(), inner, pos))
        };
        let src = std::fs::read_to_string(&file)
            .map_err(|e| refuse(format!("cannot read {file_name}: {e}")))?;
        let mut ast = engine.compile(&src).map_err(|e| in_module(e.into()))?;
        ast.set_source(file_name.as_str());

        LOADING.with(|l| l.borrow_mut().push(file.clone()));
        let result = Module::eval_ast_as_new(Scope::new(), &ast, engine);
        LOADING.with(|l| {
            l.borrow_mut().pop();
        });
        let module: SharedModule = result.map_err(in_module)?.into();
        if let Ok(mut cache) = self.cache.lock() {
            cache.insert(file, module.clone());
        }
        Ok(module)
    }
}

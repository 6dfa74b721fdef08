//! Experiment units: the heavy calls of an experiment script (`meta_train`,
//! `evaluate`, `adapt`, `adapt_and_evaluate`) as independent pieces of work
//! that another process — a Slurm array task (`crate::slurm`) — runs, with
//! their results stored in the output folder.
//!
//! ```text
//! pass k of the script (Executor::Collect)         metatamp unit DIR --key K
//!   evaluate(d, opts) ── stored in units/K.json? ──yes──▶ the stored result
//!                     └─ no: inputs all real? ─yes──▶ record unit K, a placeholder
//!                                             └─no──▶ a placeholder (blocked)
//! ```
//!
//! A unit's key is a hash of the function, its options (a `Specializers`
//! value stands as the hash of its weights), the domain's source hash, the
//! profile and the base seed: everything the result depends on. A pass that
//! returned a placeholder performs no side effects after it (writes, plots,
//! plan views) and its printed lines are dropped; the driver submits the
//! recorded units, waits, and runs the script again, until one pass finds
//! every result stored: that pass writes the tables. The runner of a unit
//! ([`run_unit`]) calls the very same script function on the stored options,
//! holding `units/K.lock` (an advisory file lock) so a unit never runs twice
//! at once; `meta_train`'s own checkpoints make a killed unit resume.

use std::collections::BTreeSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use rhai::{Array, Dynamic, INT, Map, NativeCallContext};
use serde::{Deserialize, Serialize};

use metatamp_script::{Limits, host_error, sandboxed_engine};
use metatamp_tamp::Domain;
use metatamp_tamp::learn::checkpoint::Checkpoint;
use metatamp_tamp::learn::meta::Learner;

use crate::experiment::{DomainHandle, ExperimentContext, SpecializersHandle, write_atomic};

type HostResult<T> = Result<T, Box<rhai::EvalAltResult>>;

/// The script functions that are units.
pub const UNIT_FUNCTIONS: [&str; 4] = ["meta_train", "evaluate", "adapt", "adapt_and_evaluate"];

/// How an experiment's heavy calls run.
#[derive(Clone, Default)]
pub enum Executor {
    /// In this process, as they come (the default).
    #[default]
    Local,
    /// Stored results or placeholders; missing units are recorded.
    Collect(Arc<Collector>),
}

impl std::fmt::Debug for Executor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Executor::Local => f.write_str("Local"),
            Executor::Collect(_) => f.write_str("Collect"),
        }
    }
}

impl Executor {
    /// Side effects (files, plots, prints) are skipped: a placeholder was
    /// returned earlier in this pass, so what they would write is not real.
    pub fn suppressed(&self) -> bool {
        match self {
            Executor::Local => false,
            Executor::Collect(c) => c.lock().placeholders > 0,
        }
    }
}

/// One unit of work, as the runner reads it (`units/KEY.unit.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UnitSpec {
    pub key: String,
    /// One of [`UNIT_FUNCTIONS`].
    pub func: String,
    /// The domain script (absolute) and the source hash it had.
    pub domain: PathBuf,
    pub domain_hash: u64,
    /// The `Specializers` argument (`adapt`, `adapt_and_evaluate`): a file
    /// under `units/inputs/`.
    pub specializers: Option<String>,
    /// The options map; a `Specializers` value inside is `{"$specializers": FILE}`.
    pub options: serde_json::Value,
    /// `profile()` and `seed()` of the experiment.
    pub profile: String,
    pub seed: u64,
    /// Where the script makes the call (`file:line:col`), for error messages.
    pub origin: String,
    /// A rough upper bound of the unit's run time on one core (s), for the
    /// cluster's time request.
    pub estimate_s: f64,
}

/// What one pass of the script found.
#[derive(Debug, Default)]
pub struct CollectState {
    /// Units to run (not stored, inputs real), in the order the script met them.
    pub units: Vec<UnitSpec>,
    seen: BTreeSet<String>,
    /// Placeholders returned (units recorded or blocked).
    pub placeholders: usize,
    /// Calls that wait on another unit's result.
    pub blocked: usize,
    /// Calls answered from the store.
    pub stored: usize,
    /// The script's printed lines (shown only when the pass completes).
    pub prints: Vec<String>,
}

/// The collecting side of a pass: the store and what was found.
pub struct Collector {
    pub store: UnitStore,
    state: Mutex<CollectState>,
}

impl Collector {
    pub fn new(store: UnitStore) -> Self {
        Self { store, state: Mutex::new(CollectState::default()) }
    }
    pub fn lock(&self) -> std::sync::MutexGuard<'_, CollectState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
    pub fn take(&self) -> CollectState {
        std::mem::take(&mut *self.lock())
    }
}

/// `OUT/units`: unit specs, results, inputs and locks.
#[derive(Debug, Clone)]
pub struct UnitStore {
    pub dir: PathBuf,
}

impl UnitStore {
    pub fn new(out_dir: &Path) -> Self {
        Self { dir: out_dir.join("units") }
    }
    pub fn spec_path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.unit.json"))
    }
    pub fn result_path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.json"))
    }
    pub fn lock_path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.lock"))
    }
    fn inputs(&self) -> PathBuf {
        self.dir.join("inputs")
    }
    pub fn has_result(&self, key: &str) -> bool {
        self.result_path(key).is_file()
    }

    /// Whether a runner holds the unit's lock now.
    pub fn is_running(&self, key: &str) -> bool {
        let Ok(f) = File::open(self.lock_path(key)) else { return false };
        match f.try_lock() {
            Ok(()) => {
                let _ = f.unlock();
                false
            }
            Err(_) => true,
        }
    }

    pub fn write_spec(&self, spec: &UnitSpec) -> Result<(), String> {
        std::fs::create_dir_all(&self.dir).map_err(|e| format!("cannot create {}: {e}", self.dir.display()))?;
        let p = self.spec_path(&spec.key);
        let text = serde_json::to_string_pretty(spec).map_err(|e| e.to_string())?;
        write_atomic(&p, text.as_bytes()).map_err(|e| format!("cannot write {}: {e}", p.display()))
    }

    pub fn read_spec(&self, key: &str) -> Result<UnitSpec, String> {
        let p = self.spec_path(key);
        let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: cannot read the unit: {e}", p.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: not a unit description: {e}", p.display()))
    }

    /// Saves a `Specializers` value under `inputs/` by the hash of its
    /// weights (written once); returns the file name.
    fn save_input(&self, domain: &Domain, h: &SpecializersHandle) -> Result<String, String> {
        let (ck, hash) = capture(domain, h)?;
        let name = format!("{hash:016x}.json");
        let dir = self.inputs();
        let p = dir.join(&name);
        if !p.is_file() {
            std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
            ck.save(&p).map_err(|e| e.to_string())?;
        }
        Ok(name)
    }

    fn load_input(&self, ctx: &NativeCallContext, exp: &ExperimentContext, domain: &Domain, name: &str) -> HostResult<SpecializersHandle> {
        load_handle(ctx, exp, domain, &self.inputs().join(name))
    }

    /// The stored result of a unit, with its `Specializers` values loaded.
    fn load_result(&self, ctx: &NativeCallContext, exp: &ExperimentContext, domain: &Domain, key: &str) -> HostResult<Dynamic> {
        let p = self.result_path(key);
        let text = std::fs::read_to_string(&p).map_err(|e| host_error(ctx, format!("{}: cannot read a unit's result: {e}", p.display())))?;
        let j: serde_json::Value = serde_json::from_str(&text).map_err(|e| host_error(ctx, format!("{}: not a unit's result ({e}); delete it to run the unit again", p.display())))?;
        decode(&j, &mut |file| load_handle(ctx, exp, domain, &self.dir.join(file)).map(Dynamic::from))
    }

    /// Stores a unit's result; its `Specializers` values go beside it.
    fn save_result(&self, domain: &Domain, key: &str, v: &Dynamic) -> Result<(), String> {
        let mut n = 0;
        let j = encode(v, &mut |h| {
            let (ck, _) = capture(domain, h)?;
            let name = format!("{key}.specializers-{n}.json");
            n += 1;
            ck.save(&self.dir.join(&name)).map_err(|e| e.to_string())?;
            Ok(serde_json::json!({ "$specializers": name }))
        })?;
        let p = self.result_path(key);
        let text = serde_json::to_string_pretty(&j).map_err(|e| e.to_string())?;
        write_atomic(&p, text.as_bytes()).map_err(|e| format!("cannot write {}: {e}", p.display()))
    }
}

/// A checkpoint of a handle and the hash of its weights (settings left out).
fn capture(domain: &Domain, h: &SpecializersHandle) -> Result<(Checkpoint, u64), String> {
    let g = h.set.0.lock().map_err(|_| "the specializer set's lock is poisoned (a thread panicked)".to_string())?;
    let ck = Checkpoint::capture(domain, &g, h.learner.clone(), h.iteration, serde_json::Value::Null).map_err(|e| e.to_string())?;
    let text = serde_json::to_string(&ck).map_err(|e| e.to_string())?;
    Ok((ck, metatamp_tamp::domain::fnv1a(text.as_bytes())))
}

fn load_handle(ctx: &NativeCallContext, exp: &ExperimentContext, domain: &Domain, p: &Path) -> HostResult<SpecializersHandle> {
    let ck = Checkpoint::load(p).map_err(|e| host_error(ctx, e.to_string()))?;
    let backend = crate::specializer::open_backend(&ck.backend, &exp.plugin_dirs).map_err(|e| host_error(ctx, format!("{}: cannot open specializer backend `{}`: {e}", p.display(), ck.backend)))?;
    let set = ck.restore(p, domain, backend).map_err(|e| host_error(ctx, e.to_string()))?;
    Ok(SpecializersHandle::new(set, ck.learner, ck.iteration))
}

/// Script values as JSON; `handle` turns each `Specializers` value into JSON.
/// Integers stay integers; other types become their text.
pub fn encode(v: &Dynamic, handle: &mut dyn FnMut(&SpecializersHandle) -> Result<serde_json::Value, String>) -> Result<serde_json::Value, String> {
    Ok(if v.is_unit() {
        serde_json::Value::Null
    } else if let Ok(b) = v.as_bool() {
        serde_json::Value::Bool(b)
    } else if let Ok(i) = v.as_int() {
        serde_json::json!(i)
    } else if let Ok(x) = v.as_float() {
        serde_json::json!(x)
    } else if let Some(a) = v.clone().try_cast::<Array>() {
        serde_json::Value::Array(a.iter().map(|x| encode(x, handle)).collect::<Result<_, _>>()?)
    } else if let Some(m) = v.clone().try_cast::<Map>() {
        serde_json::Value::Object(m.iter().map(|(k, x)| Ok((k.to_string(), encode(x, handle)?))).collect::<Result<_, String>>()?)
    } else if let Some(h) = v.clone().try_cast::<SpecializersHandle>() {
        handle(&h)?
    } else {
        serde_json::Value::String(v.to_string())
    })
}

/// JSON as script values (integers stay integers); `{"$specializers": FILE}`
/// objects are given to `handle`.
pub fn decode(v: &serde_json::Value, handle: &mut dyn FnMut(&str) -> HostResult<Dynamic>) -> HostResult<Dynamic> {
    Ok(match v {
        serde_json::Value::Null => Dynamic::UNIT,
        serde_json::Value::Bool(b) => Dynamic::from_bool(*b),
        serde_json::Value::Number(n) => match n.as_i64() {
            Some(i) => Dynamic::from_int(i),
            None => Dynamic::from_float(n.as_f64().unwrap_or(f64::NAN)),
        },
        serde_json::Value::String(s) => Dynamic::from(s.clone()),
        serde_json::Value::Array(a) => Dynamic::from_array(a.iter().map(|x| decode(x, handle)).collect::<HostResult<_>>()?),
        serde_json::Value::Object(o) => {
            if let (1, Some(serde_json::Value::String(file))) = (o.len(), o.get("$specializers")) {
                return handle(file);
            }
            Dynamic::from_map(o.iter().map(|(k, x)| Ok((k.as_str().into(), decode(x, handle)?))).collect::<HostResult<_>>()?)
        }
    })
}

/// A script call of one of [`UNIT_FUNCTIONS`], through the executor:
/// run here (`Local`), or answered from the store, or recorded (`Collect`).
pub fn call(
    ctx: &NativeCallContext,
    exp: &ExperimentContext,
    func: &str,
    d: &DomainHandle,
    h: Option<&SpecializersHandle>,
    m: &Map,
    run: impl FnOnce() -> HostResult<Dynamic>,
) -> HostResult<Dynamic> {
    let Executor::Collect(col) = &exp.executor else { return run() };
    let domain = &d.0;
    let pending = h.is_some_and(|h| h.pending) || m.values().any(|v| v.clone().try_cast::<SpecializersHandle>().is_some_and(|h| h.pending));
    if pending {
        let mut st = col.lock();
        st.blocked += 1;
        st.placeholders += 1;
        drop(st);
        return placeholder(ctx, exp, func, domain, h, m);
    }
    // The key: everything the result depends on.
    let weights = |h: &SpecializersHandle| -> Result<serde_json::Value, String> { Ok(serde_json::json!({ "$weights": format!("{:016x}", capture(domain, h)?.1) })) };
    let options_key = encode(&Dynamic::from_map(m.clone()), &mut |h| weights(h)).map_err(|e| host_error(ctx, e))?;
    let arg_key = match h {
        Some(h) => weights(h).map_err(|e| host_error(ctx, e))?,
        None => serde_json::Value::Null,
    };
    let key_text = serde_json::json!({ "func": func, "options": options_key, "specializers": arg_key, "domain_hash": domain.source_hash, "profile": exp.profile, "seed": exp.seed }).to_string();
    let key = format!("{}-{:016x}", func.replace('_', "-"), metatamp_tamp::domain::fnv1a(key_text.as_bytes()));
    if col.store.has_result(&key) {
        let v = col.store.load_result(ctx, exp, domain, &key)?;
        col.lock().stored += 1;
        return Ok(v);
    }
    let spec = {
        let specializers = h.map(|h| col.store.save_input(domain, h)).transpose().map_err(|e| host_error(ctx, e))?;
        let options = encode(&Dynamic::from_map(m.clone()), &mut |h| Ok(serde_json::json!({ "$specializers": format!("inputs/{}", col.store.save_input(domain, h)?) }))).map_err(|e| host_error(ctx, e))?;
        let file = std::fs::canonicalize(&domain.loaded_from).unwrap_or_else(|_| PathBuf::from(&domain.loaded_from));
        let pos = ctx.call_position();
        let origin = match (ctx.call_source(), pos.line(), pos.position()) {
            (Some(src), Some(l), Some(c)) => format!("{src}:{l}:{c}"),
            (None, Some(l), Some(c)) => format!("line {l}:{c}"),
            _ => "the script".to_string(),
        };
        UnitSpec {
            key: key.clone(),
            func: func.to_string(),
            domain: file,
            domain_hash: domain.source_hash,
            specializers,
            options,
            profile: exp.profile.clone(),
            seed: exp.seed,
            origin,
            estimate_s: estimate_s(func, domain, m),
        }
    };
    {
        let mut st = col.lock();
        st.placeholders += 1;
        if st.seen.insert(key) {
            st.units.push(spec);
        }
    }
    placeholder(ctx, exp, func, domain, h, m)
}

fn num(m: &Map, k: &str, default: f64) -> f64 {
    m.get(k).and_then(|v| v.as_float().ok().or_else(|| v.as_int().ok().map(|i| i as f64))).unwrap_or(default)
}

/// A generous bound on a unit's time on one core (s): the cluster's time
/// request is derived from it (`--slurm-time` overrides).
fn estimate_s(func: &str, domain: &Domain, m: &Map) -> f64 {
    let tasks = m.get("tasks").and_then(|v| v.clone().try_cast::<Array>()).map_or_else(|| domain.tasks_of(metatamp_tamp::TaskRole::Eval).count(), |a| a.len()) as f64;
    let eval = |m: &Map| num(m, "problems", 20.0) * tasks * num(m, "timeout", 30.0);
    match func {
        "meta_train" => {
            let iters = num(m, "iters", 100.0);
            let objects = num(m, "objects", 3.0);
            let ss = m.get("learner").and_then(|v| v.clone().into_string().ok()).is_some_and(|l| l == "ss");
            let per_iter = if ss { 5.0 } else { 0.5 } * objects;
            let every = num(m, "eval_every", 0.0);
            let evals = if every > 0.0 { (iters / every).floor() + 1.0 } else { 1.0 };
            iters * per_iter + evals * num(m, "eval_problems", 4.0) * tasks * num(m, "eval_timeout", 10.0)
        }
        "adapt" => 60.0 * num(m, "batches", 10.0),
        "adapt_and_evaluate" => {
            let budgets = m.get("budgets").and_then(|v| v.clone().try_cast::<Array>()).map_or(1.0, |a| a.len() as f64);
            tasks * 60.0 * num(m, "batches", 10.0) + budgets * eval(m)
        }
        _ => eval(m),
    }
}

/// What a unit's call returns before its result exists: the shape of the
/// real result with nothing solved and nothing trained.
fn placeholder(ctx: &NativeCallContext, exp: &ExperimentContext, func: &str, domain: &Arc<Domain>, h: Option<&SpecializersHandle>, m: &Map) -> HostResult<Dynamic> {
    let int = |k: &str, default: INT| m.get(k).and_then(|v| v.as_int().ok()).unwrap_or(default);
    let report = |objects: INT, label: Dynamic| {
        let mut r = Map::new();
        r.insert("label".into(), label);
        r.insert("strategy".into(), m.get("strategy").cloned().unwrap_or_else(|| Dynamic::from("pending".to_string())));
        r.insert("objects".into(), Dynamic::from_int(objects));
        r.insert("problems".into(), Dynamic::from_int(int("problems", 20)));
        r.insert("solved".into(), Dynamic::from_int(0));
        for k in ["solve_rate", "search_effort", "paper_effort", "median_time_s", "p90_time_s", "mean_motion_calls", "wall_time_s", "adapt_time_s"] {
            r.insert(k.into(), Dynamic::from_float(0.0));
        }
        r.insert("timeout_s".into(), Dynamic::from_float(num(m, "timeout", 30.0)));
        r.insert("max_effort".into(), m.get("max_effort").cloned().unwrap_or(Dynamic::UNIT));
        for k in ["first_place_back", "side_grasps_away"] {
            r.insert(k.into(), Dynamic::UNIT);
        }
        for k in ["first_place_back_n", "side_grasps_n", "validator_rejections"] {
            r.insert(k.into(), Dynamic::from_int(0));
        }
        r.insert("batches".into(), Dynamic::from_int(int("batches", 10)));
        r.insert("times".into(), Dynamic::from_array(vec![Dynamic::from_float(-1.0); int("problems", 20).clamp(0, 100_000) as usize]));
        r.insert("stop_reasons".into(), Dynamic::from_map(Map::new()));
        r.insert("per_task".into(), Dynamic::from_map(Map::new()));
        r.insert("pending".into(), Dynamic::TRUE);
        r
    };
    let label = m.get("label").cloned().unwrap_or_else(|| Dynamic::from(func.to_string()));
    let objects = h.map_or_else(|| int("objects", 3), |h| h.objects as INT);
    let pending_handle = |objects: usize, learner: Learner| -> HostResult<SpecializersHandle> {
        let base = match h {
            Some(h) => h.set.clone(),
            None => metatamp_tamp::learn::specializers::SharedSpecializers::new(
                crate::training::init_specializers(domain, "native", &metatamp_tamp::learn::specializers::PAPER_HIDDEN, objects, 0, &exp.plugin_dirs).map_err(|e| host_error(ctx, e.to_string()))?,
            ),
        };
        Ok(SpecializersHandle { set: base, learner, objects, iteration: 0, pending: true })
    };
    let learner = match m.get("learner").and_then(|v| v.clone().into_string().ok()) {
        Some(l) => Learner::parse(&l).map_err(|e| host_error(ctx, format!("`learner`: {e}")))?,
        None => h.map_or_else(Learner::ad, |h| h.learner.clone()),
    };
    Ok(match func {
        "meta_train" => {
            let mut r = Map::new();
            r.insert("label".into(), label);
            r.insert("learner".into(), Dynamic::from(learner.name().to_string()));
            r.insert("objects".into(), Dynamic::from_int(objects));
            r.insert("iters".into(), Dynamic::from_int(int("iters", 100)));
            for k in ["curve", "loss_curve"] {
                r.insert(k.into(), Dynamic::from_array(Array::new()));
            }
            r.insert("final_per_task".into(), Dynamic::from_map(Map::new()));
            r.insert("iters_to_50".into(), Dynamic::from_int(-1));
            for k in ["final_solve_rate", "train_time_s", "eval_time_s", "wall_time_s"] {
                r.insert(k.into(), Dynamic::from_float(0.0));
            }
            r.insert("checkpoint".into(), Dynamic::UNIT);
            r.insert("reused".into(), Dynamic::FALSE);
            r.insert("pending".into(), Dynamic::TRUE);
            r.insert("specializers".into(), Dynamic::from(pending_handle(objects.max(1) as usize, learner)?));
            Dynamic::from_map(r)
        }
        "adapt" => Dynamic::from(pending_handle(objects.max(1) as usize, learner)?),
        "adapt_and_evaluate" => match m.get("budgets").and_then(|v| v.clone().try_cast::<Array>()) {
            Some(bs) => Dynamic::from_array(bs.iter().map(|b| Dynamic::from_map(report(objects, b.clone().try_cast::<Map>().and_then(|b| b.get("label").cloned()).unwrap_or_else(|| label.clone())))).collect()),
            None => Dynamic::from_map(report(objects, label)),
        },
        _ => Dynamic::from_map(report(objects, label)),
    })
}

/// Runs one stored unit in this process and stores its result: what a Slurm
/// array task does (`metatamp unit`). Returns `Ok(false)` when its result
/// was already stored, and an error when another runner holds its lock.
pub fn run_unit(out_dir: &Path, key: &str, plugin_dirs: &[PathBuf]) -> Result<bool, String> {
    let store = UnitStore::new(out_dir);
    let spec = store.read_spec(key)?;
    if store.has_result(key) {
        return Ok(false);
    }
    let lock_path = store.lock_path(key);
    let lock = File::options().create(true).truncate(false).write(true).open(&lock_path).map_err(|e| format!("cannot open the unit's lock {}: {e}", lock_path.display()))?;
    lock.try_lock().map_err(|_| format!("unit {key} is running elsewhere (its lock {} is held); not starting it twice", lock_path.display()))?;
    if store.has_result(key) {
        return Ok(false);
    }
    let domain = Domain::load(&spec.domain).map_err(|e| e.to_string())?;
    if domain.source_hash != spec.domain_hash {
        return Err(format!("{}: the domain changed since the unit was submitted (source hash {:016x}, the unit's {:016x}); run the experiment again to resubmit", spec.domain.display(), domain.source_hash, spec.domain_hash));
    }
    let exp = Arc::new(ExperimentContext { profile: spec.profile.clone(), out_dir: out_dir.to_path_buf(), plugin_dirs: plugin_dirs.to_vec(), seed: spec.seed, quiet: true, executor: Executor::Local, args: Default::default() });
    let limits = Limits { max_operations: 0, ..Limits::default() };
    let mut engine = sandboxed_engine(&limits, None);
    engine.on_print(|text| println!("{text}"));
    crate::experiment::register(&mut engine, exp.clone(), Instant::now());
    if !UNIT_FUNCTIONS.contains(&spec.func.as_str()) {
        return Err(format!("{}: unknown unit function `{}` (units: {})", store.spec_path(key).display(), spec.func, UNIT_FUNCTIONS.join(", ")));
    }
    let with_h = spec.specializers.is_some();
    let src = if with_h { format!("fn unit(d, h, m) {{ {}(d, h, m) }}", spec.func) } else { format!("fn unit(d, m) {{ {}(d, m) }}", spec.func) };
    let ast = engine.compile(&src).map_err(|e| e.to_string())?;
    let d = DomainHandle(Arc::new(domain));
    // Decode the options (and the argument) with a script context for errors.
    let store_c = store.clone();
    let exp_c = exp.clone();
    let dom_c = d.0.clone();
    let opts_json = spec.options.clone();
    let h_file = spec.specializers.clone();
    engine.register_fn("__unit_inputs", move |ctx: NativeCallContext| -> HostResult<Array> {
        let m = decode(&opts_json, &mut |file| load_handle(&ctx, &exp_c, &dom_c, &store_c.dir.join(file)).map(Dynamic::from))?;
        let mut out = vec![m];
        if let Some(f) = &h_file {
            out.push(Dynamic::from(store_c.load_input(&ctx, &exp_c, &dom_c, f)?));
        }
        Ok(out)
    });
    let inputs: Array = engine.eval("__unit_inputs()").map_err(|e| format!("unit {key}: {e}"))?;
    let mut scope = rhai::Scope::new();
    let m = inputs[0].clone();
    let result: Dynamic = if with_h {
        engine.call_fn(&mut scope, &ast, "unit", (d.clone(), inputs[1].clone(), m))
    } else {
        engine.call_fn(&mut scope, &ast, "unit", (d.clone(), m))
    }
    .map_err(|e| format!("{} at {}: {}", spec.func, spec.origin, unwrap_call_error(&e)))?;
    store.save_result(&d.0, key, &result)?;
    drop(lock);
    Ok(true)
}

/// The message of an error raised inside the unit's wrapper function.
fn unwrap_call_error(e: &rhai::EvalAltResult) -> String {
    match e {
        rhai::EvalAltResult::ErrorInFunctionCall(_, _, inner, _) => unwrap_call_error(inner),
        rhai::EvalAltResult::ErrorRuntime(v, _) => v.to_string(),
        other => other.to_string(),
    }
}

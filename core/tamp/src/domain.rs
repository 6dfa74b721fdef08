//! Loading a domain from a rhai script.
//!
//! A domain script is run once, top to bottom, with a small declaration API
//! (`domain`, `object_type`, `constant`, `table`, `predicate`, `operator`,
//! `task`); the functions it names (predicate losses, `apply` functions,
//! specializers, samplers, `features`, `initial_state`, `initial_facts`,
//! `goal_facts`) are then checked to exist with the right number of parameters, and every fluent
//! string is parsed and checked against the declared predicates and types,
//! all before any planning starts. Every refusal names `file:line:col` of the
//! declaration at fault.
//!
//! The script API for the declaration calls is documented in `docs/domains.md`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use rhai::{AST, Array, CallFnOptions, Dynamic, Engine, EvalAltResult, Map, NativeCallContext, Position, Scope};
use serde::Serialize;

use metatamp_script::{Limits, ScriptError};

use crate::atoms::{LiftedAtom, LiftedLiteral, Term, parse_literal};

/// The role a task plays: a meta-training task or a final (evaluation) task
/// (not the half of its problem distribution: that is `ProblemSplit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum TaskRole {
    Train,
    Eval,
}

#[derive(Debug, Clone, Serialize)]
pub struct PredicateDecl {
    pub name: String,
    pub arg_types: Vec<String>,
    /// Name of the script function `L_p(θ, state, args)`; `None` for purely
    /// symbolic predicates (their loss is zero by definition).
    pub loss_fn: Option<String>,
    #[serde(skip)]
    pub pos: Position,
}

#[derive(Debug, Clone, Serialize)]
pub struct ParamSpec {
    pub names: Vec<String>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl ParamSpec {
    pub fn dim(&self) -> usize {
        self.names.len()
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct OperatorDecl {
    pub name: String,
    /// `(variable without '?', type)`.
    pub args: Vec<(String, String)>,
    pub params: ParamSpec,
    pub pre: Vec<LiftedLiteral>,
    pub add: Vec<LiftedLiteral>,
    pub del: Vec<LiftedLiteral>,
    /// `apply(world, args, θ) -> bool`.
    pub apply_fn: String,
    /// Whether the step moves the arm (and so needs a motion plan).
    pub motion: bool,
    /// Length (m) of a straight final approach along the tool axis into the
    /// target pose (0: none). Grasps need one: a free-space planner's random
    /// last edge would sweep the fingers across the object.
    pub approach: f64,
    /// Length (m) of a straight retreat along the tool axis from the start
    /// pose before the free-space motion (0: none), e.g. after releasing.
    pub depart: f64,
    /// Hand-crafted specializers `σ(state, args, step) -> θ`.
    pub specializers: Vec<String>,
    /// Conditional random sampler `(state, args, rng) -> θ`.
    pub sampler: Option<String>,
    /// How many learned specializers this operator gets (the paper: 3, and 1
    /// for `place`); defaults to the number of hand-crafted ones.
    pub learned_specializers: usize,
    /// Output parametrisation of learned specializers: θ = base(state, args,
    /// step) + scale ⊙ y, with y the network's output. One function for every
    /// network, or one per network (`learned.base: ["f0", "f1", ...]`, network
    /// i uses entry i mod the length, so re-initialised networks cycle through
    /// them). Empty: base is the middle of the parameter bounds.
    pub learned_base: Vec<String>,
    /// See `learned_base`; defaults to half the width of the bounds.
    pub learned_scale: Vec<f64>,
    /// Initial spread of the networks' proposals: each fresh network's output
    /// bias is drawn uniformly from `[-spread_k, spread_k]` per component
    /// (seeded), so an operator's networks start at different θ and the
    /// search has real alternatives to choose from. Defaults to 0 (every
    /// network starts near `base`).
    pub learned_spread: Vec<f64>,
    /// `learned.init_scale`: the factor on a fresh network's output-layer
    /// weights (default `OUTPUT_INIT_SCALE`, 0.1); 0 starts every network
    /// exactly at its base (its bias then comes from `spread` alone).
    pub learned_init_scale: f64,
    /// `learned.bound`: θ = base + scale ⊙ tanh(y) instead of base + scale ⊙ y,
    /// so a network's correction never exceeds `scale` (default false).
    pub learned_bound: bool,
    /// `learned.turn: [x, y, yaw]` (parameter names): the networks' offsets
    /// of the two position parameters are taken in the frame turned by the
    /// final value of the angle parameter (the hand's own frame), instead of
    /// the world's. `None` (the default): every offset is in the world frame.
    /// Stored as the three parameter indices.
    pub learned_turn: Option<[usize; 3]>,
    /// `learned.route: "fn"` with `learned.groups: ["g0", "g1", ..]`: the
    /// operator gets `learned_specializers` networks *per group*, and a step
    /// is offered only its group's networks, the group being what
    /// `fn(state, args)` returns at the step's state (e.g. the object's kind:
    /// each kind its own grasp networks). `None` (the default, the paper):
    /// every network serves every step. See [`Self::learned_networks`].
    pub learned_route: Option<LearnedRoute>,
    #[serde(skip)]
    pub pos: Position,
}

/// An operator's `learned.route` and `learned.groups` (see
/// [`OperatorDecl::learned_route`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LearnedRoute {
    pub function: String,
    pub groups: Vec<String>,
}

impl OperatorDecl {
    /// The operator's learned networks: `learned_specializers` per route
    /// group (group-major: group g's networks are `g · count ..`), or
    /// `learned_specializers` without a route.
    pub fn learned_networks(&self) -> usize {
        self.learned_specializers * self.learned_route.as_ref().map_or(1, |r| r.groups.len())
    }
    /// The route group network `i` serves (`None` without a route).
    pub fn learned_group_of(&self, i: usize) -> Option<usize> {
        self.learned_route.as_ref().map(|_| i / self.learned_specializers.max(1))
    }
}

/// A fixed box the domain declares at top level (`table(name, #{ .. })`):
/// a table, a shelf level, a platform. Its top is a supporting surface
/// (`release()` settles objects onto it); its name is a constant of type
/// `table` (or a subtype), usable in facts and operator arguments.
#[derive(Debug, Clone, Serialize)]
pub struct TableDecl {
    pub name: String,
    /// Centre of the top surface (m) and the turn of its local x axis about +Z.
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub yaw: f64,
    /// Half extents of the top in its local x and y (m).
    pub half_x: f64,
    pub half_y: f64,
    /// Thickness of the box below the top (m); default: down to the floor.
    pub height: f64,
    #[serde(skip)]
    pub pos: Position,
}

impl TableDecl {
    /// The declaration of an upright table (its pose a turn about +Z):
    /// [`TableDecl::table`] gives it back exactly.
    pub fn from_table(t: &metatamp_world::scene::Table) -> TableDecl {
        let v = t.pose.translation.vector;
        let yaw = t.pose.rotation.scaled_axis().z;
        TableDecl { name: t.name.clone(), x: v.x, y: v.y, z: v.z, yaw, half_x: t.half_extents[0], half_y: t.half_extents[1], height: t.height, pos: Position::NONE }
    }

    pub fn table(&self) -> metatamp_world::scene::Table {
        use metatamp_world::geometry::{Iso3, Vec3};
        metatamp_world::scene::Table {
            name: self.name.clone(),
            pose: Iso3::new(Vec3::new(self.x, self.y, self.z), Vec3::new(0.0, 0.0, self.yaw)),
            half_extents: [self.half_x, self.half_y],
            height: self.height,
        }
    }
}

/// The domain's robot, `robot("file.urdf", #{ .. })` at top level: its
/// declaration (the spec a serialised scene records) and the robot built
/// from it, shared by every scene of the domain.
#[derive(Debug, Clone)]
pub struct RobotDecl {
    pub spec: metatamp_world::robot::RobotSpec,
    pub robot: Arc<metatamp_world::robot::Robot>,
    pub pos: Position,
}

/// The options of `robot(path, #{ .. })`.
pub const ROBOT_OPTIONS: [&str; 4] = ["base", "tool", "tool_offset", "home"];

/// Where `robot(path, ..)` looks for `path`: the declaring script's folder,
/// then the repository's `assets/`; the file found (made absolute, so a
/// scene written to JSON finds it again from anywhere), or an error saying
/// where it looked.
pub fn resolve_robot_path(path: &str, dir: &Path) -> Result<PathBuf, String> {
    resolve_asset_path("robot: URDF file", path, dir)
}

/// [`resolve_robot_path`] for any file a declaration names (`what`, e.g.
/// "body `bin`: mesh file", starts the error).
pub fn resolve_asset_path(what: &str, path: &str, dir: &Path) -> Result<PathBuf, String> {
    let assets = Path::new(metatamp_world::robot::ASSETS_DIR);
    let tried = [dir.join(path), assets.join(path)];
    match tried.iter().find(|p| p.is_file()) {
        Some(p) => Ok(std::fs::canonicalize(p).unwrap_or_else(|_| p.clone())),
        None => {
            let assets = std::fs::canonicalize(assets).unwrap_or_else(|_| assets.to_path_buf());
            Err(format!("{what} `{path}` not found (looked for {} and {})", tried[0].display(), assets.join(path).display()))
        }
    }
}

/// A fixed body that is not a support, declared at top level
/// (`body(name, #{ shape, .. })`): a wall, a post, a bin's side, a mesh.
/// The arm and the held object keep clear of it; `release()` never settles
/// onto it. Its name need not be a constant.
#[derive(Debug, Clone, Serialize)]
pub struct BodyDecl {
    pub name: String,
    /// `box`, `cylinder` or `mesh` (what was declared; `body` has the geometry).
    pub shape: String,
    /// The mesh file, made absolute (for `shape: "mesh"`).
    pub file: Option<PathBuf>,
    #[serde(skip)]
    pub body: metatamp_world::scene::FixedBody,
    #[serde(skip)]
    pub pos: Position,
}

/// The fields of `body(name, #{ shape: "box", .. })`: the centre and the
/// half extents along the body's axes (turned by `yaw` about +Z).
pub const BOX_BODY_FIELDS: [(&str, bool); 7] =
    [("x", true), ("y", true), ("z", true), ("yaw", false), ("half_x", true), ("half_y", true), ("half_z", true)];
/// `body(name, #{ shape: "cylinder", .. })`: the centre, an upright axis.
pub const CYLINDER_BODY_FIELDS: [(&str, bool); 5] = [("x", true), ("y", true), ("z", true), ("radius", true), ("half_height", true)];
/// `body(name, #{ shape: "mesh", file, .. })`: where the file's origin goes,
/// and a uniform scale (default 1).
pub const MESH_BODY_FIELDS: [(&str, bool); 5] = [("x", true), ("y", true), ("z", true), ("yaw", false), ("scale", false)];

/// A named rectangle on a table's top (`region(name, #{ table, x, y })`,
/// `x` and `y` the `[low, high]` ranges in the table's frame, m): the
/// viewer draws it; a domain names the parts of a table its rules and
/// losses speak of (the back third of the goal table, a shelf's slot).
#[derive(Debug, Clone, Serialize)]
pub struct RegionDecl {
    pub name: String,
    pub table: String,
    pub x: [f64; 2],
    pub y: [f64; 2],
    #[serde(skip)]
    pub pos: Position,
}

/// The fields of `table(name, #{ .. })`: (key, required).
pub const TABLE_FIELDS: [(&str, bool); 7] =
    [("x", true), ("y", true), ("z", true), ("yaw", false), ("half_x", true), ("half_y", true), ("height", false)];

#[derive(Debug, Clone)]
pub struct TaskDecl {
    pub name: String,
    pub split: TaskRole,
    pub spec: Map,
    pub pos: Position,
}

/// A loaded, checked domain. Cheap to clone (the engine and AST are shared).
#[derive(Clone)]
pub struct Domain {
    pub name: String,
    /// The script path as given (used in messages): the file whose
    /// functions and declarations the domain runs (for a variant, its base).
    pub file: String,
    /// The file loaded, as given: `file`, or a variant's own file. Reload the
    /// domain from this (the variant's robot is declared there).
    pub loaded_from: String,
    pub dir: PathBuf,
    /// FNV-1a hash of the script text: checkpoints record it.
    pub source_hash: u64,
    pub types: Vec<(String, Option<String>)>,
    pub constants: Vec<(String, String)>,
    pub predicates: Vec<PredicateDecl>,
    pub operators: Vec<OperatorDecl>,
    pub tasks: Vec<TaskDecl>,
    /// The declared tables (supports), in declaration order: every scene of
    /// the domain has exactly these. A domain declares at least one.
    pub tables: Vec<TableDecl>,
    /// The declared fixed bodies that are not supports (`body(..)`).
    pub bodies: Vec<BodyDecl>,
    /// The declared regions of table tops (`region(..)`), drawn by the viewer.
    pub regions: Vec<RegionDecl>,
    /// The floor's height, `floor_at(z)` (default: the paper's, −0.7 m).
    pub floor_z: f64,
    /// The infeasibility fluent, `infeasibility("P")`: a declared predicate
    /// over (blocker, target) objects that the search and PlanT add to the
    /// initial state when `blocker` blocks a motion of a step on `target`
    /// (see `step::Obstructions`). `None`: motion failures are not told to
    /// the task planner.
    pub infeasibility: Option<String>,
    /// The declared robot, `robot(..)`; `None`: the bundled iiwa14.
    pub robot: Option<RobotDecl>,
    pub engine: Arc<Engine>,
    pub ast: Arc<AST>,
}

impl std::fmt::Debug for Domain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Domain")
            .field("name", &self.name)
            .field("file", &self.file)
            .field("operators", &self.operators.iter().map(|o| &o.name).collect::<Vec<_>>())
            .finish()
    }
}

/// The script functions every domain must define, with their parameter counts.
pub const REQUIRED_FUNCTIONS: &[(&str, usize, &str)] = &[
    ("initial_state", 4, "initial_state(task_spec, n_objects, rng, state) -> array of objects"),
    ("initial_facts", 1, "initial_facts(objects) -> array of fluent strings"),
    ("goal_facts", 1, "goal_facts(objects) -> array of fluent strings"),
    ("features", 3, "features(state, args, step) -> array of floats"),
];

#[derive(Default)]
struct Builder {
    name: Option<String>,
    types: Vec<(String, Option<String>)>,
    constants: Vec<(String, String)>,
    predicates: Vec<PredicateDecl>,
    operators: Vec<OperatorDecl>,
    tasks: Vec<TaskDecl>,
    tables: Vec<TableDecl>,
    bodies: Vec<BodyDecl>,
    regions: Vec<RegionDecl>,
    floor: Option<(f64, Position)>,
    infeasibility: Option<(String, Position)>,
    robot: Option<RobotDecl>,
    /// `extends(path)`, a variant's base domain.
    extends: Option<(String, Position)>,
    /// The variant's own top level is running (after `extends`): only
    /// `domain` and `robot` may be declared.
    variant: bool,
    /// A variant's base is running: its `domain(..)` does not rename a
    /// variant that named itself.
    base: bool,
    sealed: bool,
}

impl Builder {
    /// The declared floor's height, else the paper's.
    fn floor_z(&self) -> f64 {
        self.floor.map_or(metatamp_world::scene::DEFAULT_FLOOR_Z, |(z, _)| z)
    }
}

/// FNV-1a, 64 bits: the domain's source hash and other content keys.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

type HostResult<T> = Result<T, Box<EvalAltResult>>;

fn err_at(ctx: &NativeCallContext, msg: impl Into<String>) -> Box<EvalAltResult> {
    metatamp_script::host_error(ctx, msg)
}

fn strings(ctx: &NativeCallContext, what: &str, v: &Dynamic) -> HostResult<Vec<String>> {
    let arr = v
        .clone()
        .try_cast::<Array>()
        .ok_or_else(|| err_at(ctx, format!("`{what}` must be an array of strings, got {}", v.type_name())))?;
    arr.into_iter()
        .map(|x| {
            x.clone()
                .into_immutable_string()
                .map(|s| s.to_string())
                .map_err(|t| err_at(ctx, format!("`{what}` must contain only strings, found a {t}")))
        })
        .collect()
}

/// A script number (float or integer literal) as f64.
fn number(v: &Dynamic) -> Option<f64> {
    v.as_float().ok().or_else(|| v.as_int().ok().map(|i| i as f64))
}

fn floats(ctx: &NativeCallContext, what: &str, v: &Dynamic) -> HostResult<Vec<f64>> {
    let arr = v
        .clone()
        .try_cast::<Array>()
        .ok_or_else(|| err_at(ctx, format!("`{what}` must be an array of numbers, got {}", v.type_name())))?;
    arr.into_iter()
        .map(|x| number(&x).ok_or_else(|| err_at(ctx, format!("`{what}` must contain only numbers, found a {}", x.type_name()))))
        .collect()
}

fn map_get<'m>(ctx: &NativeCallContext, op: &str, m: &'m Map, key: &str) -> HostResult<&'m Dynamic> {
    m.get(key).ok_or_else(|| err_at(ctx, format!("operator `{op}`: missing field `{key}`")))
}

fn literals(ctx: &NativeCallContext, op: &str, what: &str, v: &Dynamic) -> HostResult<Vec<LiftedLiteral>> {
    strings(ctx, what, v)?
        .iter()
        .map(|s| parse_literal(s).map_err(|e| err_at(ctx, format!("operator `{op}`, `{what}`: {e}"))))
        .collect()
}

/// `operator(name, #{ args, params, pre, add, del, apply, ... })`: checks
/// every field and records the operator.
fn declare_operator(ctx: &NativeCallContext, b: &mut Builder, name: &str, spec: Map) -> HostResult<()> {
    if b.operators.iter().any(|o| o.name == name) {
        return Err(err_at(&ctx, format!("operator `{name}` is declared twice")));
    }
    let known = ["args", "params", "pre", "add", "del", "apply", "motion", "approach", "depart", "specializers", "sampler", "learned"];
    for k in spec.keys() {
        if !known.contains(&k.as_str()) {
            return Err(err_at(&ctx, format!("operator `{name}`: unknown field `{k}` (fields: {})", known.join(", "))));
        }
    }
    let mut args = Vec::new();
    for a in strings(&ctx, "args", map_get(&ctx, name, &spec, "args")?)? {
        let Some((v, t)) = a.split_once(':') else {
            return Err(err_at(&ctx, format!("operator `{name}`: argument `{a}` must be written `?name: type`")));
        };
        let v = v.trim();
        let Some(v) = v.strip_prefix('?') else {
            return Err(err_at(&ctx, format!("operator `{name}`: argument `{a}` must start with `?`")));
        };
        let t = t.trim();
        if !b.types.iter().any(|(n, _)| n == t) {
            return Err(err_at(&ctx, format!("operator `{name}`: argument type `{t}` is not declared")));
        }
        args.push((v.to_string(), t.to_string()));
    }
    let params_map = map_get(&ctx, name, &spec, "params")?
        .clone()
        .try_cast::<Map>()
        .ok_or_else(|| err_at(&ctx, format!("operator `{name}`: `params` must be a map #{{ names, lower, upper }}")))?;
    let pnames = strings(&ctx, "params.names", map_get(&ctx, name, &params_map, "names")?)?;
    let lower = floats(&ctx, "params.lower", map_get(&ctx, name, &params_map, "lower")?)?;
    let upper = floats(&ctx, "params.upper", map_get(&ctx, name, &params_map, "upper")?)?;
    if lower.len() != pnames.len() || upper.len() != pnames.len() {
        return Err(err_at(
            &ctx,
            format!(
                "operator `{name}`: parameter dimension mismatch: {} names but {} lower and {} upper bounds",
                pnames.len(),
                lower.len(),
                upper.len()
            ),
        ));
    }
    if pnames.len() > metatamp_script::MAX_DUAL_DIM {
        return Err(err_at(
            &ctx,
            format!("operator `{name}`: {} continuous parameters; at most {} are supported", pnames.len(), metatamp_script::MAX_DUAL_DIM),
        ));
    }
    for (i, (l, u)) in lower.iter().zip(&upper).enumerate() {
        if !(l < u) {
            return Err(err_at(&ctx, format!("operator `{name}`: parameter `{}` has lower bound {l} ≥ upper bound {u}", pnames[i])));
        }
    }
    let pre = literals(&ctx, name, "pre", map_get(&ctx, name, &spec, "pre")?)?;
    let add = literals(&ctx, name, "add", map_get(&ctx, name, &spec, "add")?)?;
    let del = match spec.get("del") {
        Some(d) => literals(&ctx, name, "del", d)?,
        None => Vec::new(),
    };
    let apply_fn = map_get(&ctx, name, &spec, "apply")?
        .clone()
        .into_immutable_string()
        .map_err(|_| err_at(&ctx, format!("operator `{name}`: `apply` must be a function name (string)")))?
        .to_string();
    let motion = match spec.get("motion") {
        None => false,
        Some(m) => m.as_bool().map_err(|_| err_at(&ctx, format!("operator `{name}`: `motion` must be true or false")))?,
    };
    let length = |key: &str| -> HostResult<f64> {
        match spec.get(key) {
            None => Ok(0.0),
            Some(v) => {
                number(v)
                    .filter(|x| x.is_finite() && *x >= 0.0 && *x <= 0.5)
                    .ok_or_else(|| err_at(&ctx, format!("operator `{name}`: `{key}` must be a length in metres between 0 and 0.5")))
            }
        }
    };
    let approach = length("approach")?;
    let depart = length("depart")?;
    let specializers = match spec.get("specializers") {
        None => Vec::new(),
        Some(s) => strings(&ctx, "specializers", s)?,
    };
    let sampler = match spec.get("sampler") {
        None => None,
        Some(s) => Some(
            s.clone()
                .into_immutable_string()
                .map_err(|_| err_at(&ctx, format!("operator `{name}`: `sampler` must be a function name (string)")))?
                .to_string(),
        ),
    };
    // learned: #{ count: 3, base: "fn", scale: [..], spread: [..] }
    let learned = match spec.get("learned") {
        None => Map::new(),
        Some(m) => m.clone().try_cast::<Map>().ok_or_else(|| err_at(&ctx, format!("operator `{name}`: `learned` must be a map #{{ count, base, scale, spread, init_scale, bound, turn, route, groups }}")))?,
    };
    for k in learned.keys() {
        if !["count", "base", "scale", "spread", "init_scale", "bound", "turn", "route", "groups"].contains(&k.as_str()) {
            return Err(err_at(&ctx, format!("operator `{name}`: unknown field `learned.{k}` (fields: count, base, scale, spread, init_scale, bound, turn, route, groups)")));
        }
    }
    let learned_specializers = match learned.get("count") {
        None => specializers.len().max(1),
        Some(n) => n
            .as_int()
            .ok()
            .filter(|n| *n >= 1 && *n <= 64)
            .ok_or_else(|| err_at(&ctx, format!("operator `{name}`: `learned.count` must be an integer from 1 to 64")))?
            as usize,
    };
    let learned_base = match learned.get("base") {
        None => Vec::new(),
        Some(b) => {
            let bad = || err_at(&ctx, format!("operator `{name}`: `learned.base` must be a function name (string) or an array of them, one per network"));
            let names: Vec<String> = if b.is_array() {
                let arr = b.clone().into_array().map_err(|_| bad())?;
                arr.into_iter().map(|v| v.into_immutable_string().map(|s| s.to_string()).map_err(|_| bad())).collect::<Result<_, _>>()?
            } else {
                vec![b.clone().into_immutable_string().map_err(|_| bad())?.to_string()]
            };
            if names.is_empty() {
                return Err(err_at(&ctx, format!("operator `{name}`: `learned.base` is an empty array")));
            }
            if names.len() > 1 && names.len() != learned_specializers {
                return Err(err_at(&ctx, format!("operator `{name}`: `learned.base` names {} functions; give one, or one per network (`learned.count` is {learned_specializers})", names.len())));
            }
            names
        }
    };
    let learned_scale = match learned.get("scale") {
        None => lower.iter().zip(&upper).map(|(l, u)| 0.5 * (u - l)).collect(),
        Some(v) => {
            let sc = floats(&ctx, "learned.scale", v)?;
            if sc.len() != pnames.len() {
                return Err(err_at(&ctx, format!("operator `{name}`: `learned.scale` has {} values; the operator has {} parameters", sc.len(), pnames.len())));
            }
            sc
        }
    };
    let learned_spread = match learned.get("spread") {
        None => vec![0.0; pnames.len()],
        Some(v) => {
            let sp = floats(&ctx, "learned.spread", v)?;
            if sp.len() != pnames.len() {
                return Err(err_at(&ctx, format!("operator `{name}`: `learned.spread` has {} values; the operator has {} parameters", sp.len(), pnames.len())));
            }
            if let Some(x) = sp.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                return Err(err_at(&ctx, format!("operator `{name}`: `learned.spread` values must be finite and >= 0, found {x}")));
            }
            sp
        }
    };
    let learned_init_scale = match learned.get("init_scale") {
        None => crate::learn::specializers::OUTPUT_INIT_SCALE,
        Some(v) => number(v)
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| err_at(&ctx, format!("operator `{name}`: `learned.init_scale` must be a number >= 0")))?,
    };
    let learned_bound = match learned.get("bound") {
        None => false,
        Some(v) => v.as_bool().map_err(|_| err_at(&ctx, format!("operator `{name}`: `learned.bound` must be true or false")))?,
    };
    let learned_turn = match learned.get("turn") {
        None => None,
        Some(v) => {
            let bad = |found: String| err_at(&ctx, format!("operator `{name}`: `learned.turn` must name three distinct parameters [x, y, angle] (parameters: {}); found {found}", pnames.join(", ")));
            let arr = v.clone().into_array().map_err(|_| bad(v.type_name().to_string()))?;
            let names: Vec<String> = arr.iter().map(|x| x.clone().into_immutable_string().map(|s| s.to_string())).collect::<Result<_, _>>().map_err(|_| bad(format!("{v}")))?;
            let idx: Vec<usize> = names
                .iter()
                .map(|n| pnames.iter().position(|p| p == n).ok_or_else(|| bad(format!("`{n}`"))))
                .collect::<Result<_, _>>()?;
            if idx.len() != 3 || idx[0] == idx[1] || idx[0] == idx[2] || idx[1] == idx[2] {
                return Err(bad(format!("{v}")));
            }
            Some([idx[0], idx[1], idx[2]])
        }
    };
    let learned_route = match (learned.get("route"), learned.get("groups")) {
        (None, None) => None,
        (Some(f), Some(g)) => {
            let function = f.clone().into_immutable_string().map_err(|_| err_at(&ctx, format!("operator `{name}`: `learned.route` must be a function name (string), `fn route(state, args)` returning one of `learned.groups`")))?.to_string();
            let bad = |found: String| err_at(&ctx, format!("operator `{name}`: `learned.groups` must be an array of distinct, non-empty strings (at most 64); found {found}"));
            let arr = g.clone().into_array().map_err(|_| bad(g.type_name().to_string()))?;
            let groups: Vec<String> = arr.iter().map(|x| x.clone().into_immutable_string().map(|s| s.to_string())).collect::<Result<_, _>>().map_err(|_| bad(format!("{g}")))?;
            let distinct: std::collections::BTreeSet<&String> = groups.iter().collect();
            if groups.is_empty() || groups.len() > 64 || distinct.len() != groups.len() || groups.iter().any(|s| s.is_empty()) {
                return Err(bad(format!("{g}")));
            }
            Some(LearnedRoute { function, groups })
        }
        (Some(_), None) => return Err(err_at(&ctx, format!("operator `{name}`: `learned.route` needs `learned.groups`, the names its function returns"))),
        (None, Some(_)) => return Err(err_at(&ctx, format!("operator `{name}`: `learned.groups` needs `learned.route`, the function that picks a step's group"))),
    };
    b.operators.push(OperatorDecl {
        name: name.to_string(),
        args,
        params: ParamSpec { names: pnames, lower, upper },
        pre,
        add,
        del,
        apply_fn,
        motion,
        approach,
        depart,
        specializers,
        sampler,
        learned_specializers,
        learned_base,
        learned_scale,
        learned_spread,
        learned_init_scale,
        learned_bound,
        learned_turn,
        learned_route,
        pos: ctx.call_position(),
    });
    Ok(())
}

/// `table(name, #{ x, y, z, yaw, half_x, half_y, height })`: a supporting box.
fn declare_table(ctx: &NativeCallContext, b: &mut Builder, name: &str, spec: Map) -> HostResult<()> {
    if name.is_empty() {
        return Err(err_at(&ctx, "table: the name is empty"));
    }
    if b.tables.iter().any(|t| t.name == name) {
        return Err(err_at(&ctx, format!("table `{name}` is declared twice")));
    }
    let [x, y, z, yaw, half_x, half_y, height] = crate::script_api::number_fields(&ctx, &format!("table `{name}`"), &spec, TABLE_FIELDS, "fields:", None)?;
    let yaw = if yaw.is_nan() { 0.0 } else { yaw };
    for (k, e) in [("half_x", half_x), ("half_y", half_y)] {
        if e <= 0.0 {
            return Err(err_at(&ctx, format!("table `{name}`: `{k}` must be positive (a half extent in m), got {e}")));
        }
    }
    let floor = b.floor_z();
    let height = if height.is_nan() {
        if z <= floor {
            return Err(err_at(&ctx, format!("table `{name}`: its top z = {z} is not above the floor (z = {floor}); give `height`")));
        }
        z - floor
    } else {
        height
    };
    if height <= 0.0 {
        return Err(err_at(&ctx, format!("table `{name}`: `height` (the thickness below the top, m) must be positive, got {height}")));
    }
    b.tables.push(TableDecl { name: name.to_string(), x, y, z, yaw, half_x, half_y, height, pos: ctx.call_position() });
    Ok(())
}

/// `body(name, #{ shape, .. })`: see [`BodyDecl`]; `dir` is where a mesh
/// file is looked for first.
fn declare_body(ctx: &NativeCallContext, b: &mut Builder, name: &str, mut spec: Map, dir: &Path) -> HostResult<()> {
    use metatamp_world::geometry::{Iso3, Shape, Vec3};
    if name.is_empty() {
        return Err(err_at(ctx, "body: the name is empty"));
    }
    if b.bodies.iter().any(|t| t.name == name) || b.tables.iter().any(|t| t.name == name) {
        return Err(err_at(ctx, format!("body `{name}` is declared twice (bodies and tables share names)")));
    }
    let what = format!("body `{name}`");
    let shape = match spec.remove("shape") {
        Some(v) => v.into_immutable_string().map_err(|t| err_at(ctx, format!("{what}: `shape` must be a string (\"box\", \"cylinder\" or \"mesh\"), found a {t}")))?.to_string(),
        None => return Err(err_at(ctx, format!("{what}: missing field `shape` (\"box\", \"cylinder\" or \"mesh\")"))),
    };
    let positive = |k: &str, v: f64| -> HostResult<()> {
        if v > 0.0 { Ok(()) } else { Err(err_at(ctx, format!("{what}: `{k}` must be positive (m), got {v}"))) }
    };
    let yaw0 = |y: f64| if y.is_nan() { 0.0 } else { y };
    let mut file = None;
    let (pose, shapes) = match shape.as_str() {
        "box" => {
            let [x, y, z, yaw, hx, hy, hz] = crate::script_api::number_fields(ctx, &what, &spec, BOX_BODY_FIELDS, "a box's fields: shape,", None)?;
            for (k, v) in [("half_x", hx), ("half_y", hy), ("half_z", hz)] {
                positive(k, v)?;
            }
            (Iso3::new(Vec3::new(x, y, z), Vec3::new(0.0, 0.0, yaw0(yaw))), vec![(Iso3::identity(), Shape::Box { half_extents: Vec3::new(hx, hy, hz) })])
        }
        "cylinder" => {
            let [x, y, z, r, hh] = crate::script_api::number_fields(ctx, &what, &spec, CYLINDER_BODY_FIELDS, "a cylinder's fields: shape,", None)?;
            positive("radius", r)?;
            positive("half_height", hh)?;
            (Iso3::translation(x, y, z), vec![(Iso3::identity(), Shape::Cylinder { radius: r, half_height: hh })])
        }
        "mesh" => {
            let path = match spec.remove("file") {
                Some(v) => v.into_immutable_string().map_err(|t| err_at(ctx, format!("{what}: `file` must be a string (a .stl or .obj path), found a {t}")))?.to_string(),
                None => return Err(err_at(ctx, format!("{what}: a mesh needs `file` (a .stl or .obj path, looked for beside the script, then in assets/)"))),
            };
            let [x, y, z, yaw, scale] = crate::script_api::number_fields(ctx, &what, &spec, MESH_BODY_FIELDS, "a mesh's fields: shape, file,", None)?;
            let scale = if scale.is_nan() { 1.0 } else { scale };
            positive("scale", scale)?;
            let found = resolve_asset_path(&format!("{what}: mesh file"), &path, dir).map_err(|e| err_at(ctx, e))?;
            let mesh = metatamp_world::geometry::mesh::read_mesh(&found, Vec3::new(scale, scale, scale)).map_err(|e| err_at(ctx, format!("{what}: {e}")))?;
            let shape = metatamp_world::robot::urdf::mesh_collision_shape(mesh, metatamp_world::robot::urdf::MeshCollision::HullPerObject).map_err(|e| err_at(ctx, format!("{what}: mesh {} cannot be made convex: {e}", found.display())))?;
            file = Some(found);
            (Iso3::new(Vec3::new(x, y, z), Vec3::new(0.0, 0.0, yaw0(yaw))), vec![(Iso3::identity(), shape)])
        }
        other => return Err(err_at(ctx, format!("{what}: unknown shape \"{other}\" (\"box\", \"cylinder\" or \"mesh\")"))),
    };
    let body = metatamp_world::scene::FixedBody { name: name.to_string(), pose, shapes };
    b.bodies.push(BodyDecl { name: name.to_string(), shape, file, body, pos: ctx.call_position() });
    Ok(())
}

/// `region(name, #{ table, x: [lo, hi], y: [lo, hi] })`: see [`RegionDecl`].
fn declare_region(ctx: &NativeCallContext, b: &mut Builder, name: &str, spec: Map) -> HostResult<()> {
    let what = format!("region `{name}`");
    if name.is_empty() {
        return Err(err_at(ctx, "region: the name is empty"));
    }
    if b.regions.iter().any(|r| r.name == name) {
        return Err(err_at(ctx, format!("{what} is declared twice")));
    }
    if let Some(k) = spec.keys().find(|k| !["table", "x", "y"].contains(&k.as_str())) {
        return Err(err_at(ctx, format!("{what}: unknown field `{k}` (fields: table, x, y)")));
    }
    let table = match spec.get("table") {
        Some(v) => v.clone().into_immutable_string().map_err(|t| err_at(ctx, format!("{what}: `table` must be a table's name, found a {t}")))?.to_string(),
        None => return Err(err_at(ctx, format!("{what}: missing field `table` (the table whose top it lies on)"))),
    };
    let Some(t) = b.tables.iter().find(|t| t.name == table) else {
        let known: Vec<&str> = b.tables.iter().map(|t| t.name.as_str()).collect();
        return Err(err_at(ctx, format!("{what}: no table `{table}` declared before it (tables: {})", known.join(", "))));
    };
    let range = |k: &str, half: f64| -> HostResult<[f64; 2]> {
        let v = spec.get(k).ok_or_else(|| err_at(ctx, format!("{what}: missing field `{k}` ([low, high] in the table's frame, m)")))?;
        let a = v.clone().try_cast::<rhai::Array>().filter(|a| a.len() == 2).ok_or_else(|| err_at(ctx, format!("{what}: `{k}` must be [low, high] (two numbers, m), got {v}")))?;
        let n = |d: &Dynamic| d.as_float().ok().or_else(|| d.as_int().ok().map(|i| i as f64)).filter(|x| x.is_finite());
        match (n(&a[0]), n(&a[1])) {
            (Some(lo), Some(hi)) if lo < hi && lo >= -half - 1e-9 && hi <= half + 1e-9 => Ok([lo, hi]),
            _ => Err(err_at(ctx, format!("{what}: `{k}` must be [low, high] with low < high inside table `{table}`'s top (±{half} m), got {v}"))),
        }
    };
    let (x, y) = (range("x", t.half_x)?, range("y", t.half_y)?);
    b.regions.push(RegionDecl { name: name.to_string(), table, x, y, pos: ctx.call_position() });
    Ok(())
}

/// `dir`: the declaring script's folder (where `robot(path, ..)` looks first).
fn register_declarations(engine: &mut Engine, b: Arc<Mutex<Builder>>, dir: &Path) {
    fn guard(ctx: &NativeCallContext, b: &Builder, what: &str) -> HostResult<()> {
        if b.sealed {
            return Err(err_at(ctx, format!("`{what}(...)` declares the domain and may only be called at the top level of the domain script")));
        }
        if b.variant && what != "domain" && what != "robot" {
            return Err(err_at(ctx, format!("`{what}(...)` in a variant: a file that `extends(...)` another domain declares only its `domain(...)` and `robot(...)`; the rest belongs in the base domain")));
        }
        if b.base && what == "extends" {
            return Err(err_at(ctx, "`extends(...)` in the base of a variant: a variant's base is a whole domain, not another variant"));
        }
        Ok(())
    }
    /// `what(name, #{ .. })`: a declaration `declare` makes in the builder.
    fn named(
        engine: &mut Engine,
        b: &Arc<Mutex<Builder>>,
        what: &'static str,
        declare: impl Fn(&NativeCallContext, &mut Builder, &str, Map) -> HostResult<()> + Send + Sync + 'static,
    ) {
        let bb = b.clone();
        engine.register_fn(what, move |ctx: NativeCallContext, name: &str, spec: Map| -> HostResult<()> {
            let mut b = bb.lock().expect("builder lock");
            guard(&ctx, &b, what)?;
            declare(&ctx, &mut b, name, spec)
        });
    }
    let bb = b.clone();
    engine.register_fn("domain", move |ctx: NativeCallContext, name: &str| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "domain")?;
        if !(b.base && b.name.is_some()) {
            b.name = Some(name.to_string());
        }
        Ok(())
    });
    let bb = b.clone();
    engine.register_fn("extends", move |ctx: NativeCallContext, path: &str| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "extends")?;
        let declared = b.name.is_some() || !b.types.is_empty() || !b.constants.is_empty() || !b.predicates.is_empty() || !b.operators.is_empty() || !b.tasks.is_empty() || !b.tables.is_empty() || !b.bodies.is_empty() || !b.regions.is_empty() || b.floor.is_some() || b.robot.is_some() || b.infeasibility.is_some();
        if declared {
            return Err(err_at(&ctx, "`extends(...)` must come first: it makes this file a variant of another domain"));
        }
        b.extends = Some((path.to_string(), ctx.call_position()));
        b.variant = true;
        Ok(())
    });
    let bb = b.clone();
    let robot_dir = dir.to_path_buf();
    engine.register_fn("robot", move |ctx: NativeCallContext, path: &str, spec: Map| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "robot")?;
        if let Some(first) = &b.robot {
            return Err(err_at(&ctx, format!("the robot is declared twice (`{}` at line {}, then `{path}`): a domain has one", first.spec.urdf.display(), first.pos.line().unwrap_or(0))));
        }
        if let Some(k) = spec.keys().find(|k| !ROBOT_OPTIONS.contains(&k.as_str())) {
            return Err(err_at(&ctx, format!("robot: unknown option `{k}` (options: {})", ROBOT_OPTIONS.join(", "))));
        }
        let numbers = |key: &str, n: Option<usize>, what: &str| -> HostResult<Option<Vec<f64>>> {
            let Some(v) = spec.get(key) else { return Ok(None) };
            let xs = floats(&ctx, key, v)?;
            if let Some(x) = xs.iter().find(|x| !x.is_finite()) {
                return Err(err_at(&ctx, format!("robot: `{key}` holds {x}; every value must be finite")));
            }
            if n.is_some_and(|n| xs.len() != n) {
                return Err(err_at(&ctx, format!("robot: `{key}` must be {what}, got {} values", xs.len())));
            }
            Ok(Some(xs))
        };
        let base = numbers("base", Some(4), "[x, y, z, yaw] (4 numbers: m, m, m, rad)")?;
        let tool_offset = numbers("tool_offset", Some(3), "[x, y, z] (3 numbers, m, in the tool link's frame)")?;
        let home = numbers("home", None, "")?;
        let tool = match spec.get("tool") {
            None => None,
            Some(t) => Some(t.clone().into_immutable_string().map_err(|_| err_at(&ctx, format!("robot: `tool` must be a link name (string), got {}", t.type_name())))?.to_string()),
        };
        let urdf = resolve_robot_path(path, &robot_dir).map_err(|e| err_at(&ctx, e))?;
        let spec = metatamp_world::robot::RobotSpec {
            urdf,
            tool,
            tool_offset: tool_offset.map_or([0.0; 3], |v| [v[0], v[1], v[2]]),
            base: base.map_or([0.0; 4], |v| [v[0], v[1], v[2], v[3]]),
            home,
        };
        let robot = spec.load_shared().map_err(|e| match e {
            metatamp_world::robot::RobotError::UnknownEndLink { file, link, available } => {
                err_at(&ctx, format!("robot: unknown `tool` link `{link}`: {file} has no such link (links: {available})"))
            }
            e => err_at(&ctx, format!("robot: {e}")),
        })?;
        if robot.dof() == 0 {
            return Err(err_at(&ctx, format!("robot: {}: the chain from the root to `{}` has no actuated joint: nothing to plan with (name the tool link with `tool`)", spec.urdf.display(), robot.tool_link_name())));
        }
        b.robot = Some(RobotDecl { spec, robot, pos: ctx.call_position() });
        Ok(())
    });
    let bb = b.clone();
    engine.register_fn("object_type", move |ctx: NativeCallContext, name: &str| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "object_type")?;
        if b.types.iter().any(|(t, _)| t == name) {
            return Err(err_at(&ctx, format!("object type `{name}` is declared twice")));
        }
        b.types.push((name.to_string(), None));
        Ok(())
    });
    let bb = b.clone();
    engine.register_fn("object_type", move |ctx: NativeCallContext, name: &str, parent: &str| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "object_type")?;
        if !b.types.iter().any(|(t, _)| t == parent) {
            return Err(err_at(&ctx, format!("object type `{name}`: parent type `{parent}` is not declared (declare it first)")));
        }
        b.types.push((name.to_string(), Some(parent.to_string())));
        Ok(())
    });
    let bb = b.clone();
    engine.register_fn("constant", move |ctx: NativeCallContext, name: &str, ty: &str| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "constant")?;
        if !b.types.iter().any(|(t, _)| t == ty) {
            return Err(err_at(&ctx, format!("constant `{name}`: type `{ty}` is not declared")));
        }
        b.constants.push((name.to_string(), ty.to_string()));
        Ok(())
    });
    let bb = b.clone();
    engine.register_fn(
        "predicate",
        move |ctx: NativeCallContext, name: &str, types: Array, loss: &str| -> HostResult<()> {
            let mut b = bb.lock().expect("builder lock");
            guard(&ctx, &b, "predicate")?;
            let arg_types = strings(&ctx, "predicate argument types", &Dynamic::from_array(types))?;
            for t in &arg_types {
                if !b.types.iter().any(|(n, _)| n == t) {
                    return Err(err_at(&ctx, format!("predicate `{name}`: argument type `{t}` is not declared")));
                }
            }
            if b.predicates.iter().any(|p| p.name == name) {
                return Err(err_at(&ctx, format!("predicate `{name}` is declared twice")));
            }
            b.predicates.push(PredicateDecl {
                name: name.to_string(),
                arg_types,
                loss_fn: (!loss.is_empty()).then(|| loss.to_string()),
                pos: ctx.call_position(),
            });
            Ok(())
        },
    );
    named(engine, &b, "operator", declare_operator);
    named(engine, &b, "table", declare_table);
    let body_dir = dir.to_path_buf();
    named(engine, &b, "body", move |ctx, b, name, spec| declare_body(ctx, b, name, spec, &body_dir));
    named(engine, &b, "region", declare_region);
    let bb = b.clone();
    engine.register_fn("floor_at", move |ctx: NativeCallContext, z: Dynamic| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "floor_at")?;
        let z = number(&z).filter(|z| z.is_finite()).ok_or_else(|| err_at(&ctx, format!("floor_at: the height must be a finite number (m), got {z}")))?;
        if b.floor.is_some() {
            return Err(err_at(&ctx, "the floor is declared twice: a domain has one"));
        }
        if let Some(t) = b.tables.first() {
            return Err(err_at(&ctx, format!("floor_at(...) after table `{}`: declare the floor first (a table's default height reaches down to it)", t.name)));
        }
        b.floor = Some((z, ctx.call_position()));
        Ok(())
    });
    let bb = b.clone();
    engine.register_fn("infeasibility", move |ctx: NativeCallContext, name: &str| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "infeasibility")?;
        if let Some((first, _)) = &b.infeasibility {
            return Err(err_at(&ctx, format!("the infeasibility fluent is declared twice (`{first}`, then `{name}`): a domain has one")));
        }
        b.infeasibility = Some((name.to_string(), ctx.call_position()));
        Ok(())
    });
    let bb = b;
    engine.register_fn("task", move |ctx: NativeCallContext, name: &str, split: &str, spec: Map| -> HostResult<()> {
        let mut b = bb.lock().expect("builder lock");
        guard(&ctx, &b, "task")?;
        let split = match split {
            "train" => TaskRole::Train,
            "eval" => TaskRole::Eval,
            other => return Err(err_at(&ctx, format!("task `{name}`: split must be \"train\" or \"eval\", got \"{other}\""))),
        };
        if b.tasks.iter().any(|t| t.name == name) {
            return Err(err_at(&ctx, format!("task `{name}` is declared twice")));
        }
        b.tasks.push(TaskDecl { name: name.to_string(), split, spec, pos: ctx.call_position() });
        Ok(())
    });
}

/// The engine a domain script runs in: the sandbox, the declarations and the
/// State/World/Rng API.
fn domain_engine(dir: &Path, builder: Arc<Mutex<Builder>>) -> Engine {
    let mut engine = metatamp_script::sandboxed_engine(&Limits::default(), Some(dir));
    register_declarations(&mut engine, builder, dir);
    crate::script_api::register(&mut engine);
    engine
}

/// The names of every native function a domain script can call, as the
/// engine that loads domains registers them (rhai's standard library aside),
/// sorted, each once: operators (`+`, `==`, ...), property accessors
/// (`get$x`, `set$x`) and `to_string`/`to_debug` are left out. `docs/domains.md`
/// documents each (`core/tamp/tests/docs.rs` checks it).
pub fn script_function_names() -> Vec<String> {
    let engine = domain_engine(Path::new("."), Arc::new(Mutex::new(Builder::default())));
    let mut names: Vec<String> = engine.collect_fn_metadata(None, |f| Some(f.metadata.name.to_string()), false);
    names.retain(|n| n.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') && !n.contains('$') && n != "to_string" && n != "to_debug");
    names.sort();
    names.dedup();
    names
}

/// The largest domain script [`Domain::load`] reads (16 MiB).
pub const MAX_SCRIPT_BYTES: u64 = 16 << 20;

impl Domain {
    /// Loads and checks a domain script.
    /// Reads a domain script file (a regular file of at most
    /// [`MAX_SCRIPT_BYTES`]); imports resolve in its folder.
    pub fn load(path: &Path) -> Result<Domain, ScriptError> {
        Self::load_file(path, false)
    }

    /// [`Domain::load`] for a script written before domains declared their
    /// tables (checkpoints name the scripts they were trained with, and
    /// `metatamp migrate` reads them): one that declares no table gets the
    /// paper's `start` and `goal` tables, exactly [`Scene::tabletop`]'s, as
    /// the engine used to give it. Only for reading old scripts.
    ///
    /// [`Scene::tabletop`]: metatamp_world::scene::Scene::tabletop
    pub fn load_legacy(path: &Path) -> Result<Domain, ScriptError> {
        Self::load_file(path, true)
    }

    fn load_file(path: &Path, legacy: bool) -> Result<Domain, ScriptError> {
        let file = path.display().to_string();
        // A FIFO or a device would block or never end: only regular files.
        let meta = std::fs::metadata(path).map_err(|e| ScriptError::in_file(&file, format!("cannot read domain script: {e}")))?;
        if !meta.is_file() {
            return Err(ScriptError::in_file(&file, "cannot read domain script: not a regular file (a folder, FIFO or device)"));
        }
        if meta.len() > MAX_SCRIPT_BYTES {
            return Err(ScriptError::in_file(&file, format!("cannot read domain script: {} bytes is more than the {MAX_SCRIPT_BYTES} accepted", meta.len())));
        }
        let src = std::fs::read_to_string(path)
            .map_err(|e| ScriptError::in_file(&file, format!("cannot read domain script: {e}")))?;
        // A bare file name's folder is the working directory.
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
        Self::load_text(&src, &file, &dir, legacy)
    }

    /// Loads a domain from text; `file` names it in errors; imports resolve in
    /// `dir`. A variant (`extends(base)` first) runs its own declarations,
    /// then its base's script (found relative to `dir`) as if loaded itself.
    pub fn load_str(src: &str, file: &str, dir: &Path) -> Result<Domain, ScriptError> {
        Self::load_text(src, file, dir, false)
    }

    fn load_text(src: &str, file: &str, dir: &Path, legacy: bool) -> Result<Domain, ScriptError> {
        let _scripts = metatamp_script::DeadlineGuard::setup();
        let builder = Arc::new(Mutex::new(Builder::default()));
        let engine = domain_engine(dir, builder.clone());
        let ast = metatamp_script::compile_str(&engine, src, file)?;
        let mut scope = Scope::new();
        engine.run_ast_with_scope(&mut scope, &ast).map_err(|e| ScriptError::from_eval(&engine, &e, file))?;
        let extends = builder.lock().expect("builder lock").extends.clone();
        let Some((base, pos)) = extends else {
            return Self::finish(builder, engine, &scope, src, file, dir, file, src.as_bytes().to_vec(), legacy);
        };
        if ast.iter_functions().next().is_some() {
            return Err(ScriptError::at(file, pos, format!("a variant defines no functions (`fn ...`): they belong in its base domain `{base}`")));
        }
        let path = dir.join(&base);
        let text = std::fs::metadata(&path)
            .map_err(|e| e.to_string())
            .and_then(|m| if m.is_file() && m.len() <= MAX_SCRIPT_BYTES { Ok(()) } else { Err(format!("not a regular file of at most {MAX_SCRIPT_BYTES} bytes")) })
            .and_then(|()| std::fs::read_to_string(&path).map_err(|e| e.to_string()))
            .map_err(|e| ScriptError::at(file, pos, format!("extends: cannot read the base domain {}: {e}", path.display())))?;
        {
            let mut b = builder.lock().expect("builder lock");
            b.variant = false;
            b.base = true;
        }
        let bdir = path.parent().filter(|d| !d.as_os_str().is_empty()).map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
        let bfile = path.display().to_string();
        let bengine = domain_engine(&bdir, builder.clone());
        let bast = metatamp_script::compile_str(&bengine, &text, &bfile)?;
        let mut bscope = Scope::new();
        bengine.run_ast_with_scope(&mut bscope, &bast).map_err(|e| ScriptError::from_eval(&bengine, &e, &bfile))?;
        let hashed = [src.as_bytes(), &[0], text.as_bytes()].concat();
        Self::finish(builder, bengine, &bscope, &text, &bfile, &bdir, file, hashed, legacy)
    }

    /// The rest of loading, once the top level has run: the script compiled
    /// again with its `const`s in scope, the declarations taken and checked.
    /// `given`: the file loaded (a variant's own); `hashed`: the text the
    /// source hash covers (the declared robot's URDF is added to it).
    #[allow(clippy::too_many_arguments)]
    fn finish(builder: Arc<Mutex<Builder>>, engine: Engine, scope: &Scope, src: &str, file: &str, dir: &Path, given: &str, mut hashed: Vec<u8>, legacy: bool) -> Result<Domain, ScriptError> {
        // rhai functions cannot see top-level variables. Top-level `const`s are
        // made visible inside functions by compiling once more with them in the
        // scope, so that the optimiser inlines them (a documented domain rule).
        let mut consts = Scope::new();
        for (name, is_const, value) in scope.iter_raw() {
            if is_const {
                consts.push_constant_dynamic(name.to_string(), value.clone());
            }
        }
        let mut ast = engine.compile_with_scope(&consts, src).map_err(|e| ScriptError::from_parse(&e, file))?;
        ast.set_source(file);
        // The builder stays sealed: a declaration called later, from a
        // function at planning time, is an error, not a silent no-op.
        let mut b = std::mem::replace(&mut *builder.lock().expect("builder lock"), Builder { sealed: true, ..Builder::default() });
        if legacy && b.tables.is_empty() {
            b.tables = metatamp_world::scene::Scene::tabletop(Vec::new()).tables.iter().map(TableDecl::from_table).collect();
        }
        let floor_z = b.floor_z();
        let name = b.name.ok_or_else(|| ScriptError::in_file(file, "the script never calls `domain(\"name\")`"))?;
        if let Some(r) = &b.robot {
            // The robot is part of the domain: a changed URDF is a changed domain.
            hashed.push(0);
            hashed.extend(std::fs::read(&r.spec.urdf).unwrap_or_default());
        }
        let domain = Domain {
            name,
            file: file.to_string(),
            loaded_from: given.to_string(),
            dir: dir.to_path_buf(),
            source_hash: fnv1a(&hashed),
            types: b.types,
            constants: b.constants,
            predicates: b.predicates,
            operators: b.operators,
            tasks: b.tasks,
            tables: b.tables,
            bodies: b.bodies,
            regions: b.regions,
            floor_z,
            infeasibility: b.infeasibility.as_ref().map(|(n, _)| n.clone()),
            robot: b.robot,
            engine: Arc::new(engine),
            ast: Arc::new(ast),
        };
        domain.check()?;
        if let Some((name, pos)) = &b.infeasibility {
            domain.check_infeasibility(name, *pos)?;
        }
        Ok(domain)
    }

    /// `infeasibility(name)` names a declared predicate over two objects.
    fn check_infeasibility(&self, name: &str, pos: Position) -> Result<(), ScriptError> {
        let Some(p) = self.predicate(name) else {
            let declared = self.predicates.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", ");
            return Err(self.err(pos, format!("infeasibility: unknown predicate `{name}` (declared: {declared}); declare it with `predicate(\"{name}\", [\"object\", \"object\"], \"\")`")));
        };
        if p.arg_types.len() != 2 {
            return Err(self.err(pos, format!("infeasibility: predicate `{name}` takes {} arguments; the infeasibility fluent takes two, (blocker, target)", p.arg_types.len())));
        }
        if p.loss_fn.is_some() {
            return Err(self.err(pos, format!("infeasibility: predicate `{name}` has a loss; the infeasibility fluent is added by the search, never an operator's effect to learn")));
        }
        Ok(())
    }

    fn err(&self, pos: Position, msg: impl Into<String>) -> ScriptError {
        ScriptError::at(&self.file, pos, msg)
    }

    /// Every name refers to something declared, with the right arity.
    fn check(&self) -> Result<(), ScriptError> {
        let fns: HashMap<String, Vec<usize>> = self.ast.iter_functions().fold(HashMap::new(), |mut m, f| {
            m.entry(f.name.to_string()).or_default().push(f.params.len());
            m
        });
        let has_fn = |name: &str, arity: usize| fns.get(name).is_some_and(|a| a.contains(&arity));
        let describe_fn = |name: &str, arity: usize| -> String {
            match fns.get(name) {
                None => format!("function `{name}` is not defined in the script"),
                Some(a) => format!("function `{name}` takes {:?} parameters but must take {arity}", a),
            }
        };
        for (name, arity, doc) in REQUIRED_FUNCTIONS {
            if !has_fn(name, *arity) {
                return Err(ScriptError::in_file(&self.file, format!("{}; every domain defines `{doc}`", describe_fn(name, *arity))));
            }
        }
        if self.operators.is_empty() {
            return Err(ScriptError::in_file(&self.file, "the domain declares no operators"));
        }
        for p in &self.predicates {
            if let Some(l) = &p.loss_fn
                && !has_fn(l, 3) {
                    return Err(self.err(p.pos, format!("predicate `{}`: loss {} (a loss is `fn {l}(theta, state, args)`)", p.name, describe_fn(l, 3))));
                }
        }
        for op in &self.operators {
            let vars: Vec<&str> = op.args.iter().map(|(v, _)| v.as_str()).collect();
            let lits = op.pre.iter().map(|l| ("pre", l)).chain(op.add.iter().map(|l| ("add", l))).chain(op.del.iter().map(|l| ("del", l)));
            for (part, lit) in lits {
                let (atom, bound): (&LiftedAtom, Option<(&str, &str)>) = match lit {
                    LiftedLiteral::Pos(a) => (a, None),
                    LiftedLiteral::Neg(a) => {
                        if part != "pre" {
                            return Err(self.err(op.pos, format!("operator `{}`: `not` is only allowed in `pre`; list deleted fluents in `del`", op.name)));
                        }
                        (a, None)
                    }
                    LiftedLiteral::Forall { var, ty, atom, negated } => {
                        if !self.types.iter().any(|(t, _)| t == ty) {
                            return Err(self.err(op.pos, format!("operator `{}`, `{part}`: type `{ty}` in `forall` is not declared", op.name)));
                        }
                        if part == "pre" && !negated {
                            return Err(self.err(op.pos, format!("operator `{}`: only `forall ?x: t. not P(..)` is supported in `pre`", op.name)));
                        }
                        if part != "pre" && *negated {
                            return Err(self.err(op.pos, format!("operator `{}`: write effects without `not` (deleted fluents go in `del`)", op.name)));
                        }
                        (atom, Some((var.as_str(), ty.as_str())))
                    }
                };
                let Some(pred) = self.predicates.iter().find(|p| p.name == atom.predicate) else {
                    return Err(self.err(
                        op.pos,
                        format!(
                            "operator `{}`, `{part}`: unknown predicate `{}` (declared: {})",
                            op.name,
                            atom.predicate,
                            self.predicates.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", ")
                        ),
                    ));
                };
                if pred.arg_types.len() != atom.args.len() {
                    return Err(self.err(
                        op.pos,
                        format!("operator `{}`, `{part}`: `{}` has {} arguments but predicate `{}` takes {}", op.name, atom, atom.args.len(), pred.name, pred.arg_types.len()),
                    ));
                }
                for t in &atom.args {
                    match t {
                        Term::Var(v) => {
                            if !vars.contains(&v.as_str()) && bound.map(|b| b.0) != Some(v.as_str()) {
                                return Err(self.err(op.pos, format!("operator `{}`, `{part}`: variable `?{v}` in `{atom}` is not an argument of the operator", op.name)));
                            }
                        }
                        Term::Const(c) => {
                            if !self.constants.iter().any(|(n, _)| n == c) {
                                return Err(self.err(op.pos, format!("operator `{}`, `{part}`: `{c}` in `{atom}` is neither a variable (`?{c}`) nor a declared constant", op.name)));
                            }
                        }
                    }
                }
            }
            if !has_fn(&op.apply_fn, 3) {
                return Err(self.err(op.pos, format!("operator `{}`: apply {} (`fn {}(world, args, theta)`)", op.name, describe_fn(&op.apply_fn, 3), op.apply_fn)));
            }
            for s in &op.specializers {
                if !has_fn(s, 3) {
                    return Err(self.err(op.pos, format!("operator `{}`: specializer {} (`fn {s}(state, args, step)`)", op.name, describe_fn(s, 3))));
                }
            }
            for b in &op.learned_base {
                if !has_fn(b, 3) {
                    return Err(self.err(op.pos, format!("operator `{}`: learned.base {} (`fn {b}(state, args, step)`)", op.name, describe_fn(b, 3))));
                }
            }
            if let Some(r) = &op.learned_route
                && !has_fn(&r.function, 2) {
                    return Err(self.err(op.pos, format!("operator `{}`: learned.route {} (`fn {}(state, args)`)", op.name, describe_fn(&r.function, 2), r.function)));
                }
            if let Some(s) = &op.sampler
                && !has_fn(s, 3) {
                    return Err(self.err(op.pos, format!("operator `{}`: sampler {} (`fn {s}(state, args, rng)`)", op.name, describe_fn(s, 3))));
                }
        }
        if self.tables.is_empty() {
            return Err(ScriptError::in_file(
                &self.file,
                "the domain declares no table: objects stand on tables, declare each with `table(\"name\", #{ x, y, z, half_x, half_y })` (its name a constant)",
            ));
        }
        let movable = metatamp_symbolic::model::ROOT_TYPE;
        for t in &self.tables {
            match self.constants.iter().find(|(n, _)| *n == t.name) {
                None => {
                    return Err(self.err(t.pos, format!("table `{}`: no constant of that name; declare it with `constant(\"{}\", \"<type>\")`", t.name, t.name)));
                }
                Some((_, ty)) if ty == movable => {
                    return Err(self.err(t.pos, format!("table `{}`: the constant `{}` has type `{movable}`, the type of the movable objects; give tables a type of their own (`object_type(\"table\")`)", t.name, t.name)));
                }
                Some(_) => {}
            }
        }
        // Every constant of a type some table has is a table: the scene holds
        // exactly the declared tables, so `OnTable(o, c)` must mean one.
        let table_types: Vec<&str> = self.tables.iter().filter_map(|t| self.constants.iter().find(|(n, _)| *n == t.name)).map(|(_, ty)| ty.as_str()).collect();
        for (c, ty) in &self.constants {
            if table_types.contains(&ty.as_str()) && !self.tables.iter().any(|t| t.name == *c) {
                return Err(self.err(
                    self.tables[0].pos,
                    format!("the constant `{c}` has type `{ty}`, as declared tables do, but is not declared as a table: declare it with `table(\"{c}\", #{{ .. }})` (the scene holds exactly the declared tables)"),
                ));
            }
        }
        if !self.tasks.iter().any(|t| t.split == TaskRole::Eval) {
            return Err(ScriptError::in_file(&self.file, "the domain declares no evaluation task (`task(name, \"eval\", spec)`)"));
        }
        Ok(())
    }

    /// Is type `ty` `ancestor` or declared below it?
    pub fn is_subtype(&self, ty: &str, ancestor: &str) -> bool {
        let mut t = Some(ty.to_string());
        for _ in 0..=self.types.len() {
            match t {
                Some(ref n) if n == ancestor => return true,
                Some(ref n) => t = self.types.iter().find(|(x, _)| x == n).and_then(|(_, p)| p.clone()),
                None => return false,
            }
        }
        false
    }

    /// The scene of a problem with these objects: the declared robot (the
    /// bundled iiwa14 if none), tables and fixed bodies.
    pub fn scene(&self, objects: Vec<metatamp_world::scene::SceneObject>) -> metatamp_world::scene::Scene {
        use metatamp_world::scene::Scene;
        let mut scene = Scene::with_bodies(
            self.tables.iter().map(TableDecl::table).collect(),
            self.bodies.iter().map(|b| b.body.clone()).collect(),
            objects,
        );
        scene.floor_z = self.floor_z;
        if let Some(r) = &self.robot {
            scene.robot = r.robot.clone();
        }
        scene
    }

    /// The names of operator `name`'s continuous parameters θ, in order (empty
    /// for an unknown operator): what `plan` and the viewer label θ with.
    pub fn param_names(&self, name: &str) -> &[String] {
        self.operator(name).map_or(&[], |(_, o)| o.params.names.as_slice())
    }

    pub fn operator(&self, name: &str) -> Option<(usize, &OperatorDecl)> {
        self.operators.iter().enumerate().find(|(_, o)| o.name == name)
    }

    pub fn predicate(&self, name: &str) -> Option<&PredicateDecl> {
        self.predicates.iter().find(|p| p.name == name)
    }

    pub fn task(&self, name: &str) -> Result<&TaskDecl, String> {
        self.tasks.iter().find(|t| t.name == name).ok_or_else(|| {
            format!(
                "domain `{}` has no task `{name}`; its tasks are: {}",
                self.name,
                self.tasks.iter().map(|t| format!("{} ({:?})", t.name, t.split).to_lowercase()).collect::<Vec<_>>().join(", ")
            )
        })
    }

    pub fn tasks_of(&self, split: TaskRole) -> impl Iterator<Item = &TaskDecl> {
        self.tasks.iter().filter(move |t| t.split == split)
    }

    /// Calls a script function without re-running the script's top level.
    /// Runs operator `a`'s `apply(world, args, θ)` on a copy of `state`:
    /// whether the step is kinematically possible, the resulting state, and
    /// what `apply` did. The one place rhai values are made for `apply`.
    pub fn apply(
        &self,
        a: usize,
        state: &crate::script_api::StateView,
        args: &[String],
        theta: &[f64],
        mode: crate::script_api::MoveMode,
    ) -> Result<(bool, crate::script_api::StateView, crate::script_api::ApplyRecord), ScriptError> {
        use crate::script_api::{ApplyRecord, ScriptWorld, WorldEdit};
        let op = &self.operators[a];
        let world = ScriptWorld(Arc::new(Mutex::new(WorldEdit { view: state.clone(), mode, record: ApplyRecord::default() })));
        let ok = self.call::<bool>(&op.apply_fn, (world.clone(), args_array(args), theta_array(theta)))?;
        // Invariant: the script finished, nobody else holds the lock.
        let e = world.0.lock().expect("world lock");
        Ok((ok, e.view.clone(), e.record.clone()))
    }

    /// `L_p(θ, state, args)` of predicate `pred` (`None`: the predicate has
    /// no loss, so it holds by definition).
    pub fn effect_loss(&self, pred: &str, args: &[String], state: &crate::script_api::StateView, theta: &[f64]) -> Result<Option<f64>, ScriptError> {
        Ok(self.effect_loss_grad(pred, args, state, theta)?.map(|(v, _)| v))
    }

    /// [`Self::effect_loss`] with its exact gradient in θ.
    pub fn effect_loss_grad(&self, pred: &str, args: &[String], state: &crate::script_api::StateView, theta: &[f64]) -> Result<Option<(f64, Vec<f64>)>, ScriptError> {
        let Some(p) = self.predicate(pred) else { return Ok(None) };
        let Some(loss) = &p.loss_fn else { return Ok(None) };
        let s = crate::script_api::ScriptState(Arc::new(state.clone()));
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Script);
        metatamp_script::eval_loss(&self.engine, &self.ast, loss, (s, args_array(args)), theta).map(Some)
    }

    /// The route group of a step of operator `a` (`learned.route`, called at
    /// the step's state): `None` when the operator has no route. A value that
    /// is not one of `learned.groups` is an error at the function.
    pub fn learned_group(&self, a: usize, state: &crate::script_api::StateView, args: &[String]) -> Result<Option<usize>, ScriptError> {
        let Some(r) = &self.operators[a].learned_route else { return Ok(None) };
        let s = crate::script_api::ScriptState(Arc::new(state.clone()));
        let v: Dynamic = self.call(&r.function, (s, args_array(args)))?;
        let at = |message: String| ScriptError::at(&self.file, metatamp_script::fn_position(&self.ast, &r.function, 2).unwrap_or(Position::NONE), message);
        let name = v.into_immutable_string().map_err(|found| at(format!("`{}` must return a string, one of {:?}; got a {found}", r.function, r.groups)))?;
        r.groups.iter().position(|g| g.as_str() == name.as_str()).map(Some).ok_or_else(|| {
            at(format!("`{}` returned \"{name}\" for operator `{}` with arguments {args:?}; `learned.groups` is {:?}", r.function, self.operators[a].name, r.groups))
        })
    }

    /// θ from the script function `f(state, args, x)` (a specializer with
    /// `x` the step index, a sampler with `x` its RNG, a learned base).
    pub fn theta_fn(&self, a: usize, f: &str, state: &crate::script_api::StateView, args: &[String], x: Dynamic) -> Result<Vec<f64>, ScriptError> {
        let s = crate::script_api::ScriptState(Arc::new(state.clone()));
        let v: Dynamic = self.call(f, (s, args_array(args), x))?;
        crate::problem::theta_from_dynamic(self, f, v, self.operators[a].params.dim())
    }

    /// The numbers script function `fn_name` (taking `arity` parameters)
    /// returned, e.g. θ from a specializer or sampler, or the features: an
    /// array of finite numbers, `dim` long when given (`why` says why, e.g.
    /// "the operator has 5 parameters"). Integers are read as floats (θ and
    /// features are values, not slopes; a loss's integer is refused by
    /// `metatamp_script::eval_loss`). An error is at the function's
    /// `file:line:col`.
    pub fn numbers_returned(&self, fn_name: &str, arity: usize, v: Dynamic, dim: Option<usize>, why: &str) -> Result<Vec<f64>, ScriptError> {
        let at = |message: String| ScriptError::at(&self.file, metatamp_script::fn_position(&self.ast, fn_name, arity).unwrap_or(Position::NONE), message);
        // (the type's name first: `try_cast` consumes the value, and a copy
        // of every θ and feature array would cost an allocation per call)
        let type_name = v.type_name();
        let Some(arr) = v.try_cast::<Array>() else {
            let n = dim.map_or(String::new(), |d| format!("{d} "));
            return Err(at(format!("`{fn_name}` must return an array of {n}numbers, got a {type_name}")));
        };
        if dim.is_some_and(|d| d != arr.len()) {
            return Err(at(format!("`{fn_name}` returned {} values; {why}", arr.len())));
        }
        arr.iter()
            .enumerate()
            .map(|(i, x)| match number(x) {
                Some(f) if f.is_finite() => Ok(f),
                Some(f) => Err(at(format!("`{fn_name}` returned the non-finite value {f} (value {i})"))),
                None => Err(at(format!("`{fn_name}` returned a {} where a number was expected (value {i})", x.type_name()))),
            })
            .collect()
    }

    pub fn call<T: rhai::Variant + Clone>(&self, name: &str, args: impl rhai::FuncArgs) -> Result<T, ScriptError> {
        let _phase = metatamp_world::profile::enter(metatamp_world::profile::Phase::Script);
        let mut scope = Scope::new();
        self.engine
            .call_fn_with_options::<T>(CallFnOptions::new().eval_ast(false).rewind_scope(true), &mut scope, &self.ast, name, args)
            .map_err(|e| ScriptError::from_eval(&self.engine, &e, &self.file))
    }
}

/// Step arguments as script values.
pub fn args_array(args: &[String]) -> Array {
    args.iter().map(|a| Dynamic::from(a.clone())).collect()
}

/// θ as a script array of floats.
pub fn theta_array(theta: &[f64]) -> Array {
    theta.iter().map(|x| Dynamic::from_float(*x)).collect()
}

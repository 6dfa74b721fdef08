//! Problem instances drawn from a task: the script's `initial_state` arranges
//! objects on the start table, `initial_facts` and `goal_facts` say what holds
//! and what must hold. Same (task, n, seed), same problem.

use std::collections::HashMap;
use std::sync::Arc;

use rhai::{Array, Dynamic, INT, Map};
use serde::Serialize;

use metatamp_script::ScriptError;
use metatamp_world::scene::{ObjectKind, Scene, SceneObject, WorldState};

use crate::atoms::{GroundAtom, parse_ground};
use crate::domain::Domain;
use crate::script_api::{ScriptRng, ScriptState, StateView};

/// One TAMP problem `(I, G)`.
#[derive(Clone)]
pub struct Problem {
    pub task: String,
    pub n_objects: usize,
    pub seed: u64,
    pub scene: Arc<Scene>,
    /// Object name → index into `scene.objects`.
    pub names: Arc<HashMap<String, usize>>,
    pub init: WorldState,
    pub init_facts: Vec<GroundAtom>,
    pub goal: Vec<GroundAtom>,
    /// Per object, the table (index into `scene.tables`) it starts on: the
    /// objects the search blames for a blocked motion are those still there.
    pub start_tables: Vec<usize>,
    /// The table the engine's statistics call the goal: `goal` when the
    /// domain declares no tables, else the first table the goal facts name.
    pub goal_table: Option<usize>,
}

/// A short description for reports.
#[derive(Debug, Clone, Serialize)]
pub struct ProblemId {
    pub task: String,
    pub n_objects: usize,
    pub seed: u64,
}

impl Problem {
    pub fn id(&self) -> ProblemId {
        ProblemId { task: self.task.clone(), n_objects: self.n_objects, seed: self.seed }
    }

    /// Objects of the symbolic problem: the scene objects (type from the script,
    /// default `object`) and the domain's constants.
    pub fn symbolic_objects(&self, domain: &Domain) -> Vec<(String, String)> {
        let mut v: Vec<(String, String)> = self.scene.objects.iter().map(|o| (o.name.clone(), "object".to_string())).collect();
        v.extend(domain.constants.iter().cloned());
        v
    }

    /// Is object `o` resting, in `ws`, on the table it started on?
    pub fn on_start_table(&self, ws: &WorldState, o: usize) -> bool {
        let Some(&t) = self.start_tables.get(o) else { return false };
        crate::script_api::objects_on(&self.scene, ws, &self.scene.tables[t].name).any(|i| i == o)
    }

    pub fn view(&self) -> StateView {
        StateView::new(self.scene.clone(), self.names.clone(), self.init.clone(), None)
    }
}

fn get_f(m: &Map, k: &str) -> Option<f64> {
    let v = m.get(k)?;
    v.as_float().ok().or_else(|| v.as_int().ok().map(|i| i as f64))
}

/// One object of `initial_state`'s answer: name, kind, where (x, y, the
/// optional bottom height z) and the optional table it starts on.
struct Placed {
    name: String,
    kind: ObjectKind,
    x: f64,
    y: f64,
    z: Option<f64>,
    yaw: Option<f64>,
    on: Option<String>,
}

fn kind_from_map(m: &Map, dir: &std::path::Path) -> Result<Placed, String> {
    let name = m.get("name").and_then(|v| v.clone().into_immutable_string().ok()).ok_or("each object needs a `name` string")?;
    let kind = m.get("kind").and_then(|v| v.clone().into_immutable_string().ok()).ok_or_else(|| format!("object `{name}`: needs a `kind` string"))?;
    let need = |k: &str| get_f(m, k).ok_or_else(|| format!("object `{name}`: needs a number `{k}`"));
    let (x, y) = (need("x")?, need("y")?);
    // An optional field that, when given, must be a finite number.
    let optional = |k: &str, what: &str| match m.get(k) {
        None => Ok(None),
        Some(_) => get_f(m, k).filter(|v| v.is_finite()).map(Some).ok_or_else(|| format!("object `{name}`: `{k}` ({what}) must be a finite number")),
    };
    let z = optional("z", "its bottom's height, m")?;
    let yaw = optional("yaw", "its turn about +Z, rad")?;
    let on = match m.get("on") {
        None => None,
        Some(v) => Some(v.clone().into_immutable_string().map_err(|_| format!("object `{name}`: `on` must be a table name (string)"))?.to_string()),
    };
    let kind = match kind.as_str() {
        "cylinder" => ObjectKind::Cylinder { radius: need("radius")?, height: need("height")? },
        "bowl" => ObjectKind::Bowl { radius: need("radius")?, height: need("height")?, thickness: get_f(m, "thickness").unwrap_or(0.006) },
        // A vase of body radius r and total height h: body 60% of the height,
        // a neck of 0.9 r for 30%, a lip flush with the body for the last 10%,
        // 5 mm walls. (A narrower neck would not let the inner finger of the
        // fixed 6 cm gripper in: a lip grasp straddles the wall.)
        "vase" => {
            let (r, h) = (need("radius")?, need("height")?);
            ObjectKind::Vase {
                body_radius: r,
                body_height: 0.6 * h,
                neck_radius: 0.9 * r,
                neck_height: 0.3 * h,
                lip_radius: r,
                lip_height: 0.1 * h,
                thickness: get_f(m, "thickness").unwrap_or(0.005),
            }
        }
        "box" => ObjectKind::Box { half_x: need("half_x")?, half_y: need("half_y")?, height: need("height")? },
        "mesh" => {
            let file = m.get("file").and_then(|v| v.clone().into_immutable_string().ok()).ok_or_else(|| format!("object `{name}`: a mesh needs `file` (a .stl or .obj path)"))?;
            let scale = get_f(m, "scale").unwrap_or(1.0);
            if !(scale.is_finite() && scale > 0.0) {
                return Err(format!("object `{name}`: `scale` must be positive, got {scale}"));
            }
            let found = crate::domain::resolve_asset_path(&format!("object `{name}`: mesh file"), &file, dir)?;
            ObjectKind::mesh(found.clone(), scale, &mesh_points(&found, scale).map_err(|e| format!("object `{name}`: {e}"))?)
        }
        other => return Err(format!("object `{name}`: unknown kind `{other}` (cylinder, bowl, vase, box, mesh)")),
    };
    kind.validate(&name).map_err(|e| e.to_string())?;
    Ok(Placed { name: name.to_string(), kind, x, y, z, yaw, on })
}

/// The hull vertices of a mesh object's file at `scale`, read once per
/// process (problems are drawn thousands of times).
fn mesh_points(path: &std::path::Path, scale: f64) -> Result<Vec<metatamp_world::geometry::Pt3>, String> {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    type Cache = Mutex<HashMap<(std::path::PathBuf, u64), Vec<metatamp_world::geometry::Pt3>>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = (path.to_path_buf(), scale.to_bits());
    if let Some(p) = CACHE.get_or_init(Default::default).lock().expect("mesh cache").get(&key) {
        return Ok(p.clone());
    }
    let v = metatamp_world::geometry::Vec3::new(scale, scale, scale);
    let mesh = metatamp_world::geometry::mesh::read_mesh(path, v).map_err(|e| e.to_string())?;
    let whole = metatamp_world::robot::urdf::MeshCollision::ConvexHull;
    let metatamp_world::geometry::Shape::ConvexHull { points } =
        metatamp_world::robot::urdf::mesh_collision_shape(mesh, whole).map_err(|e| format!("mesh {} cannot be made convex: {e}", path.display()))?
    else {
        return Err(format!("mesh {}: its collision shape is not one hull", path.display()));
    };
    CACHE.get_or_init(Default::default).lock().expect("mesh cache").insert(key, points.clone());
    Ok(points)
}

/// How far (m) an object's declared bottom `z` may be from the top it rests
/// on; it is then put exactly on that top.
pub const REST_TOLERANCE: f64 = 1e-3;

fn facts(domain: &Domain, fn_name: &str, objs: &Array) -> Result<Vec<GroundAtom>, ScriptError> {
    let v: Array = domain.call(fn_name, (objs.clone(),))?;
    v.into_iter()
        .map(|f| {
            let s = f
                .into_immutable_string()
                .map_err(|t| ScriptError::in_file(&domain.file, format!("`{fn_name}` must return fluent strings, found a {t}")))?;
            let a = parse_ground(&s).map_err(|e| ScriptError::in_file(&domain.file, format!("`{fn_name}`: {e}")))?;
            let Some(p) = domain.predicate(&a.predicate) else {
                return Err(ScriptError::in_file(&domain.file, format!("`{fn_name}` returned `{a}`: unknown predicate `{}`", a.predicate)));
            };
            if p.arg_types.len() != a.args.len() {
                return Err(ScriptError::in_file(
                    &domain.file,
                    format!("`{fn_name}` returned `{a}`: `{}` takes {} arguments", p.name, p.arg_types.len()),
                ));
            }
            Ok(a)
        })
        .collect()
}

/// Draws a problem of `task` with `n` objects. The script's sampler is
/// retried with derived seeds when an arrangement overlaps.
/// The most objects a generated problem may have: the networks' inputs grow
/// with it, and no tabletop holds more.
pub const MAX_OBJECTS: usize = 64;

/// `n` objects for a generated problem: 1 to [`MAX_OBJECTS`].
pub fn check_object_count(n: usize) -> Result<(), String> {
    if (1..=MAX_OBJECTS).contains(&n) {
        Ok(())
    } else {
        Err(format!("{n} objects: a problem has 1 to {MAX_OBJECTS} objects"))
    }
}

pub fn generate(domain: &Domain, task: &str, n: usize, seed: u64) -> Result<Problem, ScriptError> {
    check_object_count(n).map_err(|e| ScriptError::in_file(&domain.file, e))?;
    let _scripts = metatamp_script::DeadlineGuard::setup();
    let t = domain.task(task).map_err(|e| ScriptError::in_file(&domain.file, e))?;
    let empty = Arc::new(domain.scene(Vec::new()));
    let empty_view = StateView::new(empty.clone(), Arc::new(HashMap::new()), WorldState { q: empty.robot.home(), object_poses: vec![], held: None }, None);
    let mut last_err = String::new();
    for attempt in 0..20u64 {
        let rng = ScriptRng::new(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(attempt));
        let objs: Array = domain.call("initial_state", (t.spec.clone(), n as INT, rng, ScriptState(Arc::new(empty_view.clone()))))?;
        let mut placed: Vec<Placed> = Vec::with_capacity(objs.len());
        for o in &objs {
            let m = o.clone().try_cast::<Map>().ok_or_else(|| {
                ScriptError::in_file(&domain.file, format!("`initial_state` must return an array of maps, found a {}", o.type_name()))
            })?;
            let p = kind_from_map(&m, &domain.dir).map_err(|e| ScriptError::in_file(&domain.file, format!("`initial_state`: {e}")))?;
            if placed.iter().any(|s| s.name == p.name) {
                return Err(ScriptError::in_file(&domain.file, format!("`initial_state`: two objects are named `{}`", p.name)));
            }
            placed.push(p);
        }
        let scene = domain.scene(placed.iter().map(|p| SceneObject { name: p.name.clone(), kind: p.kind.clone() }).collect());
        // Each object rests on a table: the one `on` names, else the highest
        // declared top over its centre. With `z` (its bottom's height), it
        // rests at that height: on that table's top, or on the top of an
        // object listed before it (stacking), each within REST_TOLERANCE.
        let err = |m: String| ScriptError::in_file(&domain.file, format!("`initial_state`: {m}"));
        let mut start_tables = Vec::with_capacity(placed.len());
        let mut bottoms: Vec<f64> = Vec::with_capacity(placed.len());
        for (i, o) in placed.iter().enumerate() {
            let (name, x, y) = (&o.name, o.x, o.y);
            let p = metatamp_world::geometry::Pt3::new(x, y, 0.0);
            let t = match &o.on {
                Some(t) => {
                    let k = scene.table_index(t).ok_or_else(|| {
                        let known: Vec<&str> = scene.tables.iter().map(|t| t.name.as_str()).collect();
                        err(format!("object `{name}` is `on` `{t}`, which is not a table (tables: {})", known.join(", ")))
                    })?;
                    if !scene.tables[k].contains_footprint(&p, 0.0) {
                        return Err(err(format!("object `{name}` at ({x:.3}, {y:.3}) is not over table `{t}`")));
                    }
                    k
                }
                None => scene
                    .tables
                    .iter()
                    .enumerate()
                    .filter(|(_, t)| t.contains_footprint(&p, 0.0))
                    .filter(|(_, t)| o.z.is_none_or(|z| t.pose.translation.vector.z <= z + REST_TOLERANCE))
                    .max_by(|a, b| a.1.pose.translation.vector.z.total_cmp(&b.1.pose.translation.vector.z))
                    .map(|(k, _)| k)
                    .ok_or_else(|| err(format!("object `{name}` at ({x:.3}, {y:.3}) is over no table; say which with `on: \"table\"`")))?,
            };
            let top = scene.tables[t].pose.translation.vector.z;
            let (table, bottom) = match o.z {
                None => (t, top),
                Some(z) if (z - top).abs() <= REST_TOLERANCE => (t, top),
                Some(z) => {
                    // On an object listed before it, over its centre.
                    let below = (0..i).find(|&j| {
                        let r = placed[j].kind.footprint_radius();
                        (placed[j].x - x).hypot(placed[j].y - y) <= r && (bottoms[j] + placed[j].kind.height() - z).abs() <= REST_TOLERANCE
                    });
                    match below {
                        Some(j) => (start_tables[j], bottoms[j] + placed[j].kind.height()),
                        None => {
                            return Err(err(format!(
                                "object `{name}` at z = {z:.4} rests on nothing: table `{}`'s top is at z = {top:.4}, and no object listed before it has its top there under ({x:.3}, {y:.3})",
                                scene.tables[t].name
                            )));
                        }
                    }
                }
            };
            start_tables.push(table);
            bottoms.push(bottom);
        }
        // Footprints at the same height must not overlap (the script should
        // ensure it; check natively): an object stacked on another does not
        // overlap it.
        let mut overlap = None;
        for i in 0..placed.len() {
            for j in i + 1..placed.len() {
                let (a, b) = (&placed[i], &placed[j]);
                let apart = bottoms[i] + a.kind.height() <= bottoms[j] + REST_TOLERANCE || bottoms[j] + b.kind.height() <= bottoms[i] + REST_TOLERANCE;
                if !apart && ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt() < a.kind.footprint_radius() + b.kind.footprint_radius() {
                    overlap = Some((i, j));
                }
            }
        }
        if let Some((i, j)) = overlap {
            last_err = format!("`{}` and `{}` overlap", placed[i].name, placed[j].name);
            continue;
        }
        let poses = placed
            .iter()
            .zip(&bottoms)
            .map(|(o, &z)| match o.yaw {
                None => metatamp_world::geometry::Iso3::translation(o.x, o.y, z),
                Some(yaw) => metatamp_world::geometry::Iso3::new(metatamp_world::geometry::Vec3::new(o.x, o.y, z), metatamp_world::geometry::Vec3::new(0.0, 0.0, yaw)),
            })
            .collect();
        let init = WorldState { q: scene.robot.home(), object_poses: poses, held: None };
        let names: HashMap<String, usize> = scene.objects.iter().enumerate().map(|(i, o)| (o.name.clone(), i)).collect();
        let init_facts = facts(domain, "initial_facts", &objs)?;
        let goal = facts(domain, "goal_facts", &objs)?;
        let goal_table = goal.iter().flat_map(|g| g.args.iter()).find_map(|a| scene.table_index(a));
        return Ok(Problem {
            task: task.to_string(),
            n_objects: n,
            seed,
            scene: Arc::new(scene),
            names: Arc::new(names),
            init,
            init_facts,
            goal,
            start_tables,
            goal_table,
        });
    }
    Err(ScriptError::in_file(&domain.file, format!("task `{task}`: could not draw a non-overlapping arrangement of {n} objects in 20 tries ({last_err})")))
}

/// Converts a value returned by a specializer or sampler into θ.
pub fn theta_from_dynamic(domain: &Domain, fn_name: &str, v: Dynamic, dim: usize) -> Result<Vec<f64>, ScriptError> {
    domain.numbers_returned(fn_name, 3, v, Some(dim), &format!("the operator has {dim} parameters"))
}

//! What domain scripts see of the world: `State` (read-only), `World` (what an
//! operator's `apply` function may change), `Rng` (seeded), and the pose
//! helpers on θ = [x, y, z, yaw, pitch].
//!
//! One place for the whole script API of these types (STYLE.md, rhai habit).
//! Everything here is called a handful of times per plan step, never inside a
//! collision check or a motion-planner step: scripts describe, native code
//! computes.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::{RngExt as _, SeedableRng};
use rhai::{Array, Dynamic, Engine, EvalAltResult, FLOAT, INT, Map, NativeCallContext};

use metatamp_script::{Dual, host_error};
use metatamp_world::SeededRng;
use metatamp_world::geometry::{Iso3, Vec3};
use metatamp_world::robot::IkOptions;
use metatamp_world::scene::{ObjectKind, Scene, WorldState};

type HostResult<T> = Result<T, Box<EvalAltResult>>;

/// Dimension of the pose parameters θ used by the native pose helpers.
pub const POSE_DIM: usize = 5;

/// θ = [x, y, z, yaw, pitch] → tool pose. The approach axis (tool +Z) is
/// (cos yaw cos pitch, sin yaw cos pitch, −sin pitch); the fingers close along
/// tool ±Y = (−sin yaw, cos yaw, 0), always horizontal.
pub fn pose_from_theta(th: &[f64]) -> Iso3 {
    let (yaw, pitch) = (th[3], th[4]);
    let z = Vector3::new(yaw.cos() * pitch.cos(), yaw.sin() * pitch.cos(), -pitch.sin());
    let y = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
    let x = y.cross(&z);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Iso3::from_parts(Vector3::new(th[0], th[1], th[2]).into(), UnitQuaternion::from_rotation_matrix(&rot))
}

/// Tool pose → θ (inverse of [`pose_from_theta`] for poses of that family;
/// for others, the closest θ by approach axis and finger axis).
pub fn theta_from_pose(p: &Iso3) -> [f64; POSE_DIM] {
    let r = p.rotation.to_rotation_matrix();
    let y = r.matrix().column(1);
    let z = r.matrix().column(2);
    let yaw = (-y[0]).atan2(y[1]);
    let horiz = z[0] * yaw.cos() + z[1] * yaw.sin();
    let pitch = (-z[2]).atan2(horiz);
    let t = p.translation.vector;
    [t.x, t.y, t.z, yaw, pitch]
}

/// Dual-number version of `pose_from_theta(θ) * local` for a point.
fn tool_point_dual(th: &[Dual], local: [f64; 3]) -> [Dual; 3] {
    let (cy, sy) = (th[3].cos(), th[3].sin());
    let (cp, sp) = (th[4].cos(), th[4].sin());
    // columns: x = y × z, y = (−sy, cy, 0), z = (cy cp, sy cp, −sp)
    let zc = [cy * cp, sy * cp, -sp];
    let yc = [-sy, cy, Dual::constant(0.0)];
    let xc = [yc[1] * zc[2] - yc[2] * zc[1], yc[2] * zc[0] - yc[0] * zc[2], yc[0] * zc[1] - yc[1] * zc[0]];
    let mut out = [th[0], th[1], th[2]];
    for i in 0..3 {
        out[i] = out[i] + xc[i] * local[0] + yc[i] * local[1] + zc[i] * local[2];
    }
    out
}

/// Everything a script may read about one world state.
#[derive(Clone)]
pub struct StateView {
    pub scene: Arc<Scene>,
    pub names: Arc<HashMap<String, usize>>,
    pub ws: WorldState,
    pub ee: Iso3,
    /// θ of the tool when the held object was grasped.
    pub grasp_theta: Option<[f64; POSE_DIM]>,
    /// The object the last step released, if that was the last thing the
    /// hand did: its grasp offset and grasp θ, so a loss scoring the release
    /// can still write the object's pose as a function of the place θ.
    pub released: Option<Released>,
}

/// See [`StateView::released`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Released {
    pub object: usize,
    /// The object's bottom centre in the tool frame while it was held.
    pub offset: [f64; 3],
    pub grasp_theta: [f64; POSE_DIM],
}

impl StateView {
    pub fn new(scene: Arc<Scene>, names: Arc<HashMap<String, usize>>, ws: WorldState, grasp_theta: Option<[f64; POSE_DIM]>) -> Self {
        let ee = scene.robot.ee_pose(&ws.q);
        Self { scene, names, ws, ee, grasp_theta, released: None }
    }

    fn object(&self, ctx: &NativeCallContext, name: &str) -> HostResult<usize> {
        self.names.get(name).copied().ok_or_else(|| {
            let mut known: Vec<&String> = self.names.keys().collect();
            known.sort();
            host_error(ctx, format!("no object named `{name}`; objects: {}", known.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")))
        })
    }

    pub fn object_pose(&self, i: usize) -> Iso3 {
        self.ws.object_pose(&self.scene.robot, i)
    }

    fn table(&self, ctx: &NativeCallContext, name: &str) -> HostResult<Map> {
        let t = self.scene.tables.iter().find(|t| t.name == name).ok_or_else(|| {
            host_error(ctx, format!("no table named `{name}`; tables: {}", self.scene.tables.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")))
        })?;
        let c = t.pose.translation.vector;
        let mut m = Map::new();
        m.insert("name".into(), Dynamic::from(t.name.clone()));
        m.insert("x".into(), Dynamic::from_float(c.x));
        m.insert("y".into(), Dynamic::from_float(c.y));
        m.insert("z".into(), Dynamic::from_float(c.z));
        m.insert("hx".into(), Dynamic::from_float(t.half_extents[0]));
        m.insert("hy".into(), Dynamic::from_float(t.half_extents[1]));
        // the table's local axes: local +x = (c, s), local +y = (-s, c)
        let x_axis = t.pose.rotation * Vec3::x();
        m.insert("c".into(), Dynamic::from_float(x_axis.x));
        m.insert("s".into(), Dynamic::from_float(x_axis.y));
        Ok(m)
    }

    /// Objects resting on table `name` (not held; bottom within 2 cm of the
    /// top; centre over the top).
    pub fn objects_on(&self, name: &str) -> Vec<usize> {
        objects_on(&self.scene, &self.ws, name).collect()
    }

    pub fn held_offset(&self) -> Option<[f64; 3]> {
        self.ws.held.map(|h| {
            let t = h.grasp.translation.vector;
            [t.x, t.y, t.z]
        })
    }
}

/// Objects resting on table `name` in `ws` (not held; bottom within 2 cm of
/// the top; centre over the top). No allocation.
pub fn objects_on<'a>(scene: &'a Scene, ws: &'a WorldState, name: &str) -> impl Iterator<Item = usize> + 'a {
    let table = scene.tables.iter().find(|t| t.name == name);
    (0..scene.objects.len()).filter(move |&i| {
        let Some(t) = table else { return false };
        if ws.held.map(|h| h.object) == Some(i) {
            return false;
        }
        let p = ws.object_poses[i].translation.vector;
        t.contains_footprint(&p.into(), 0.0) && (p.z - t.pose.translation.vector.z).abs() < 0.02
    })
}

fn arr3(v: Vec3) -> Array {
    vec![Dynamic::from_float(v.x), Dynamic::from_float(v.y), Dynamic::from_float(v.z)]
}

fn arr(v: &[f64]) -> Array {
    v.iter().map(|x| Dynamic::from_float(*x)).collect()
}

fn kind_dims(k: &ObjectKind) -> Map {
    let mut m = Map::new();
    let mut put = |k: &str, v: f64| {
        m.insert(k.into(), Dynamic::from_float(v));
    };
    match *k {
        ObjectKind::Cylinder { radius, height } => {
            put("radius", radius);
            put("height", height);
        }
        ObjectKind::Bowl { radius, height, thickness } => {
            put("radius", radius);
            put("height", height);
            put("thickness", thickness);
        }
        ObjectKind::Vase { body_radius, .. } => {
            put("radius", body_radius);
            put("height", k.height());
            put("thickness", k.lip_thickness().unwrap_or(0.0));
        }
        ObjectKind::Box { half_x, half_y, height } => {
            put("radius", k.footprint_radius());
            put("height", height);
            put("half_x", half_x);
            put("half_y", half_y);
        }
        ObjectKind::Mesh { scale, .. } => {
            put("radius", k.footprint_radius());
            put("height", k.height());
            put("scale", scale);
        }
    }
    m
}

/// A side grasp (the fingers around a standing object, approaching
/// horizontally), the native test behind `world.side_grasp_legal(o, rule)`:
/// the tool point within `offset` (m) of the object's axis, between `low`
/// and `high` times the object's height above its bottom, the approach
/// within `pitch` (rad) of horizontal. The thresholds are the domain's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideGrasp {
    pub offset: f64,
    pub low: f64,
    pub high: f64,
    pub pitch: f64,
}

impl SideGrasp {
    pub const FIELDS: [&'static str; 4] = ["offset", "low", "high", "pitch"];

    pub fn holds(&self, kind: &ObjectKind, object: &Iso3, tool: &Iso3) -> bool {
        let th = theta_from_pose(tool);
        let p = object.translation.vector;
        let off = ((th[0] - p.x).powi(2) + (th[1] - p.y).powi(2)).sqrt();
        let z = th[2] - p.z;
        let height = kind.height();
        off <= self.offset && z >= self.low * height && z <= self.high * height && th[4].abs() <= self.pitch
    }
}

/// A side grasp of a box, the native test behind `world.box_grasp_legal(o,
/// rule)`: a [`SideGrasp`] (`offset`, `low`, `high`, `pitch`) whose approach
/// is within `square` (rad) of one of the box's face normals, and whose
/// fingers, closing across the other pair of faces, open wider than the box
/// there (`gap`, m: the gripper's opening). `None` for an object that is not
/// a box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxGrasp {
    pub side: SideGrasp,
    pub square: f64,
    pub gap: f64,
}

impl BoxGrasp {
    pub const FIELDS: [&'static str; 6] = ["offset", "low", "high", "pitch", "square", "gap"];

    pub fn holds(&self, kind: &ObjectKind, object: &Iso3, tool: &Iso3) -> Option<bool> {
        let ObjectKind::Box { half_x, half_y, .. } = *kind else { return None };
        let th = theta_from_pose(tool);
        let (_, _, box_yaw) = object.rotation.euler_angles();
        // The approach's angle from the box's local x, folded into a quarter turn.
        let rel = (th[3] - box_yaw).rem_euclid(std::f64::consts::FRAC_PI_2);
        let off_face = rel.min(std::f64::consts::FRAC_PI_2 - rel);
        // Approaching along local x the fingers close across y, and vice versa.
        let along_x = (th[3] - box_yaw).cos().abs() >= (th[3] - box_yaw).sin().abs();
        let across = 2.0 * if along_x { half_y } else { half_x };
        Some(self.side.holds(kind, object, tool) && off_face <= self.square && across < self.gap)
    }
}

/// A lip grasp (from above, the fingers closing radially on the rim of a
/// bowl or vase), the native test behind `world.lip_grasp_legal(o, rule)`:
/// the tool point within `radial` (m) of the rim circle and `height` (m) of
/// the lip's height, pointing down within `pitch` (rad), the fingers radial
/// within `across` (|cos| of the angle between the hand's yaw and the
/// direction from the object's axis). `None` for an object without a lip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LipGrasp {
    pub radial: f64,
    pub height: f64,
    pub pitch: f64,
    pub across: f64,
}

impl LipGrasp {
    pub const FIELDS: [&'static str; 4] = ["radial", "height", "pitch", "across"];

    pub fn holds(&self, kind: &ObjectKind, object: &Iso3, tool: &Iso3) -> Option<bool> {
        let (r, lip) = (kind.lip_radius()?, kind.lip_height()?);
        let th = theta_from_pose(tool);
        let p = object.translation.vector;
        let off = ((th[0] - p.x).powi(2) + (th[1] - p.y).powi(2)).sqrt();
        let z = th[2] - p.z;
        let along = (th[1] - p.y).atan2(th[0] - p.x);
        Some(
            (off - r).abs() <= self.radial
                && (z - lip).abs() <= self.height
                && (th[4] - std::f64::consts::FRAC_PI_2).abs() <= self.pitch
                && (th[3] - along).cos().abs() <= self.across,
        )
    }
}

/// The number fields of a script map `spec`, in the order of `fields`
/// (`(name, required)`): a key not among them, a missing required field, or
/// a value that is not a finite number (at least `at_least`, when given) is
/// an error at the call, naming `what` and listing the fields after
/// `listed`; an absent optional field is NaN. Declarations (`table(...)`)
/// and the grasp rules read their maps with it.
pub(crate) fn number_fields<const N: usize>(ctx: &NativeCallContext, what: &str, spec: &Map, fields: [(&str, bool); N], listed: &str, at_least: Option<f64>) -> HostResult<[f64; N]> {
    let names = fields.iter().map(|(k, _)| *k).collect::<Vec<_>>().join(", ");
    if let Some(k) = spec.keys().find(|k| !fields.iter().any(|(f, _)| *f == k.as_str())) {
        return Err(host_error(ctx, format!("{what}: unknown field `{k}` ({listed} {names})")));
    }
    let mut out = [f64::NAN; N];
    for (slot, (k, required)) in out.iter_mut().zip(fields) {
        let Some(v) = spec.get(k) else {
            if required {
                return Err(host_error(ctx, format!("{what}: missing field `{k}` ({listed} {names})")));
            }
            continue;
        };
        let x = v.as_float().ok().or_else(|| v.as_int().ok().map(|i| i as f64));
        *slot = match x {
            Some(x) if x.is_finite() && at_least.is_none_or(|m| x >= m) => x,
            _ => return Err(host_error(ctx, format!("{what}: `{k}` must be a finite number{}, got {v}", at_least.map_or(String::new(), |m| format!(" ≥ {m}"))))),
        };
    }
    Ok(out)
}



/// Where released object `o` (at `pose`, the other objects at `ws`) comes to
/// rest: upright on the highest support under its bottom centre that is not
/// above it (1 cm of slack for an object released just into it), else on
/// the floor; its yaw is kept. Supports are the table tops and the tops of
/// the other objects (stacking): the disc of an object's footprint radius at
/// its height, a bowl's or vase's open top counting as flat.
pub fn drop_pose(scene: &Scene, ws: &WorldState, o: usize, pose: &Iso3) -> Iso3 {
    let p = pose.translation.vector;
    let tables = scene.tables.iter().filter(|t| t.contains_footprint(&p.into(), 0.0)).map(|t| t.pose.translation.vector.z);
    let objects = scene.objects.iter().enumerate().filter(|&(j, _)| j != o && ws.held.is_none_or(|h| h.object != j)).filter_map(|(j, obj)| {
        let q = ws.object_poses.get(j)?.translation.vector;
        let r = obj.kind.footprint_radius();
        ((p.x - q.x).powi(2) + (p.y - q.y).powi(2) <= r * r).then(|| q.z + obj.kind.height())
    });
    let top = tables.chain(objects).filter(|&z| p.z >= z - 0.01).fold(None, |m: Option<f64>, z| Some(m.map_or(z, |m| m.max(z))));
    let (_, _, yaw) = pose.rotation.euler_angles();
    Iso3::new(Vec3::new(p.x, p.y, top.unwrap_or(scene.floor_z)), Vec3::new(0.0, 0.0, yaw))
}

/// How `World.move_to` finds configurations.
#[derive(Clone)]
pub enum MoveMode {
    /// Solve IK, seeded from the current configuration, then random restarts;
    /// with `self_check`, restarts continue past a solution whose links
    /// collide with each other ([`IkSolver::solve_preferring`](metatamp_world::robot::IkSolver::solve_preferring)).
    Solve { ik: IkOptions, rng: Arc<Mutex<SeededRng>>, self_check: Option<Arc<Mutex<metatamp_world::collision::CollisionChecker>>> },
    /// Replay a recorded configuration (the validator): check that its tool
    /// pose matches θ instead of solving.
    Replay { q: Option<Vec<f64>>, tolerance: f64 },
}

/// What one `apply` call did.
#[derive(Debug, Clone, Default)]
pub struct ApplyRecord {
    /// The configuration `move_to` reached (None if no move or it failed).
    pub target_q: Option<Vec<f64>>,
    /// The first reason the step is impossible, in words.
    pub failure: Option<String>,
    pub attached: Option<usize>,
    pub released: Option<usize>,
}

pub struct WorldEdit {
    pub view: StateView,
    pub mode: MoveMode,
    pub record: ApplyRecord,
}

/// The script's handle on the world being changed by an `apply` function.
#[derive(Clone)]
pub struct ScriptWorld(pub Arc<Mutex<WorldEdit>>);

/// The world's current view, borrowed under its lock (no copy per query).
pub struct WorldView<'a>(std::sync::MutexGuard<'a, WorldEdit>);

impl std::ops::Deref for WorldView<'_> {
    type Target = StateView;
    fn deref(&self) -> &StateView {
        &self.0.view
    }
}

fn world_view(w: &ScriptWorld) -> WorldView<'_> {
    WorldView(w.0.lock().expect("world lock"))
}

fn state_view(s: &ScriptState) -> &StateView {
    &s.0
}

/// The script's read-only state.
#[derive(Clone)]
pub struct ScriptState(pub Arc<StateView>);

/// The script's seeded random number generator.
#[derive(Clone)]
pub struct ScriptRng(pub Arc<Mutex<SeededRng>>);

impl ScriptRng {
    pub fn new(seed: u64) -> Self {
        Self(Arc::new(Mutex::new(SeededRng::seed_from_u64(seed))))
    }
}

fn num(ctx: &NativeCallContext, what: &str, v: &Dynamic) -> HostResult<f64> {
    if let Some(f) = v.clone().try_cast::<FLOAT>() {
        Ok(f)
    } else if let Some(i) = v.clone().try_cast::<INT>() {
        Ok(i as f64)
    } else if let Some(d) = v.clone().try_cast::<Dual>() {
        Ok(d.v)
    } else {
        Err(host_error(ctx, format!("{what} must be a number, got {}", v.type_name())))
    }
}

/// Reads a plain θ (numbers) of exactly `n` values.
pub fn theta_arg(ctx: &NativeCallContext, th: &Array, n: usize) -> HostResult<Vec<f64>> {
    if th.len() != n {
        return Err(host_error(ctx, format!("θ must have {n} values [x, y, z, yaw, pitch], got {}", th.len())));
    }
    th.iter().enumerate().map(|(i, v)| num(ctx, &format!("θ[{i}]"), v)).collect()
}

fn duals_arg(ctx: &NativeCallContext, th: &Array) -> HostResult<Vec<Dual>> {
    if th.len() != POSE_DIM {
        return Err(host_error(ctx, format!("θ must have {POSE_DIM} values [x, y, z, yaw, pitch], got {}", th.len())));
    }
    th.iter()
        .enumerate()
        .map(|(i, v)| {
            if let Some(d) = v.clone().try_cast::<Dual>() {
                Ok(d)
            } else {
                num(ctx, &format!("θ[{i}]"), v).map(Dual::constant)
            }
        })
        .collect()
}

macro_rules! view_fns {
    ($engine:ident, $ty:ty, $get:expr) => {{
        let get = $get;
        $engine.register_fn("object_pos", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<Array> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            Ok(arr3(v.object_pose(i).translation.vector))
        });
        $engine.register_fn("object_kind", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<String> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            Ok(v.scene.objects[i].kind.kind_name().to_string())
        });
        $engine.register_fn("kind_onehot", move |ctx: NativeCallContext, s: &mut $ty, o: &str, kinds: Array| -> HostResult<Array> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            let name = v.scene.objects[i].kind.kind_name();
            let kinds: Vec<String> = kinds.into_iter().map(|k| k.into_immutable_string().map(|k| k.to_string())).collect::<Result<_, _>>()
                .map_err(|t| host_error(&ctx, format!("kind_onehot: the kinds must be strings, found a {t}")))?;
            if !kinds.iter().any(|k| k == name) {
                return Err(host_error(&ctx, format!("kind_onehot: `{o}` is a {name}, not one of {kinds:?}")));
            }
            Ok(kinds.iter().map(|k| Dynamic::from_float(if k == name { 1.0 } else { 0.0 })).collect())
        });
        $engine.register_fn("object_yaw", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<f64> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            Ok(v.object_pose(i).rotation.euler_angles().2)
        });
        $engine.register_fn("object_dims", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<Map> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            Ok(kind_dims(&v.scene.objects[i].kind))
        });
        $engine.register_fn("object_radius", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<FLOAT> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            Ok(v.scene.objects[i].kind.footprint_radius())
        });
        $engine.register_fn("lip_radius", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<FLOAT> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            v.scene.objects[i].kind.lip_radius().ok_or_else(|| host_error(&ctx, format!("`{o}` is a {} and has no lip", v.scene.objects[i].kind.kind_name())))
        });
        $engine.register_fn("lip_height", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<FLOAT> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            v.scene.objects[i].kind.lip_height().ok_or_else(|| host_error(&ctx, format!("`{o}` is a {} and has no lip", v.scene.objects[i].kind.kind_name())))
        });
        $engine.register_fn("ee_theta", move |s: &mut $ty| -> Array { arr(&theta_from_pose(&get(s).ee)) });
        $engine.register_fn("ee_pos", move |s: &mut $ty| -> Array { arr3(get(s).ee.translation.vector) });
        $engine.register_fn("held", move |s: &mut $ty| -> String {
            let v = get(s);
            v.ws.held.map(|h| v.scene.objects[h.object].name.clone()).unwrap_or_default()
        });
        $engine.register_fn("held_index", move |s: &mut $ty| -> INT { get(s).ws.held.map_or(-1, |h| h.object as INT) });
        $engine.register_fn("held_offset", move |ctx: NativeCallContext, s: &mut $ty| -> HostResult<Array> {
            get(s).held_offset().map(|o| arr(&o)).ok_or_else(|| host_error(&ctx, "held_offset(): nothing is held"))
        });
        $engine.register_fn("held_object_pos_now", move |ctx: NativeCallContext, s: &mut $ty| -> HostResult<Array> {
            let v = get(s);
            let h = v.ws.held.ok_or_else(|| host_error(&ctx, "held_object_pos_now(): nothing is held"))?;
            Ok(arr3(v.object_pose(h.object).translation.vector))
        });
        $engine.register_fn("released", move |s: &mut $ty| -> String {
            let v = get(s);
            v.released.map(|r| v.scene.objects[r.object].name.clone()).unwrap_or_default()
        });
        $engine.register_fn("released_offset", move |ctx: NativeCallContext, s: &mut $ty| -> HostResult<Array> {
            get(s).released.map(|r| arr(&r.offset)).ok_or_else(|| host_error(&ctx, "released_offset(): the last step released nothing"))
        });
        $engine.register_fn("released_grasp_pose", move |ctx: NativeCallContext, s: &mut $ty| -> HostResult<Array> {
            get(s).released.map(|r| arr(&r.grasp_theta)).ok_or_else(|| host_error(&ctx, "released_grasp_pose(): the last step released nothing"))
        });
        $engine.register_fn("grasp_pose", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<Array> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            match (v.ws.held, v.grasp_theta) {
                (Some(h), Some(g)) if h.object == i => Ok(arr(&g)),
                _ => Err(host_error(&ctx, format!("grasp_pose(`{o}`): `{o}` is not held"))),
            }
        });
        $engine.register_fn("table", move |ctx: NativeCallContext, s: &mut $ty, name: &str| -> HostResult<Map> { get(s).table(&ctx, name) });
        $engine.register_fn("table_point", move |ctx: NativeCallContext, s: &mut $ty, name: &str, lx: Dynamic, ly: Dynamic| -> HostResult<Array> {
            let v = get(s);
            let (lx, ly) = (num(&ctx, "table_point: x", &lx)?, num(&ctx, "table_point: y", &ly)?);
            let t = v.scene.tables.iter().find(|t| t.name == name).ok_or_else(|| host_error(&ctx, format!("no table named `{name}`")))?;
            Ok(arr3((t.pose * nalgebra::Point3::new(lx, ly, 0.0)).coords))
        });
        $engine.register_fn("objects", move |s: &mut $ty| -> Array {
            get(s).scene.objects.iter().map(|o| Dynamic::from(o.name.clone())).collect()
        });
        $engine.register_fn("objects_on", move |s: &mut $ty, t: &str| -> Array {
            let v = get(s);
            v.objects_on(t).into_iter().map(|i| Dynamic::from(v.scene.objects[i].name.clone())).collect()
        });
        $engine.register_fn("base_position", move |s: &mut $ty| -> Array { arr3(get(s).scene.robot.base_pose().translation.vector) });
        $engine.register_fn("object_features", move |ctx: NativeCallContext, s: &mut $ty, o: &str| -> HostResult<Array> {
            let v = get(s);
            let i = v.object(&ctx, o)?;
            let k = &v.scene.objects[i].kind;
            let p = v.object_pose(i).translation.vector;
            // The paper's three kinds (a box or a mesh has none of them: a
            // domain with those builds its features with `kind_onehot`).
            let onehot = match k {
                ObjectKind::Cylinder { .. } => [1.0, 0.0, 0.0],
                ObjectKind::Bowl { .. } => [0.0, 1.0, 0.0],
                ObjectKind::Vase { .. } => [0.0, 0.0, 1.0],
                ObjectKind::Box { .. } | ObjectKind::Mesh { .. } => [0.0, 0.0, 0.0],
            };
            Ok(arr(&[p.x, p.y, p.z, onehot[0], onehot[1], onehot[2], k.footprint_radius(), k.height(), k.lip_radius().unwrap_or(0.0)]))
        });
    }};
}

/// Clearances beyond this (m) are not resolved by [`arm_clearance`]: no
/// penalty, no slope, and no finite differences spent on them.
pub const CLEARANCE_CUTOFF: f64 = 0.05;

/// The script's `s.arm_clearance(θ, skip)`: the smallest signed distance (m,
/// negative when penetrating, capped at [`CLEARANCE_CUTOFF`]) between the arm
/// (with the held object) at the configuration that puts the tool at θ and
/// everything else but object `skip` (the one about to be grasped), with its
/// gradient with respect to θ as a dual number. This is what lets a predicate
/// loss see collisions of the end configuration, which no script geometry
/// can model faithfully (links 5 and 6 swing with the wrist).
///
/// The configuration is the state's own when its tool is at θ (the step's IK
/// solution, so the loss scores the configuration that was executed), else an
/// IK solution seeded from it (restarts seeded from θ's bits: deterministic).
/// The slope is by forward differences through IK: each θ_k is nudged by
/// 1e-4, re-solved locally from that configuration (no restarts, so the same
/// branch), and the clearance re-measured; a nudge IK cannot follow
/// contributes no slope. Unreachable θ gives the cutoff (no penalty: reach is
/// the predicates' business).
pub fn arm_clearance(view: &StateView, th: &[Dual], skip: Option<usize>) -> Result<Dual, String> {
    use metatamp_world::collision::CollisionChecker;
    let vals: Vec<f64> = th.iter().map(|d| d.v).collect();
    let target = pose_from_theta(&vals);
    let robot = &view.scene.robot;
    let mut checker = CollisionChecker::new(&view.scene).map_err(|e| format!("cannot build the collision world: {e}"))?;
    checker.set_state(&view.ws);
    let at_theta = (view.ee.translation.vector - target.translation.vector).norm() < 1e-4 && view.ee.rotation.angle_to(&target.rotation) < 1e-3;
    let seed = vals.iter().fold(0x00c1_ea7a_u64, |h, v| (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3));
    let mut rng = SeededRng::seed_from_u64(seed);
    let q0 = if at_theta {
        view.ws.q.clone()
    } else {
        match robot.ik(&target, &IkOptions { max_restarts: 3, ..IkOptions::default() }, Some(&view.ws.q), &mut rng) {
            Some(q) => q,
            None => return Ok(Dual::constant(CLEARANCE_CUTOFF)),
        }
    };
    let c0 = checker.clearance_excluding(&q0, skip, CLEARANCE_CUTOFF);
    if !(c0 < CLEARANCE_CUTOFF) {
        return Ok(Dual::constant(CLEARANCE_CUTOFF));
    }
    const H: f64 = 1e-4;
    let local = IkOptions { max_restarts: 0, max_iterations: 30, ..IkOptions::default() };
    let mut out = Dual::constant(c0);
    out.n = th.iter().map(|d| d.n).max().unwrap_or(0);
    for k in 0..vals.len() {
        if th[k].grad().iter().all(|g| *g == 0.0) {
            continue;
        }
        let mut v = vals.clone();
        v[k] += H;
        let Some(qk) = robot.ik(&pose_from_theta(&v), &local, Some(&q0), &mut rng) else { continue };
        let slope = (checker.clearance_excluding(&qk, skip, 1.0) - c0) / H;
        if !slope.is_finite() {
            continue;
        }
        for (o, dk) in out.d.iter_mut().zip(th[k].d.iter()) {
            *o += slope * dk;
        }
    }
    Ok(out)
}

/// The script's `s.reach_error(θ)`: 0 when IK reaches θ from the state's
/// configuration (with a few seeded restarts), else how far the tool stays
/// from θ where the descent from the state's configuration stalls (position
/// error in m plus 0.1 m per radian of orientation error), with its slope:
/// at the stall point the error is locally least over the configuration, so
/// its derivative with respect to θ is the partial one at that configuration
/// (forward differences on θ, no IK). This gives a loss something to descend
/// on when θ is out of reach, where the arm's clearance is undefined.
pub fn reach_error(view: &StateView, th: &[Dual]) -> Dual {
    use metatamp_world::robot::IkSolver;
    let vals: Vec<f64> = th.iter().map(|d| d.v).collect();
    let target = pose_from_theta(&vals);
    let robot = &view.scene.robot;
    let seed = vals.iter().fold(0x7eac_4e44_u64, |h, v| (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3));
    let mut rng = SeededRng::seed_from_u64(seed);
    let mut solver = IkSolver::new(robot);
    if solver.solve(robot, &target, &IkOptions { max_restarts: 3, ..IkOptions::default() }, Some(&view.ws.q), &mut rng).is_some() {
        return Dual::constant(0.0);
    }
    let _ = solver.solve(robot, &target, &IkOptions { max_restarts: 0, max_iterations: 200, ..IkOptions::default() }, Some(&view.ws.q), &mut rng);
    let reached = robot.ee_pose(solver.configuration());
    let error = |v: &[f64]| {
        let t = pose_from_theta(v);
        (t.translation.vector - reached.translation.vector).norm() + 0.1 * t.rotation.angle_to(&reached.rotation)
    };
    let e0 = error(&vals);
    let mut out = Dual::constant(e0);
    out.n = th.iter().map(|d| d.n).max().unwrap_or(0);
    const H: f64 = 1e-6;
    for k in 0..vals.len() {
        let mut v = vals.clone();
        v[k] += H;
        let slope = (error(&v) - e0) / H;
        if slope.is_finite() {
            for (o, dk) in out.d.iter_mut().zip(th[k].d.iter()) {
                *o += slope * dk;
            }
        }
    }
    out
}

thread_local! {
    /// True while this thread scores a trajectory loss (see [`while_training`]).
    static TRAINING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with the script's `training()` returning true: the learners score
/// `L_τ` inside it, the search and the validator never do. A domain can so
/// train its specializers against tightened constraints (a margin) that the
/// search then accepts at their nominal values: gradient descent on a hinge
/// approaches the feasible set from outside, and without a margin learned θ
/// end just short of it (docs/results.md, "Measurements moved out of doc
/// comments").
pub fn while_training<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            TRAINING.with(|t| t.set(self.0));
        }
    }
    let _restore = Restore(TRAINING.with(|t| t.replace(true)));
    f()
}

/// See [`while_training`].
pub fn is_training() -> bool {
    TRAINING.with(|t| t.get())
}

/// Registers State, World, Rng and the pose helpers on a domain engine.
pub fn register(engine: &mut Engine) {
    engine.register_type_with_name::<ScriptState>("State");
    engine.register_type_with_name::<ScriptWorld>("World");
    engine.register_type_with_name::<ScriptRng>("Rng");

    view_fns!(engine, ScriptState, state_view);
    view_fns!(engine, ScriptWorld, world_view);
    register_queries(engine);
    register_actions(engine);
    register_random(engine);
    register_pose_math(engine);
}

/// The state queries a loss may call with native geometry inside:
/// `training()`, `arm_clearance`, `reach_error`.
fn register_queries(engine: &mut Engine) {
    engine.register_fn("training", is_training);
    engine.register_fn("arm_clearance", |ctx: NativeCallContext, s: &mut ScriptState, th: Array, skip: &str| -> HostResult<Dual> {
        let th = duals_arg(&ctx, &th)?;
        let skip = if skip.is_empty() { None } else { Some(s.0.object(&ctx, skip)?) };
        arm_clearance(&s.0, &th, skip).map_err(|e| host_error(&ctx, format!("arm_clearance: {e}")))
    });
    engine.register_fn("reach_error", |ctx: NativeCallContext, s: &mut ScriptState, th: Array| -> HostResult<Dual> {
        let th = duals_arg(&ctx, &th)?;
        Ok(reach_error(&s.0, &th))
    });
}

/// What an operator's `apply` does to the world: `move_to` (IK), the grasp
/// rules, `attach`, `release`.
fn register_actions(engine: &mut Engine) {
    engine.register_fn("move_to", |ctx: NativeCallContext, w: &mut ScriptWorld, th: Array| -> HostResult<bool> {
        let th = theta_arg(&ctx, &th, POSE_DIM)?;
        let mut e = w.0.lock().expect("world lock");
        let target = pose_from_theta(&th);
        let robot = e.view.scene.robot.clone();
        let q = match &e.mode {
            MoveMode::Solve { ik, rng, self_check } => {
                let mut rng = rng.lock().expect("rng lock");
                match self_check {
                    None => robot.ik(&target, ik, Some(&e.view.ws.q), &mut rng),
                    Some(checker) => {
                        let mut checker = checker.lock().expect("checker lock");
                        let mut solver = metatamp_world::robot::IkSolver::new(&robot);
                        solver
                            .solve_preferring(&robot, &target, ik, Some(&e.view.ws.q), &mut rng, &mut |q| checker.self_collision(q).is_none())
                            .map(<[f64]>::to_vec)
                    }
                }
            }
            MoveMode::Replay { q, tolerance } => q.clone().filter(|q| {
                let p = robot.ee_pose(q);
                (p.translation.vector - target.translation.vector).norm() <= *tolerance
                    && p.rotation.angle_to(&target.rotation) <= 10.0 * tolerance
            }),
        };
        match q {
            Some(q) => {
                e.view.ws.q = q.clone();
                e.view.ee = robot.ee_pose(&q);
                e.view.released = None;
                e.record.target_q = Some(q);
                Ok(true)
            }
            None => {
                if e.record.failure.is_none() {
                    e.record.failure = Some(match e.mode {
                        MoveMode::Solve { .. } => format!(
                            "IK unreachable: no configuration reaches the pose [{:.3}, {:.3}, {:.3}, yaw {:.2}, pitch {:.2}]",
                            th[0], th[1], th[2], th[3], th[4]
                        ),
                        MoveMode::Replay { .. } => "the recorded configuration does not reach θ".into(),
                    });
                }
                Ok(false)
            }
        }
    });
    // A pure query: an illegal grasp is not a refusal (the paper's execution
    // semantics: the gripper then closes on nothing).
    engine.register_fn("side_grasp_legal", |ctx: NativeCallContext, w: &mut ScriptWorld, o: &str, rule: Map| -> HostResult<bool> {
        let [offset, low, high, pitch] = number_fields(&ctx, "side_grasp_legal", &rule, SideGrasp::FIELDS.map(|f| (f, true)), "the rule takes", Some(0.0))?;
        let e = w.0.lock().expect("world lock");
        let i = e.view.object(&ctx, o)?;
        Ok(e.view.ws.held.is_none() && SideGrasp { offset, low, high, pitch }.holds(&e.view.scene.objects[i].kind, &e.view.object_pose(i), &e.view.ee))
    });
    engine.register_fn("box_grasp_legal", |ctx: NativeCallContext, w: &mut ScriptWorld, o: &str, rule: Map| -> HostResult<bool> {
        let [offset, low, high, pitch, square, gap] = number_fields(&ctx, "box_grasp_legal", &rule, BoxGrasp::FIELDS.map(|f| (f, true)), "the rule takes", Some(0.0))?;
        let e = w.0.lock().expect("world lock");
        let i = e.view.object(&ctx, o)?;
        let rule = BoxGrasp { side: SideGrasp { offset, low, high, pitch }, square, gap };
        let legal = rule.holds(&e.view.scene.objects[i].kind, &e.view.object_pose(i), &e.view.ee);
        let legal = legal.ok_or_else(|| host_error(&ctx, format!("box_grasp_legal: object `{o}` is a {}, not a box", e.view.scene.objects[i].kind.kind_name())))?;
        Ok(e.view.ws.held.is_none() && legal)
    });
    engine.register_fn("lip_grasp_legal", |ctx: NativeCallContext, w: &mut ScriptWorld, o: &str, rule: Map| -> HostResult<bool> {
        let [radial, height, pitch, across] = number_fields(&ctx, "lip_grasp_legal", &rule, LipGrasp::FIELDS.map(|f| (f, true)), "the rule takes", Some(0.0))?;
        let e = w.0.lock().expect("world lock");
        let i = e.view.object(&ctx, o)?;
        let legal = LipGrasp { radial, height, pitch, across }.holds(&e.view.scene.objects[i].kind, &e.view.object_pose(i), &e.view.ee);
        let legal = legal.ok_or_else(|| host_error(&ctx, format!("lip_grasp_legal: object `{o}` ({}) has no lip", e.view.scene.objects[i].kind.kind_name())))?;
        Ok(e.view.ws.held.is_none() && legal)
    });
    engine.register_fn("attach", |ctx: NativeCallContext, w: &mut ScriptWorld, o: &str| -> HostResult<()> {
        let mut e = w.0.lock().expect("world lock");
        let i = e.view.object(&ctx, o)?;
        if e.view.ws.held.is_some() {
            return Err(host_error(&ctx, format!("attach(`{o}`): the hand already holds an object")));
        }
        let robot = e.view.scene.robot.clone();
        e.view.ws.grasp(&robot, i);
        e.view.grasp_theta = Some(theta_from_pose(&e.view.ee));
        e.view.released = None;
        e.record.attached = Some(i);
        Ok(())
    });
    // Opens the gripper, as a simulator would: with nothing held nothing
    // happens; a held object drops where the scene puts it (upright onto the
    // top of the table under its centre, else to the floor). Always true:
    // whether the object rests where the step wanted is the effects' losses'
    // business.
    engine.register_fn("release", |w: &mut ScriptWorld| -> bool {
        let mut e = w.0.lock().expect("world lock");
        let Some(h) = e.view.ws.held else {
            e.view.released = None;
            return true;
        };
        let robot = e.view.scene.robot.clone();
        let offset = e.view.held_offset().unwrap_or([0.0; 3]);
        let grasp_theta = e.view.grasp_theta.unwrap_or_else(|| theta_from_pose(&e.view.ee));
        e.view.ws.release(&robot);
        e.view.grasp_theta = None;
        e.view.released = Some(Released { object: h.object, offset, grasp_theta });
        e.record.released = Some(h.object);
        let pose = e.view.ws.object_poses[h.object];
        e.view.ws.object_poses[h.object] = drop_pose(&e.view.scene, &e.view.ws, h.object, &pose);
        true
    });
}

/// The samplers' random numbers: `uniform`, `index`.
fn register_random(engine: &mut Engine) {
    engine.register_fn("uniform", |ctx: NativeCallContext, r: &mut ScriptRng, a: Dynamic, b: Dynamic| -> HostResult<FLOAT> {
        let (a, b) = (num(&ctx, "uniform(a, b): a", &a)?, num(&ctx, "uniform(a, b): b", &b)?);
        if !(a <= b) {
            return Err(host_error(&ctx, format!("uniform({a}, {b}): the lower bound is above the upper bound")));
        }
        let mut g = r.0.lock().expect("rng lock");
        Ok(if a == b { a } else { g.random_range(a..b) })
    });
    engine.register_fn("index", |ctx: NativeCallContext, r: &mut ScriptRng, n: INT| -> HostResult<INT> {
        if n <= 0 {
            return Err(host_error(&ctx, format!("index({n}): needs a positive count")));
        }
        let mut g = r.0.lock().expect("rng lock");
        Ok(g.random_range(0..n))
    });
}

/// Dual numbers and the pose arithmetic losses use: `dual`, `tool_point`,
/// `pose_point`.
fn register_pose_math(engine: &mut Engine) {
    engine.register_fn("dual", |x: FLOAT| Dual::constant(x));
    engine.register_fn("dual", |x: INT| Dual::constant(x as f64));
    engine.register_fn("dual", |x: Dual| x);
    engine.register_fn("tool_point", |ctx: NativeCallContext, th: Array, local: Array| -> HostResult<Array> {
        let th = duals_arg(&ctx, &th)?;
        let l = theta_arg(&ctx, &local, 3).map_err(|_| host_error(&ctx, "tool_point(θ, p): p must be [x, y, z]"))?;
        Ok(tool_point_dual(&th, [l[0], l[1], l[2]]).into_iter().map(Dynamic::from).collect())
    });
    engine.register_fn("pose_point", |ctx: NativeCallContext, th: Array, local: Array| -> HostResult<Array> {
        let th = theta_arg(&ctx, &th, POSE_DIM)?;
        let l = theta_arg(&ctx, &local, 3)?;
        Ok(arr3((pose_from_theta(&th) * nalgebra::Point3::new(l[0], l[1], l[2])).coords))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn theta_pose_round_trip() {
        for th in [[0.5, -0.3, 0.2, 0.7, 0.0], [0.4, 0.1, 0.1, -2.0, 1.5], [0.6, 0.0, 0.3, 3.0, 0.8]] {
            let p = pose_from_theta(&th);
            let back = theta_from_pose(&p);
            for i in 0..5 {
                let d = if i >= 3 { (th[i] - back[i]).sin().abs() } else { (th[i] - back[i]).abs() };
                assert!(d < 1e-9, "{th:?} vs {back:?}");
            }
            // approach axis as documented
            let z = p.rotation * Vector3::z();
            assert!((z.z + th[4].sin()).abs() < 1e-12);
        }
    }

    #[test]
    fn tool_point_matches_pose() {
        let th = [0.5, -0.3, 0.2, 0.7, 0.4];
        let duals = metatamp_script::seed_duals(&th).unwrap();
        let local = [0.01, -0.02, 0.05];
        let d = tool_point_dual(&duals, local);
        let p = pose_from_theta(&th) * nalgebra::Point3::new(local[0], local[1], local[2]);
        for i in 0..3 {
            assert!((d[i].v - p[i]).abs() < 1e-12);
        }
        // gradient vs central differences
        let h = 1e-6;
        for j in 0..5 {
            let mut a = th;
            let mut b = th;
            a[j] += h;
            b[j] -= h;
            let pa = pose_from_theta(&a) * nalgebra::Point3::new(local[0], local[1], local[2]);
            let pb = pose_from_theta(&b) * nalgebra::Point3::new(local[0], local[1], local[2]);
            for i in 0..3 {
                let fd = (pa[i] - pb[i]) / (2.0 * h);
                assert!((d[i].d[j] - fd).abs() < 1e-6, "d{i}/dθ{j}: {} vs {fd}", d[i].d[j]);
            }
        }
    }
}

#[cfg(test)]
mod grasp_debug {
    use super::*;
    use metatamp_world::scene::{Scene, SceneObject};
    use rand::SeedableRng;

    #[test]
    fn a_released_object_settles_on_the_top_of_an_object_under_it() {
        let kinds = [ObjectKind::Cylinder { radius: 0.03, height: 0.14 }, ObjectKind::Cylinder { radius: 0.025, height: 0.1 }];
        let scene = Scene::tabletop(kinds.iter().enumerate().map(|(i, k)| SceneObject { name: format!("c{i}"), kind: k.clone() }).collect());
        let goal = &scene.tables[1];
        let top = goal.pose.translation.vector.z;
        let (x, y) = (goal.pose.translation.vector.x, goal.pose.translation.vector.y);
        let mut ws = scene.initial_state();
        ws.object_poses[0] = Iso3::translation(x, y, top);
        let at = |ws: &WorldState, dx: f64, z: f64| drop_pose(&scene, ws, 1, &Iso3::translation(x + dx, y, z));
        // Above the standing cylinder (its top at +0.14): onto it; a little
        // into its top (within 1 cm): onto it too.
        assert_eq!(at(&ws, 0.01, top + 0.2).translation.vector.z, top + 0.14);
        assert_eq!(at(&ws, 0.0, top + 0.135).translation.vector.z, top + 0.14);
        // Beside it, or released below its top: onto the table.
        assert_eq!(at(&ws, 0.05, top + 0.2).translation.vector.z, top);
        assert_eq!(at(&ws, 0.0, top + 0.1).translation.vector.z, top);
        // The object itself and a held object are no supports.
        assert_eq!(drop_pose(&scene, &ws, 0, &Iso3::translation(x, y, top + 0.2)).translation.vector.z, top);
        ws.held = Some(metatamp_world::scene::Held { object: 0, grasp: Iso3::identity() });
        assert_eq!(at(&ws, 0.0, top + 0.2).translation.vector.z, top);
    }

    #[test]
    fn ik_to_side_grasp_is_legal() {
        let scene = Scene::tabletop(vec![SceneObject { name: "c".into(), kind: ObjectKind::Cylinder { radius: 0.03, height: 0.14 } }]);
        let obj = Iso3::translation(0.5, -0.4, 0.0);
        let toward = (-0.4f64).atan2(0.5);
        let th = [0.5, -0.4, 0.07, toward, 0.0];
        let target = pose_from_theta(&th);
        let mut rng = SeededRng::seed_from_u64(1);
        let q = scene.robot.ik(&target, &IkOptions::default(), Some(&scene.robot.home()), &mut rng).expect("ik");
        let ee = scene.robot.ee_pose(&q);
        let back = theta_from_pose(&ee);
        eprintln!("th {th:?}\nback {back:?}");
        assert!(SideGrasp { offset: 0.01, low: 0.25, high: 0.8, pitch: 0.1 }.holds(&scene.objects[0].kind, &obj, &ee));
    }
}

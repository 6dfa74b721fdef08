//! A solved plan as one self-contained HTML page: a small WebGL renderer of
//! our own (no third-party JS, no network), the plan's motion as an animation,
//! the step list, a tree of the bodies (names, visibility), the scene's
//! context (floor grid, axes, a pedestal under the robot, goal regions, the
//! goal state as a ghost, the end-effector's trail), and optionally the
//! search's failed attempts of every kind on a timeline linked to the 3-D
//! view. Without WebGL the steps and the failures are still listed as text.
//!
//! Why this shape: a page that opens anywhere (CI artefacts, e-mail, a laptop
//! without Rust) is worth more than a native viewer. So everything the browser
//! needs is computed here, natively and once:
//! - every [`Shape`] is tessellated into a triangle mesh per body (links,
//!   tables, objects), with normals split at creases so boxes look boxy and
//!   cylinders round, as `f32`/`i8`/`u16|u32` arrays;
//! - the animation is a table of body poses sampled at [`FRAMES_PER_SECOND`]
//!   over *plan time* (joint-space path length at [`JOINT_SPEED`] rad/s plus
//!   [`EVENT_SECONDS`] per step without motion), quantised to `i16`; the page
//!   interpolates between samples, so scrubbing is smooth;
//! - all binary data is one zlib stream in base64, which the page inflates
//!   synchronously with its own small inflate (so it draws before the load
//!   event, in any browser): a third of the size of the plain arrays.
//!
//! The page reads `?t=SECONDS` (open paused at that time), `?attempt=K`
//! (open failed attempt K of the page's list: end-pose collisions first),
//! `yaw`, `pitch`, `dist` (camera), `webgl=1` (force WebGL 1) and `webgl=0`
//! (no WebGL: the text fallback), and writes `data-state="ok"`, `"nowebgl"`
//! or `"error"` (with a message) on its `#status` element, which the browser
//! test reads.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::Point3;
use serde_json::{Value, json};
use thiserror::Error;

use metatamp_world::collision::BodyId;
use metatamp_world::geometry::{Iso3, Pt3, Shape, Vec3};
use metatamp_world::robot::Robot;
use metatamp_world::scene::{Scene, WorldState};

use metatamp_tamp::{Domain, Problem};
use metatamp_tamp::search::{Attempt, FailureReason, SolvedPlan, motion_world};

/// Animation samples per second of plan time.
pub const FRAMES_PER_SECOND: f64 = 30.0;
/// Nominal joint speed (rad/s, joint-space Euclidean) that turns path length into time.
pub const JOINT_SPEED: f64 = 1.0;
/// Plan time of a step without a motion (an attach or release event).
pub const EVENT_SECONDS: f64 = 0.3;
/// At most this many failed attempts of each kind are embedded (the page
/// stays small); the page says "K of N shown".
pub const MAX_ATTEMPTS: usize = 60;
/// The kinds of failed attempt, in the page's order: `(key, title)`.
pub const ATTEMPT_KINDS: [(&str, &str); 6] = [
    ("collision", "end-pose collision"),
    ("ik", "IK unreachable"),
    ("motion", "motion planner failed"),
    ("effect", "effect not achieved"),
    ("apply", "apply refused"),
    ("script", "script error"),
];
/// Segments around a cylinder, capsule or sphere.
const ROUND_SEGMENTS: usize = 32;
/// Rings per hemisphere of spheres and capsule caps.
const HEMI_RINGS: usize = 8;
/// Faces meeting at more than this angle keep separate normals (a crease).
const CREASE_DEGREES: f64 = 40.0;
/// Vertices closer than this (m) are welded before normals are computed.
const WELD: f64 = 1e-6;

const VIEWER_JS: &str = include_str!("view/viewer.js");
const VIEWER_CSS: &str = include_str!("view/viewer.css");

/// Why a page could not be written.
#[derive(Debug, Error)]
pub enum ViewError {
    #[error("cannot write the plan page {}: {source} (check that the folder exists and is writable)", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("the plan is inconsistent: {0} (a SolvedPlan from the search has one state more than steps)")]
    Inconsistent(String),
}

/// What was written, for the CLI to report.
#[derive(Debug, Clone, PartialEq)]
pub struct PageStats {
    /// Size of the HTML file.
    pub bytes: u64,
    /// Bodies drawn (robot links, tables, objects, the floor).
    pub bodies: usize,
    pub triangles: usize,
    /// Animation samples.
    pub frames: usize,
    /// Plan time covered by the animation (s).
    pub duration_s: f64,
    /// Failed attempts embedded that are end-pose collisions.
    pub attempts_shown: usize,
    /// Failed attempts embedded, of every kind (at most [`MAX_ATTEMPTS`] per kind).
    pub failures_shown: usize,
    /// Failed attempts the search recorded (all kinds).
    pub failures_total: usize,
    /// Shapes that could not be tessellated (a degenerate hull) and are missing.
    pub shapes_skipped: usize,
    /// Time to build and write the page.
    pub elapsed: Duration,
}

/// A triangle mesh in a body's frame, ready for the GPU.
#[derive(Debug, Clone, Default)]
pub struct BodyMesh {
    pub positions: Vec<[f32; 3]>,
    /// Unit normals quantised to `i8` (× 127).
    pub normals: Vec<[i8; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// Raw triangles before welding and normals.
#[derive(Default)]
struct Soup {
    points: Vec<Pt3>,
    tris: Vec<[u32; 3]>,
}

impl Soup {
    fn push(&mut self, p: Pt3) -> u32 {
        self.points.push(p);
        // Invariant: meshes here are far below 4 billion vertices.
        u32::try_from(self.points.len() - 1).expect("mesh vertex count fits u32")
    }
}

/// Appends the triangles of `shape` at `pose` (in the body frame); returns
/// how many shapes could not be tessellated.
fn tessellate(shape: &Shape, pose: &Iso3, out: &mut Soup) -> usize {
    let tri = |out: &mut Soup, a: Pt3, b: Pt3, c: Pt3| {
        let (i, j, k) = (out.push(pose * a), out.push(pose * b), out.push(pose * c));
        out.tris.push([i, j, k]);
    };
    match shape {
        Shape::Box { half_extents: h } => {
            let c = |sx: f64, sy: f64, sz: f64| Pt3::new(sx * h.x, sy * h.y, sz * h.z);
            // Each face as two triangles, listed by its outward axis.
            for axis in 0..3 {
                for s in [-1.0, 1.0] {
                    let corner = |u: f64, v: f64| {
                        let mut p = [0.0; 3];
                        p[axis] = s;
                        p[(axis + 1) % 3] = u;
                        p[(axis + 2) % 3] = v;
                        c(p[0], p[1], p[2])
                    };
                    let (a, b, cc, d) = (corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0));
                    if s > 0.0 {
                        tri(out, a, b, cc);
                        tri(out, a, cc, d);
                    } else {
                        tri(out, a, cc, b);
                        tri(out, a, d, cc);
                    }
                }
            }
            0
        }
        Shape::Cylinder { radius, half_height } => {
            let n = ROUND_SEGMENTS;
            let rim = |i: usize, z: f64| {
                let a = std::f64::consts::TAU * (i % n) as f64 / n as f64;
                Pt3::new(radius * a.cos(), radius * a.sin(), z)
            };
            let (lo, hi) = (-half_height, *half_height);
            for i in 0..n {
                tri(out, rim(i, lo), rim(i + 1, lo), rim(i + 1, hi));
                tri(out, rim(i, lo), rim(i + 1, hi), rim(i, hi));
                tri(out, Pt3::new(0.0, 0.0, hi), rim(i, hi), rim(i + 1, hi));
                tri(out, Pt3::new(0.0, 0.0, lo), rim(i + 1, lo), rim(i, lo));
            }
            0
        }
        Shape::Capsule { radius, half_length } => {
            round(*radius, *half_length, pose, out);
            0
        }
        Shape::Sphere { radius } => {
            round(*radius, 0.0, pose, out);
            0
        }
        Shape::ConvexHull { points } => match hull_triangles(points) {
            Some((verts, faces)) => {
                let base = out.points.len() as u32;
                out.points.extend(verts.iter().map(|p| pose * p));
                out.tris.extend(faces.iter().map(|f| [f[0] + base, f[1] + base, f[2] + base]));
                0
            }
            None => 1,
        },
        Shape::Compound { parts } => parts.iter().map(|(p, s)| tessellate(s, &(pose * p), out)).sum(),
        Shape::TriMesh { vertices, indices } => {
            let base = out.points.len() as u32;
            out.points.extend(vertices.iter().map(|p| pose * p));
            let n = vertices.len() as u32;
            // Out-of-range indices would make the page throw: drop those faces.
            out.tris.extend(indices.iter().filter(|f| f.iter().all(|&i| i < n)).map(|f| [f[0] + base, f[1] + base, f[2] + base]));
            0
        }
    }
}

/// A sphere (`half_length == 0`) or a Z capsule as a latitude-longitude grid.
fn round(radius: f64, half_length: f64, pose: &Iso3, out: &mut Soup) {
    let (n, m) = (ROUND_SEGMENTS, HEMI_RINGS);
    // Ring r from the south pole (0) to the north pole (2m); the equator is
    // doubled for capsules (one ring per cap), joined by the cylinder band.
    let point = |ring: usize, i: usize, north: bool| {
        let lat = std::f64::consts::FRAC_PI_2 * (ring as f64 / m as f64 - 1.0);
        let lon = std::f64::consts::TAU * (i % n) as f64 / n as f64;
        let z = radius * lat.sin() + if north { half_length } else { -half_length };
        Pt3::new(radius * lat.cos() * lon.cos(), radius * lat.cos() * lon.sin(), z)
    };
    let mut quad = |a: Pt3, b: Pt3, c: Pt3, d: Pt3| {
        for (x, y, z) in [(a, b, c), (a, c, d)] {
            let (i, j, k) = (out.push(pose * x), out.push(pose * y), out.push(pose * z));
            out.tris.push([i, j, k]);
        }
    };
    for i in 0..n {
        for r in 0..2 * m {
            let north = r >= m;
            quad(point(r, i, north), point(r, i + 1, north), point(r + 1, i + 1, north), point(r + 1, i, north));
        }
        if half_length > 0.0 {
            quad(point(m, i, false), point(m, i + 1, false), point(m, i + 1, true), point(m, i, true));
        }
    }
}

/// Faces of the convex hull of `points` (parry's hull; `None` when degenerate).
fn hull_triangles(points: &[Pt3]) -> Option<(Vec<Pt3>, Vec<[u32; 3]>)> {
    if points.len() < 4 || points.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return None;
    }
    let pts: Vec<parry3d_f64::math::Vector3> = points.iter().map(|p| parry3d_f64::math::Vector3::new(p.x, p.y, p.z)).collect();
    // parry's hull code may panic on near-degenerate input (flat point sets):
    // a missing piece in a picture is better than a crash.
    let r = std::panic::catch_unwind(|| parry3d_f64::transformation::try_convex_hull(&pts)).ok()?.ok()?;
    let (verts, faces) = r;
    if faces.is_empty() {
        return None;
    }
    Some((verts.iter().map(|v| Pt3::new(v.x, v.y, v.z)).collect(), faces))
}

/// Welds coincident vertices, drops degenerate faces, and gives every face
/// corner the area-weighted normal of the faces around it that meet its own
/// face at less than [`CREASE_DEGREES`].
fn finish_mesh(soup: &Soup) -> BodyMesh {
    let mut weld: HashMap<[i64; 3], u32> = HashMap::new();
    let mut welded: Vec<Pt3> = Vec::new();
    let remap: Vec<u32> = soup
        .points
        .iter()
        .map(|p| {
            let key = [(p.x / WELD).round() as i64, (p.y / WELD).round() as i64, (p.z / WELD).round() as i64];
            *weld.entry(key).or_insert_with(|| {
                welded.push(*p);
                (welded.len() - 1) as u32
            })
        })
        .collect();
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(soup.tris.len());
    let mut face_n: Vec<Vec3> = Vec::with_capacity(soup.tris.len());
    for t in &soup.tris {
        let f = [remap[t[0] as usize], remap[t[1] as usize], remap[t[2] as usize]];
        if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            continue;
        }
        let (a, b, c) = (welded[f[0] as usize], welded[f[1] as usize], welded[f[2] as usize]);
        let n = (b - a).cross(&(c - a));
        if n.norm() < 1e-14 {
            continue;
        }
        faces.push(f);
        face_n.push(n);
    }
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); welded.len()];
    for (fi, f) in faces.iter().enumerate() {
        for &v in f {
            incident[v as usize].push(fi as u32);
        }
    }
    let cos_crease = CREASE_DEGREES.to_radians().cos();
    let mut mesh = BodyMesh::default();
    let mut out_index: HashMap<(u32, [i8; 3]), u32> = HashMap::new();
    for (fi, f) in faces.iter().enumerate() {
        let own = face_n[fi].normalize();
        let mut tri = [0u32; 3];
        for (k, &v) in f.iter().enumerate() {
            let mut n = Vec3::zeros();
            for &g in &incident[v as usize] {
                let gn = face_n[g as usize];
                if gn.normalize().dot(&own) >= cos_crease {
                    n += gn;
                }
            }
            let n = if n.norm() > 0.0 { n.normalize() } else { own };
            let q = [quant_i8(n.x), quant_i8(n.y), quant_i8(n.z)];
            tri[k] = *out_index.entry((v, q)).or_insert_with(|| {
                let p = welded[v as usize];
                mesh.positions.push([p.x as f32, p.y as f32, p.z as f32]);
                mesh.normals.push(q);
                (mesh.positions.len() - 1) as u32
            });
        }
        mesh.triangles.push(tri);
    }
    mesh
}

fn quant_i8(x: f64) -> i8 {
    (x * 127.0).round().clamp(-127.0, 127.0) as i8
}

/// The mesh of a list of shapes in one body frame; also the count of shapes skipped.
pub fn body_mesh(shapes: &[(Iso3, Shape)]) -> (BodyMesh, usize) {
    let mut soup = Soup::default();
    let skipped = shapes.iter().map(|(p, s)| tessellate(s, p, &mut soup)).sum();
    (finish_mesh(&soup), skipped)
}

/// Standard base64 (RFC 4648, with padding).
fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// The page's binary data: sections, each 4-byte aligned (so the page can view
/// them as typed arrays in place), deflated as one zlib stream.
#[derive(Default)]
struct Blob(Vec<u8>);

impl Blob {
    /// Appends a section; returns `[offset, length]` for the page.
    fn push(&mut self, data: &[u8]) -> [usize; 2] {
        while !self.0.len().is_multiple_of(4) {
            self.0.push(0);
        }
        let at = self.0.len();
        self.0.extend_from_slice(data);
        [at, data.len()]
    }
}

fn mesh_json(m: &BodyMesh, blob: &mut Blob) -> Value {
    let mut p = Vec::with_capacity(m.positions.len() * 12);
    for v in &m.positions {
        for c in v {
            p.extend_from_slice(&c.to_le_bytes());
        }
    }
    let n: Vec<u8> = m.normals.iter().flat_map(|v| v.map(|c| c as u8)).collect();
    // 16-bit indices where they fit: smaller, and WebGL 1 needs no extension.
    let wide = m.positions.len() > u16::MAX as usize;
    let mut i = Vec::with_capacity(m.triangles.len() * if wide { 12 } else { 6 });
    for t in &m.triangles {
        for &k in t {
            if wide {
                i.extend_from_slice(&k.to_le_bytes());
            } else {
                i.extend_from_slice(&(k as u16).to_le_bytes());
            }
        }
    }
    json!({ "p": blob.push(&p), "n": blob.push(&n), "i": blob.push(&i), "wide": wide })
}

/// Pose as `[x, y, z, qx, qy, qz, qw]`.
fn pose7(p: &Iso3) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.coords; // nalgebra order: i, j, k, w
    [t.x, t.y, t.z, q[0], q[1], q[2], q[3]]
}

fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

/// Where each body sits in the page's list.
struct Layout {
    links: usize,
    tables: usize,
    /// Fixed bodies that are not supports (walls, posts, meshes).
    fixed: usize,
}

impl Layout {
    fn body(&self, id: BodyId) -> usize {
        match id {
            BodyId::Link(i) => i,
            BodyId::Table(i) => self.links + i,
            BodyId::Fixed(i) => self.links + self.tables + i,
            BodyId::Object(o) | BodyId::Held(o) => self.object(o),
        }
    }

    /// The page's index of object `o`: after the links, tables and fixed bodies.
    fn object(&self, o: usize) -> usize {
        self.links + self.tables + self.fixed + o
    }
}

/// Poses of the dynamic bodies (links, then objects) in `world`; `links` is scratch.
fn dynamic_poses(robot: &Robot, world: &WorldState, links: &mut [Iso3], out: &mut Vec<[f64; 7]>) {
    robot.link_poses(&world.q, links);
    out.extend(links.iter().map(pose7));
    out.extend((0..world.object_poses.len()).map(|i| pose7(&world.object_pose(robot, i))));
}

/// A step's timing: its start (s), duration (s), and the cumulative
/// joint-space length at each path state (for motion steps).
struct StepTime {
    start: f64,
    duration: f64,
    cumulative: Vec<f64>,
}

fn step_times(plan: &SolvedPlan) -> (Vec<StepTime>, f64) {
    let mut t = 0.0;
    let mut out = Vec::with_capacity(plan.steps.len());
    for st in &plan.steps {
        let (duration, cumulative) = match &st.path {
            Some(path) if path.len() >= 2 => {
                let mut c = vec![0.0];
                for w in path.windows(2) {
                    let d = w[0].iter().zip(&w[1]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
                    c.push(c.last().copied().unwrap_or(0.0) + d);
                }
                (c.last().copied().unwrap_or(0.0) / JOINT_SPEED, c)
            }
            _ => (EVENT_SECONDS, Vec::new()),
        };
        out.push(StepTime { start: t, duration, cumulative });
        t += duration;
    }
    (out, t)
}

/// The configuration `s` (joint-space arc length) along `path`.
fn along(path: &[Vec<f64>], cumulative: &[f64], s: f64, q: &mut [f64]) {
    let k = cumulative.partition_point(|&c| c <= s).clamp(1, path.len() - 1);
    let (c0, c1) = (cumulative[k - 1], cumulative[k]);
    let a = if c1 > c0 { ((s - c0) / (c1 - c0)).clamp(0.0, 1.0) } else { 1.0 };
    for ((qi, x), y) in q.iter_mut().zip(&path[k - 1]).zip(&path[k]) {
        *qi = x + a * (y - x);
    }
}

/// Samples the animation: for each frame, the poses of the dynamic bodies.
fn sample_frames(scene: &Scene, plan: &SolvedPlan, times: &[StepTime], duration: f64) -> Vec<[f64; 7]> {
    let robot = &scene.robot;
    let mut links = vec![Iso3::identity(); robot.links().len()];
    let frames = (duration * FRAMES_PER_SECOND).ceil() as usize + 1;
    let per_frame = links.len() + scene.objects.len();
    let mut out = Vec::with_capacity(frames * per_frame);
    // The world each step moves through (the held object rides along), made once per step.
    let worlds: Vec<WorldState> = (0..plan.steps.len()).map(|j| motion_world(&plan.states[j], &plan.states[j + 1])).collect();
    let mut w = plan.states[0].clone();
    for f in 0..frames {
        let t = (f as f64 / FRAMES_PER_SECOND).min(duration);
        // The step running at t (the last one whose start is at or before t).
        let j = times.partition_point(|s| s.start <= t).saturating_sub(1);
        if plan.steps.is_empty() || t >= duration {
            w.clone_from(plan.states.last().unwrap_or(&plan.states[0]));
        } else {
            let (st, time) = (&plan.steps[j], &times[j]);
            let local = t - time.start;
            match &st.path {
                Some(path) if path.len() >= 2 => {
                    w.clone_from(&worlds[j]);
                    along(path, &time.cumulative, local * JOINT_SPEED, &mut w.q);
                }
                _ => {
                    let a = (local / time.duration).clamp(0.0, 1.0);
                    let (from, to) = (&plan.states[j], &plan.states[j + 1]);
                    w.clone_from(if a < 0.5 { from } else { to });
                    for ((qi, x), y) in w.q.iter_mut().zip(&from.q).zip(&to.q) {
                        *qi = x + a * (y - x);
                    }
                }
            }
        }
        dynamic_poses(robot, &w, &mut links, &mut out);
    }
    out
}

/// Quantises poses to `i16`: positions in units of `scale` m, quaternions × 32767,
/// each body's quaternion kept on one hemisphere from frame to frame so that
/// the page can interpolate component-wise. The bytes are stored as each
/// value's (wrapping) difference from the same value one frame earlier, low
/// bytes first, then high bytes: most differences are tiny, so this deflates
/// about three times smaller than the plain table.
fn quantise(poses: &mut [[f64; 7]], per_frame: usize) -> (Vec<u8>, f64) {
    let max = poses.iter().flat_map(|p| p[..3].iter()).fold(0.0f64, |m, x| m.max(x.abs()));
    let scale = (max / 32000.0).max(1e-6);
    for k in per_frame..poses.len() {
        let prev = poses[k - per_frame];
        let p = &mut poses[k];
        if (3..7).map(|i| prev[i] * p[i]).sum::<f64>() < 0.0 {
            for x in &mut p[3..7] {
                *x = -*x;
            }
        }
    }
    let values: Vec<i16> = poses
        .iter()
        .flat_map(|p| p.iter().enumerate().map(|(i, &x)| if i < 3 { (x / scale).round() } else { (x * 32767.0).round() }))
        .map(|v| v.clamp(-32767.0, 32767.0) as i16)
        .collect();
    let stride = per_frame * 7;
    let n = values.len();
    let mut bytes = vec![0u8; 2 * n];
    for (i, &v) in values.iter().enumerate() {
        let prev = if i >= stride { values[i - stride] } else { 0 };
        let d = v.wrapping_sub(prev) as u16;
        bytes[i] = d as u8;
        bytes[n + i] = (d >> 8) as u8;
    }
    (bytes, scale)
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Index into [`ATTEMPT_KINDS`] of a failure.
fn attempt_kind(r: &FailureReason) -> usize {
    match r {
        FailureReason::EndPoseCollision { .. } => 0,
        FailureReason::Apply { detail } if detail.starts_with("IK") => 1,
        FailureReason::Motion { .. } => 2,
        FailureReason::EffectLoss { .. } => 3,
        FailureReason::Apply { .. } => 4,
        FailureReason::Script { .. } => 5,
    }
}

/// Writes the plan page for `problem` to `path`. With `plan == None` the page
/// shows the initial state only (useful with the failed attempts of an
/// unsolved search). `attempts`: the search's attempts; every kind (at most
/// [`MAX_ATTEMPTS`] of each) is listed, put on a timeline and drawn.
pub fn write_plan_html(path: &Path, domain: &Domain, problem: &Problem, plan: Option<&SolvedPlan>, attempts: Option<&[Attempt]>, title: &str) -> Result<PageStats, ViewError> {
    let started = Instant::now();
    let html = plan_html(domain, problem, plan, attempts, title)?;
    std::fs::write(path, html.0.as_bytes()).map_err(|source| ViewError::Io { path: path.to_path_buf(), source })?;
    Ok(PageStats { bytes: html.0.len() as u64, elapsed: started.elapsed(), ..html.1 })
}

/// The page as a string, with its statistics (`bytes` and `elapsed` unset).
/// `domain` names each step's θ by its operator's parameters.
pub fn plan_html(domain: &Domain, problem: &Problem, plan: Option<&SolvedPlan>, attempts: Option<&[Attempt]>, title: &str) -> Result<(String, PageStats), ViewError> {
    let scene = &problem.scene;
    let robot = &scene.robot;
    let initial_only;
    let plan = match plan {
        Some(p) => {
            if p.states.len() != p.steps.len() + 1 {
                return Err(ViewError::Inconsistent(format!("{} steps but {} states", p.steps.len(), p.states.len())));
            }
            if let Some((j, _)) = p.states.iter().enumerate().find(|(_, s)| s.q.len() != robot.dof() || s.object_poses.len() != scene.objects.len()) {
                return Err(ViewError::Inconsistent(format!(
                    "state {j} has {} joints and {} object poses; the scene's robot has {} joints and {} objects",
                    p.states[j].q.len(),
                    p.states[j].object_poses.len(),
                    robot.dof(),
                    scene.objects.len()
                )));
            }
            if let Some(j) = p.steps.iter().position(|s| s.path.as_ref().is_some_and(|path| path.iter().any(|q| q.len() != robot.dof()))) {
                return Err(ViewError::Inconsistent(format!("the path of step {} has configurations of the wrong length", j + 1)));
            }
            p
        }
        None => {
            initial_only = SolvedPlan { steps: Vec::new(), states: vec![problem.init.clone()] };
            &initial_only
        }
    };
    let layout = Layout { links: robot.links().len(), tables: scene.tables.len(), fixed: scene.bodies.len() };
    let mut stats = PageStats { bytes: 0, bodies: 0, triangles: 0, frames: 0, duration_s: 0.0, attempts_shown: 0, failures_shown: 0, failures_total: 0, shapes_skipped: 0, elapsed: Duration::ZERO };

    // Bodies: links (dynamic), tables (static), objects (dynamic), floor (static).
    let mut bodies: Vec<Value> = Vec::new();
    let mut blob = Blob::default();
    let mut body = |stats: &mut PageStats, name: &str, color: [f64; 3], shapes: &[(Iso3, Shape)], fixed: Option<&Iso3>| {
        let (mesh, skipped) = body_mesh(shapes);
        stats.shapes_skipped += skipped;
        stats.triangles += mesh.triangles.len();
        let mut b = json!({ "name": name, "color": color, "mesh": mesh_json(&mesh, &mut blob) });
        if let Some(p) = fixed {
            b["pose"] = json!(pose7(p).map(round4));
        }
        b
    };
    let ee = robot.ee_link();
    for (i, l) in robot.links().iter().enumerate() {
        // Viewers draw the visual geometry (meshes as meshes); a link with
        // none is drawn with its collision shapes.
        let shapes = if l.visual.is_empty() { &l.collision } else { &l.visual };
        let color = if i >= ee { [0.25, 0.25, 0.28] } else if i % 2 == 1 { [0.95, 0.5, 0.12] } else { [0.86, 0.86, 0.88] };
        let mut b = body(&mut stats, &format!("link {}", l.name), color, shapes, None);
        // Odd links win the depth test where they meet their neighbours (see viewer.js, uBias).
        if i % 2 == 1 {
            b["bias"] = json!(0.0015);
        }
        bodies.push(b);
    }
    let mut low = 0.0f64;
    let mut reach = 0.5f64;
    for (k, t) in scene.tables.iter().enumerate() {
        let table_body = t.body();
        low = low.min(t.pose.translation.vector.z - t.height);
        reach = reach.max(t.pose.translation.vector.xy().norm() + t.half_extents[0].hypot(t.half_extents[1]));
        let color = if k % 2 == 0 { [0.62, 0.46, 0.32] } else { [0.52, 0.4, 0.3] };
        bodies.push(body(&mut stats, &format!("table {}", t.name), color, &[table_body], Some(&t.pose)));
    }
    for b in &scene.bodies {
        bodies.push(body(&mut stats, &format!("body {}", b.name), [0.58, 0.6, 0.64], &b.shapes, Some(&b.pose)));
    }
    for o in &scene.objects {
        let color = match o.kind.kind_name() {
            "bowl" => [0.25, 0.65, 0.35],
            "vase" => [0.55, 0.35, 0.75],
            "box" => [0.85, 0.6, 0.2],
            "mesh" => [0.6, 0.6, 0.55],
            _ => [0.2, 0.45, 0.85],
        };
        bodies.push(body(&mut stats, &format!("object {}", o.name), color, &[(Iso3::identity(), o.kind.shape())], None));
    }
    let floor_half = 1.6 * reach;
    let floor = Shape::Box { half_extents: Vec3::new(floor_half, floor_half, 0.005) };
    let floor_pose = Iso3::translation(0.0, 0.0, low - 0.006);
    bodies.push(body(&mut stats, "floor", [0.9, 0.9, 0.88], &[(Iso3::identity(), floor)], Some(&floor_pose)));
    stats.bodies = bodies.len();

    // Scenery that is not a body of the scene (not in `bodies`): a pedestal
    // from the floor up to the robot's base, which the scene leaves floating.
    let mut extras: Vec<Value> = Vec::new();
    let mut base_links = vec![Iso3::identity(); layout.links];
    robot.link_poses(&problem.init.q, &mut base_links);
    if let Some(base) = base_links.first() {
        let b = base.translation.vector;
        let height = b.z - low;
        if height > 0.02 {
            let ped = Shape::Cylinder { radius: 0.13, half_height: 0.5 * (height - 0.002) };
            let pose = Iso3::translation(b.x, b.y, low + 0.5 * height - 0.001);
            let mut e = body(&mut stats, "pedestal", [0.55, 0.57, 0.6], &[(Iso3::identity(), ped)], Some(&pose));
            e["kind"] = json!("scene");
            extras.push(e);
        }
    }
    // A marker for a failed attempt's target tool pose (drawn only there).
    let mut marker = body(&mut stats, "target marker", [0.1, 0.1, 0.1], &[(Iso3::identity(), Shape::Box { half_extents: Vec3::new(0.012, 0.012, 0.012) })], Some(&Iso3::identity()));
    marker["kind"] = json!("marker");
    extras.push(marker);
    // Goal regions: the tables the goal names (e.g. OnTable(o, goal)).
    let goal_tables: Vec<bool> = scene.tables.iter().map(|t| problem.goal.iter().any(|g| g.args.iter().any(|a| *a == t.name))).collect();
    let tables: Vec<Value> = scene
        .tables
        .iter()
        .zip(&goal_tables)
        .map(|(t, &goal)| json!({ "name": t.name, "pose": pose7(&t.pose).map(round4), "half": [round4(t.half_extents[0]), round4(t.half_extents[1])], "goal": goal }))
        .collect();
    // The domain's regions (`region(..)`): rectangles on their tables' tops.
    let regions: Vec<Value> = domain
        .regions
        .iter()
        .filter_map(|r| {
            let t = scene.tables.iter().find(|t| t.name == r.table)?;
            let centre = t.pose * Iso3::translation(0.5 * (r.x[0] + r.x[1]), 0.5 * (r.y[0] + r.y[1]), 0.0);
            Some(json!({ "name": r.name, "table": r.table, "pose": pose7(&centre).map(round4), "half": [round4(0.5 * (r.x[1] - r.x[0])), round4(0.5 * (r.y[1] - r.y[0]))] }))
        })
        .collect();
    for (i, b) in bodies.iter_mut().enumerate() {
        let kind = if i < layout.links {
            "link"
        } else if i < layout.links + layout.tables {
            "table"
        } else if i < layout.object(0) {
            "body"
        } else if i < layout.object(scene.objects.len()) {
            "object"
        } else {
            "scene"
        };
        b["kind"] = json!(kind);
    }
    for (o, b) in scene.objects.iter().zip(&mut bodies[layout.object(0)..]) {
        b["type"] = json!(o.kind.kind_name());
    }

    // The animation.
    let (times, duration) = step_times(plan);
    let per_frame = layout.links + scene.objects.len();
    let mut poses = sample_frames(scene, plan, &times, duration);
    stats.frames = poses.len() / per_frame.max(1);
    stats.duration_s = duration;
    let (frame_bytes, pos_scale) = quantise(&mut poses, per_frame);
    let frame_section = blob.push(&frame_bytes);
    let dynamic: Vec<usize> = (0..layout.links).chain((0..scene.objects.len()).map(|o| layout.object(o))).collect();

    let steps: Vec<Value> = plan
        .steps
        .iter()
        .zip(&times)
        .map(|(s, t)| {
            json!({
                "t": round4(t.start), "op": s.operator, "args": s.args.join(", "), "label": s.label,
                "theta": s.theta.iter().map(|x| (x * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
                "names": domain.param_names(&s.operator),
            })
        })
        .collect();

    // Failed attempts, every kind, at most MAX_ATTEMPTS of each; end-pose
    // collisions first (so `?attempt=1` is one when there is any), then the
    // other kinds, each in search order. Each names its search-order number
    // `n` of `attemptsTotal`.
    let all = attempts.unwrap_or(&[]);
    stats.failures_total = all.len();
    // Past MAX_ATTEMPTS of a kind, every (total / MAX_ATTEMPTS)-th is kept,
    // so the timeline shows the whole search, not its beginning.
    let mut counts = vec![0usize; ATTEMPT_KINDS.len()];
    for a in all {
        counts[attempt_kind(&a.reason)] += 1;
    }
    let mut seen = vec![0usize; ATTEMPT_KINDS.len()];
    let mut shown_of = vec![0usize; ATTEMPT_KINDS.len()];
    let mut by_kind: Vec<Vec<Value>> = vec![Vec::new(); ATTEMPT_KINDS.len()];
    let mut links = vec![Iso3::identity(); layout.links];
    let world_ok = |w: &WorldState| w.q.len() == robot.dof() && w.object_poses.len() == scene.objects.len();
    // End-pose collisions carry their poses as JSON (as they always did);
    // the other kinds' states go to the binary data as i16 (a tenth of the size).
    let mut states: Vec<[f64; 7]> = Vec::new();
    let poses_json = |w: &WorldState, links: &mut [Iso3]| -> Value {
        let mut p = Vec::with_capacity(per_frame);
        dynamic_poses(robot, w, links, &mut p);
        json!(p.iter().map(|x| x.map(round3)).collect::<Vec<_>>())
    };
    let state_of = |w: &WorldState, links: &mut [Iso3], states: &mut Vec<[f64; 7]>| -> usize {
        dynamic_poses(robot, w, links, states);
        states.len() / per_frame.max(1) - 1
    };
    for (n, a) in all.iter().enumerate() {
        let k = attempt_kind(&a.reason);
        let j = seen[k];
        seen[k] += 1;
        if shown_of[k] >= MAX_ATTEMPTS || (j + 1) * MAX_ATTEMPTS / counts[k].max(MAX_ATTEMPTS) == j * MAX_ATTEMPTS / counts[k].max(MAX_ATTEMPTS) {
            continue;
        }
        let head = format!("skeleton {}, step {}: {}({}) with {}", a.skeleton + 1, a.step + 1, a.operator, a.args.join(", "), a.candidate);
        let mut v = json!({ "n": n + 1, "kind": ATTEMPT_KINDS[k].0, "skeleton": a.skeleton + 1, "step": a.step + 1, "red": [] });
        // The tool pose the candidate asked for (θ is a tool pose in the tabletop domain).
        let target = if a.theta.len() == metatamp_tamp::script_api::POSE_DIM { Some(metatamp_tamp::script_api::pose_from_theta(&a.theta)) } else { None };
        let before = a.before.as_deref().filter(|w| world_ok(w));
        let after = a.after.as_deref().filter(|w| world_ok(w));
        match &a.reason {
            FailureReason::EndPoseCollision { body_a, body_b, bodies: ids, world, .. } => {
                let Some(world) = world.as_deref().filter(|w| world_ok(w)) else { continue };
                v["text"] = json!(format!("{head}: {body_a} × {body_b}"));
                v["poses"] = poses_json(world, &mut links);
                v["red"] = json!(ids.iter().map(|&id| layout.body(id)).collect::<Vec<_>>());
            }
            FailureReason::Apply { detail } => {
                v["text"] = json!(format!("{head}: {detail}"));
                let Some(w) = after.or(before) else { continue };
                v["s"] = json!(state_of(w, &mut links, &mut states));
            }
            FailureReason::Motion { status, blamed } => {
                let why = if blamed.is_empty() { format!("motion planner: {status}") } else { format!("motion planner: {status}, blocked by {}", blamed.join(", ")) };
                v["text"] = json!(format!("{head}: {why}"));
                let Some(w) = before else { continue };
                v["s"] = json!(state_of(w, &mut links, &mut states));
                if let Some(g) = after {
                    v["gs"] = json!(state_of(&WorldState { q: g.q.clone(), ..w.clone() }, &mut links, &mut states));
                }
                let red: Vec<usize> = blamed.iter().filter_map(|b| scene.objects.iter().position(|o| o.name == *b)).map(|o| layout.object(o)).collect();
                v["red"] = json!(red);
            }
            FailureReason::EffectLoss { fluent, loss } => {
                v["text"] = json!(format!("{head}: effect {fluent} not achieved, loss {loss:.4}"));
                v["loss"] = json!(round4(*loss));
                v["fluent"] = json!(fluent);
                let Some(w) = after.or(before) else { continue };
                v["s"] = json!(state_of(w, &mut links, &mut states));
                if let Some(o) = a.args.first().and_then(|o| scene.objects.iter().position(|x| x.name == *o)) {
                    v["mark"] = json!([layout.object(o)]);
                }
            }
            FailureReason::Script { message } => {
                v["text"] = json!(format!("{head}: {message}"));
                let Some(w) = after.or(before) else { continue };
                v["s"] = json!(state_of(w, &mut links, &mut states));
            }
        }
        if let Some(t) = target {
            v["target"] = json!(pose7(&t).map(round4));
        }
        shown_of[k] += 1;
        by_kind[k].push(v);
    }
    stats.attempts_shown = shown_of[0];
    stats.failures_shown = shown_of.iter().sum();
    let shown: Vec<Value> = by_kind.into_iter().flatten().collect();
    // The attempts' states: i16, positions in units of `scale` m, quaternions × 32767.
    let state_scale = (states.iter().flat_map(|p| p[..3].iter()).fold(0.0f64, |m, x| m.max(x.abs())) / 32000.0).max(1e-6);
    let state_bytes: Vec<u8> = states
        .iter()
        .flat_map(|p| p.iter().enumerate().map(|(i, &x)| if i < 3 { (x / state_scale).round() } else { (x * 32767.0).round() }))
        .flat_map(|v| (v.clamp(-32767.0, 32767.0) as i16).to_le_bytes())
        .collect();
    let state_section = blob.push(&state_bytes);
    let packed = miniz_oxide::deflate::compress_to_vec_zlib(&blob.0, 9);
    let attempt_kinds: Vec<Value> =
        ATTEMPT_KINDS.iter().zip(counts.iter().zip(&shown_of)).map(|((key, title), (&total, &sh))| json!({ "kind": key, "title": title, "total": total, "shown": sh })).collect();
    // The goal state's objects (the plan's last state), drawn translucent.
    let ghost: Option<Vec<[f64; 7]>> = (!plan.steps.is_empty()).then(|| {
        let last = plan.states.last().unwrap_or(&plan.states[0]);
        (0..scene.objects.len()).map(|i| pose7(&last.object_pose(robot, i)).map(round4)).collect()
    });

    let center = Point3::new(0.35 * reach, 0.0, 0.3);
    let data = json!({
        "title": title,
        "fps": FRAMES_PER_SECOND,
        "duration": round4(duration),
        "frames": stats.frames,
        "posScale": pos_scale,
        "dynamic": dynamic,
        "framePoses": frame_section,
        "blob": base64(&packed),
        "blobBytes": blob.0.len(),
        "bodies": bodies,
        "steps": steps,
        "attempts": shown,
        "attemptsGiven": attempts.is_some(),
        "attemptsTotal": all.len(),
        "attemptKinds": attempt_kinds,
        "attemptStates": { "sec": state_section, "scale": state_scale },
        "extras": extras,
        "tables": tables,
        "regions": regions,
        "ghost": ghost,
        "ee": robot.ee_link(),
        "floorZ": round4(low),
        "floorHalf": round4(floor_half),
        "robotName": robot.name(),
        "view": { "center": [center.x, center.y, center.z], "distance": 2.6 * reach, "yaw": std::f64::consts::PI - 0.35, "pitch": 0.85 },
        "problem": { "task": problem.task, "objects": problem.n_objects, "seed": problem.seed },
    });
    // `</` inside the JSON would end the script element early; `<\/` is the same JSON string.
    let data = data.to_string().replace("</", "<\\/");
    let mut html = String::with_capacity(data.len() + VIEWER_JS.len() + 4096);
    let t = html_escape(title);
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>{t}</title>\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <style>{VIEWER_CSS}</style></head>\n<body>\n\
         <div id=\"main\"><canvas id=\"view\"></canvas>\n\
         <div id=\"side\"><h1>{t}</h1><div id=\"info\"></div><h2>Steps</h2><ol id=\"steps\"></ol>\
         <h2 id=\"attempts-title\">Failed attempts</h2><div id=\"attempts\"></div>\
         <h2>Bodies</h2><div id=\"bodies\"></div></div>\
         <div id=\"overlay\"><div id=\"labels\"></div><div id=\"hover\"></div>\
         <div id=\"nogl\" hidden></div><div id=\"timeline\" hidden></div></div></div>\n\
         <div id=\"bar\"><button id=\"play\" type=\"button\">Play</button>\
         <input id=\"slider\" type=\"range\" min=\"0\" max=\"1000\" step=\"1\" value=\"0\">\
         <span id=\"time\"></span><span id=\"status\" data-state=\"loading\">loading</span></div>\n\
         <script type=\"application/json\" id=\"data\">{data}</script>\n\
         <script>{VIEWER_JS}</script>\n</body></html>\n"
    );
    Ok((html, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (i, o) in [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foob", "Zm9vYg=="), ("fooba", "Zm9vYmE="), ("foobar", "Zm9vYmFy")] {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }

    #[test]
    fn box_has_flat_faces_and_sphere_is_smooth() {
        let (b, _) = body_mesh(&[(Iso3::identity(), Shape::Box { half_extents: Vec3::new(0.1, 0.2, 0.3) })]);
        assert_eq!(b.triangles.len(), 12);
        // Crease split: 6 faces × 4 corners.
        assert_eq!(b.positions.len(), 24);
        let (s, _) = body_mesh(&[(Iso3::identity(), Shape::Sphere { radius: 0.5 })]);
        // Smooth: every normal points away from the centre.
        for (p, n) in s.positions.iter().zip(&s.normals) {
            let dot = p[0] * n[0] as f32 + p[1] * n[1] as f32 + p[2] * n[2] as f32;
            assert!(dot / 127.0 > 0.5 * 0.97, "normal {n:?} at {p:?}");
        }
        let (c, _) = body_mesh(&[(Iso3::identity(), Shape::Capsule { radius: 0.1, half_length: 0.2 })]);
        let zmax = c.positions.iter().map(|p| p[2]).fold(f32::MIN, f32::max);
        assert!((zmax - 0.3).abs() < 1e-6, "capsule top at {zmax}");
    }

    #[test]
    fn hull_and_degenerate_hull() {
        let cube: Vec<Pt3> = (0..8).map(|i| Pt3::new((i & 1) as f64, (i >> 1 & 1) as f64, (i >> 2 & 1) as f64)).collect();
        let (m, skipped) = body_mesh(&[(Iso3::identity(), Shape::ConvexHull { points: cube })]);
        assert_eq!(skipped, 0);
        assert_eq!(m.triangles.len(), 12);
        // A flat point set is still drawn (as a flat polygon); too few points are skipped.
        let flat: Vec<Pt3> = (0..4).map(|i| Pt3::new((i & 1) as f64, (i >> 1) as f64, 0.0)).collect();
        let (m, skipped) = body_mesh(&[(Iso3::identity(), Shape::ConvexHull { points: flat })]);
        assert_eq!(skipped, 0);
        assert!(!m.triangles.is_empty());
        let few = vec![Pt3::origin(), Pt3::new(1.0, 0.0, 0.0), Pt3::new(0.0, 1.0, 0.0)];
        let (m, skipped) = body_mesh(&[(Iso3::identity(), Shape::ConvexHull { points: few })]);
        assert_eq!((skipped, m.triangles.len()), (1, 0));
    }
}

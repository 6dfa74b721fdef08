//! `bench motion`'s scenes: the tabletop with its objects and the cage ring.

use super::*;

/// Shoulder angle (joint 2, `q[1]`, radians from vertical) at which the
/// [cage ring](cage_ring_tables) blocks the upper arm. See [`QueryClass::Disconnected`].
pub const CAGE_SHOULDER_ANGLE: f64 = 1.2;
/// Every configuration with `|q[1] − CAGE_SHOULDER_ANGLE| ≤ CAGE_BAND` collides
/// with the ring (checked by the `bench_motion` tests on random samples); the
/// band is far wider than any planning resolution, so no discretely checked
/// motion can step over it.
pub const CAGE_BAND: f64 = 0.15;
/// Distance along the upper arm, from the shoulder joint, of the point the
/// ring passes through (on link 3's capsule axis, radius 0.07).
pub const CAGE_ARM_POINT: f64 = 0.3;
/// Height of the shoulder joint (joint 2) above the base of the bundled iiwa14.
pub(super) const SHOULDER_Z: f64 = 0.36;
pub const CAGE_SEGMENTS: usize = 16;
/// Cross-section of each ring segment (m).
pub(super) const CAGE_THICKNESS: f64 = 0.03;

/// Which scene a query is planned in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchScene {
    /// The tabletop with [`bench_objects`] on the start table.
    Tabletop,
    /// The same plus the cage ring ([`cage_ring_tables`]).
    Caged,
}

/// Objects on the start table: two cylinders, a bowl and a vase, sized for
/// the bundled gripper.
pub fn bench_objects() -> Vec<SceneObject> {
    let cyl = |name: &str, radius, height| SceneObject { name: name.into(), kind: ObjectKind::Cylinder { radius, height } };
    vec![
        cyl("cylinder_1", 0.025, 0.15),
        SceneObject { name: "bowl_2".into(), kind: ObjectKind::Bowl { radius: 0.07, height: 0.06, thickness: 0.01 } },
        SceneObject {
            name: "vase_3".into(),
            kind: ObjectKind::Vase {
                body_radius: 0.045,
                body_height: 0.12,
                neck_radius: 0.025,
                neck_height: 0.04,
                lip_radius: 0.035,
                lip_height: 0.015,
                thickness: 0.005,
            },
        },
        cyl("cylinder_4", 0.028, 0.12),
    ]
}

/// The ring of [`CAGE_SEGMENTS`] boxes around the robot (as tables, which are
/// boxes the checker tests every arm link against). It is a regular polygon
/// through the circle traced by the point [`CAGE_ARM_POINT`] along the upper
/// arm when `q[1] = CAGE_SHOULDER_ANGLE`; the polygon's sides stay within
/// 6 mm of that circle, inside each box's 3 cm cross-section.
pub fn cage_ring_tables() -> Vec<Table> {
    let radius = CAGE_ARM_POINT * CAGE_SHOULDER_ANGLE.sin();
    let z = SHOULDER_Z + CAGE_ARM_POINT * CAGE_SHOULDER_ANGLE.cos();
    let half_angle = PI / CAGE_SEGMENTS as f64;
    // Tangential half length reaching the polygon's corners, plus overlap.
    let half_length = radius * half_angle.tan() + 0.5 * CAGE_THICKNESS;
    // Centre the box on the circle at each side's middle: the chord's middle
    // lies inside by r(1 − cos), which the thickness absorbs.
    (0..CAGE_SEGMENTS)
        .map(|i| {
            let yaw = (2 * i) as f64 * half_angle;
            let c = Vec3::new(radius * yaw.cos(), radius * yaw.sin(), z + 0.5 * CAGE_THICKNESS);
            Table {
                name: format!("cage_{i}"),
                pose: Iso3::new(c, Vec3::new(0.0, 0.0, yaw)),
                half_extents: [0.5 * CAGE_THICKNESS, half_length],
                height: CAGE_THICKNESS,
            }
        })
        .collect()
}

/// The benchmark scenes: tabletop with [`bench_objects`], and that plus the cage.
pub fn bench_scene(which: BenchScene) -> Scene {
    let mut scene = Scene::tabletop(bench_objects());
    if which == BenchScene::Caged {
        scene.tables.extend(cage_ring_tables());
    }
    scene
}

/// A checker posed at the scene's initial state (objects on the start table).
pub fn bench_checker(which: BenchScene) -> Result<(CollisionChecker, WorldState), GeometryError> {
    let scene = bench_scene(which);
    let state = scene.initial_state();
    let mut checker = CollisionChecker::new(&scene)?;
    checker.set_state(&state);
    Ok((checker, state))
}


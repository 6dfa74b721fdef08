//! metatamp-world: the kinematic world. Native, allocation-free hot paths.
//!
//! - [`geometry`]: shapes (primitive and convex mesh), poses, mesh loading.
//! - [`robot`]: URDF loading, forward kinematics, Jacobian, inverse kinematics.
//! - [`scene`]: tables and objects (cylinders, bowls, vases) and the world state.
//! - [`collision`]: collision checking (broad phase + parry narrow phase) and
//!   signed distance over a scene.
//! - [`motion`]: the configuration space the core hands to planner plugins
//!   (a [`metatamp_plugin_api::SpaceInformation`]) and independent path validation.
//! - [`profile`]: time per phase for benchmarks (off unless asked for).

pub mod collision;
pub mod geometry;
pub mod motion;
pub mod profile;
pub mod robot;
pub mod scene;

/// The one random number generator type used everywhere: seeded, portable,
/// reproducible across platforms and releases.
pub type SeededRng = rand_chacha::ChaCha8Rng;

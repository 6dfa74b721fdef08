//! `metatamp robot [FILE.urdf | --domain D]`: load a robot (a URDF, the
//! robot a domain declares, or the bundled iiwa14 by default)
//! and print what metatamp sees of it: joints and limits, links and their
//! collision shapes, the tool frame at home. For people bringing their own
//! URDF: a broken file or a missing mesh is reported here, before planning.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use metatamp::world::geometry::Shape;
use metatamp::world::robot::Robot;

use super::Global;

#[derive(Debug, Args)]
pub struct RobotArgs {
    /// A URDF file (mesh paths relative to it); default: the bundled KUKA iiwa14.
    #[arg(conflicts_with = "domain")]
    pub urdf: Option<PathBuf>,
    /// Show the robot this domain script plans with (its `robot(...)`
    /// declaration: tool, base and home included; else the bundled iiwa14).
    #[arg(long, value_name = "FILE")]
    pub domain: Option<PathBuf>,
}

fn shape_name(s: &Shape) -> String {
    match s {
        Shape::Box { .. } => "box".into(),
        Shape::Cylinder { .. } => "cylinder".into(),
        Shape::Capsule { .. } => "capsule".into(),
        Shape::Sphere { .. } => "sphere".into(),
        Shape::ConvexHull { points } => format!("convex hull ({} points)", points.len()),
        Shape::Compound { parts } => format!("compound of {}", parts.len()),
        Shape::TriMesh { indices, .. } => format!("mesh ({} triangles)", indices.len()),
    }
}

pub fn run(_global: &Global, a: RobotArgs) -> anyhow::Result<ExitCode> {
    let robot = match (&a.urdf, &a.domain) {
        (Some(p), _) => Robot::from_urdf_file(p)?,
        (None, Some(d)) => {
            let domain = metatamp_tamp::Domain::load(d).map_err(|e| anyhow::anyhow!("{e}"))?;
            (*domain.scene(Vec::new()).robot).clone()
        }
        (None, None) => Robot::iiwa14(),
    };
    println!("robot {}: {} joints, {} links with geometry", robot.name(), robot.dof(), robot.links().len());
    for (i, n) in robot.joint_names().iter().enumerate() {
        println!("  joint {i} {n:<24} [{:+.3}, {:+.3}] rad", robot.lower_limits()[i], robot.upper_limits()[i]);
    }
    for l in robot.links() {
        let shapes: Vec<String> = l.collision.iter().map(|(_, s)| shape_name(s)).collect();
        println!("  link {:<24} collision: {}", l.name, if shapes.is_empty() { "none".into() } else { shapes.join(", ") });
    }
    let home = robot.home();
    let t = robot.ee_pose(&home).translation.vector;
    println!("  tool frame at home: ({:.3}, {:.3}, {:.3}) m; self-collision pairs excluded: {}", t.x, t.y, t.z, robot.adjacent_pairs().len());
    Ok(ExitCode::SUCCESS)
}

//! Robot model tests: the bundled iiwa, FK against pybullet's reference, the
//! Jacobian against finite differences, IK round trips, URDF and mesh loading
//! and the errors for broken input.

use metatamp_world::geometry::{Iso3, Vec3};
use metatamp_world::robot::Robot;

#[test]
fn bundled_iiwa_loads() {
    let robot = Robot::iiwa14();
    assert_eq!(robot.dof(), 7);
    assert_eq!(robot.tool_link_name(), "iiwa_tool");
    let names: Vec<&str> = robot.links().iter().map(|l| l.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "lbr_iiwa_link_0",
            "lbr_iiwa_link_1",
            "lbr_iiwa_link_2",
            "lbr_iiwa_link_3",
            "lbr_iiwa_link_4",
            "lbr_iiwa_link_5",
            "lbr_iiwa_link_6",
            "lbr_iiwa_link_7",
            "gripper_palm",
            "gripper_finger_left",
            "gripper_finger_right"
        ]
    );
    assert!(robot.within_limits(&robot.home()));
    // Zero configuration: the arm stands straight up; flange at 1.306 m, tool 0.09 m above it.
    let tool = robot.ee_pose(&[0.0; 7]);
    assert!((tool.translation.vector - Vec3::new(0.0, 0.0, 1.306 + 0.09)).norm() < 1e-9, "{tool}");
    let mut poses = vec![Iso3::identity(); robot.links().len()];
    robot.link_poses(&[0.0; 7], &mut poses);
    assert!((poses[8].translation.vector - Vec3::new(0.0, 0.0, 1.306)).norm() < 1e-9);
    assert_eq!(robot.links()[robot.ee_link()].name, "gripper_palm");
}

<?xml version="1.0"?>
<!--
  Franka Emika Panda with a Franka Hand (fingers fixed open), for metatamp.
  Written for this project from published kinematic facts; no URDF text of
  franka_description or elsewhere is copied. Licence: this file is part of
  metatamp (MIT OR Apache-2.0, as the rest of the repository).

  Where each number comes from:
  - Joint origins: the modified Denavit-Hartenberg parameters Franka publishes
    in the Franka Control Interface documentation ("Robot and interface
    specifications", Denavit-Hartenberg parameters):
      joint a (m)     d (m)  alpha (rad)
      1     0         0.333  0
      2     0         0      -pi/2
      3     0         0.316  pi/2
      4     0.0825    0      pi/2
      5     -0.0825   0.384  -pi/2
      6     0         0      pi/2
      7     0.088     0      pi/2
      flange 0        0.107  0
    Each joint's origin below is Trans_x(a) Rot_x(alpha) Trans_z(d), written
    as xyz = (a, -d sin alpha, d cos alpha) and rpy = (alpha, 0, 0).
  - Joint limits (rad), velocity limits (rad/s) and torque limits (N m):
    Franka's datasheet / FCI "limits for Panda": q1,q3,q5,q7 +-2.8973,
    q2 +-1.7628, q4 [-3.0718, -0.0698], q6 [-0.0175, 3.7525];
    velocities 2.1750 (joints 1-4), 2.6100 (5-7); torques 87 (1-4), 12 (5-7).
  - Hand: mounted at the flange turned -pi/4 about Z; fingers start 0.0584 m
    and the tool centre point (TCP) is 0.1034 m from the flange (FCI
    documentation, "end effector frame"); maximum opening 0.08 m (datasheet).
    Here the fingers are fixed 0.06 m apart (inner faces), inside that range
    and as the bundled iiwa14's gripper: tabletop's lip grasps put one finger
    inside a bowl's 3.3-3.6 cm mouth, which a fully open hand spans.
  - Collision geometry: simple capsules per link and boxes for the hand,
    sized by eye to enclose the real links (not taken from any file).
  CAPSULE CONVENTION (as assets/iiwa14.urdf): a <collision>/<visual> named
  "capsule" with a <cylinder> means a capsule of that segment length.
  TOOL FRAME (panda_tool): the TCP, +Z the approach direction, fingers along +-Y.
-->
<robot name="panda">
  <material name="white"><color rgba="0.92 0.92 0.92 1.0"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1.0"/></material>
  <link name="panda_link0">
    <visual name="capsule"><origin xyz="0 0 0.12" rpy="-0 0 0"/><geometry><cylinder radius="0.08" length="0.12"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0 0.12" rpy="-0 0 0"/><geometry><cylinder radius="0.08" length="0.12"/></geometry></collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link1">
    <visual name="capsule"><origin xyz="0 0 -0.11" rpy="-0 0 0"/><geometry><cylinder radius="0.065" length="0.16"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0 -0.11" rpy="-0 0 0"/><geometry><cylinder radius="0.065" length="0.16"/></geometry></collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link2">
    <visual name="capsule"><origin xyz="0 0 0" rpy="-0 0 0"/><geometry><cylinder radius="0.06" length="0.12"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0 0" rpy="-0 0 0"/><geometry><cylinder radius="0.06" length="0.12"/></geometry></collision>
    <visual name="capsule"><origin xyz="0 -0.1 0" rpy="1.57079632679 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 -0.1 0" rpy="1.57079632679 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link3">
    <visual name="capsule"><origin xyz="0 0 -0.08" rpy="-0 0 0"/><geometry><cylinder radius="0.06" length="0.1"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0 -0.08" rpy="-0 0 0"/><geometry><cylinder radius="0.06" length="0.1"/></geometry></collision>
    <visual name="capsule"><origin xyz="0.04125 0 0" rpy="-0 1.57079632679 0"/><geometry><cylinder radius="0.055" length="0.0825"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0.04125 0 0" rpy="-0 1.57079632679 0"/><geometry><cylinder radius="0.055" length="0.0825"/></geometry></collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link4">
    <visual name="capsule"><origin xyz="0 0 0" rpy="-0 0 0"/><geometry><cylinder radius="0.055" length="0.1"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0 0" rpy="-0 0 0"/><geometry><cylinder radius="0.055" length="0.1"/></geometry></collision>
    <visual name="capsule"><origin xyz="-0.04125 0.05 0" rpy="-0.880996282061 -1.57079632679 0"/><geometry><cylinder radius="0.055" length="0.129639"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="-0.04125 0.05 0" rpy="-0.880996282061 -1.57079632679 0"/><geometry><cylinder radius="0.055" length="0.129639"/></geometry></collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link5">
    <visual name="capsule"><origin xyz="0 0 -0.165" rpy="-0 0 0"/><geometry><cylinder radius="0.055" length="0.21"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0 -0.165" rpy="-0 0 0"/><geometry><cylinder radius="0.055" length="0.21"/></geometry></collision>
    <visual name="capsule"><origin xyz="0 0.07 -0.085" rpy="-0 0 0"/><geometry><cylinder radius="0.04" length="0.07"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0.07 -0.085" rpy="-0 0 0"/><geometry><cylinder radius="0.04" length="0.07"/></geometry></collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link6">
    <visual name="capsule"><origin xyz="0 0 0" rpy="-0 0 0"/><geometry><cylinder radius="0.05" length="0.06"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0 0" rpy="-0 0 0"/><geometry><cylinder radius="0.05" length="0.06"/></geometry></collision>
    <visual name="capsule"><origin xyz="0.044 0 0" rpy="-0 1.57079632679 0"/><geometry><cylinder radius="0.05" length="0.088"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0.044 0 0" rpy="-0 1.57079632679 0"/><geometry><cylinder radius="0.05" length="0.088"/></geometry></collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link7">
    <visual name="capsule"><origin xyz="0 0 0.025" rpy="-0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision name="capsule"><origin xyz="0 0 0.025" rpy="-0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
  </link>
  <!-- Flange (0.107 m along joint 7's axis) and hand, turned -pi/4 about Z. -->
  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_hand"/>
    <origin xyz="0 0 0.107" rpy="0 0 -0.785398163"/>
  </joint>
  <link name="panda_hand">
    <visual><origin xyz="0 0 0.03" rpy="0 0 0"/><geometry><box size="0.06 0.2 0.056"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 0.03" rpy="0 0 0"/><geometry><box size="0.06 0.2 0.056"/></geometry></collision>
  </link>
  <joint name="panda_finger_left_joint" type="fixed">
    <parent link="panda_hand"/>
    <child link="panda_finger_left"/>
    <origin xyz="0 0.0375 0.0584" rpy="0 0 0"/>
  </joint>
  <link name="panda_finger_left">
    <visual><origin xyz="0 0 0.027" rpy="0 0 0"/><geometry><box size="0.02 0.015 0.054"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0.027" rpy="0 0 0"/><geometry><box size="0.02 0.015 0.054"/></geometry></collision>
  </link>
  <joint name="panda_finger_right_joint" type="fixed">
    <parent link="panda_hand"/>
    <child link="panda_finger_right"/>
    <origin xyz="0 -0.0375 0.0584" rpy="0 0 0"/>
  </joint>
  <link name="panda_finger_right">
    <visual><origin xyz="0 0 0.027" rpy="0 0 0"/><geometry><box size="0.02 0.015 0.054"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0.027" rpy="0 0 0"/><geometry><box size="0.02 0.015 0.054"/></geometry></collision>
  </link>
  <!-- Tool frame: the TCP, 0.1034 m from the flange. -->
  <joint name="panda_tool_joint" type="fixed">
    <parent link="panda_hand"/>
    <child link="panda_tool"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
  <link name="panda_tool"/>
</robot>

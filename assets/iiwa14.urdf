<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 14 R820 with a simple parallel gripper, for metatamp.

  Kinematics: the published KUKA parameters (base->J2 0.36 m, J2->J4 0.42 m,
  J4->J6 0.40 m, J6->flange 0.126 m), written with the same joint frames as
  pybullet_data's kuka_iiwa/model.urdf (every joint turns about its own Z;
  the frame rotations make the axes alternate between the arm's long axis and
  the bending axis), so link frames can be checked against pybullet's FK.
  Joint limits: +-170, +-120, +-170, +-120, +-170, +-120, +-175 deg.
  Velocity limits: 85, 85, 100, 75, 130, 135, 135 deg/s; efforts 320, 320, 176,
  176, 110, 40, 40 N m (KUKA's data sheet for the 14 kg variant).

  Collision geometry is primitive, for speed.
  CAPSULE CONVENTION: a <collision> (or <visual>) whose name is "capsule" and
  whose geometry is a <cylinder> means a capsule: the cylinder plus two
  hemispherical caps of the same radius (the segment has the cylinder's length).
  Standard URDF tools see the bare cylinder, which lies inside the capsule.
  Each arm link's capsule runs from its own joint towards the next joint.

  The base cylinder starts 5 mm above the base frame so that a robot standing on
  a table surface does not register contact with it.

  Gripper: palm box and two fixed finger boxes (the fingers do not move; a grasp
  places the object between them). TOOL FRAME (iiwa_tool): origin at the grasp
  point between the finger tips, +Z the approach direction (out of the flange),
  the fingers close along +-Y. Flange to tool: 0.09 m. Finger gap: 0.06 m (objects up to 5.6 cm wide fit between the fingers).
-->
<robot name="iiwa14">
  <material name="grey"><color rgba="0.4 0.4 0.4 1.0"/></material>
  <material name="orange"><color rgba="1.0 0.42 0.04 1.0"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1.0"/></material>

  <link name="lbr_iiwa_link_0">
    <visual>
      <origin xyz="0 0 0.0775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.145"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.145"/></geometry>
    </collision>
  </link>

  <joint name="lbr_iiwa_joint_1" type="revolute">
    <parent link="lbr_iiwa_link_0"/>
    <child link="lbr_iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="320" velocity="1.48352986420"/>
  </joint>
  <link name="lbr_iiwa_link_1">
    <visual name="capsule">
      <origin xyz="0 0 0.11625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.1725"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="capsule">
      <origin xyz="0 0 0.11625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.1725"/></geometry>
    </collision>
  </link>

  <joint name="lbr_iiwa_joint_2" type="revolute">
    <parent link="lbr_iiwa_link_1"/>
    <child link="lbr_iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.57079632679 0 3.14159265359"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="320" velocity="1.48352986420"/>
  </joint>
  <link name="lbr_iiwa_link_2">
    <visual name="capsule">
      <origin xyz="0 0.10225 0" rpy="-1.57079632679 0 0"/>
      <geometry><cylinder radius="0.075" length="0.2045"/></geometry>
      <material name="orange"/>
    </visual>
    <collision name="capsule">
      <origin xyz="0 0.10225 0" rpy="-1.57079632679 0 0"/>
      <geometry><cylinder radius="0.075" length="0.2045"/></geometry>
    </collision>
  </link>

  <joint name="lbr_iiwa_joint_3" type="revolute">
    <parent link="lbr_iiwa_link_2"/>
    <child link="lbr_iiwa_link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.57079632679 0 3.14159265359"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="176" velocity="1.74532925199"/>
  </joint>
  <link name="lbr_iiwa_link_3">
    <visual name="capsule">
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2155"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="capsule">
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2155"/></geometry>
    </collision>
  </link>

  <joint name="lbr_iiwa_joint_4" type="revolute">
    <parent link="lbr_iiwa_link_3"/>
    <child link="lbr_iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="176" velocity="1.30899693899"/>
  </joint>
  <link name="lbr_iiwa_link_4">
    <visual name="capsule">
      <origin xyz="0 0.09225 0" rpy="-1.57079632679 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1845"/></geometry>
      <material name="orange"/>
    </visual>
    <collision name="capsule">
      <origin xyz="0 0.09225 0" rpy="-1.57079632679 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1845"/></geometry>
    </collision>
  </link>

  <joint name="lbr_iiwa_joint_5" type="revolute">
    <parent link="lbr_iiwa_link_4"/>
    <child link="lbr_iiwa_link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.57079632679 3.14159265359 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="110" velocity="2.26892802759"/>
  </joint>
  <link name="lbr_iiwa_link_5">
    <!-- Stops short of J6: the wrist housing around J6 belongs to link 6. -->
    <visual name="capsule">
      <origin xyz="0 0 0.07275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1455"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="capsule">
      <origin xyz="0 0 0.07275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1455"/></geometry>
    </collision>
  </link>

  <joint name="lbr_iiwa_joint_6" type="revolute">
    <parent link="lbr_iiwa_link_5"/>
    <child link="lbr_iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="40" velocity="2.35619449019"/>
  </joint>
  <link name="lbr_iiwa_link_6">
    <visual name="capsule">
      <origin xyz="0 0.03 0" rpy="-1.57079632679 0 0"/>
      <geometry><cylinder radius="0.065" length="0.06"/></geometry>
      <material name="orange"/>
    </visual>
    <collision name="capsule">
      <origin xyz="0 0.03 0" rpy="-1.57079632679 0 0"/>
      <geometry><cylinder radius="0.065" length="0.06"/></geometry>
    </collision>
  </link>

  <joint name="lbr_iiwa_joint_7" type="revolute">
    <parent link="lbr_iiwa_link_6"/>
    <child link="lbr_iiwa_link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.57079632679 3.14159265359 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05432619099" upper="3.05432619099" effort="40" velocity="2.35619449019"/>
  </joint>
  <link name="lbr_iiwa_link_7">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.045"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.045"/></geometry>
    </collision>
  </link>

  <!-- Gripper, rigidly mounted on the flange (0.045 m above the J7 frame). -->
  <joint name="gripper_mount" type="fixed">
    <parent link="lbr_iiwa_link_7"/>
    <child link="gripper_palm"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="gripper_palm">
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.05 0.11 0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.05 0.11 0.03"/></geometry>
    </collision>
  </link>

  <joint name="gripper_finger_left_joint" type="fixed">
    <parent link="gripper_palm"/>
    <child link="gripper_finger_left"/>
    <origin xyz="0 0.0375 0.03" rpy="0 0 0"/>
  </joint>
  <link name="gripper_finger_left">
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
    </collision>
  </link>

  <joint name="gripper_finger_right_joint" type="fixed">
    <parent link="gripper_palm"/>
    <child link="gripper_finger_right"/>
    <origin xyz="0 -0.0375 0.03" rpy="0 0 0"/>
  </joint>
  <link name="gripper_finger_right">
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
    </collision>
  </link>

  <!-- Tool frame: 0.01 m short of the finger tips (0.06 m into the 0.07 m fingers), 0.09 m from the flange. -->
  <joint name="tool_joint" type="fixed">
    <parent link="gripper_palm"/>
    <child link="iiwa_tool"/>
    <origin xyz="0 0 0.09" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_tool"/>
</robot>

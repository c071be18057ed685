<?xml version="1.0"?>
<!-- A made-up mobile manipulator for tests/pinocchio.rs: a base with two
     wheels, a lifting torso and a three-joint arm, a camera that pans on the
     arm's second link (its mass moves with the arm), and a gripper whose
     second finger mimics the first. Every moving joint off the
     base_link -> tool path is held by [robot] hold_off_chain: the wheels and
     fingers at 0, the camera at 0.2 rad, the end of its <limit> nearest 0.
     Written for these tests; no real robot's data. -->
<robot name="mobile_arm">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.1"/><mass value="20"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.6" iyz="0" izz="0.8"/></inertial>
  </link>
  <link name="wheel_left">
    <inertial><mass value="1.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.004"/></inertial>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_left"/>
    <origin xyz="0 0.25 0.08" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit effort="10" velocity="5"/>
  </joint>
  <link name="wheel_right">
    <inertial><mass value="1.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.004"/></inertial>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_right"/>
    <origin xyz="0 -0.25 0.08" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit effort="10" velocity="5"/>
  </joint>
  <link name="torso">
    <inertial><origin xyz="0 0 0.2"/><mass value="6"/>
      <inertia ixx="0.09" ixy="0.001" ixz="0" iyy="0.08" iyz="0" izz="0.03"/></inertial>
  </link>
  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/><child link="torso"/>
    <origin xyz="0.05 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.35" effort="500" velocity="0.1"/>
    <dynamics damping="50" friction="0"/>
  </joint>
  <link name="arm_1">
    <inertial><origin xyz="0 0 0.05"/><mass value="2"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.004"/></inertial>
  </link>
  <joint name="arm_1_joint" type="revolute">
    <parent link="torso"/><child link="arm_1"/>
    <origin xyz="0.1 0 0.4" rpy="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="2"/>
  </joint>
  <link name="arm_2">
    <inertial><origin xyz="0.15 0 0" rpy="0.1 0 0"/><mass value="1.8"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0004" iyy="0.015" iyz="0" izz="0.015"/></inertial>
  </link>
  <joint name="arm_2_joint" type="revolute">
    <parent link="arm_1"/><child link="arm_2"/>
    <origin xyz="0 0 0.1" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.8" upper="1.8" effort="40" velocity="2"/>
  </joint>
  <link name="camera">
    <inertial><origin xyz="0.02 0 0.03"/><mass value="0.4"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0004"/></inertial>
  </link>
  <joint name="camera_pan_joint" type="revolute">
    <parent link="arm_2"/><child link="camera"/>
    <origin xyz="0.1 0.05 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.2" upper="1.0" effort="2" velocity="1"/>
  </joint>
  <link name="arm_3">
    <inertial><origin xyz="0.12 0 0"/><mass value="1.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/></inertial>
  </link>
  <joint name="arm_3_joint" type="revolute">
    <parent link="arm_2"/><child link="arm_3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.2" upper="2.2" effort="20" velocity="2.5"/>
  </joint>
  <link name="tool">
    <inertial><origin xyz="0.03 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="arm_3"/><child link="tool"/>
    <origin xyz="0.25 0 0" rpy="0 0.2 0"/>
  </joint>
  <link name="finger_left">
    <inertial><origin xyz="0.02 0 0"/><mass value="0.1"/>
      <inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.00002" iyz="0" izz="0.00002"/></inertial>
  </link>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="tool"/><child link="finger_left"/>
    <origin xyz="0.06 0.01 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.05"/>
  </joint>
  <link name="finger_right">
    <inertial><origin xyz="0.02 0 0"/><mass value="0.1"/>
      <inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.00002" iyz="0" izz="0.00002"/></inertial>
  </link>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="tool"/><child link="finger_right"/>
    <origin xyz="0.06 -0.01 0"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.05"/>
    <mimic joint="finger_left_joint"/>
  </joint>
</robot>

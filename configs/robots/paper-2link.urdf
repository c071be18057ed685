<?xml version="1.0"?>
<!-- The two-link direct-drive arm of the paper's section 4: point masses
     m1 = 10 kg, m2 = 3 kg at the ends of links l1 = 1.1 m, l2 = 0.8 m,
     moving in a vertical plane. q is measured from the horizontal, so in a
     z-up world the plane is x-z and each joint turns about -y. effort is
     the actuators' limit (600, 200 N m); damping and friction are F(q_dot)
     = [3 q1_dot + 0.5 sign(q1_dot), 2 q2_dot + 0.5 sign(q2_dot)]. -->
<robot name="npd_paper_arm">
  <link name="world"/>
  <joint name="joint1" type="continuous">
    <parent link="world"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="600" velocity="100"/>
    <dynamics damping="3" friction="0.5"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="1.1 0 0"/>
      <mass value="10"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="200" velocity="100"/>
    <dynamics damping="2" friction="0.5"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.8 0 0"/>
      <mass value="3"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>

<?xml version="1.0"?>
<!--
  A planar two-link arm moving in the vertical x-z plane (both joints turn about y; at q = 0
  both links point along +x, horizontal, where gravity loads them most).
  Link 1: 0.45 m aluminium tube with the elbow motor, 3.2 kg, centre of mass 0.21 m out and
          1 cm off the tube axis; link 2: 0.35 m, 1.6 kg, centre of mass 0.15 m out.
  Inertias about the centres of mass are those of solid rods (radius 4 cm and 3 cm) of the same
  mass and length, so the C(q, dq) coupling and the gravity terms are both of realistic size.
  Joint damping (viscous friction) 0.15 and 0.08 N m s/rad; efforts 60 and 25 N m.
-->
<robot name="two_link_planar">
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.1 0.1 0.1"/></geometry>
      <material name="dark"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="60" velocity="4"/>
    <dynamics damping="0.15" friction="0.0"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.21 0 0.01" rpy="0 0 0"/>
      <mass value="3.2"/>
      <inertia ixx="0.00256" ixy="0" ixz="0" iyy="0.05528" iyz="0" izz="0.05528"/>
    </inertial>
    <visual>
      <origin xyz="0.225 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.45"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.85 1"/></material>
    </visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.8" upper="2.8" effort="25" velocity="6"/>
    <dynamics damping="0.08" friction="0.0"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.00072" ixy="0" ixz="0" iyy="0.0166933333333" iyz="0" izz="0.0166933333333"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.35"/></geometry>
      <material name="orange"><color rgba="0.95 0.55 0.1 1"/></material>
    </visual>
  </link>
  <joint name="tool_mount" type="fixed">
    <parent link="forearm"/>
    <child link="tool"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>

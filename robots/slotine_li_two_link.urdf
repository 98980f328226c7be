<?xml version="1.0"?>
<!--
  The two-link arm of Slotine & Li's adaptive-control example (Slotine & Li, "On the adaptive
  control of robot manipulators", IJRR 6(3), 1987; Applied Nonlinear Control, 1991, example 9.2),
  moving in a horizontal plane: both joints turn about z, gravity (along -z) does no work.

  The book's physical parameters:
    link 1:        m1 = 1 kg, l1 = 1 m, lc1 = 0.5 m, I1 = 0.12 kg m^2 (about its centre of mass)
    link 2 + load: me = 2 kg, lce = 0.6 m, delta_e = 30 deg, Ie = 0.25 kg m^2
  so that H11 = a1 + 2 a3 cos q2 + 2 a4 sin q2, H12 = a2 + a3 cos q2 + a4 sin q2, H22 = a2,
  h = a3 sin q2 - a4 cos q2, with
    a1 = I1 + m1 lc1^2 + Ie + me lce^2 + me l1^2 = 3.34,  a2 = Ie + me lce^2 = 0.97,
    a3 = me l1 lce cos(delta_e) = 1.0392,                 a4 = me l1 lce sin(delta_e) = 0.6.
  The book's angle delta_e is measured so that a4 enters H11 with a plus sign: the centre of mass
  of link 2 is at lce (cos delta_e, -sin delta_e, 0) in link 2's frame, i.e. a4 = -l1 (me c_y).
  The in-plane inertias (about x and y) do not affect planar motion; they are chosen to make
  each link a realizable rigid body (a thin bar along x for link 1, a plate for link 2).
  No joint friction (the book has none).
-->
<robot name="slotine_li_two_link">
  <link name="base"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.12" iyz="0" izz="0.12"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.03" length="1.0"/></geometry>
    </visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.5196152422706632 -0.3 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.13" ixy="0" ixz="0" iyy="0.13" iyz="0" izz="0.25"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.025" length="1.0"/></geometry>
    </visual>
  </link>
  <joint name="tool_mount" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>

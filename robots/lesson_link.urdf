<?xml version="1.0"?>
<!--
  The rotary link of the adaptive-control lesson (Chapter 18, Lesson 4):

      J q'' + b q' + h sin q = tau,   J = 2.5 kg m^2, b = 0.8 N m s/rad, h = m g l = 5.0 N m.

  The joint turns about y; at q = 0 the centre of mass hangs straight below the axis, so the
  gravity torque is m g l sin q (g = 9.81 m/s^2, Pinocchio's default).  With m = 2 kg the arm
  is l = h / (m g) = 0.254841997961264 m, and the inertia about the centre of mass is chosen so
  that the inertia about the joint axis is J:  I_yy,com = J - m l^2 = 2.370111112150222.
  I_xx and I_zz make a physically realizable body (triangle inequality holds).
  Viscous friction b is the URDF joint damping.
-->
<robot name="lesson_link">
  <link name="base">
    <visual>
      <geometry><cylinder radius="0.03" length="0.12"/></geometry>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <joint name="joint" type="revolute">
    <parent link="base"/>
    <child link="link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="100" velocity="10"/>
    <dynamics damping="0.8" friction="0.0"/>
  </joint>
  <link name="link">
    <inertial>
      <origin xyz="0 0 -0.254841997961264" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="2.370111112150222" ixy="0" ixz="0" iyy="2.370111112150222" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.3"/></geometry>
      <material name="orange"><color rgba="0.95 0.55 0.1 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 -0.254841997961264" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="orange"><color rgba="0.95 0.55 0.1 1"/></material>
    </visual>
  </link>
</robot>

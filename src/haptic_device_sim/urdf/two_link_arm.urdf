<?xml version="1.0"?>
<!--
  The planar 2-link arm of the haptic workstation (Wen's thesis, Appendix A): one arm of the NSK
  direct-drive dual-arm facility. Links are uniform aluminium bars modelled as thin rods, centre of
  mass at mid-length and inertia m L^2 / 12 about it, which reproduces the thesis' dynamic model
  (eqs 4.5 and 4.6). Joint axes are vertical (z): the arm moves in a horizontal plane, so gravity
  acts along the joint axes and produces no joint torque.
    L1 = 0.2207 m, L2 = 0.1603 m, m1 = 12.88 kg, m2 = 2.5 kg
    torque limits 88.2 Nm (joint1) and 9.8 Nm (joint2): NSK Megatorque motors
  Frame "tool" is the end effector, where the strain-gauge force sensor and the handle sit; its x
  axis points along link 2.
-->
<robot name="nsk_two_link_arm">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="88.2" velocity="10.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.11035 0 0" rpy="0 0 0"/>
      <mass value="12.88"/>
      <!-- izz = m1 L1^2 / 12 = 12.88 * 0.2207^2 / 12; ixx, iyy of a thin rod -->
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0522804459333" iyz="0" izz="0.0522804459333"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.2207 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="9.8" velocity="20.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.08015 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <!-- izz = m2 L2^2 / 12 = 2.5 * 0.1603^2 / 12 -->
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0053533520833" iyz="0" izz="0.0053533520833"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.1603 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>

<?xml version="1.0"?>
<!--
  ANAT (Articulated Nimble Adaptable Trunk), 7 DOF, as used in
  "Workspace tracking trajectory for 7-DOF ANAT robot using a hierarchical control strategy".

  Geometry reproduces the paper's eq. (5) exactly:
    x = L4 c2345 s6 + L3 c2345 + L (c234 + c23 + c2) + L1
    y = L4 s2345 s6 + L3 s2345 + L (s234 + s23 + s2)
    z = -L4 c6 + L2 + q1
  with the assumed lengths (docs/design.md)  L1 = 0.10 m, L2 = 0.30 m, L = 0.20 m, L3 = 0.12 m, L4 = 0.10 m.

  joint1  prismatic along z (vertical lift of the whole trunk)
  joint2..joint4  revolute about z: three identical modules of length L
  joint5  revolute about z, link of length L3 (wrist yaw)
  joint6  revolute about -y (tool pitch; q6 = 0 points the tool straight down)
  joint7  revolute about the tool axis (roll; does not move the tool point)
  tool    frame at the tool point, L4 from joint 6 along the tool axis

  Inertial data, friction and limits are ASSUMED (not in the paper): aluminium box
  modules 50 mm x 50 mm carrying a geared DC motor. Module inertias are those of a
  uniform box about its centre of mass:  I = m/12 (b^2 + c^2), etc.
    link1 carriage      2.00 kg   COM at its joint
    link2..link4        0.50 kg   box 0.20 x 0.05 x 0.05 m, COM at mid-length
    link5               0.30 kg   box 0.12 x 0.05 x 0.05 m, COM at mid-length
    link6               0.20 kg   box 0.05 x 0.05 x 0.06 m, COM 30 mm down the tool axis
    link7 (+ tool)      0.10 kg   box 0.03 x 0.03 x 0.04 m, COM 20 mm down the tool axis
  Reflected rotor inertia of the geared drives (armature, N^2 J_rotor) cannot be
  written in URDF; anat-core adds it (anat_core::robots::ANAT_ARMATURE):
    joint1 0.5 kg, joints 2-4 0.05 kg m^2, joint5 0.02 kg m^2.
  Viscous damping (F of eq. 1) / Coulomb friction:
    joint1: 5.0 N s/m, 2.0 N;  joints 2-7: 0.05 N m s/rad, 0.02 N m
-->
<robot name="anat">
  <link name="base_link"/>

  <joint name="joint1" type="prismatic">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.15" upper="0.15" effort="200" velocity="0.5"/>
    <dynamics damping="5.0" friction="2.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.05 0 0.15" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0200" ixy="0" ixz="0" iyy="0.0210" iyz="0" izz="0.0025"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.10 0 0.30" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="2.0"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.10 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="2.083e-4" ixy="0" ixz="0" iyy="1.771e-3" iyz="0" izz="1.771e-3"/>
    </inertial>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.20 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="2.0"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.10 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="2.083e-4" ixy="0" ixz="0" iyy="1.771e-3" iyz="0" izz="1.771e-3"/>
    </inertial>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.20 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="2.0"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.10 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="2.083e-4" ixy="0" ixz="0" iyy="1.771e-3" iyz="0" izz="1.771e-3"/>
    </inertial>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.20 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="5" velocity="3.0"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="1.250e-4" ixy="0" ixz="0" iyy="4.225e-4" iyz="0" izz="4.225e-4"/>
    </inertial>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.6" upper="1.6" effort="3" velocity="3.0"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="1.017e-4" ixy="0" ixz="0" iyy="1.017e-4" iyz="0" izz="8.333e-5"/>
    </inertial>
  </link>

  <joint name="joint7" type="continuous">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 -0.06" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit effort="1" velocity="5.0"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.083e-5" ixy="0" ixz="0" iyy="2.083e-5" iyz="0" izz="1.500e-5"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link7"/>
    <child link="tool"/>
    <origin xyz="0 0 -0.04" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>

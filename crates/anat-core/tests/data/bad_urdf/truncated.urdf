<?xml version="1.0"?>
<!-- a tree with leaves hand_left, hand_right and camera and no tip chosen -->
<robot name="leaves">
  <link name="base"/>
  <joint name="torso" type="revolute"><parent link="base"/><child link="chest"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <link name="chest"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="shoulder_l" type="revolute"><parent link="chest"/><child link="hand_left"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" vel
<?xml version="1.0"?>
<!-- a tree with leaves hand_left, hand_right and camera: loads without a tip -->
<robot name="leaves">
  <link name="base"/>
  <joint name="torso" type="revolute"><parent link="base"/><child link="chest"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <link name="chest"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="shoulder_l" type="revolute"><parent link="chest"/><child link="hand_left"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <link name="hand_left"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="shoulder_r" type="revolute"><parent link="chest"/><child link="hand_right"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <link name="hand_right"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="camera_mount" type="fixed"><parent link="chest"/><child link="camera"/><origin xyz="0 0 0.3" rpy="0 0 0"/></joint>
  <link name="camera"/>
</robot>

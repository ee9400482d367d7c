<?xml version="1.0"?>
<!-- only fixed joints: a 0-DOF model (nq = 0), a fixed tree -->
<robot name="no_active">
  <link name="base"/>
  <joint name="bolt" type="fixed"><parent link="base"/><child link="plate"/><origin xyz="0 0 0.1" rpy="0 0 0"/></joint>
  <link name="plate"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
</robot>

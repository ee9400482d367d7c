<?xml version="1.0"?>
<robot name="x">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="l1"/>
  </joint>
  <link name="l1"/>
</robot
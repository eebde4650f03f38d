<?xml version="1.0"?>
<!-- A tiny VALID URDF for the malformed-input corpus (leading underscore: not a case).
     foot (fixed to shank) <- ankle <- ... : root it at "foot". -->
<robot name="tiny">
  <link name="foot">
    <inertial><origin xyz="0.05 0 0.02" rpy="0 0 0"/><mass value="0.5"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
  </link>
  <link name="shank">
    <inertial><origin xyz="0 0 0.2" rpy="0.1 0.2 0.3"/><mass value="3.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.004"/></inertial>
  </link>
  <link name="thigh">
    <inertial><origin xyz="0 0 0.2" rpy="0 0 0"/><mass value="6.0"/>
      <inertia ixx="0.06" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="tip"
    <inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="ankle_fix" type="fixed">
    <parent link="shank"/><child link="foot"/>
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
  </joint>
  <joint name="knee" type="revolute">
    <parent link="thigh"/><child link="shank"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="100" velocity="5"/>
  </joint>
  <joint name="hip" type="revolute">
    <parent link="thigh"/><child link="tip"/>
    <origin xyz="0 0 0.45" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="100" velocity="5"/>
  </joint>


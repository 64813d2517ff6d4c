<?xml version="1.0"?>
<!--
  fish3: the 0.5 m biofish with three tail joints (biofish.urdf's peduncle split into two
  equal segments of 41.5 mm and 0.15 kg each; head and caudal link unchanged).

  Frames: every link frame has x forward (toward the nose), y to the left, z up.
  Masses and inertias: docs/physics.md §2 and docs/vehicles.md (slender-rod inertias
  m l^2 / 12 for the tail segments). Hydrodynamic parameters: fish3_hydro.toml beside it.
-->
<robot name="fish3">
  <link name="head">
    <inertial>
      <origin xyz="0 0 -0.010" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0021" ixy="0" ixz="0" iyy="0.0077" iyz="0" izz="0.0069"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/head.obj" scale="1 1 1"/></geometry>
      <material name="fish_blue"><color rgba="0.20 0.45 0.80 1.0"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.08 0.12"/></geometry>
    </collision>
  </link>

  <joint name="tail_joint_1" type="revolute">
    <parent link="head"/>
    <child link="peduncle_front"/>
    <origin xyz="-0.125 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.4" upper="0.4" velocity="8.0" effort="5.0"/>
  </joint>

  <link name="peduncle_front">
    <inertial>
      <origin xyz="-0.02075 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.0000215" iyz="0" izz="0.0000215"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/peduncle.obj" scale="0.5 1 1"/></geometry>
      <material name="fish_blue_light"><color rgba="0.30 0.55 0.85 1.0"/></material>
    </visual>
    <collision>
      <origin xyz="-0.02075 0 0" rpy="0 0 0"/>
      <geometry><box size="0.0415 0.05 0.08"/></geometry>
    </collision>
  </link>

  <joint name="tail_joint_2" type="revolute">
    <parent link="peduncle_front"/>
    <child link="peduncle_rear"/>
    <origin xyz="-0.0415 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" velocity="10.0" effort="5.0"/>
  </joint>

  <link name="peduncle_rear">
    <inertial>
      <origin xyz="-0.02075 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.0000215" iyz="0" izz="0.0000215"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/peduncle.obj" scale="0.5 1 1"/></geometry>
      <material name="fish_blue_light"><color rgba="0.30 0.55 0.85 1.0"/></material>
    </visual>
    <collision>
      <origin xyz="-0.02075 0 0" rpy="0 0 0"/>
      <geometry><box size="0.0415 0.05 0.08"/></geometry>
    </collision>
  </link>

  <joint name="tail_joint_3" type="revolute">
    <parent link="peduncle_rear"/>
    <child link="caudal"/>
    <origin xyz="-0.0415 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.9" upper="0.9" velocity="12.0" effort="5.0"/>
  </joint>

  <link name="caudal">
    <inertial>
      <origin xyz="-0.0835 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.000465" iyz="0" izz="0.000465"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/caudal_body.obj" scale="1 1 1"/></geometry>
      <material name="fish_blue_light"><color rgba="0.30 0.55 0.85 1.0"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/caudal_fin.obj" scale="1 1 1"/></geometry>
      <material name="fin_orange"><color rgba="0.95 0.55 0.15 1.0"/></material>
    </visual>
    <collision>
      <origin xyz="-0.12 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.01 0.12"/></geometry>
    </collision>
  </link>

  <!-- The caudal fin's trailing edge, where the Lighthill reactive force acts. -->
  <joint name="trailing_edge_joint" type="fixed">
    <parent link="caudal"/>
    <child link="trailing_edge"/>
    <origin xyz="-0.167 0 0" rpy="0 0 0"/>
  </joint>
  <link name="trailing_edge"/>
</robot>

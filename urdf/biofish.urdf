<?xml version="1.0"?>
<!--
  biofish: a 0.5 m carangiform robotic fish (free head + two revolute tail joints).

  Frames: every link frame has x forward (toward the nose), y to the left, z up.
  The head link frame sits at the head's centre of buoyancy (the body's centre of
  volume); the head's centre of gravity is 10 mm below it, so the whole fish has its
  centre of gravity 8 mm below its centre of buoyancy (docs/physics.md §3).
  Masses and inertias: docs/physics.md §2 (head ellipsoid 2.0 kg, peduncle 0.3 kg,
  caudal link with fin 0.2 kg; slender-rod inertias m l^2 / 12 for the tail links).
  Hydrodynamic parameters are not in this file: see biofish_hydro.toml beside it.
  The paper's own plant (its ref. [27]) is unknown: this is our plant, not theirs.
-->
<robot name="biofish">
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
    <child link="peduncle"/>
    <origin xyz="-0.125 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.6" velocity="8.0" effort="5.0"/>
  </joint>

  <link name="peduncle">
    <inertial>
      <origin xyz="-0.0415 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00006" ixy="0" ixz="0" iyy="0.000172" iyz="0" izz="0.000172"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/peduncle.obj" scale="1 1 1"/></geometry>
      <material name="fish_blue_light"><color rgba="0.30 0.55 0.85 1.0"/></material>
    </visual>
    <collision>
      <origin xyz="-0.0415 0 0" rpy="0 0 0"/>
      <geometry><box size="0.083 0.05 0.08"/></geometry>
    </collision>
  </link>

  <joint name="tail_joint_2" type="revolute">
    <parent link="peduncle"/>
    <child link="caudal"/>
    <origin xyz="-0.083 0 0" rpy="0 0 0"/>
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

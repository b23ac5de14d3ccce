<?xml version="1.0"?>
<robot name="pnmpc_space_robot">
  <mujoco>
    <compiler fusestatic="false" discardvisual="true" balanceinertia="false" inertiafromgeom="false" autolimits="true" />
  </mujoco>
  <link name="base_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="40.0" />
      <inertia ixx="1.1300000000000001" ixy="0.0" ixz="0.0" iyy="1.1300000000000001" iyz="0.0" izz="1.6600000000000001" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.5 0.5 0.3" />
      </geometry>
      <material name="base_link_material">
        <color rgba="0.75 0.75 0.78 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.5 0.5 0.3" />
      </geometry>
    </collision>
  </link>
  <link name="left_link_1">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <mass value="1.0" />
      <inertia ixx="0.0017" ixy="0.0" ixz="0.0" iyy="0.0017" iyz="0.0" izz="0.0017" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="left_link_1_material">
        <color rgba="0.20 0.45 0.85 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="left_joint_1" type="revolute">
    <origin xyz="0.0 0.2 0.15" rpy="0.0 0.0 0.0" />
    <parent link="base_link" />
    <child link="left_link_1" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="left_link_2">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <mass value="1.0" />
      <inertia ixx="0.0017" ixy="0.0" ixz="0.0" iyy="0.0017" iyz="0.0" izz="0.0017" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="left_link_2_material">
        <color rgba="0.20 0.45 0.85 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="left_joint_2" type="revolute">
    <origin xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0" />
    <parent link="left_link_1" />
    <child link="left_link_2" />
    <axis xyz="0.0 1.0 0.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="left_link_3">
    <inertial>
      <origin xyz="0.215 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="3.0" />
      <inertia ixx="0.005" ixy="0.0" ixz="0.0" iyy="0.04870000000000001" iyz="0.0" izz="0.04870000000000001" />
    </inertial>
    <visual>
      <origin xyz="0.215 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.43 0.1 0.1" />
      </geometry>
      <material name="left_link_3_material">
        <color rgba="0.20 0.45 0.85 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.215 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.43 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="left_joint_3" type="revolute">
    <origin xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0" />
    <parent link="left_link_2" />
    <child link="left_link_3" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="left_link_4">
    <inertial>
      <origin xyz="0.32 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="5.0" />
      <inertia ixx="0.0083" ixy="0.0" ixz="0.0" iyy="0.1748" iyz="0.0" izz="0.1748" />
    </inertial>
    <visual>
      <origin xyz="0.32 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.64 0.1 0.1" />
      </geometry>
      <material name="left_link_4_material">
        <color rgba="0.20 0.45 0.85 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.32 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.64 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="left_joint_4" type="revolute">
    <origin xyz="0.43 0.0 0.0" rpy="0.0 0.0 0.0" />
    <parent link="left_link_3" />
    <child link="left_link_4" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="left_link_5">
    <inertial>
      <origin xyz="0.05 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="3.0" />
      <inertia ixx="0.005" ixy="0.0" ixz="0.0" iyy="0.005" iyz="0.0" izz="0.005" />
    </inertial>
    <visual>
      <origin xyz="0.05 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="left_link_5_material">
        <color rgba="0.20 0.45 0.85 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.05 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="left_joint_5" type="revolute">
    <origin xyz="0.64 0.0 0.0" rpy="0.0 0.0 0.0" />
    <parent link="left_link_4" />
    <child link="left_link_5" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="left_link_6">
    <inertial>
      <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0" />
      <mass value="1.0" />
      <inertia ixx="0.0017" ixy="0.0" ixz="0.0" iyy="0.0017" iyz="0.0" izz="0.0017" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="left_link_6_material">
        <color rgba="0.20 0.45 0.85 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="left_joint_6" type="revolute">
    <origin xyz="0.1 0.0 0.0" rpy="0.0 0.0 0.0" />
    <parent link="left_link_5" />
    <child link="left_link_6" />
    <axis xyz="0.0 1.0 0.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="left_link_7">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <mass value="3.0" />
      <inertia ixx="0.005" ixy="0.0" ixz="0.0" iyy="0.005" iyz="0.0" izz="0.005" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="left_link_7_material">
        <color rgba="0.20 0.45 0.85 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="left_joint_7" type="revolute">
    <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
    <parent link="left_link_6" />
    <child link="left_link_7" />
    <axis xyz="1.0 0.0 0.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="left_ee" />
  <joint name="left_ee_joint" type="fixed">
    <origin xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0" />
    <parent link="left_link_7" />
    <child link="left_ee" />
  </joint>
  <link name="right_link_1">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <mass value="1.0" />
      <inertia ixx="0.0017" ixy="0.0" ixz="0.0" iyy="0.0017" iyz="0.0" izz="0.0017" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="right_link_1_material">
        <color rgba="0.85 0.35 0.20 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="right_joint_1" type="revolute">
    <origin xyz="0.0 -0.2 0.15" rpy="0.0 0.0 0.0" />
    <parent link="base_link" />
    <child link="right_link_1" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="right_link_2">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <mass value="1.0" />
      <inertia ixx="0.0017" ixy="0.0" ixz="0.0" iyy="0.0017" iyz="0.0" izz="0.0017" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="right_link_2_material">
        <color rgba="0.85 0.35 0.20 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="right_joint_2" type="revolute">
    <origin xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0" />
    <parent link="right_link_1" />
    <child link="right_link_2" />
    <axis xyz="0.0 1.0 0.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="right_link_3">
    <inertial>
      <origin xyz="0.215 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="3.0" />
      <inertia ixx="0.005" ixy="0.0" ixz="0.0" iyy="0.04870000000000001" iyz="0.0" izz="0.04870000000000001" />
    </inertial>
    <visual>
      <origin xyz="0.215 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.43 0.1 0.1" />
      </geometry>
      <material name="right_link_3_material">
        <color rgba="0.85 0.35 0.20 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.215 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.43 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="right_joint_3" type="revolute">
    <origin xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0" />
    <parent link="right_link_2" />
    <child link="right_link_3" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="right_link_4">
    <inertial>
      <origin xyz="0.32 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="5.0" />
      <inertia ixx="0.0083" ixy="0.0" ixz="0.0" iyy="0.1748" iyz="0.0" izz="0.1748" />
    </inertial>
    <visual>
      <origin xyz="0.32 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.64 0.1 0.1" />
      </geometry>
      <material name="right_link_4_material">
        <color rgba="0.85 0.35 0.20 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.32 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.64 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="right_joint_4" type="revolute">
    <origin xyz="0.43 0.0 0.0" rpy="0.0 0.0 0.0" />
    <parent link="right_link_3" />
    <child link="right_link_4" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="right_link_5">
    <inertial>
      <origin xyz="0.05 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="3.0" />
      <inertia ixx="0.005" ixy="0.0" ixz="0.0" iyy="0.005" iyz="0.0" izz="0.005" />
    </inertial>
    <visual>
      <origin xyz="0.05 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="right_link_5_material">
        <color rgba="0.85 0.35 0.20 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.05 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="right_joint_5" type="revolute">
    <origin xyz="0.64 0.0 0.0" rpy="0.0 0.0 0.0" />
    <parent link="right_link_4" />
    <child link="right_link_5" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="right_link_6">
    <inertial>
      <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0" />
      <mass value="1.0" />
      <inertia ixx="0.0017" ixy="0.0" ixz="0.0" iyy="0.0017" iyz="0.0" izz="0.0017" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="right_link_6_material">
        <color rgba="0.85 0.35 0.20 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.025" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="right_joint_6" type="revolute">
    <origin xyz="0.1 0.0 0.0" rpy="0.0 0.0 0.0" />
    <parent link="right_link_5" />
    <child link="right_link_6" />
    <axis xyz="0.0 1.0 0.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="right_link_7">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <mass value="3.0" />
      <inertia ixx="0.005" ixy="0.0" ixz="0.0" iyy="0.005" iyz="0.0" izz="0.005" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
      <material name="right_link_7_material">
        <color rgba="0.85 0.35 0.20 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.1 0.1 0.1" />
      </geometry>
    </collision>
  </link>
  <joint name="right_joint_7" type="revolute">
    <origin xyz="0.0 0.0 0.05" rpy="0.0 0.0 0.0" />
    <parent link="right_link_6" />
    <child link="right_link_7" />
    <axis xyz="1.0 0.0 0.0" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50.0" velocity="100.0" />
  </joint>
  <link name="right_ee" />
  <joint name="right_ee_joint" type="fixed">
    <origin xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0" />
    <parent link="right_link_7" />
    <child link="right_ee" />
  </joint>
  <link name="payload">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0" />
      <mass value="10.0" />
      <inertia ixx="0.8300000000000001" ixy="0.0" ixz="0.0" iyy="0.8300000000000001" iyz="0.0" izz="0.8300000000000001" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.4 1.0 0.4" />
      </geometry>
      <material name="payload_material">
        <color rgba="0.85 0.75 0.30 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.4 1.0 0.4" />
      </geometry>
    </collision>
  </link>
  <joint name="payload_joint" type="fixed">
    <origin xyz="0.15 -0.3 0.2" rpy="0.0 0.0 0.0" />
    <parent link="right_ee" />
    <child link="payload" />
  </joint>
</robot>

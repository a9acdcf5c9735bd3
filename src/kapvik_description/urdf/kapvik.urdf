<?xml version="1.0"?>
<robot name="kapvik_arm">
  <!-- Generated from config/kapvik.yaml by `make urdf`. Do not edit by hand: edit the YAML and run `make urdf` again; tests/test_mass_model_urdf.py fails when this copy is stale. -->
  <material name="tube">
    <color rgba="0.75 0.75 0.78 1" />
  </material>
  <material name="housing">
    <color rgba="0.15 0.15 0.15 1" />
  </material>
  <material name="scoop">
    <color rgba="0.85 0.45 0.1 1" />
  </material>
  <link name="arm_base" />
  <link name="azimuth_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <mass value="1.28" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
    <visual name="azimuth_joint_housing">
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <cylinder radius="0.03" length="0.06" />
      </geometry>
      <material name="housing" />
    </visual>
  </link>
  <joint name="azimuth_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0" />
    <parent link="arm_base" />
    <child link="azimuth_link" />
    <axis xyz="0 0 1" />
    <limit lower="-2.792526803190927" upper="1.7453292519943295" effort="72.828" velocity="0.12840636639672565" />
  </joint>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0.3939781482042594 0 0" rpy="0 0 0" />
      <mass value="1.7576920041761497" />
      <inertia ixx="0.00013310450551176617" ixy="0" ixz="0" iyy="0.020072132199268556" iyz="0" izz="0.020072132199268556" />
    </inertial>
    <visual name="shoulder_joint_housing">
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <cylinder radius="0.03" length="0.06" />
      </geometry>
      <material name="housing" />
    </visual>
    <visual name="upper_arm_link_tube">
      <origin xyz="0.22 0 0" rpy="0 1.5707963267948966 0" />
      <geometry>
        <cylinder radius="0.02" length="0.44" />
      </geometry>
      <material name="tube" />
    </visual>
  </link>
  <joint name="shoulder_joint" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963267948966 -1.5707963267948966 0" />
    <parent link="azimuth_link" />
    <child link="upper_arm_link" />
    <axis xyz="0 0 1" />
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="72.828" velocity="0.12840636639672565" />
  </joint>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0.3761487374426067 0 0" rpy="0 0 0" />
      <mass value="1.0544052770932475" />
      <inertia ixx="0.00013915471030775557" ixy="0" ixz="0" iyy="0.01976940330132578" iyz="0" izz="0.01976940330132578" />
    </inertial>
    <visual name="elbow_joint_housing">
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <cylinder radius="0.03" length="0.06" />
      </geometry>
      <material name="housing" />
    </visual>
    <visual name="forearm_link_tube">
      <origin xyz="0.23 0 0" rpy="0 1.5707963267948966 0" />
      <geometry>
        <cylinder radius="0.02" length="0.46" />
      </geometry>
      <material name="tube" />
    </visual>
  </link>
  <joint name="elbow_joint" type="revolute">
    <origin xyz="0.44 0 0" rpy="0 0 3.141592653589793" />
    <parent link="upper_arm_link" />
    <child link="forearm_link" />
    <axis xyz="0 0 1" />
    <limit lower="-2.6179938779914944" upper="1.9198621771937625" effort="45.951" velocity="0.20351197693065953" />
  </joint>
  <link name="scoop_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <mass value="0.5" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
    <visual name="wrist_joint_housing">
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <cylinder radius="0.03" length="0.06" />
      </geometry>
      <material name="housing" />
    </visual>
    <visual name="scoop">
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.04" />
      </geometry>
      <material name="scoop" />
    </visual>
  </link>
  <joint name="wrist_joint" type="revolute">
    <origin xyz="0.46 0 0" rpy="0 0 0" />
    <parent link="forearm_link" />
    <child link="scoop_link" />
    <axis xyz="0 0 1" />
    <limit lower="-1.5707963267948966" upper="0.08726646259971647" effort="58.089000000000006" velocity="0.16098708622873067" />
  </joint>
  <link name="tool0" />
  <joint name="tool0_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0" />
    <parent link="scoop_link" />
    <child link="tool0" />
  </joint>
</robot>

<?xml version="1.0"?>
<!-- TidyBot++-like holonomic base (Wu et al. 2024, arXiv 2412.10447), simplified for PyBullet:
     a 0.5 x 0.5 m body and four steerable wheels at (+-0.19, +-0.17) m, radius 0.05 m, as plain
     swerve modules (no caster offset; hmppi_ros/sim/wheels.py maps a twist to steer angle and
     wheel speed). Mass 40 kg in all: body 34 kg + 4 x (steer 0.5 kg + wheel 1.0 kg).
     base_link lies on the ground at the base centre, x forward; the arm mounts on the top plate
     at z = 0.34 m (the World attaches the pybullet_data Panda there at run time).
     Wheel collision shapes are spheres: a point contact that rolls along the wheel and resists
     sideways slip, and re-steers without scrubbing a cylinder edge. PyBullet recomputes the
     inertia tensors from the collision shapes (the Panda must not be loaded with
     URDF_USE_INERTIA_FROM_FILE); the tensors below are for tools that read the file. -->
<robot name="tidybot_base">
  <material name="body"><color rgba="0.30 0.32 0.36 1"/></material>
  <material name="plate"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="steel"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="rubber"><color rgba="0.08 0.08 0.08 1"/></material>

  <link name="base_link">
    <!-- Heavy parts (batteries, computer) sit low: centre of mass 0.15 m above the ground. -->
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="34.0"/>
      <inertia ixx="0.86" ixy="0" ixz="0" iyy="0.86" iyz="0" izz="1.42"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.22" rpy="0 0 0"/>
      <geometry><box size="0.5 0.5 0.22"/></geometry>
      <material name="body"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.335" rpy="0 0 0"/>
      <geometry><box size="0.46 0.46 0.01"/></geometry>
      <material name="plate"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.225" rpy="0 0 0"/>
      <geometry><box size="0.5 0.5 0.23"/></geometry>
    </collision>
  </link>
  <link name="steer_fl_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.05"/></geometry>
      <material name="steel"/>
    </visual>
  </link>
  <joint name="steer_fl_joint" type="revolute">
    <parent link="base_link"/>
    <child link="steer_fl_link"/>
    <origin xyz="0.19 0.17 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7" upper="1.7" effort="50" velocity="12"/>
  </joint>
  <link name="wheel_fl_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.05" length="0.04"/></geometry>
      <material name="rubber"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.001"/>
    </contact>
  </link>
  <joint name="wheel_fl_joint" type="continuous">
    <parent link="steer_fl_link"/>
    <child link="wheel_fl_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="40"/>
  </joint>
  <link name="steer_fr_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.05"/></geometry>
      <material name="steel"/>
    </visual>
  </link>
  <joint name="steer_fr_joint" type="revolute">
    <parent link="base_link"/>
    <child link="steer_fr_link"/>
    <origin xyz="0.19 -0.17 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7" upper="1.7" effort="50" velocity="12"/>
  </joint>
  <link name="wheel_fr_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.05" length="0.04"/></geometry>
      <material name="rubber"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.001"/>
    </contact>
  </link>
  <joint name="wheel_fr_joint" type="continuous">
    <parent link="steer_fr_link"/>
    <child link="wheel_fr_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="40"/>
  </joint>
  <link name="steer_rl_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.05"/></geometry>
      <material name="steel"/>
    </visual>
  </link>
  <joint name="steer_rl_joint" type="revolute">
    <parent link="base_link"/>
    <child link="steer_rl_link"/>
    <origin xyz="-0.19 0.17 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7" upper="1.7" effort="50" velocity="12"/>
  </joint>
  <link name="wheel_rl_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.05" length="0.04"/></geometry>
      <material name="rubber"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.001"/>
    </contact>
  </link>
  <joint name="wheel_rl_joint" type="continuous">
    <parent link="steer_rl_link"/>
    <child link="wheel_rl_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="40"/>
  </joint>
  <link name="steer_rr_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.05"/></geometry>
      <material name="steel"/>
    </visual>
  </link>
  <joint name="steer_rr_joint" type="revolute">
    <parent link="base_link"/>
    <child link="steer_rr_link"/>
    <origin xyz="-0.19 -0.17 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7" upper="1.7" effort="50" velocity="12"/>
  </joint>
  <link name="wheel_rr_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.05" length="0.04"/></geometry>
      <material name="rubber"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.001"/>
    </contact>
  </link>
  <joint name="wheel_rr_joint" type="continuous">
    <parent link="steer_rr_link"/>
    <child link="wheel_rr_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="40"/>
  </joint>
</robot>

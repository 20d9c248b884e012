<?xml version='1.0' encoding='utf-8'?>
<robot name="human2d_10dof">
  <link name="world"/>
  <link name="forward_slider"/>
  <link name="up_slider"/>
  <link name="pelvis"/>
  <link name="trunk">
    <inertial>
      <origin xyz="0.0 0.387 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="45.447"/>
      <inertia ixx="2.551025417" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="2.551025417"/>
    </inertial>
    <visual name="trunk_visual">
      <geometry>
        <cylinder radius="0.12" length="0.57"/>
      </geometry>
      <origin xyz="0.0 0.285 0.0" rpy="-1.5707963267948966 -0.0 0.0"/>
      <material name="trunk_visual_material">
        <color rgba="0.85 0.65 0.5 1.0"/>
      </material>
    </visual>
    <visual name="head_visual">
      <geometry>
        <sphere radius="0.11"/>
      </geometry>
      <origin xyz="0.0 0.691 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="head_material">
        <color rgba="0.85 0.65 0.5 1.0"/>
      </material>
    </visual>
  </link>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.0 -0.15 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="4.072"/>
      <inertia ixx="0.030544088" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.030544088"/>
    </inertial>
    <visual name="upper_arm_visual">
      <geometry>
        <cylinder radius="0.045" length="0.339"/>
      </geometry>
      <origin xyz="0.0 -0.1695 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
      <material name="upper_arm_visual_material">
        <color rgba="0.85 0.65 0.5 1.0"/>
      </material>
    </visual>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0.0 -0.138 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="3.877"/>
      <inertia ixx="0.018965267" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.018965267"/>
    </inertial>
    <visual name="forearm_visual">
      <geometry>
        <cylinder radius="0.04" length="0.311"/>
      </geometry>
      <origin xyz="0.0 -0.1555 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
      <material name="forearm_visual_material">
        <color rgba="0.85 0.65 0.5 1.0"/>
      </material>
    </visual>
  </link>
  <link name="thigh">
    <inertial>
      <origin xyz="0.0 -0.226 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="20.35"/>
      <inertia ixx="0.36758765" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.36758765"/>
    </inertial>
    <visual name="thigh_visual">
      <geometry>
        <cylinder radius="0.075" length="0.465"/>
      </geometry>
      <origin xyz="0.0 -0.2325 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
      <material name="thigh_visual_material">
        <color rgba="0.85 0.65 0.5 1.0"/>
      </material>
    </visual>
  </link>
  <link name="shank">
    <inertial>
      <origin xyz="0.0 -0.221 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="7.988"/>
      <inertia ixx="0.134987328" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.134987328"/>
    </inertial>
    <visual name="shank_visual">
      <geometry>
        <cylinder radius="0.055" length="0.433"/>
      </geometry>
      <origin xyz="0.0 -0.2165 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
      <material name="shank_visual_material">
        <color rgba="0.85 0.65 0.5 1.0"/>
      </material>
    </visual>
  </link>
  <link name="hind_foot">
    <inertial>
      <origin xyz="0.0 0.0 0.055" rpy="0.0 -0.0 0.0"/>
      <mass value="1.794"/>
      <inertia ixx="0.04328115" ixy="0.0" ixz="0.0" iyy="0.04328115" iyz="0.0" izz="0.0"/>
    </inertial>
    <visual name="hind_foot_visual">
      <geometry>
        <cylinder radius="0.035" length="0.2"/>
      </geometry>
      <origin xyz="0.0 0.0 0.1" rpy="0.0 -0.0 0.0"/>
      <material name="hind_foot_visual_material">
        <color rgba="0.85 0.65 0.5 1.0"/>
      </material>
    </visual>
  </link>
  <link name="fore_foot">
    <inertial>
      <origin xyz="0.0 0.0 0.025" rpy="0.0 -0.0 0.0"/>
      <mass value="0.199"/>
      <inertia ixx="0.008875625" ixy="0.0" ixz="0.0" iyy="0.008875625" iyz="0.0" izz="0.0"/>
    </inertial>
    <visual name="fore_foot_visual">
      <geometry>
        <cylinder radius="0.03" length="0.05"/>
      </geometry>
      <origin xyz="0.0 0.0 0.025" rpy="0.0 -0.0 0.0"/>
      <material name="fore_foot_visual_material">
        <color rgba="0.85 0.65 0.5 1.0"/>
      </material>
    </visual>
  </link>
  <link name="wrist">
    <visual name="box_visual">
      <geometry>
        <box size="0.3 0.25 0.3"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="box_material">
        <color rgba="0.6 0.4 0.2 1.0"/>
      </material>
    </visual>
  </link>
  <link name="toe"/>
  <link name="ankle"/>
  <link name="ball"/>
  <link name="heel"/>
  <joint name="global_forward" type="prismatic">
    <parent link="world"/>
    <child link="forward_slider"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="500.0" velocity="10.0" lower="-5.0" upper="5.0"/>
  </joint>
  <joint name="global_up" type="prismatic">
    <parent link="forward_slider"/>
    <child link="up_slider"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="500.0" velocity="10.0" lower="-5.0" upper="5.0"/>
  </joint>
  <joint name="global_rotation" type="revolute">
    <parent link="up_slider"/>
    <child link="pelvis"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="500.0" velocity="10.0" lower="-0.174532925199" upper="0.174532925199"/>
  </joint>
  <joint name="spine" type="revolute">
    <parent link="pelvis"/>
    <child link="trunk"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="400.0" velocity="10.0" lower="0.0" upper="2.094395102393"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="trunk"/>
    <child link="upper_arm"/>
    <origin xyz="0.0 0.57 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="184.0" velocity="10.0" lower="-3.14159265359" upper="1.570796326795"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.0 -0.339 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="120.6" velocity="10.0" lower="-2.617993877991" upper="0.0"/>
  </joint>
  <joint name="hip" type="revolute">
    <parent link="pelvis"/>
    <child link="thigh"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="408.0" velocity="10.0" lower="-2.617993877991" upper="1.570796326795"/>
  </joint>
  <joint name="knee" type="revolute">
    <parent link="thigh"/>
    <child link="shank"/>
    <origin xyz="0.0 -0.465 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="518.2" velocity="10.0" lower="0.0" upper="2.443460952792"/>
  </joint>
  <joint name="ankle" type="revolute">
    <parent link="shank"/>
    <child link="hind_foot"/>
    <origin xyz="0.0 -0.433 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="170.6" velocity="10.0" lower="-0.349065850399" upper="1.047197551197"/>
  </joint>
  <joint name="mtp" type="revolute">
    <parent link="hind_foot"/>
    <child link="fore_foot"/>
    <origin xyz="0.0 0.0 0.2" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="140.0" velocity="10.0" lower="-1.047197551197" upper="0.0"/>
  </joint>
  <joint name="wrist_point" type="fixed">
    <parent link="forearm"/>
    <child link="wrist"/>
    <origin xyz="0.0 -0.311 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="toe_point" type="fixed">
    <parent link="fore_foot"/>
    <child link="toe"/>
    <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="ankle_point" type="fixed">
    <parent link="hind_foot"/>
    <child link="ankle"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="ball_point" type="fixed">
    <parent link="hind_foot"/>
    <child link="ball"/>
    <origin xyz="0.0 0.0 0.2" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="heel_point" type="fixed">
    <parent link="hind_foot"/>
    <child link="heel"/>
    <origin xyz="0.0 0.0 -0.05" rpy="0.0 -0.0 0.0"/>
  </joint>
</robot>

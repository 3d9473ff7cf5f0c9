<?xml version="1.0"?>
<!-- gestadapt demo humanoid: an upper body of our own for `gestadapt demo`
     and the tests. Torso frame: x forward, y left, z up, origin at the
     pelvis. Two 7-DoF arms (shoulder pitch/roll/yaw, elbow, wrist
     yaw/pitch/roll), upper arm 0.30 m, forearm 0.27 m, palm centre 0.08 m
     past the wrist; arms hang straight down at the zero pose. Simple
     primitives only, so any URDF reader (MuJoCo included) loads it. -->
<robot name="gestadapt_demo_humanoid">
  <link name="torso">
    <inertial><origin xyz="0 0 0"/><mass value="8.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 0.25"/><geometry><cylinder radius="0.12" length="0.45"/></geometry></visual>
    <collision><origin xyz="0 0 0.25"/><geometry><cylinder radius="0.12" length="0.45"/></geometry></collision>
  </link>
  <link name="head">
    <inertial><origin xyz="0 0 0"/><mass value="2.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><sphere radius="0.1"/></geometry></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><sphere radius="0.1"/></geometry></collision>
  </link>
  <joint name="neck_fixed" type="fixed">
    <origin xyz="0 0 0.50" rpy="0 0 0"/>
    <parent link="torso"/>
    <child link="head"/>
  </joint>
  <link name="left_shoulder_pitch_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="left_shoulder_pitch_joint" type="revolute">
    <origin xyz="0 0.17 0.42" rpy="0 0 0"/>
    <parent link="torso"/>
    <child link="left_shoulder_pitch_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="1.0" effort="20" velocity="10"/>
  </joint>
  <link name="left_shoulder_roll_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="left_shoulder_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="left_shoulder_pitch_link"/>
    <child link="left_shoulder_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.3" upper="2.6" effort="20" velocity="10"/>
  </joint>
  <link name="left_shoulder_yaw_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.04" length="0.30"/></geometry></visual>
    <collision><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.04" length="0.30"/></geometry></collision>
  </link>
  <joint name="left_shoulder_yaw_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="left_shoulder_roll_link"/>
    <child link="left_shoulder_yaw_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="20" velocity="10"/>
  </joint>
  <link name="left_elbow_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 -0.135"/><geometry><cylinder radius="0.035" length="0.27"/></geometry></visual>
    <collision><origin xyz="0 0 -0.135"/><geometry><cylinder radius="0.035" length="0.27"/></geometry></collision>
  </link>
  <joint name="left_elbow_joint" type="revolute">
    <origin xyz="0 0 -0.30" rpy="0 0 0"/>
    <parent link="left_shoulder_yaw_link"/>
    <child link="left_elbow_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4" upper="0.0" effort="20" velocity="10"/>
  </joint>
  <link name="left_wrist_yaw_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="left_wrist_yaw_joint" type="revolute">
    <origin xyz="0 0 -0.27" rpy="0 0 0"/>
    <parent link="left_elbow_link"/>
    <child link="left_wrist_yaw_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="20" velocity="10"/>
  </joint>
  <link name="left_wrist_pitch_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="left_wrist_pitch_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="left_wrist_yaw_link"/>
    <child link="left_wrist_pitch_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2" upper="1.2" effort="20" velocity="10"/>
  </joint>
  <link name="left_wrist_roll_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="left_wrist_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="left_wrist_pitch_link"/>
    <child link="left_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.6" upper="0.6" effort="20" velocity="10"/>
  </joint>
  <link name="left_palm">
    <inertial><origin xyz="0 0 0"/><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.03 0.08 0.10"/></geometry></visual>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.03 0.08 0.10"/></geometry></collision>
  </link>
  <joint name="left_palm_fixed" type="fixed">
    <origin xyz="0 0 -0.08" rpy="0 0 0"/>
    <parent link="left_wrist_roll_link"/>
    <child link="left_palm"/>
  </joint>
  <link name="right_shoulder_pitch_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="right_shoulder_pitch_joint" type="revolute">
    <origin xyz="0 -0.17 0.42" rpy="0 0 0"/>
    <parent link="torso"/>
    <child link="right_shoulder_pitch_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="1.0" effort="20" velocity="10"/>
  </joint>
  <link name="right_shoulder_roll_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="right_shoulder_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="right_shoulder_pitch_link"/>
    <child link="right_shoulder_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.6" upper="0.3" effort="20" velocity="10"/>
  </joint>
  <link name="right_shoulder_yaw_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.04" length="0.30"/></geometry></visual>
    <collision><origin xyz="0 0 -0.15"/><geometry><cylinder radius="0.04" length="0.30"/></geometry></collision>
  </link>
  <joint name="right_shoulder_yaw_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="right_shoulder_roll_link"/>
    <child link="right_shoulder_yaw_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="20" velocity="10"/>
  </joint>
  <link name="right_elbow_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 -0.135"/><geometry><cylinder radius="0.035" length="0.27"/></geometry></visual>
    <collision><origin xyz="0 0 -0.135"/><geometry><cylinder radius="0.035" length="0.27"/></geometry></collision>
  </link>
  <joint name="right_elbow_joint" type="revolute">
    <origin xyz="0 0 -0.30" rpy="0 0 0"/>
    <parent link="right_shoulder_yaw_link"/>
    <child link="right_elbow_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4" upper="0.0" effort="20" velocity="10"/>
  </joint>
  <link name="right_wrist_yaw_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="right_wrist_yaw_joint" type="revolute">
    <origin xyz="0 0 -0.27" rpy="0 0 0"/>
    <parent link="right_elbow_link"/>
    <child link="right_wrist_yaw_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="20" velocity="10"/>
  </joint>
  <link name="right_wrist_pitch_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="right_wrist_pitch_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="right_wrist_yaw_link"/>
    <child link="right_wrist_pitch_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2" upper="1.2" effort="20" velocity="10"/>
  </joint>
  <link name="right_wrist_roll_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="right_wrist_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="right_wrist_pitch_link"/>
    <child link="right_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.6" upper="0.6" effort="20" velocity="10"/>
  </joint>
  <link name="right_palm">
    <inertial><origin xyz="0 0 0"/><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.03 0.08 0.10"/></geometry></visual>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.03 0.08 0.10"/></geometry></collision>
  </link>
  <joint name="right_palm_fixed" type="fixed">
    <origin xyz="0 0 -0.08" rpy="0 0 0"/>
    <parent link="right_wrist_roll_link"/>
    <child link="right_palm"/>
  </joint>
</robot>

<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 14 R820 with a Robotiq 3-finger gripper in pinch mode, written by pushgrasp from
  public kinematic data (datasheet offsets d1 = 0.360, d3 = 0.420, d5 = 0.400, d7 = 0.126 m; limits
  ±170, ±120, ±170, ±120, ±170, ±120, ±175°; speeds 85, 85, 100, 75, 130, 135, 135 °/s; link masses
  about 4, 4, 3, 2.7, 1.7, 1.8, 0.3 kg). At q = 0 the arm points straight up; joints 1, 3, 5, 7
  turn about z, joints 2, 4, 6 about ±y. Collision geometry: cylinders per link.
  The gripper in pinch mode is a two-sided parallel jaw: two finger pads on prismatic joints
  along the hand's y axis, 0–77.5 mm each (aperture up to 155 mm), force 15–60 N.
  The "tcp" link is the grasp frame: x = approach, y = closing, z = hand axis; origin midway
  between the pads, 15 mm above the fingertips.
-->
<robot name="iiwa14_robotiq_pinch">
  <link name="link_0">
    <inertial><origin xyz="-0.1 0 0.07"/><mass value="5.0"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.03"/></inertial>
    <collision><origin xyz="0 0 0.075"/><geometry><cylinder radius="0.11" length="0.15"/></geometry></collision>
  </link>
  <joint name="joint_a1" type="revolute">
    <parent link="link_0"/><child link="link_1"/>
    <origin xyz="0 0 0.1575"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="320" velocity="1.48353"/>
  </joint>
  <link name="link_1">
    <inertial><origin xyz="0 -0.03 0.12"/><mass value="4.0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.09" iyz="0" izz="0.02"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.08" length="0.2"/></geometry></collision>
  </link>
  <joint name="joint_a2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0 0 0.2025"/><axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="320" velocity="1.48353"/>
  </joint>
  <link name="link_2">
    <inertial><origin xyz="0.0003 0.059 0.042"/><mass value="4.0"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.044"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.075" length="0.16"/></geometry></collision>
  </link>
  <joint name="joint_a3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0 0 0.2045"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="176" velocity="1.74533"/>
  </joint>
  <link name="link_3">
    <inertial><origin xyz="0 0.03 0.13"/><mass value="3.0"/><inertia ixx="0.08" ixy="0" ixz="0" iyy="0.075" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.07" length="0.2"/></geometry></collision>
  </link>
  <joint name="joint_a4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0 0 0.2155"/><axis xyz="0 -1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="176" velocity="1.309"/>
  </joint>
  <link name="link_4">
    <inertial><origin xyz="0 0.067 0.034"/><mass value="2.7"/><inertia ixx="0.03" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.029"/></inertial>
    <collision><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.065" length="0.15"/></geometry></collision>
  </link>
  <joint name="joint_a5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0 0 0.1845"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="110" velocity="2.26893"/>
  </joint>
  <link name="link_5">
    <inertial><origin xyz="0.0001 0.021 0.076"/><mass value="1.7"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.005"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.06" length="0.18"/></geometry></collision>
  </link>
  <joint name="joint_a6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0 0 0.2155"/><axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="40" velocity="2.35619"/>
  </joint>
  <link name="link_6">
    <inertial><origin xyz="0 0.0006 0.0004"/><mass value="1.8"/><inertia ixx="0.005" ixy="0" ixz="0" iyy="0.0036" iyz="0" izz="0.0047"/></inertial>
    <collision><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.06" length="0.08"/></geometry></collision>
  </link>
  <joint name="joint_a7" type="revolute">
    <parent link="link_6"/><child link="link_7"/>
    <origin xyz="0 0 0.081"/><axis xyz="0 0 1"/>
    <limit lower="-3.05433" upper="3.05433" effort="40" velocity="2.35619"/>
  </joint>
  <link name="link_7">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <collision><origin xyz="0 0 0.0225"/><geometry><cylinder radius="0.045" length="0.045"/></geometry></collision>
  </link>
  <joint name="flange" type="fixed">
    <parent link="link_7"/><child link="hand"/>
    <origin xyz="0 0 0.045"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0 0 0.03"/><mass value="1.2"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.004"/></inertial>
    <collision><origin xyz="0 0 0.03"/><geometry><box size="0.07 0.12 0.06"/></geometry></collision>
  </link>
  <joint name="finger_left" type="prismatic">
    <parent link="hand"/><child link="finger_left"/>
    <origin xyz="0 0 0.06"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.0775" effort="60" velocity="0.11"/>
  </joint>
  <link name="finger_left">
    <inertial><origin xyz="0 0.006 0.03"/><mass value="0.1"/><inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.00002" iyz="0" izz="0.00001"/></inertial>
    <collision><origin xyz="0 0.006 0.03"/><geometry><box size="0.03 0.012 0.06"/></geometry></collision>
  </link>
  <joint name="finger_right" type="prismatic">
    <parent link="hand"/><child link="finger_right"/>
    <origin xyz="0 0 0.06"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.0775" effort="60" velocity="0.11"/>
  </joint>
  <link name="finger_right">
    <inertial><origin xyz="0 -0.006 0.03"/><mass value="0.1"/><inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.00002" iyz="0" izz="0.00001"/></inertial>
    <collision><origin xyz="0 -0.006 0.03"/><geometry><box size="0.03 0.012 0.06"/></geometry></collision>
  </link>
  <joint name="tcp" type="fixed">
    <parent link="hand"/><child link="tcp"/>
    <origin xyz="0 0 0.105" rpy="0 -1.5707963267948966 0"/>
  </joint>
  <link name="tcp"/>
</robot>

<?xml version="1.0"?>
<!-- FANUC M-16iB/20-class arm for drake_topt.
     Kinematics, joint limits, max speeds and link-side torque limits: published (see README.md).
     Masses, inertias, friction and rotor inertias: ESTIMATES (see README.md).
     Units SI. effort, damping, friction: link side. drake:rotor_inertia: motor side
     (Drake adds rotor_inertia * gear_ratio^2 to the mass matrix diagonal).
     Real arm: J3 is mechanically coupled to J2; modelled here as a plain serial chain. -->
<robot name="m16ib_payload20" xmlns:drake="http://drake.mit.edu">
  <link name="world"/>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
  </joint>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <mass value="63"/>
      <inertia ixx="1.31723" ixy="0" ixz="0" iyy="1.31723" iyz="0" izz="2.12625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.22" length="0.245"/></geometry>
      <material name="base_link_0"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0.05 0.04 0.14" rpy="0 0 0"/>
      <mass value="65"/>
      <inertia ixx="1.35417" ixy="0" ixz="0" iyy="1.58437" iyz="0" izz="1.96354"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0.14" rpy="0 0 0"/>
      <geometry><box size="0.42 0.38 0.28"/></geometry>
      <material name="link_1_0"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.15 0.13759 0.28" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.13" length="0.10"/></geometry>
      <material name="link_1_1"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0 -0.05 0.36" rpy="0 0 0"/>
      <mass value="40"/>
      <inertia ixx="2.86133" ixy="0" ixz="0" iyy="2.83333" iyz="0" izz="0.294667"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.03 0.385" rpy="0 0 0"/>
      <geometry><box size="0.16 0.10 0.90"/></geometry>
      <material name="link_2_0"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.13" length="0.12"/></geometry>
      <material name="link_2_1"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="-0.02 0 0.08" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="0.45" ixy="0" ixz="0" iyy="0.625" iyz="0" izz="0.625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.12" length="0.30"/></geometry>
      <material name="link_3_0"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.11" length="0.40"/></geometry>
      <material name="link_3_1"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="15"/>
      <inertia ixx="0.064" ixy="0" ixz="0" iyy="0.424" iyz="0" izz="0.424"/>
    </inertial>
    <visual>
      <origin xyz="0.28 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.07" length="0.56"/></geometry>
      <material name="link_4_0"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0.03 0 0" rpy="0 0 0"/>
      <mass value="6"/>
      <inertia ixx="0.017" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.0226"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
      <material name="link_5_0"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="-0.01 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00166667" ixy="0" ixz="0" iyy="0.000866667" iyz="0" izz="0.000866667"/>
    </inertial>
    <visual>
      <origin xyz="-0.01 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.05" length="0.02"/></geometry>
      <material name="link_6_0"><color rgba="0.95 0.8 0.1 1"/></material>
    </visual>
  </link>
  <link name="tool0"/>
  <!-- 20 kg payload (rated), COM 0.1 m in front of the flange on the J6 axis,
       inertia of a 0.16 m sphere of 20 kg: 2/5 m r^2 = 0.0512 kg m^2 -->
  <link name="payload">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="0.0512" ixy="0" ixz="0" iyy="0.0512" iyz="0" izz="0.0512"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.08"/></geometry>
      <material name="payload"><color rgba="0.2 0.4 0.9 1"/></material>
    </visual>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.245" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" velocity="2.8798" effort="1782.4"/>
    <!-- estimates: damping = 4% of effort at the max speed, friction = 2.5% of effort -->
    <dynamics damping="24.8" friction="44.6"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.15 0.18759 0.28" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="2.7925" velocity="2.8798" effort="1789.7"/>
    <!-- estimates: damping = 4% of effort at the max speed, friction = 2.5% of effort -->
    <dynamics damping="24.9" friction="44.7"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 -0.18759 0.77" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.9671" upper="5.0615" velocity="3.0543" effort="1647.2"/>
    <!-- estimates: damping = 4% of effort at the max speed, friction = 2.5% of effort -->
    <dynamics damping="21.6" friction="41.2"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.18425 0 0.1" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-3.4907" upper="3.4907" velocity="6.1087" effort="97.2"/>
    <!-- estimates: damping = 4% of effort at the max speed, friction = 2.5% of effort -->
    <dynamics damping="0.636" friction="2.43"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.55575 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.4435" upper="2.4435" velocity="5.9341" effort="108.5"/>
    <!-- estimates: damping = 4% of effort at the max speed, friction = 2.5% of effort -->
    <dynamics damping="0.731" friction="2.71"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-7.854" upper="7.854" velocity="9.0757" effort="79.1"/>
    <!-- estimates: damping = 4% of effort at the max speed, friction = 2.5% of effort -->
    <dynamics damping="0.349" friction="1.98"/>
  </joint>
  <joint name="joint_6-tool0" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="tool0-payload" type="fixed">
    <parent link="tool0"/>
    <child link="payload"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <transmission name="transmission_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_1">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_1">
      <!-- gear ratio = 1782.4 / 10.21; rotor inertia estimated, reflected J_m r^2 = 30.48 kg m^2 -->
      <drake:rotor_inertia value="0.001"/>
      <drake:gear_ratio value="174.5739471"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_2">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_2">
      <!-- gear ratio = 1789.7 / 10.21; rotor inertia estimated, reflected J_m r^2 = 30.73 kg m^2 -->
      <drake:rotor_inertia value="0.001"/>
      <drake:gear_ratio value="175.2889324"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_3">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_3">
      <!-- gear ratio = 1647.2 / 8.6; rotor inertia estimated, reflected J_m r^2 = 29.35 kg m^2 -->
      <drake:rotor_inertia value="0.0008"/>
      <drake:gear_ratio value="191.5348837"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_4">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_4">
      <!-- gear ratio = 97.2 / 4.3; rotor inertia estimated, reflected J_m r^2 = 0.1022 kg m^2 -->
      <drake:rotor_inertia value="0.0002"/>
      <drake:gear_ratio value="22.60465116"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_5">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_5">
      <!-- gear ratio = 108.5 / 1.58; rotor inertia estimated, reflected J_m r^2 = 0.2829 kg m^2 -->
      <drake:rotor_inertia value="6e-05"/>
      <drake:gear_ratio value="68.67088608"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_6">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_6">
      <!-- gear ratio = 79.1 / 1.58; rotor inertia estimated, reflected J_m r^2 = 0.1504 kg m^2 -->
      <drake:rotor_inertia value="6e-05"/>
      <drake:gear_ratio value="50.06329114"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>

<?xml version="1.0"?>
<!-- PUMA 560, standard-DH parameters of Corke & Armstrong-Helouvry (1994) as shipped in
     Corke's Robotics Toolbox.  Generated from the DH table; see README.md for every
     conversion and quirk.  Units SI.  effort/damping/friction: link side;
     drake:rotor_inertia: motor side (Drake adds rotor_inertia * gear_ratio^2). -->
<robot name="puma560" xmlns:drake="http://drake.mit.edu">
  <link name="world"/>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
  </joint>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.6"/></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0.6718" rpy="1.570796327 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="0.175" ixy="0" ixz="0" iyy="0.35" iyz="0" izz="0.175"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.3359" rpy="0 0 0"/>
      <geometry><box size="0.07 0.07 0.6718"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0.068 0.006 0.2275" rpy="0 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.13" ixy="0" ixz="0" iyy="0.524" iyz="0" izz="0.539"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.2159 0 0" rpy="0 0 0"/>
      <geometry><box size="0.4318 0.08 0.08"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="0 0.07 0.16415" rpy="-1.570796327 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.066" ixy="0" ixz="0" iyy="0.086" iyz="0" izz="0.0205"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.075025" rpy="0 0 0"/>
      <geometry><box size="0.07 0.07 0.15005"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0.01015 0 0.15005" rpy="0 0 0"/>
      <geometry><box size="0.0203 0.08 0.08"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0 1.163414459e-18 0.4508" rpy="1.570796327 0 0"/>
      <mass value="0.82"/>
      <inertia ixx="0.0018" ixy="0" ixz="0" iyy="0.0013" iyz="0" izz="0.0018"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="dark"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.2159" rpy="0 0 0"/>
      <geometry><box size="0.07 0.07 0.4318"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0 0 0" rpy="-1.570796327 0 0"/>
      <mass value="0.34"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="dark"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="0 0 0.032" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="4e-05"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="dark"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803" upper="2.792526803" velocity="6.4" effort="97.6"/>
    <!-- damping = B G^2 = 0.00148 * -62.6111^2; friction = |G| (|Tc+| + |Tc-|)/2 (ignored by Drake) -->
    <dynamics damping="5.80182" friction="25.9836"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0.6718" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7853981634" upper="3.926990817" velocity="3.7" effort="186.4"/>
    <!-- damping = B G^2 = 0.000817 * 107.815^2; friction = |G| (|Tc+| + |Tc-|)/2 (ignored by Drake) -->
    <dynamics damping="9.49687" friction="10.6198"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.926990817" upper="0.7853981634" velocity="7.4" effort="89.4"/>
    <!-- damping = B G^2 = 0.00138 * -53.7063^2; friction = |G| (|Tc+| + |Tc-|)/2 (ignored by Drake) -->
    <dynamics damping="3.98043" friction="6.3642"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.919862177" upper="2.967059728" velocity="5.3" effort="24.2"/>
    <!-- damping = B G^2 = 7.12e-05 * 76.0364^2; friction = |G| (|Tc+| + |Tc-|)/2 (ignored by Drake) -->
    <dynamics damping="0.411645" friction="1.06831"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0.4318" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.745329252" upper="1.745329252" velocity="5.6" effort="20.1"/>
    <!-- damping = B G^2 = 8.26e-05 * 71.923^2; friction = |G| (|Tc+| + |Tc-|)/2 (ignored by Drake) -->
    <dynamics damping="0.427283" friction="0.854445"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.64257581" upper="4.64257581" velocity="5.2" effort="21.3"/>
    <!-- damping = B G^2 = 3.67e-05 * 76.686^2; friction = |G| (|Tc+| + |Tc-|)/2 (ignored by Drake) -->
    <dynamics damping="0.215823" friction="0.55444"/>
  </joint>
  <link name="tool0"/>
  <!-- tool0 = DH frame 6 = link_6 * Tz(d6) Tx(a6) Rx(alpha6) = identity for this arm -->
  <joint name="joint_6-tool0" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <transmission name="transmission_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_1">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_1">
      <!-- published G = -62.6111 (sign = motor direction); Drake uses |G|.
           mechanicalReduction = 1: effort is already link side (Drake warns on other values) -->
      <drake:rotor_inertia value="0.0002"/>
      <drake:gear_ratio value="62.6111"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_2">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_2">
      <!-- published G = 107.815 (sign = motor direction); Drake uses |G|.
           mechanicalReduction = 1: effort is already link side (Drake warns on other values) -->
      <drake:rotor_inertia value="0.0002"/>
      <drake:gear_ratio value="107.815"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_3">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_3">
      <!-- published G = -53.7063 (sign = motor direction); Drake uses |G|.
           mechanicalReduction = 1: effort is already link side (Drake warns on other values) -->
      <drake:rotor_inertia value="0.0002"/>
      <drake:gear_ratio value="53.7063"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_4">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_4">
      <!-- published G = 76.0364 (sign = motor direction); Drake uses |G|.
           mechanicalReduction = 1: effort is already link side (Drake warns on other values) -->
      <drake:rotor_inertia value="3.3e-05"/>
      <drake:gear_ratio value="76.0364"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_5">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_5">
      <!-- published G = 71.923 (sign = motor direction); Drake uses |G|.
           mechanicalReduction = 1: effort is already link side (Drake warns on other values) -->
      <drake:rotor_inertia value="3.3e-05"/>
      <drake:gear_ratio value="71.923"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="transmission_6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_6">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_6">
      <!-- published G = 76.686 (sign = motor direction); Drake uses |G|.
           mechanicalReduction = 1: effort is already link side (Drake warns on other values) -->
      <drake:rotor_inertia value="3.3e-05"/>
      <drake:gear_ratio value="76.686"/>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>

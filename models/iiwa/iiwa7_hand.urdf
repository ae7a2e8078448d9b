<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 14 R820 (7 DOF) with a simple static hand, written for av_drake from the
  published iiwa 14 kinematics: base to joint-2 axis 0.36 m (0.1575 + 0.2025), joint 2 to
  joint 4 0.42 m (0.2045 + 0.2155), joint 4 to joint 6 0.40 m (0.1845 + 0.2155), joint 6 to
  flange 0.126 m (0.081 + 0.045).  Each iiwa_link_i frame sits on joint i with z along its
  axis (the layout of Drake's iiwa14 description).  Limits are the datasheet values:
  position +-170, +-120, +-170, +-120, +-170, +-120, +-175 deg; velocity 85, 85, 100, 75,
  130, 135, 135 deg/s; torque 320, 320, 176, 176, 110, 40, 40 N m.
  Masses and inertias are plausible values of the iiwa 14's size, not identified ones.

  The hand is one rigid body (palm plus two fixed fingers) welded to the flange; its z axis
  is the flange normal.  A held object is welded to the massless `object_mount` link between
  the fingers (z = approach direction, x across the finger gap).
  A magenta ball (`hand_marker`, visual only) on the palm lets vision find the hand.
  Geometry is primitive only (no meshes).
-->
<robot name="iiwa">
  <material name="iiwa_grey">
    <color rgba="0.62 0.63 0.65 1.0"/>
  </material>
  <material name="iiwa_orange">
    <color rgba="1.0 0.42 0.04 1.0"/>
  </material>
  <material name="iiwa_dark">
    <color rgba="0.2 0.2 0.22 1.0"/>
  </material>
  <!-- The hand (palm and fingers) is a saturated blue, like a coloured glove: its colour
       model (Ude et al. 2008, eq. 11) must tell it from the greys and whites of object labels. -->
  <material name="hand_blue">
    <color rgba="0.08 0.3 0.85 1.0"/>
  </material>
  <material name="hand_marker_magenta">
    <color rgba="1.0 0.0 1.0 1.0"/>
  </material>

  <link name="iiwa_link_0">
    <inertial>
      <origin xyz="-0.1 0 0.07" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.1575"/></geometry>
      <material name="iiwa_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.1575"/></geometry>
    </collision>
  </link>

  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="320" velocity="1.4835298641951802"/>
    <dynamics damping="0.5"/>
  </joint>

  <link name="iiwa_link_1">
    <inertial>
      <origin xyz="0 -0.03 0.12" rpy="0 0 0"/>
      <mass value="5.76"/>
      <inertia ixx="0.033" ixy="0" ixz="0" iyy="0.0333" iyz="0" izz="0.0123"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.18"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2025" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.15"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.18"/></geometry>
    </collision>
  </link>

  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="320" velocity="1.4835298641951802"/>
    <dynamics damping="0.5"/>
  </joint>

  <link name="iiwa_link_2">
    <inertial>
      <origin xyz="0 0.059 0.042" rpy="0 0 0"/>
      <mass value="6.35"/>
      <inertia ixx="0.0305" ixy="0" ixz="0" iyy="0.0304" iyz="0" izz="0.011"/>
    </inertial>
    <visual>
      <origin xyz="0 0.11 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.11 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
    </collision>
  </link>

  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="176" velocity="1.7453292519943295"/>
    <dynamics damping="0.5"/>
  </joint>

  <link name="iiwa_link_3">
    <inertial>
      <origin xyz="0 0.03 0.13" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.025" ixy="0" ixz="0" iyy="0.0238" iyz="0" izz="0.0076"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
    </collision>
  </link>

  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="176" velocity="1.3089969389957472"/>
    <dynamics damping="0.5"/>
  </joint>

  <link name="iiwa_link_4">
    <inertial>
      <origin xyz="0 0.067 0.034" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.017" ixy="0" ixz="0" iyy="0.0164" iyz="0" izz="0.006"/>
    </inertial>
    <visual>
      <origin xyz="0 0.1 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.15"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.1 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.15"/></geometry>
    </collision>
  </link>

  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="110" velocity="2.2689280275926285"/>
    <dynamics damping="0.5"/>
  </joint>

  <link name="iiwa_link_5">
    <inertial>
      <origin xyz="0.0001 0.021 0.076" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.0087" iyz="0" izz="0.00449"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.16"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.16"/></geometry>
    </collision>
  </link>

  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="40" velocity="2.356194490192345"/>
    <dynamics damping="0.5"/>
  </joint>

  <link name="iiwa_link_6">
    <inertial>
      <origin xyz="0 0.0006 0.0004" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.0049" ixy="0" ixz="0" iyy="0.0047" iyz="0" izz="0.0036"/>
    </inertial>
    <visual>
      <origin xyz="0 0.025 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.05"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.025 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.05"/></geometry>
    </collision>
  </link>

  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261909900767" upper="3.0543261909900767" effort="40" velocity="2.356194490192345"/>
    <dynamics damping="0.5"/>
  </joint>

  <link name="iiwa_link_7">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.045"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.045"/></geometry>
    </collision>
  </link>

  <!-- The flange face lies 0.045 m beyond joint 7 (0.126 m from the joint-6 axis). -->
  <joint name="iiwa_link_7-hand_fixed_joint" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="hand"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>

  <!-- Palm 0.145 x 0.05 x 0.04 and two fingers 0.015 x 0.03 x 0.08 with a 0.10 m gap. -->
  <link name="hand">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.000845" ixy="0" ixz="0" iyy="0.00177125" iyz="0" izz="0.00117625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.145 0.05 0.04"/></geometry>
      <material name="hand_blue"/>
    </visual>
    <!-- Hand marker for the hand-eye calibration: a magenta ball on the palm's -x end, found
         in the image by colour (visual only). -->
    <visual name="hand_marker">
      <origin xyz="-0.085 0 0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.016"/></geometry>
      <material name="hand_marker_magenta"/>
    </visual>
    <visual>
      <origin xyz="0.0575 0 0.08" rpy="0 0 0"/>
      <geometry><box size="0.015 0.03 0.08"/></geometry>
      <material name="hand_blue"/>
    </visual>
    <visual>
      <origin xyz="-0.0575 0 0.08" rpy="0 0 0"/>
      <geometry><box size="0.015 0.03 0.08"/></geometry>
      <material name="hand_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.145 0.05 0.04"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0575 0 0.08" rpy="0 0 0"/>
      <geometry><box size="0.015 0.03 0.08"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0575 0 0.08" rpy="0 0 0"/>
      <geometry><box size="0.015 0.03 0.08"/></geometry>
    </collision>
  </link>

  <!--
    Where a held object's frame is welded: centred between the fingers, 0.05 m above the
    palm (0.04 m short of the fingertips), same orientation as the hand.
  -->
  <joint name="hand-object_mount_fixed_joint" type="fixed">
    <parent link="hand"/>
    <child link="object_mount"/>
    <origin xyz="0 0 0.09" rpy="0 0 0"/>
  </joint>

  <link name="object_mount"/>

  <!-- One actuator per arm joint; Drake takes each effort limit from the joint. -->
  <transmission name="iiwa_joint_1_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_actuator_1">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_joint_2_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_2">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_actuator_2">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_joint_3_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_3">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_actuator_3">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_joint_4_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_4">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_actuator_4">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_joint_5_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_5">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_actuator_5">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_joint_6_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_6">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_actuator_6">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_joint_7_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_7">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_actuator_7">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>

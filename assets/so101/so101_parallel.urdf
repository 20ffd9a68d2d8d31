<?xml version="1.0"?>
<!--
  SO-101 follower arm with a PARALLEL two-finger gripper, 12 V STS3215 servos
  (the paper's RIGHT arm, whose fingertips carry 10x10 tactile pads).

  Arm links and joints are those of so101_standard.urdf (shared/facts/so101.md); only
  the servo voltage (stall torque, <limit effort>) and the gripper differ.

  Parallel gripper (the paper does not publish its geometry; this is our design):
  - the gripper servo turns a pinion of pitch radius 25 mm that drives two opposed
    racks, one per finger, so both fingers slide symmetrically along the gripper
    body's x axis (finger_b mirrors finger_a: <mimic>);
  - joint `gripper` is finger_a's slide, 0 (closed, pads touching) .. 45 mm per
    finger, i.e. a 0..90 mm opening; servo angle = slide / 0.025 m, 0..1.8 rad;
  - each finger carries a flat elastomer pad (link finger_*_pad, collision `pad`,
    22 x 22 x 3 mm, sensing face towards the grasp: the pad's local -x face) sized for
    a 10 x 10 taxel array at 2 mm pitch. The pad rides on a short slide joint along its
    normal (finger_*_pad, compression positive): haptic-twin gives it the elastomer's
    stiffness (URDF has no springs), so grip force follows how far the fingers close
    past contact, as on a real skin;
  - the pad centres sit on the tool point `gripperframe`, so the grasp centre is the
    same point as on the standard gripper.
  Jaw force at stall: the pinion torque is shared by the two racks, tau = 2 F r, so
  each finger presses with F = 2.94 N*m / (2 * 0.025 m) = 58.8 N.
  The slide joints carry the servo's figures reflected through the pinion (r = 0.025 m):
  effort 2.94 / r = 117.6 N (shared by both fingers), velocity 4.712 rad/s * r =
  0.1178 m/s, damping 0.60 / r^2 = 960 N*s/m, frictionloss 0.052 / r = 2.08 N (on the
  driven finger only: finger_b follows through the rack and adds none of its own).
-->
<robot name="so101_parallel">
  <link name="base">
    <inertial>
      <origin xyz="0.0137179 -5.2e-05 0.0334843" rpy="0 0 0"/>
      <mass value="0.147"/>
      <inertia ixx="0.000114686" iyy="0.000136117" izz="0.000130364" ixy="-4.59787e-07" ixz="4.97151e-06" iyz="9.75275e-08"/>
    </inertial>
    <visual>
      <origin xyz="0.0137 0 0.0251" rpy="0 0 0"/>
      <geometry><box size="0.096 0.111 0.055"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0137 0 0.0251" rpy="0 0 0"/>
      <geometry><box size="0.096 0.111 0.055"/></geometry>
    </collision>
  </link>
  <link name="shoulder">
    <inertial>
      <origin xyz="-0.0307604 -1.67e-05 -0.0252713" rpy="0 0 0"/>
      <mass value="0.100006"/>
      <inertia ixx="8.3759e-05" iyy="8.10403e-05" izz="2.39783e-05" ixy="7.55525e-08" ixz="-1.16342e-06" iyz="1.54663e-07"/>
    </inertial>
    <visual>
      <origin xyz="-0.025 -0.004 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.06 0.045 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.025 -0.004 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.06 0.045 0.05"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan" type="revolute">
    <parent link="base"/>
    <child link="shoulder"/>
    <origin xyz="0.0388353 0 0.0624" rpy="3.14159265 0 3.14159265"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.91986" upper="1.91986" effort="2.94" velocity="4.712"/>
    <dynamics damping="0.6" friction="0.052"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="-0.0898471 -0.00838224 0.0184089" rpy="0 0 0"/>
      <mass value="0.103"/>
      <inertia ixx="4.08002e-05" iyy="0.000147318" izz="0.000142487" ixy="-1.97819e-05" ixz="-4.03e-08" iyz="8.97e-09"/>
    </inertial>
    <visual>
      <origin xyz="-0.056285 -0.014 0.018" rpy="0 0 -2.89780576"/>
      <geometry><box size="0.136 0.032 0.036"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.056285 -0.014 0.018" rpy="0 0 -2.89780576"/>
      <geometry><box size="0.136 0.032 0.036"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder"/>
    <child link="upper_arm"/>
    <origin xyz="-0.0303992 -0.0182778 -0.0542" rpy="-1.57079633 -1.57079633 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.74533" upper="1.74533" effort="2.94" velocity="4.712"/>
    <dynamics damping="0.6" friction="0.052"/>
  </joint>
  <link name="lower_arm">
    <inertial>
      <origin xyz="-0.0980701 0.00324376 0.0182831" rpy="0 0 0"/>
      <mass value="0.104"/>
      <inertia ixx="2.87438e-05" iyy="0.000159844" izz="0.00014529" ixy="7.41152e-06" ixz="1.26409e-06" iyz="-4.9e-08"/>
    </inertial>
    <visual>
      <origin xyz="-0.06745 0.0026 0.018" rpy="0 0 3.10306466"/>
      <geometry><box size="0.155 0.028 0.03"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.06745 0.0026 0.018" rpy="0 0 3.10306466"/>
      <geometry><box size="0.155 0.028 0.03"/></geometry>
    </collision>
  </link>
  <joint name="elbow_flex" type="revolute">
    <parent link="upper_arm"/>
    <child link="lower_arm"/>
    <origin xyz="-0.11257 -0.028 0" rpy="0 0 1.57079633"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.69" upper="1.69" effort="2.94" velocity="4.712"/>
    <dynamics damping="0.6" friction="0.052"/>
  </joint>
  <link name="wrist">
    <inertial>
      <origin xyz="-0.000103 -0.0386143 0.0281156" rpy="0 0 0"/>
      <mass value="0.079"/>
      <inertia ixx="3.68263e-05" iyy="2.5391e-05" izz="2.1e-05" ixy="1.79e-08" ixz="-5.28e-08" iyz="3.6412e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.032 0.022" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.036"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.032 0.022" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.036"/></geometry>
    </collision>
  </link>
  <joint name="wrist_flex" type="revolute">
    <parent link="lower_arm"/>
    <child link="wrist"/>
    <origin xyz="-0.1349 0.0052 0" rpy="0 0 -1.57079633"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.65806" upper="1.65806" effort="2.94" velocity="4.712"/>
    <dynamics damping="0.6" friction="0.052"/>
  </joint>
  <link name="gripper">
    <inertial>
      <origin xyz="0.000214 0.000245 -0.03" rpy="0 0 0"/>
      <mass value="0.095"/>
      <inertia ixx="3.2e-05" iyy="4.8e-05" izz="3.9e-05" ixy="-3.35e-07" ixz="-5.7352e-06" iyz="-5.18e-08"/>
    </inertial>
    <visual>
      <origin xyz="0.002 0 -0.022" rpy="0 0 0"/>
      <geometry><box size="0.045 0.035 0.042"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.002 0 -0.022" rpy="0 0 0"/>
      <geometry><box size="0.045 0.035 0.042"/></geometry>
    </collision>
    <visual name="rail">
      <origin xyz="-0.0079 0 -0.052" rpy="0 0 0"/>
      <geometry><box size="0.13 0.03 0.012"/></geometry>
    </visual>
    <collision name="rail">
      <origin xyz="-0.0079 0 -0.052" rpy="0 0 0"/>
      <geometry><box size="0.13 0.03 0.012"/></geometry>
    </collision>
  </link>
  <joint name="wrist_roll" type="revolute">
    <parent link="wrist"/>
    <child link="gripper"/>
    <origin xyz="0 -0.0611 0.0181" rpy="1.57079633 0.0486795149 3.14159265"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.74385" upper="2.84121" effort="2.94" velocity="4.712"/>
    <dynamics damping="0.6" friction="0.052"/>
  </joint>
  <link name="finger_a">
    <inertial>
      <origin xyz="0.006 0 -0.026" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="2.9e-06" iyy="3.3e-06" izz="6e-07" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="plate">
      <origin xyz="0.006 0 -0.024" rpy="0 0 0"/>
      <geometry><box size="0.006 0.024 0.056"/></geometry>
    </visual>
    <collision name="plate">
      <origin xyz="0.006 0 -0.024" rpy="0 0 0"/>
      <geometry><box size="0.006 0.024 0.056"/></geometry>
    </collision>
  </link>
  <joint name="gripper" type="prismatic">
    <parent link="gripper"/>
    <child link="finger_a"/>
    <origin xyz="-0.0079 -0.000218 -0.06" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.045" effort="117.6" velocity="0.1178"/>
    <dynamics damping="960" friction="2.08"/>
  </joint>
  <link name="finger_a_pad">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="4e-7" iyy="2e-7" izz="2e-7" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="pad">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.003 0.022 0.022"/></geometry>
    </visual>
    <collision name="pad">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.003 0.022 0.022"/></geometry>
    </collision>
  </link>
  <joint name="finger_a_pad" type="prismatic">
    <parent link="finger_a"/>
    <child link="finger_a_pad"/>
    <origin xyz="0.0015 0 -0.0381274" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.0005" upper="0.0025" effort="1000" velocity="1"/>
  </joint>
  <link name="finger_b">
    <inertial>
      <origin xyz="0.006 0 -0.026" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="2.9e-06" iyy="3.3e-06" izz="6e-07" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="plate">
      <origin xyz="0.006 0 -0.024" rpy="0 0 0"/>
      <geometry><box size="0.006 0.024 0.056"/></geometry>
    </visual>
    <collision name="plate">
      <origin xyz="0.006 0 -0.024" rpy="0 0 0"/>
      <geometry><box size="0.006 0.024 0.056"/></geometry>
    </collision>
  </link>
  <joint name="finger_b" type="prismatic">
    <parent link="gripper"/>
    <child link="finger_b"/>
    <origin xyz="-0.0079 -0.000218 -0.06" rpy="0 0 3.14159265"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.045" effort="117.6" velocity="0.1178"/>
    <dynamics damping="0" friction="0"/>
    <mimic joint="gripper" multiplier="1" offset="0"/>
  </joint>
  <link name="finger_b_pad">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="4e-7" iyy="2e-7" izz="2e-7" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual name="pad">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.003 0.022 0.022"/></geometry>
    </visual>
    <collision name="pad">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.003 0.022 0.022"/></geometry>
    </collision>
  </link>
  <joint name="finger_b_pad" type="prismatic">
    <parent link="finger_b"/>
    <child link="finger_b_pad"/>
    <origin xyz="0.0015 0 -0.0381274" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.0005" upper="0.0025" effort="1000" velocity="1"/>
  </joint>
  <link name="gripperframe">

  </link>
  <joint name="gripperframe" type="fixed">
    <parent link="gripper"/>
    <child link="gripperframe"/>
    <origin xyz="-0.0079 -0.000218 -0.0981274" rpy="0 1.57079631 0"/>
  </joint>
  <link name="wrist_camera">

  </link>
  <!-- wrist camera: on the gripper's back (+y, up in a side grasp) side, 60 mm off the
       jaw axis and 30 mm below the wrist-roll axis, aimed at a point 22 mm past the tool
       point between the jaws (tilt atan(60 / 90) = 0.588 rad); image x along the jaws'
       closing axis, so the jaws stand left and right with the object between them -->
  <joint name="wrist_camera" type="fixed">
    <parent link="gripper"/>
    <child link="wrist_camera"/>
    <origin xyz="-0.0079 0.06 -0.03" rpy="-0.588 0 0"/>
  </joint>
</robot>

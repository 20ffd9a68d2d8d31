<?xml version="1.0"?>
<!--
  SO-101 follower arm, standard rotary-jaw gripper, 7.4 V STS3215 servos
  (the paper's LEFT arm).

  Written for haptic-twin from the numbers in shared/facts/so101.md ("new calibration":
  every joint's zero is the middle of its range; each hinge turns about its local z).
  Joint origins reproduce the published child-body poses (quaternions converted to
  URDF roll-pitch-yaw); masses, centres of mass and inertias are the published ones.
  Collision shapes are primitives (boxes) that bound each link: no meshes, so MuJoCo
  and any URDF tool load this file with nothing beside it.

  Conventions haptic-twin relies on:
  - links named *_camera become MuJoCo cameras (MuJoCo convention: looking along -z,
    image up along +y); other massless links on fixed joints become sites;
  - <limit effort> is the servo's stall torque (N*m) and becomes the actuator's
    force range; <dynamics damping friction> become MuJoCo damping / frictionloss.
-->
<robot name="so101_standard">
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
    <limit lower="-1.91986" upper="1.91986" effort="1.91" velocity="5.445"/>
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
    <limit lower="-1.74533" upper="1.74533" effort="1.91" velocity="5.445"/>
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
    <limit lower="-1.69" upper="1.69" effort="1.91" velocity="5.445"/>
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
    <limit lower="-1.65806" upper="1.65806" effort="1.91" velocity="5.445"/>
    <dynamics damping="0.6" friction="0.052"/>
  </joint>
  <link name="gripper">
    <inertial>
      <origin xyz="0.000214 0.000245 -0.025187" rpy="0 0 0"/>
      <mass value="0.087"/>
      <inertia ixx="2.75087e-05" iyy="4.33657e-05" izz="3.45059e-05" ixy="-3.35e-07" ixz="-5.7352e-06" iyz="-5.18e-08"/>
    </inertial>
    <visual>
      <origin xyz="0.002 0 -0.022" rpy="0 0 0"/>
      <geometry><box size="0.045 0.035 0.042"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.002 0 -0.022" rpy="0 0 0"/>
      <geometry><box size="0.045 0.035 0.042"/></geometry>
    </collision>
    <visual name="fixed_jaw">
      <origin xyz="-0.0038 0 -0.072" rpy="0 0 0"/>
      <geometry><box size="0.008 0.02 0.066"/></geometry>
    </visual>
    <collision name="fixed_jaw">
      <origin xyz="-0.0038 0 -0.072" rpy="0 0 0"/>
      <geometry><box size="0.008 0.02 0.066"/></geometry>
    </collision>
  </link>
  <joint name="wrist_roll" type="revolute">
    <parent link="wrist"/>
    <child link="gripper"/>
    <origin xyz="0 -0.0611 0.0181" rpy="1.57079633 0.0486795149 3.14159265"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.74385" upper="2.84121" effort="1.91" velocity="5.445"/>
    <dynamics damping="0.6" friction="0.052"/>
  </joint>
  <link name="moving_jaw">
    <inertial>
      <origin xyz="-0.00157495 -0.0300244 0.0192755" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="6.61427e-06" iyy="1.89032e-06" izz="5.28738e-06" ixy="-3.198e-07" ixz="-5.9e-09" iyz="-1.099e-07"/>
    </inertial>
    <visual name="moving_jaw">
      <origin xyz="0 -0.047 0.0188" rpy="0 0 0"/>
      <geometry><box size="0.008 0.064 0.02"/></geometry>
    </visual>
    <collision name="moving_jaw">
      <origin xyz="0 -0.047 0.0188" rpy="0 0 0"/>
      <geometry><box size="0.008 0.064 0.02"/></geometry>
    </collision>
  </link>
  <joint name="gripper" type="revolute">
    <parent link="gripper"/>
    <child link="moving_jaw"/>
    <origin xyz="0.0202 0.0188 -0.0234" rpy="1.57079633 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.174533" upper="1.74533" effort="1.91" velocity="5.445"/>
    <dynamics damping="0.6" friction="0.052"/>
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

<?xml version="1.0"?>
<!--
  The planar two-link arm of the thesis (section 5.2.1, Figure 5.2) with the course's numbers
  (the design notes, "The model"; acmpc_lib.arm.robot.ArmParameters defaults). Kinematics and
  inertias only: no meshes, no collision geometry.

  Where each number comes from
  * Links: aluminium cylinders, length l = 0.5 m (thesis 5.2.1), radius 0.05 m, mass
    m1 = m2 = 10.6 kg (design notes; 2700 kg/m^3 * pi * 0.05^2 * 0.5 = 10.60 kg).
    Centre of mass at l/2 = 0.25 m from the proximal joint (design notes).
    Inertia about the centre of mass (design notes): across the cylinder
    m (3 r^2 + l^2) / 12 = 10.6 * (3 * 0.05^2 + 0.5^2) / 12 = 0.22745833333333332 kg m^2
    (ixx, iyy; iyy is the one about the joint axis), along it m r^2 / 2 = 0.01325 kg m^2 (izz,
    which never enters the planar dynamics).
  * End-effector: a PVC sphere of radius 0.1 m, mass 5.4 kg, inertia 2/5 m r^2 = 0.0216 kg m^2,
    its centre at the tip of link 2 (design notes). The frame "ee" is its centre: the contact
    point of acmpc_lib (PinocchioArm.from_urdf(..., contact_frame="ee")).
  * Joint limits: the thesis states none. URDF requires a <limit> on a revolute joint (and
    pinocchio's "continuous" joint has two coordinates per angle), so the joints are revolute
    with +-2 pi [rad] (two full turns, wider than every motion of the course) and placeholder
    effort 1e4 N m and velocity 100 rad/s that no stage of acmpc_lib enforces.

  Conventions (mapped to the course's, acmpc_lib.arm.robot): the arm moves in the world's x-z
  plane with z up, so pinocchio's default gravity (0, 0, -9.81) m/s^2 is the course's g along
  -y. Both joint axes are -y: a positive angle turns the arm from -z towards +x, i.e.
  counter-clockwise in the course's (x, y) = (x, z) picture. At q = 0 both links hang straight
  down (-z), and q2 is relative to link 1 (the joint of a URDF child is always relative to its
  parent). The course's 2-D end-effector point is (x, z) of the frame "ee":
  PinocchioArm.from_urdf(path, contact_frame="ee", plane_axes=(0, 2)).
-->
<robot name="two_link">
  <link name="base"/>

  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="10000" velocity="100"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="10.6"/>
      <inertia ixx="0.22745833333333332" ixy="0" ixz="0"
               iyy="0.22745833333333332" iyz="0" izz="0.01325"/>
    </inertial>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="10000" velocity="100"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="10.6"/>
      <inertia ixx="0.22745833333333332" ixy="0" ixz="0"
               iyy="0.22745833333333332" iyz="0" izz="0.01325"/>
    </inertial>
  </link>

  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
  </joint>

  <link name="ee">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="5.4"/>
      <inertia ixx="0.0216" ixy="0" ixz="0" iyy="0.0216" iyz="0" izz="0.0216"/>
    </inertial>
  </link>
</robot>

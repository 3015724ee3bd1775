<?xml version="1.0"?>
<!--
  A three-link planar arm: a made-up test robot (not from the thesis) for the stages that must
  not assume two joints. Physically sensible numbers, each derived here:

  * Links: aluminium (2700 kg/m^3) cylinders of radius 0.04 m and lengths 0.40, 0.35, 0.25 m
    (reach 1.0 m, as the thesis's arm); mass = 2700 pi 0.04^2 l, rounded to the gram:
    5.429, 4.750, 3.393 kg. Centre of mass at l/2. Inertia about the centre of mass: across
    m (3 r^2 + l^2) / 12 (ixx, iyy; iyy is about the joint axis), along m r^2 / 2 (izz):
      link1: 0.07455826666666669, 0.0043432 kg m^2
      link2: 0.05038958333333333, 0.0038 kg m^2
      link3: 0.019029075, 0.0027144 kg m^2
  * End-effector: a PVC (1300 kg/m^3) sphere of radius 0.05 m, 0.681 kg, inertia
    2/5 m r^2 = 0.000681 kg m^2, its centre (the frame "ee", the contact point) at the tip of
    link 3.
  * Joint limits +-170 degrees = +-2.9670597283903604 rad. Torque limits 200, 120, 60 N m:
    about 2.7, 4.2 and 10 times the largest static gravity torque of each joint (73, 28 and
    5.8 N m with the arm stretched out horizontally). Velocity limits 4 rad/s (not used).

  Conventions as data/robots/two_link.urdf: the arm moves in the world's x-z plane with z up
  (pinocchio's default gravity along -z), all joint axes are -y (counter-clockwise positive in
  the (x, z) picture), q = 0 hangs straight down, each angle relative to its parent link:
  PinocchioArm.from_urdf(path, contact_frame="ee", plane_axes=(0, 2)).
-->
<robot name="three_link_planar">
  <link name="base"/>

  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="200" velocity="4"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="5.429"/>
      <inertia ixx="0.07455826666666669" ixy="0" ixz="0"
               iyy="0.07455826666666669" iyz="0" izz="0.0043432"/>
    </inertial>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="120" velocity="4"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.175" rpy="0 0 0"/>
      <mass value="4.75"/>
      <inertia ixx="0.05038958333333333" ixy="0" ixz="0"
               iyy="0.05038958333333333" iyz="0" izz="0.0038"/>
    </inertial>
  </link>

  <joint name="wrist" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 -0.35" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="60" velocity="4"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <mass value="3.393"/>
      <inertia ixx="0.019029075" ixy="0" ixz="0" iyy="0.019029075" iyz="0" izz="0.0027144"/>
    </inertial>
  </link>

  <joint name="ee_joint" type="fixed">
    <parent link="link3"/>
    <child link="ee"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
  </joint>

  <link name="ee">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.681"/>
      <inertia ixx="0.000681" ixy="0" ixz="0" iyy="0.000681" iyz="0" izz="0.000681"/>
    </inertial>
  </link>
</robot>

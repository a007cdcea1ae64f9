<?xml version="1.0"?>
<!-- rrnn:home 0 0.6 0 -1.2 0 0.8 0 -->
<!-- KUKA LBR iiwa 14 R820, kinematic model written from its public data sheet:
     modified-DH alpha = {0, -pi/2, pi/2, pi/2, -pi/2, -pi/2, pi/2} rad, d = {0.36, 0, 0.42, 0, 0.40, 0, 0.126} m,
     a = 0. Each MDH step RotX(alpha) TransZ(d) RotZ(theta) is a URDF joint with
     xyz = (0, -d sin(alpha), d cos(alpha)), rpy = (alpha, 0, 0), axis z.
     Limits: position +-170/120/170/120/170/120/175 deg, velocity 85/85/100/75/130/135/135 deg/s,
     stored here in rad and rad/s. Effort values (N m) are the data sheet torques; rrnn does not use them. -->
<robot name="iiwa14">
  <link name="iiwa_link_0"/>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0.0 0.0 0.36" rpy="0.0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.4835298641951802" effort="320"/>
  </joint>
  <link name="iiwa_link_1"/>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0.0 0.0 0.0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.4835298641951802" effort="320"/>
  </joint>
  <link name="iiwa_link_2"/>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0.0 -0.42 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.7453292519943295" effort="176"/>
  </joint>
  <link name="iiwa_link_3"/>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.3089969389957472" effort="176"/>
  </joint>
  <link name="iiwa_link_4"/>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0.0 0.4 0.0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.2689280275926285" effort="110"/>
  </joint>
  <link name="iiwa_link_5"/>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0.0 0.0 0.0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="2.356194490192345" effort="40"/>
  </joint>
  <link name="iiwa_link_6"/>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0.0 -0.126 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261909900767" upper="3.0543261909900767" velocity="2.356194490192345" effort="40"/>
  </joint>
  <link name="iiwa_link_7"/>
  <!-- Flange / tool point: coincides with the MDH frame 7 at d7 = 0.126 m. -->
  <joint name="iiwa_joint_ee" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="iiwa_link_ee"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_link_ee"/>
</robot>

<?xml version="1.0"?>
<!-- Inertias as CAD exports write them (tests/test_urdf_files.py): link "body" has an
     eigenvalue of -2.5e-22 beside 3e-6 and l1 misses the triangle inequality by 1e-9 relative
     (both round-off: silent); l2's principal moments (0.01, 0.01, 0.05) break it for real and
     l3 ("foot") has mass 0 with a 5.7e-7 inertia (accepted, one warning naming both links);
     the base link's own inertia plays no part and is not checked. -->
<robot name="roundoff">
  <link name="base"><inertial><mass value="1"/><inertia ixx="-1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l1"><inertial><origin xyz="0 0 0.2"/><mass value="1"/><inertia ixx="0.02" iyy="0.03" izz="0.05000000005" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="body"><inertial><mass value="0.1"/><inertia ixx="1.5e-6" iyy="1.5e-6" izz="3e-6" ixy="1.5e-6" ixz="0" iyz="-2.459440265763482e-22"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/><inertia ixx="0.001" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="foot"><inertial><mass value="0"/><inertia ixx="5.7e-7" iyy="8.4e-7" izz="5.3e-7" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="body_fixed" type="fixed"><parent link="l1"/><child link="body"/><origin xyz="0 0 0.1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="20" velocity="2"/></joint>
  <joint name="foot_fixed" type="fixed"><parent link="l3"/><child link="foot"/><origin xyz="0.2 0 0"/></joint>
</robot>

<?xml version="1.0"?>
<!-- As exporters write limits: effort="0" and velocity="0" for "none" (read as no limit, with a
     note), position limits kept (joint a: [-1, 1], joint b: [-0.5, 2]), and lower = upper = 0
     (read as no position limit) on joint c (tests/test_urdf_files.py). -->
<robot name="effort0">
  <link name="base"/>
  <link name="la"><inertial><origin xyz="0 0 0.2"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="lb"><inertial><origin xyz="0 0 0.2"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="lc"><inertial><origin xyz="0 0 0.1"/><mass value="0.5"/><inertia ixx="0.004" iyy="0.004" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="a" type="revolute"><parent link="base"/><child link="la"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="0" velocity="0"/></joint>
  <joint name="b" type="revolute"><parent link="la"/><child link="lb"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-0.5" upper="2" effort="20" velocity="0"/></joint>
  <joint name="c" type="prismatic"><parent link="lb"/><child link="lc"/><origin xyz="0 0 0.4"/><axis xyz="0 0 1"/><limit lower="0" upper="0" effort="0" velocity="1"/></joint>
</robot>

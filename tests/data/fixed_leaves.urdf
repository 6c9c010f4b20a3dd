<?xml version="1.0"?>
<!-- Three moving joints; leaves base, ee_link and tool0 are fixed frames on the one moving
     chain (as in ur5_robot.urdf): the arm loads without a tip, named by tool0 (tests/test_urdf_files.py). -->
<robot name="fixed_leaves">
  <link name="base_link"><inertial><mass value="4"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2"/><inertia ixx="0.02" iyy="0.02" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="1.5"/><inertia ixx="0.005" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.1 0 0"/><mass value="0.8"/><inertia ixx="0.002" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="ee_link"><inertial><origin xyz="0.01 0 0"/><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tool0"/>
  <joint name="base_link-base_fixed_joint" type="fixed"><parent link="base_link"/><child link="base"/><origin rpy="0 0 3.14159265359"/></joint>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1" effort="150" velocity="3"/></joint>
  <joint name="elbow" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0.1 0.2" rpy="1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" effort="150" velocity="3"/></joint>
  <joint name="wrist" type="continuous"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/><axis xyz="1 0 0"/><limit effort="28" velocity="6"/></joint>
  <joint name="ee_fixed_joint" type="fixed"><parent link="l3"/><child link="ee_link"/><origin xyz="0.1 0 0" rpy="0 0 1.5708"/></joint>
  <joint name="l3-tool0_fixed_joint" type="fixed"><parent link="l3"/><child link="tool0"/><origin xyz="0.12 0 0" rpy="-1.5708 0 -1.5708"/></joint>
</robot>

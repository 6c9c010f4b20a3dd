<?xml version="1.0"?>
<!-- A 7-joint arm with rotated frames for the derive budget (tests/test_derive_budget.py):
     an arbitrary rpy on every joint origin and every inertial, full inertias, masses 0.5-3 kg.
     Written once by a seeded script (numpy default_rng(2028)); its numbers mean nothing. -->
<robot name="rotated7">
  <link name="base_link"/>
  <link name="link1"><inertial><origin xyz="0.00944647 0.0141242 -0.0453274" rpy="-1.19853 -1.94917 -1.62233"/><mass value="2.74495"/><inertia ixx="0.0675333" iyy="0.0612847" izz="0.0556795" ixy="0.00220851" ixz="-0.00452771" iyz="-0.00151957"/></inertial></link>
  <joint name="joint1" type="revolute"><parent link="base_link"/><child link="link1"/><origin xyz="0.0901931 -0.0562754 0.147543" rpy="-0.740459 -0.923338 -0.723159"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="50" velocity="2"/></joint>
  <link name="link2"><inertial><origin xyz="-0.0465399 -0.0261244 -0.0335668" rpy="0.928384 1.90431 -1.97257"/><mass value="2.06715"/><inertia ixx="0.0366232" iyy="0.0561369" izz="0.050124" ixy="0.0074085" ixz="-0.012364" iyz="-0.00267002"/></inertial></link>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0.0494456 -0.0262309 0.294595" rpy="0.987291 -0.73633 0.181753"/><axis xyz="0 1 0"/><limit lower="-2.9" upper="2.9" effort="50" velocity="2"/></joint>
  <link name="link3"><inertial><origin xyz="0.0442435 2.85636e-05 0.00250306" rpy="-1.55481 -0.148606 -2.93148"/><mass value="1.01795"/><inertia ixx="0.0529919" iyy="0.0690374" izz="0.0618635" ixy="0.00165758" ixz="-0.00741503" iyz="-0.0159476"/></inertial></link>
  <joint name="joint3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="-0.0809521 0.0650504 0.235148" rpy="0.874176 -0.906308 -1.10246"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="50" velocity="2"/></joint>
  <link name="link4"><inertial><origin xyz="0.0164822 -0.0271818 -0.0151714" rpy="-0.937992 1.44353 0.175719"/><mass value="0.715149"/><inertia ixx="0.0280168" iyy="0.0307666" izz="0.0417155" ixy="0.00107891" ixz="-4.05392e-05" iyz="0.00358761"/></inertial></link>
  <joint name="joint4" type="revolute"><parent link="link3"/><child link="link4"/><origin xyz="0.0385234 0.0661872 0.180017" rpy="-0.069741 0.221757 1.42688"/><axis xyz="0 1 0"/><limit lower="-2.9" upper="2.9" effort="50" velocity="2"/></joint>
  <link name="link5"><inertial><origin xyz="0.0373638 -0.0314016 -0.0469083" rpy="1.12529 -2.16771 0.122184"/><mass value="2.18828"/><inertia ixx="0.0716779" iyy="0.0766931" izz="0.0566376" ixy="-0.00464606" ixz="-0.00466391" iyz="-0.00145855"/></inertial></link>
  <joint name="joint5" type="revolute"><parent link="link4"/><child link="link5"/><origin xyz="0.00489179 0.0359381 0.17619" rpy="1.13778 0.750134 0.835342"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="50" velocity="2"/></joint>
  <link name="link6"><inertial><origin xyz="0.0478517 0.0316371 0.0425015" rpy="0.0276907 -1.96064 1.44685"/><mass value="1.65929"/><inertia ixx="0.0652027" iyy="0.0593003" izz="0.0638231" ixy="-0.00104945" ixz="-0.000283094" iyz="-0.00717214"/></inertial></link>
  <joint name="joint6" type="revolute"><parent link="link5"/><child link="link6"/><origin xyz="-0.0825986 0.038889 0.210363" rpy="0.814196 0.801994 0.688561"/><axis xyz="0 1 0"/><limit lower="-2.9" upper="2.9" effort="50" velocity="2"/></joint>
  <link name="link7"><inertial><origin xyz="-0.0364992 0.00167619 -0.00920467" rpy="-2.02929 -0.752093 1.31687"/><mass value="1.24702"/><inertia ixx="0.0798251" iyy="0.0670655" izz="0.0844781" ixy="-0.00398861" ixz="-0.00184136" iyz="0.00139195"/></inertial></link>
  <joint name="joint7" type="revolute"><parent link="link6"/><child link="link7"/><origin xyz="0.0568725 -0.0247678 0.272214" rpy="-1.11923 1.43515 0.634706"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="50" velocity="2"/></joint>
</robot>

<?xml version="1.0"?>
<!--
  Apollo right arm (symmo's embedded default robot), 8 configuration variables.

  Provenance and assumptions:
  * Arm: a KUKA LWR-like 7-DOF serial arm as on the Apollo platform used by Ratliff,
    Toussaint, Bohg, Schaal, "On the Fundamental Importance of Gauss-Newton in Motion
    Optimization". Joint axes alternate z/y/z/y/z/y/z; base to shoulder (joint_2) 0.31 m
    (joint_1 sits 0.11 m above the base), shoulder to elbow (joint_4) 0.40 m, elbow to
    wrist (joint_6, joint_7 through the same point) 0.39 m, wrist to flange 0.078 m.
    Limits +-170 deg (joints 1, 3, 5, 7) and +-120 deg (joints 2, 4, 6). At q = 0 the
    arm points straight up (+z). Dimensions are nominal, not a calibrated model.
    Effort and speed limits are the KUKA LWR 4+ data sheet's: 176, 176, 100, 100, 100,
    30, 30 N m and 110, 110, 128, 128, 204, 184, 184 deg/s (1.92, 1.92, 2.23, 2.23,
    3.56, 3.21, 3.21 rad/s).
  * Hand: a Barrett-like three-finger hand (palm 0.04 m above the flange). All six
    finger joints follow finger_1_knuckle_1 through URDF mimic tags (proximal knuckles
    multiplier 1, distal knuckles multiplier 0.5, an assumed fixed coupling), so the hand
    is ONE variable, limits 0 to 2.4 rad. Positive angles close the fingers.
    Fingers 1 and 2 sit side by side, finger 3 opposes them; two segments each.
    Finger mounts are 0.1 m apart and splayed 0.3 rad outward, so the open hand spans
    about 0.17 m and the fingertips wrap an object of 3-6 cm radius before they meet.
  * Inertias follow the paper's controlled kinetic-energy experiment: upper arm (link_3)
    and forearm (link_5) are uniform cylinders of 9 kg, length 0.5 m, radius 0.12 m:
    b_1 = m l^2/12 = 0.1875 kg m^2 along the link axis (z), b_2 = b_3 = m r^2/4 =
    0.0324 kg m^2, i.e. I = diag(0.2199, 0.2199, 0.0648). Their COMs are at the
    segment midpoints (shoulder-elbow, elbow-wrist). The hand (palm) has the same
    profile with 0.9 kg.
  * Every other moving link has a small assumed mass with a full-rank cylinder inertia,
    so that M(q) is positive definite at every configuration (at q = 0 joints 1, 3, 5, 7
    are aligned; massless links would make M singular): link_1, link_2, link_4 0.5 kg
    (0.2 m x 0.06 m cylinders), link_6 0.3 kg, link_7 0.2 kg, finger proximal segments
    0.05 kg, distal 0.04 kg. The base (4 kg) is fixed to the world.
  * Geometry is primitives only (cylinder, sphere, box) so viewers need no meshes.
  * Frames for task maps: palm, flange, wrist_lower (on the forearm, 0.07 m below the
    wrist centre), wrist_upper (on link_7, 0.04 m above it), finger_{i}_knuckle_{1,2}
    (joint frames), finger_{i}_tip.
-->
<robot name="apollo">
  <material name="orange"><color rgba="1.0 0.5 0.1 1.0"/></material>
  <material name="grey"><color rgba="0.6 0.6 0.6 1.0"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.2 1.0"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.0140333" ixy="0" ixz="0" iyy="0.0140333" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.11"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.11"/></geometry>
    </collision>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00211667" ixy="0" ixz="0" iyy="0.00211667" iyz="0" izz="0.0009"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="176" velocity="1.92"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00211667" ixy="0" ixz="0" iyy="0.00211667" iyz="0" izz="0.0009"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="176" velocity="1.92"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="9"/>
      <inertia ixx="0.2199" ixy="0" ixz="0" iyy="0.2199" iyz="0" izz="0.0648"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="100" velocity="2.23"/>
  </joint>
  <link name="link_4">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00211667" ixy="0" ixz="0" iyy="0.00211667" iyz="0" izz="0.0009"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="100" velocity="2.23"/>
  </joint>
  <link name="link_5">
    <inertial>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <mass value="9"/>
      <inertia ixx="0.2199" ixy="0" ixz="0" iyy="0.2199" iyz="0" izz="0.0648"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.19"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.19"/></geometry>
    </collision>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="100" velocity="3.56"/>
  </joint>
  <link name="link_6">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0003475" ixy="0" ixz="0" iyy="0.0003475" iyz="0" izz="0.000375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="30" velocity="3.21"/>
  </joint>
  <link name="link_7">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00020265" ixy="0" ixz="0" iyy="0.00020265" iyz="0" izz="0.0002025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.039" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.078"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.039" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.078"/></geometry>
    </collision>
  </link>
  <joint name="joint_7" type="revolute">
    <parent link="link_6"/>
    <child link="link_7"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="30" velocity="3.21"/>
  </joint>
  <link name="flange">
  </link>
  <joint name="flange_joint" type="fixed">
    <parent link="link_7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
  </joint>
  <link name="wrist_lower">
  </link>
  <joint name="wrist_lower_joint" type="fixed">
    <parent link="link_5"/>
    <child link="wrist_lower"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
  <link name="wrist_upper">
  </link>
  <joint name="wrist_upper_joint" type="fixed">
    <parent link="link_7"/>
    <child link="wrist_upper"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
  </joint>
  <link name="palm">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="0.02199" ixy="0" ixz="0" iyy="0.02199" iyz="0" izz="0.00648"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.13 0.09 0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.13 0.09 0.08"/></geometry>
    </collision>
  </link>
  <joint name="palm_joint" type="fixed">
    <parent link="flange"/>
    <child link="palm"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
  </joint>
  <link name="finger_1_proximal">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.16667e-05" ixy="0" ixz="0" iyy="2.16667e-05" iyz="0" izz="2.5e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.07"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.07"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_knuckle_1" type="revolute">
    <parent link="palm"/>
    <child link="finger_1_proximal"/>
    <origin xyz="0.05 0.03 0.04" rpy="0 0.3 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.000000" upper="2.400000" effort="5" velocity="2"/>
  </joint>
  <link name="finger_1_distal">
    <inertial>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="1.08933e-05" ixy="0" ixz="0" iyy="1.08933e-05" iyz="0" izz="1.62e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.055"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.055"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_knuckle_2" type="revolute">
    <parent link="finger_1_proximal"/>
    <child link="finger_1_distal"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.000000" upper="1.200000" effort="5" velocity="2"/>
    <mimic joint="finger_1_knuckle_1" multiplier="0.5" offset="0"/>
  </joint>
  <link name="finger_1_tip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.009"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.009"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_tip_joint" type="fixed">
    <parent link="finger_1_distal"/>
    <child link="finger_1_tip"/>
    <origin xyz="0 0 0.055" rpy="0 0 0"/>
  </joint>
  <link name="finger_2_proximal">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.16667e-05" ixy="0" ixz="0" iyy="2.16667e-05" iyz="0" izz="2.5e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.07"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.07"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_knuckle_1" type="revolute">
    <parent link="palm"/>
    <child link="finger_2_proximal"/>
    <origin xyz="0.05 -0.03 0.04" rpy="0 0.3 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.000000" upper="2.400000" effort="5" velocity="2"/>
    <mimic joint="finger_1_knuckle_1" multiplier="1" offset="0"/>
  </joint>
  <link name="finger_2_distal">
    <inertial>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="1.08933e-05" ixy="0" ixz="0" iyy="1.08933e-05" iyz="0" izz="1.62e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.055"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.055"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_knuckle_2" type="revolute">
    <parent link="finger_2_proximal"/>
    <child link="finger_2_distal"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.000000" upper="1.200000" effort="5" velocity="2"/>
    <mimic joint="finger_1_knuckle_1" multiplier="0.5" offset="0"/>
  </joint>
  <link name="finger_2_tip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.009"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.009"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_tip_joint" type="fixed">
    <parent link="finger_2_distal"/>
    <child link="finger_2_tip"/>
    <origin xyz="0 0 0.055" rpy="0 0 0"/>
  </joint>
  <link name="finger_3_proximal">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.16667e-05" ixy="0" ixz="0" iyy="2.16667e-05" iyz="0" izz="2.5e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.07"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.07"/></geometry>
    </collision>
  </link>
  <joint name="finger_3_knuckle_1" type="revolute">
    <parent link="palm"/>
    <child link="finger_3_proximal"/>
    <origin xyz="-0.05 0 0.04" rpy="0 0.3 3.141592653589793"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.000000" upper="2.400000" effort="5" velocity="2"/>
    <mimic joint="finger_1_knuckle_1" multiplier="1" offset="0"/>
  </joint>
  <link name="finger_3_distal">
    <inertial>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="1.08933e-05" ixy="0" ixz="0" iyy="1.08933e-05" iyz="0" izz="1.62e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.055"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.055"/></geometry>
    </collision>
  </link>
  <joint name="finger_3_knuckle_2" type="revolute">
    <parent link="finger_3_proximal"/>
    <child link="finger_3_distal"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.000000" upper="1.200000" effort="5" velocity="2"/>
    <mimic joint="finger_1_knuckle_1" multiplier="0.5" offset="0"/>
  </joint>
  <link name="finger_3_tip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.009"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.009"/></geometry>
    </collision>
  </link>
  <joint name="finger_3_tip_joint" type="fixed">
    <parent link="finger_3_distal"/>
    <child link="finger_3_tip"/>
    <origin xyz="0 0 0.055" rpy="0 0 0"/>
  </joint>

</robot>

<?xml version="1.0"?>
<!--
  UR5 arm with the Franka (Panda) parallel-jaw hand, for ManiSkill3 / SAPIEN and mplib.

  Arm: written for nesy-maniskill from the public UR5 kinematics. Joint origins follow the
  ROS-Industrial ur_description (pre-calibration ur5.urdf.xacro), whose joint angles are those
  of the real controller:
    d1 = 0.089159, a2 = 0.425, a3 = 0.39225, d4 = 0.10915, d5 = 0.09465, d6 = 0.0823
    shoulder_offset 0.13585 - elbow_offset 0.1197 + wrist_1_length 0.093 = d4.
  The DH base frame is base_link turned by pi about z ("base" in ur_description); tool0 is the
  DH flange frame (z out of the flange).
  Masses are the public UR5 ones (base 4.0, shoulder 3.7, upper arm 8.393, forearm 2.275,
  wrist 1 and 2 1.219, wrist 3 0.1879 kg); inertias are those of solid cylinders of the
  link's size about its centre of mass.
  Geometry: cylinders only (URDF has no capsules), the same shapes for visual and collision
  so that what the camera sees is what collides and what mplib plans around.

  Hand: the Panda hand of ManiSkill's panda_v2.urdf (visual meshes copied into
  meshes/franka_hand, see NOTICE.md; collision boxes as in panda_v2 for the fingers, boxes
  fitted to hand.stl for the hand). It sits on a 10 mm coupling on the flange. The TCP
  (ur5_tcp) is placed like panda_hand_tcp: z along the approach direction, y the direction the
  fingers open (left finger along +y), 0.1034 m from the hand frame.
  Wrist camera: camera_link placed on the hand as in ManiSkill's panda_v3.urdf (SAPIEN camera
  convention: x forward along the approach direction, y left, z up).
-->
<robot name="ur5_panda_gripper">
  <material name="ur_blue">
    <color rgba="0.32 0.60 0.82 1"/>
  </material>
  <material name="ur_grey">
    <color rgba="0.78 0.79 0.80 1"/>
  </material>
  <material name="ur_dark">
    <color rgba="0.20 0.21 0.22 1"/>
  </material>

  <!-- ============================== arm ============================== -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.019" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.038"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.019" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.038"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.019" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.006106" ixy="0" ixz="0" iyy="0.006106" iyz="0" izz="0.01125"/>
    </inertial>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <link name="shoulder_link">
    <!-- pan motor housing (vertical) -->
    <visual>
      <origin xyz="0 0 0.007" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.116"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.007" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.116"/></geometry>
    </collision>
    <!-- lift motor housing (along the shoulder-lift axis, y) -->
    <visual>
      <origin xyz="0 0.0425 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.085"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.0425 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.085"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.00777" ixy="0" ixz="0" iyy="0.00777" iyz="0" izz="0.00666"/>
    </inertial>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <link name="upper_arm_link">
    <!-- shoulder cap -->
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
    </collision>
    <!-- tube -->
    <visual>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.425"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.425"/></geometry>
    </collision>
    <!-- elbow cap -->
    <visual>
      <origin xyz="0 0 0.425" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.425" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <mass value="8.393"/>
      <inertia ixx="0.131578" ixy="0" ixz="0" iyy="0.131578" iyz="0" izz="0.010491"/>
    </inertial>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <link name="forearm_link">
    <!-- elbow motor housing -->
    <visual>
      <origin xyz="0 0.0125 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.105"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.0125 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.105"/></geometry>
    </collision>
    <!-- tube -->
    <visual>
      <origin xyz="0 0 0.196125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.39225"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.196125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.39225"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.196125" rpy="0 0 0"/>
      <mass value="2.275"/>
      <inertia ixx="0.030079" ixy="0" ixz="0" iyy="0.030079" iyz="0" izz="0.00182"/>
    </inertial>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.39225" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <link name="wrist_1_link">
    <visual>
      <origin xyz="0 0.0075 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.095"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.0075 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.095"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0.0075 0" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.001891" ixy="0" ixz="0" iyy="0.000857" iyz="0" izz="0.001891"/>
    </inertial>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <link name="wrist_2_link">
    <!-- wrist 2 motor housing (along z) -->
    <visual>
      <origin xyz="0 0 0.0085" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.097"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0085" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.097"/></geometry>
    </collision>
    <!-- wrist 3 motor housing (along the wrist 3 axis, y) -->
    <visual>
      <origin xyz="0 0.015 0.09465" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.015 0.09465" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.11"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.047" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.001891" ixy="0" ixz="0" iyy="0.001891" iyz="0" izz="0.000857"/>
    </inertial>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <link name="wrist_3_link">
    <!-- tool flange -->
    <visual>
      <origin xyz="0 0.07615 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.0123"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.07615 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.0123"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0.07615 0" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="0.000105" ixy="0" ixz="0" iyy="0.000132" iyz="0" izz="0.000105"/>
    </inertial>
  </link>

  <!-- DH flange frame: z out of the flange (ur_description "tool0") -->
  <joint name="tool0_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0.0823 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="tool0"/>

  <!-- ============================== hand ============================== -->
  <!-- the hand frame is tool0 moved 10 mm out along the flange axis (the coupling) -->
  <joint name="hand_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="hand"/>
    <origin xyz="0 0.0923 0" rpy="-1.5707963267948966 0 0"/>
  </joint>

  <link name="hand">
    <visual>
      <geometry><mesh filename="meshes/franka_hand/hand.glb"/></geometry>
    </visual>
    <!-- coupling between the UR flange and the Franka hand -->
    <visual>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.01"/></geometry>
      <material name="ur_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0315" length="0.01"/></geometry>
    </collision>
    <!-- hand body: a wide lower box and a narrower upper box around hand.stl -->
    <collision>
      <origin xyz="0 -0.0018 0.005" rpy="0 0 0"/>
      <geometry><box size="0.063 0.2044 0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.043" rpy="0 0 0"/>
      <geometry><box size="0.044 0.2008 0.046"/></geometry>
    </collision>
    <inertial>
      <origin xyz="-0.01 0 0.03" rpy="0 0 0"/>
      <mass value="0.73"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0017"/>
    </inertial>
  </link>

  <joint name="ur5_tcp_joint" type="fixed">
    <parent link="hand"/>
    <child link="ur5_tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
  <link name="ur5_tcp"/>

  <joint name="left_finger_joint" type="prismatic">
    <parent link="hand"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="100" velocity="0.2"/>
    <dynamics damping="0.3"/>
  </joint>
  <joint name="right_finger_joint" type="prismatic">
    <parent link="hand"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" effort="100" velocity="0.2"/>
    <mimic joint="left_finger_joint"/>
    <dynamics damping="0.3"/>
  </joint>

  <link name="left_finger">
    <visual>
      <geometry><mesh filename="meshes/franka_hand/finger.glb"/></geometry>
    </visual>
    <!-- screw mount -->
    <collision>
      <origin xyz="0 0.0185 0.011" rpy="0 0 0"/>
      <geometry><box size="0.022 0.015 0.02"/></geometry>
    </collision>
    <!-- carriage sledge -->
    <collision>
      <origin xyz="0 0.0068 0.0022" rpy="0 0 0"/>
      <geometry><box size="0.022 0.0088 0.0038"/></geometry>
    </collision>
    <!-- diagonal finger -->
    <collision>
      <origin xyz="0 0.0159 0.02835" rpy="0.5235987755982988 0 0"/>
      <geometry><box size="0.0175 0.007 0.0235"/></geometry>
    </collision>
    <!-- rubber tip with which to grasp -->
    <collision>
      <origin xyz="0 0.00758 0.04525" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0185"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="2.375e-06" ixy="0" ixz="0" iyy="2.375e-06" iyz="0" izz="7.5e-07"/>
    </inertial>
  </link>
  <link name="right_finger">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
      <geometry><mesh filename="meshes/franka_hand/finger.glb"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.0185 0.011" rpy="0 0 0"/>
      <geometry><box size="0.022 0.015 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.0068 0.0022" rpy="0 0 0"/>
      <geometry><box size="0.022 0.0088 0.0038"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.0159 0.02835" rpy="-0.5235987755982988 0 0"/>
      <geometry><box size="0.0175 0.007 0.0235"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.00758 0.04525" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0185"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="2.375e-06" ixy="0" ixz="0" iyy="2.375e-06" iyz="0" izz="7.5e-07"/>
    </inertial>
  </link>

  <!-- centre of each rubber tip, used to check where an object sits between the fingers -->
  <joint name="left_finger_pad_joint" type="fixed">
    <parent link="left_finger"/>
    <child link="left_finger_pad"/>
    <origin xyz="0 0 0.0455" rpy="0 0 0"/>
  </joint>
  <link name="left_finger_pad"/>
  <joint name="right_finger_pad_joint" type="fixed">
    <parent link="right_finger"/>
    <child link="right_finger_pad"/>
    <origin xyz="0 0 0.0455" rpy="0 0 0"/>
  </joint>
  <link name="right_finger_pad"/>

  <!-- ============================== wrist camera ============================== -->
  <!-- same place on the hand as ManiSkill's panda_v3 camera_link; a box for the camera body -->
  <joint name="camera_joint" type="fixed">
    <parent link="hand"/>
    <child link="camera_link"/>
    <origin xyz="0.0465 -0.02 0.036" rpy="0 -1.5707963267948966 3.141592653589793"/>
  </joint>
  <link name="camera_link">
    <visual>
      <origin xyz="-0.0125 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.099 0.023"/></geometry>
      <material name="ur_dark"/>
    </visual>
    <collision>
      <origin xyz="-0.0125 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.099 0.023"/></geometry>
    </collision>
    <inertial>
      <origin xyz="-0.0125 0.02 0" rpy="0 0 0"/>
      <mass value="0.07"/>
      <inertia ixx="6.0e-05" ixy="0" ixz="0" iyy="5.5e-06" iyz="0" izz="5.9e-05"/>
    </inertial>
  </link>
</robot>

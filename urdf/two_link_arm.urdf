<?xml version="1.0"?>
<!--
  The paper's 2-link planar arm (Simulation II): m1 = m2 = 2 kg, l1 = l2 = 2 m,
  lc1 = lc2 = 1 m, I1 = I2 = 1.0 kg m^2 about each link's centre of mass.

  Plane: the paper's X-Y plane is Drake's world x-z plane, a VERTICAL plane, so
  gravity (-9.81 m/s^2 along world -z, the paper's -Y) loads the joints and the
  controller's gravity compensation is exercised. Both joints turn about world
  -y, so a positive angle turns +x towards +z (the paper's X towards Y).
  Frame `end_effector` sits at the tip of link2.
-->
<robot name="two_link_arm">
  <link name="base">
    <visual>
      <geometry><sphere radius="0.12"/></geometry>
      <material name="base_grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="1 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>
    </inertial>
    <visual>
      <origin xyz="1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="2.0"/></geometry>
      <material name="link_blue"><color rgba="0.2 0.45 0.8 1"/></material>
    </visual>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="1 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>
    </inertial>
    <visual>
      <origin xyz="1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="2.0"/></geometry>
      <material name="link_orange"><color rgba="0.95 0.55 0.15 1"/></material>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="joint_grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
  </link>

  <link name="end_effector">
    <visual>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="tip_red"><color rgba="0.85 0.1 0.1 1"/></material>
    </visual>
  </link>

  <joint name="shoulder" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 -1 0"/>
  </joint>

  <joint name="elbow" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="2 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>

  <joint name="tip" type="fixed">
    <parent link="link2"/>
    <child link="end_effector"/>
    <origin xyz="2 0 0"/>
  </joint>

  <transmission type="SimpleTransmission" name="shoulder_transmission">
    <actuator name="shoulder_motor"/>
    <joint name="shoulder"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission type="SimpleTransmission" name="elbow_transmission">
    <actuator name="elbow_motor"/>
    <joint name="elbow"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
</robot>

<?xml version="1.0"?>
<!-- armdb arm5: the 5-dof arm of the paper (J1 base yaw, J2 shoulder pitch, J3 elbow pitch,
     J4 wrist pitch, J5 wrist roll). Zero pose: arm straight up. Velocity and effort limits from
     the paper's Table 1; acceleration and jerk limits live in arm5.limits.yaml. -->
<robot name="arm5">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="5.279167e-03" ixy="0" ixz="0" iyy="5.279167e-03" iyz="0" izz="7.225000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.085" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.085" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="1.630000e-03" ixy="0" ixz="0" iyy="1.630000e-03" iyz="0" izz="1.815000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.085"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.085"/></geometry>
    </collision>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="1.665938e-02" ixy="0" ixz="0" iyy="1.665938e-02" iyz="0" izz="9.187500e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.36"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.36"/></geometry>
    </collision>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.16" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="8.758333e-03" ixy="0" ixz="0" iyy="8.758333e-03" iyz="0" izz="4.500000e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.16" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.32"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.16" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.32"/></geometry>
    </collision>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="2.417333e-04" ixy="0" ixz="0" iyy="2.417333e-04" iyz="0" izz="1.568000e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.028" length="0.07"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.028" length="0.07"/></geometry>
    </collision>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="2.829167e-04" ixy="0" ixz="0" iyy="4.725000e-04" iyz="0" izz="2.829167e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.09 0.04 0.03"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.09 0.04 0.03"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.035 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.012 0.03 0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.035 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.012 0.03 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.035 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.012 0.03 0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.035 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.012 0.03 0.06"/></geometry>
    </collision>
  </link>
  <link name="tool"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.103" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="2.792526803190927" velocity="5.340707511102648" effort="45.65"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.112" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" velocity="5.340707511102648" effort="45.65"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.36" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.443460952792061" upper="2.443460952792061" velocity="5.340707511102648" effort="45.65"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.32" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="5.340707511102648" effort="20.42"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" velocity="5.340707511102648" effort="20.42"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link5"/>
    <child link="tool"/>
    <origin xyz="0 0 0.095" rpy="0 0 0"/>
  </joint>
</robot>

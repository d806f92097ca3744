<?xml version="1.0"?>
<!--
  UFactory Lite 6, nominal kinematics (xarm_ros2 humble, xarm_description: default kinematics yaml
  and lite6 urdf xacro; limits, efforts and velocities as published there). Joint origins are the
  published nominal values; real arms ship per-unit calibrated ones. Collision (and visual)
  geometry is a set of cylinders and spheres sized to the real link housings (about 90 mm across at
  the shoulder, 80 mm at the elbow, 70 mm at the wrist), not the vendor meshes, so that collision
  checks stay cheap. Written for dagdiff; the gripper body is modelled from the configuration
  (gripper.palm and finger sizes), not here.
-->
<robot name="lite6">
  <material name="white"><color rgba="0.9 0.9 0.9 1"/></material>
  <link name="link_base">
    <!-- base housing, up to the joint 1 module -->
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.14"/></geometry>
    </collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="link_base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.2435" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="50" velocity="3.14"/>
  </joint>
  <link name="link1">
    <!-- joint 1 module and shoulder -->
    <visual>
      <origin xyz="0 0 -0.02925" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1485"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.02925" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1485"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 -1.5707963267949 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.61799" upper="2.61799" effort="50" velocity="3.14"/>
  </joint>
  <link name="link2">
    <!-- joint 2 housing and upper arm -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.1001 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.04" length="0.2002"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.1001 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.04" length="0.2002"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.2002 0 0" rpy="-3.14159265358979 0 1.5707963267949"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.061087" upper="5.235988" effort="32" velocity="3.14"/>
  </joint>
  <link name="link3">
    <!-- joint 3 housing, elbow offset and forearm -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.0435 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.035" length="0.087"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.087 -0.113805 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.035" length="0.22761"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0435 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.035" length="0.087"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.087 -0.113805 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.035" length="0.22761"/></geometry>
    </collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.087 -0.22761 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="32" velocity="3.14"/>
  </joint>
  <link name="link4">
    <!-- wrist module (joints 4 and 5) -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.1642" upper="2.1642" effort="32" velocity="3.14"/>
  </joint>
  <link name="link5">
    <!-- joint 5 housing and the offset to joint 6 -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0 0.03125 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.03" length="0.0625"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.03125 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.03" length="0.0625"/></geometry>
    </collision>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0.0625 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="20" velocity="3.14"/>
  </joint>
  <link name="link6">
    <!-- flange -->
    <visual>
      <origin xyz="0 0 -0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.015"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.015"/></geometry>
    </collision>
  </link>
  <joint name="joint_eef" type="fixed">
    <parent link="link6"/>
    <child link="link_eef"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- The flange the gripper mounts on (config flange_link). -->
  <link name="link_eef"/>
  <!-- Lite 6 gripper: tool centre point, midway between the pads (config gripper.tcp_offset). -->
  <joint name="joint_tcp" type="fixed">
    <parent link="link_eef"/>
    <child link="link_tcp"/>
    <origin xyz="0 0 0.0836" rpy="0 0 0"/>
  </joint>
  <link name="link_tcp"/>
</robot>

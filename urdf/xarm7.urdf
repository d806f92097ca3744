<?xml version="1.0"?>
<!--
  UFactory xArm7, nominal kinematics (xarm_ros2 humble, xarm_description: default kinematics yaml
  and xarm7 urdf xacro; limits as in the UFactory user manual). Joint origins are the published
  nominal values; real arms ship per-unit calibrated ones. Collision (and visual) geometry is a
  set of cylinders and spheres sized to the real link housings (joint modules about 100 mm across
  at the shoulder, 90 mm at the elbow, 80 mm at the wrist), not the vendor meshes, so that
  collision checks stay cheap. Written for dagdiff; the gripper body is modelled from the
  configuration (gripper.palm and finger sizes), not here.
-->
<robot name="xarm7">
  <material name="white"><color rgba="0.9 0.9 0.9 1"/></material>
  <link name="link_base">
    <!-- base housing, up to the joint 1 module -->
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.063" length="0.16"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.063" length="0.16"/></geometry>
    </collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="link_base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.267" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="50" velocity="3.14"/>
  </joint>
  <link name="link1">
    <!-- joint 1 module and shoulder -->
    <visual>
      <origin xyz="0 0 -0.036" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.162"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.036" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.162"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.059" upper="2.0944" effort="50" velocity="3.14"/>
  </joint>
  <link name="link2">
    <!-- joint 2 housing and upper arm -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0 -0.1465 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.045" length="0.293"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.1465 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.045" length="0.293"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 -0.293 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="30" velocity="3.14"/>
  </joint>
  <link name="link3">
    <!-- joint 3 housing and elbow offset -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.02625 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.045" length="0.0525"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.02625 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.045" length="0.0525"/></geometry>
    </collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0525 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.19198" upper="3.927" effort="30" velocity="3.14"/>
  </joint>
  <link name="link4">
    <!-- joint 4 housing and forearm -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.03875 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.04" length="0.0775"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.0775 -0.17125 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.04" length="0.3425"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.03875 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.04" length="0.0775"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0775 -0.17125 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.04" length="0.3425"/></geometry>
    </collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.0775 -0.3425 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="30" velocity="3.14"/>
  </joint>
  <link name="link5">
    <!-- wrist module (joints 5 and 6) -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.69297" upper="3.14159265358979" effort="20" velocity="3.14"/>
  </joint>
  <link name="link6">
    <!-- joint 6 housing and the offset to joint 7 -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.038 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.035" length="0.076"/></geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.076 0.0485 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.035" length="0.097"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.038 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.035" length="0.076"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.076 0.0485 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.035" length="0.097"/></geometry>
    </collision>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.076 0.097 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="20" velocity="3.14"/>
  </joint>
  <link name="link7">
    <!-- flange -->
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.02"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.02"/></geometry>
    </collision>
  </link>
  <joint name="joint_eef" type="fixed">
    <parent link="link7"/>
    <child link="link_eef"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- The flange the gripper mounts on (config flange_link). -->
  <link name="link_eef"/>
  <!-- xArm Gripper: tool centre point, midway between the pads (config gripper.tcp_offset). -->
  <joint name="joint_tcp" type="fixed">
    <parent link="link_eef"/>
    <child link="link_tcp"/>
    <origin xyz="0 0 0.172" rpy="0 0 0"/>
  </joint>
  <link name="link_tcp"/>
</robot>

<?xml version="1.0"?>
<!--
  ABB IRB 1600-6/1.2 arm for the lfd_robots cells.

  Kinematics (link and joint names, origins, axes, limits, and the base,
  flange and tool0 frames) follow the ROS-Industrial package
  abb_irb1600_support (irb1600_6_12).

  Geometry - by default one primitive per link, sized from the bounding box of
  the support package's collision mesh plus about 5 mm; base_link, link_1 and
  link_3 are the convex hulls of their collision meshes padded by 5 mm (the
  base's kept above its mounting plane; meshes/collision/*_hull.stl, made by
  robots/common/scripts/padded_hull.py), because their boxes collided with the
  forearm near the base where the real meshes are 12-88 mm apart. use_meshes:=true swaps in the support package's meshes
  (package://abb_irb1600_support/...).
-->
<robot xmlns:xacro="http://ros.org/wiki/xacro">
  <xacro:include filename="$(find lfd_robots)/common/urdf/link_geometry.xacro"/>

  <xacro:macro name="lfd_abb_irb1600_6_12" params="prefix use_meshes:=false">
    <xacro:property name="irb1600_mesh_dir" value="package://abb_irb1600_support/meshes"/>

    <!-- links -->
    <xacro:lfd_arm_link name="${prefix}base_link" use_meshes="${use_meshes}"
        visual_mesh="${irb1600_mesh_dir}/irb1600/visual/base_link.stl"
        collision_mesh="${irb1600_mesh_dir}/irb1600/collision/base_link.stl"
        material_name="lfd_abb_orange" rgba="${lfd_rgba_abb_orange}">
      <primitive>
        <origin xyz="0 0 0" rpy="0 0 0"/>
        <geometry><mesh filename="package://lfd_robots/irb1600/meshes/collision/base_link_hull.stl"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <xacro:lfd_arm_link name="${prefix}link_1" use_meshes="${use_meshes}"
        visual_mesh="${irb1600_mesh_dir}/irb1600/visual/link_1.stl"
        collision_mesh="${irb1600_mesh_dir}/irb1600/collision/link_1.stl"
        material_name="lfd_abb_orange" rgba="${lfd_rgba_abb_orange}">
      <primitive>
        <origin xyz="0 0 0" rpy="0 0 0"/>
        <geometry><mesh filename="package://lfd_robots/irb1600/meshes/collision/link_1_hull.stl"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <!-- the lower arm sits to the side (negative y) of the joint_2 axis -->
    <xacro:lfd_arm_link name="${prefix}link_2" use_meshes="${use_meshes}"
        visual_mesh="${irb1600_mesh_dir}/irb1600_6_12/visual/link_2.stl"
        collision_mesh="${irb1600_mesh_dir}/irb1600_6_12/collision/link_2.stl"
        material_name="lfd_abb_orange" rgba="${lfd_rgba_abb_orange}">
      <primitive>
        <origin xyz="-0.0075 -0.18 0.2275" rpy="0 0 0"/>
        <geometry><box size="0.235 0.16 0.645"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <xacro:lfd_arm_link name="${prefix}link_3" use_meshes="${use_meshes}"
        visual_mesh="${irb1600_mesh_dir}/irb1600/visual/link_3.stl"
        collision_mesh="${irb1600_mesh_dir}/irb1600/collision/link_3.stl"
        material_name="lfd_abb_orange" rgba="${lfd_rgba_abb_orange}">
      <primitive>
        <origin xyz="0 0 0" rpy="0 0 0"/>
        <geometry><mesh filename="package://lfd_robots/irb1600/meshes/collision/link_3_hull.stl"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <!-- forearm - the body (the mesh up to x = 0.259, as a padded hull), and around the joint_5 axis a cylinder holding the fork
         (every part of the fork lies within 56 mm of that axis), so the tool turns past
         it at any joint_5 angle; the visual is one box -->
    <link name="${prefix}link_4">
      <xacro:if value="${use_meshes}">
        <visual>
          <origin xyz="0 0 0" rpy="0 0 0"/>
          <geometry><mesh filename="${irb1600_mesh_dir}/irb1600/visual/link_4.stl"/></geometry>
          <material name="lfd_abb_orange"><color rgba="${lfd_rgba_abb_orange}"/></material>
        </visual>
        <collision>
          <origin xyz="0 0 0" rpy="0 0 0"/>
          <geometry><mesh filename="${irb1600_mesh_dir}/irb1600/collision/link_4.stl"/></geometry>
        </collision>
      </xacro:if>
      <xacro:unless value="${use_meshes}">
        <visual>
          <origin xyz="0.185 0 0" rpy="0 0 0"/>
          <geometry><box size="0.35 0.14 0.12"/></geometry>
          <material name="lfd_abb_orange"><color rgba="${lfd_rgba_abb_orange}"/></material>
        </visual>
        <collision>
          <origin xyz="0 0 0" rpy="0 0 0"/>
          <geometry><mesh filename="package://lfd_robots/irb1600/meshes/collision/link_4_body_hull.stl"/></geometry>
        </collision>
        <collision>
          <origin xyz="0.3 0 0" rpy="${pi/2} 0 0"/>
          <geometry><cylinder radius="0.0607" length="0.136"/></geometry>
        </collision>
      </xacro:unless>
    </link>

    <!-- wrist - a cylinder along the joint_5 axis (y) -->
    <xacro:lfd_arm_link name="${prefix}link_5" use_meshes="${use_meshes}"
        visual_mesh="${irb1600_mesh_dir}/irb1600/visual/link_5.stl"
        collision_mesh="${irb1600_mesh_dir}/irb1600/collision/link_5.stl"
        material_name="lfd_abb_orange" rgba="${lfd_rgba_abb_orange}">
      <primitive>
        <origin xyz="0 0 0" rpy="${pi/2} 0 0"/>
        <geometry><cylinder radius="0.047" length="0.057"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <!-- tool plate - a cylinder along x that ends at the flange (x = 0) -->
    <xacro:lfd_arm_link name="${prefix}link_6" use_meshes="${use_meshes}"
        visual_mesh="${irb1600_mesh_dir}/irb1600/visual/link_6.stl"
        collision_mesh="${irb1600_mesh_dir}/irb1600/collision/link_6.stl"
        material_name="lfd_abb_orange" rgba="${lfd_rgba_abb_orange}">
      <primitive>
        <origin xyz="-0.035 0 0" rpy="0 ${pi/2} 0"/>
        <geometry><cylinder radius="0.03" length="0.07"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <link name="${prefix}base"/>
    <link name="${prefix}flange"/>
    <link name="${prefix}tool0"/>

    <!-- joints (numbers as in abb_irb1600_support, irb1600_6_12) -->
    <joint name="${prefix}joint_1" type="revolute">
      <parent link="${prefix}base_link"/>
      <child link="${prefix}link_1"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <axis xyz="0 0 1"/>
      <limit lower="-${pi}" upper="${pi}" effort="0" velocity="2.618"/>
    </joint>
    <joint name="${prefix}joint_2" type="revolute">
      <parent link="${prefix}link_1"/>
      <child link="${prefix}link_2"/>
      <origin xyz="0.15 0 0.4865" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
      <limit lower="-1.0995" upper="1.9198" effort="0" velocity="2.7925"/>
    </joint>
    <joint name="${prefix}joint_3" type="revolute">
      <parent link="${prefix}link_2"/>
      <child link="${prefix}link_3"/>
      <origin xyz="0 0 0.475" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
      <limit lower="-4.1015" upper="0.9599" effort="0" velocity="2.9670"/>
    </joint>
    <joint name="${prefix}joint_4" type="revolute">
      <parent link="${prefix}link_3"/>
      <child link="${prefix}link_4"/>
      <origin xyz="0.300 0 0" rpy="0 0 0"/>
      <axis xyz="1 0 0"/>
      <limit lower="-3.4906" upper="3.4906" effort="0" velocity="5.5850"/>
    </joint>
    <joint name="${prefix}joint_5" type="revolute">
      <parent link="${prefix}link_4"/>
      <child link="${prefix}link_5"/>
      <origin xyz="0.300 0 0" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
      <limit lower="-2.0071" upper="2.0071" effort="0" velocity="6.9813"/>
    </joint>
    <joint name="${prefix}joint_6" type="revolute">
      <parent link="${prefix}link_5"/>
      <child link="${prefix}link_6"/>
      <origin xyz="0.065 0 0" rpy="0 0 0"/>
      <axis xyz="1 0 0"/>
      <limit lower="-6.9813" upper="6.9813" effort="0" velocity="7.854"/>
    </joint>

    <!-- base - ABB's base frame, coincident with base_link -->
    <joint name="${prefix}base_link-base" type="fixed">
      <parent link="${prefix}base_link"/>
      <child link="${prefix}base"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
    </joint>
    <!-- flange - x out of the tool plate, at the link_6 origin -->
    <joint name="${prefix}joint_6-flange" type="fixed">
      <parent link="${prefix}link_6"/>
      <child link="${prefix}flange"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
    </joint>
    <!-- tool0 - z out of the tool plate (joint name as in the support package) -->
    <joint name="${prefix}link_6-tool0" type="fixed">
      <parent link="${prefix}flange"/>
      <child link="${prefix}tool0"/>
      <origin xyz="0 0 0" rpy="0 ${radians(90)} 0"/>
    </joint>
  </xacro:macro>
</robot>

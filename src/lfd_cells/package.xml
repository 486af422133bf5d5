<?xml version="1.0"?>
<package format="2">
  <name>lfd_cells</name>
  <version>0.1.0</version>
  <description>The cell manager: a library of robot cells added on request (a support package's xacro, or a
    URDF with its meshes, from the recorder), generated with generate_cell and started in their own namespace.</description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>lfd_task_planner</exec_depend>
  <exec_depend>lfd_scene_sync</exec_depend>
  <exec_depend>lfd_robot_control</exec_depend>
  <exec_depend>lfd_demo</exec_depend>
  <exec_depend>lfd_robots</exec_depend>
</package>

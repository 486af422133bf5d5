<?xml version="1.0"?>
<package format="2">
  <name>lfd_scene_sync</name>
  <version>0.1.0</version>
  <description>Planning scene server and the recorder-side scene synchronizer.</description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>lfd_task_planner</exec_depend>  <!-- robot model (frames, joint state) -->
  <exec_depend>python3-yaml</exec_depend>      <!-- scene files -->
  <exec_depend>python3-rospkg</exec_depend>    <!-- package:// scene file paths -->
  <exec_depend>python3-trimesh</exec_depend>   <!-- Unity capsule colliders (pip: trimesh) -->
</package>

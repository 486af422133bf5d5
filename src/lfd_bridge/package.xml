<?xml version="1.0"?>
<package format="2">
  <name>lfd_bridge</name>
  <version>0.1.0</version>
  <description>TCP bridge for external recorders (ROS-TCP-Connector 0.7 protocol, many clients, allow-list, limits) and the server-side task recorder with its task library.</description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>rosgraph</exec_depend>          <!-- master URI, legal names, topic list -->
  <exec_depend>genpy</exec_depend>             <!-- message classes, raw wire classes -->
  <exec_depend>lfd_msgs</exec_depend>          <!-- wire-identical moveit/industrial/control types, recorder services -->
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>          <!-- ~ready -->
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>actionlib_msgs</exec_depend>    <!-- plan_task action topics -->
  <exec_depend>lfd_task_planner</exec_depend>  <!-- MTDF parser (recorder output is checked with it) -->
  <exec_depend>lfd_scene_sync</exec_depend>    <!-- poses and the Unity frame change -->
  <exec_depend>python3-yaml</exec_depend>      <!-- MTDF writing, task library -->
</package>

<?xml version="1.0"?>
<package format="2">
  <name>lfd_demo</name>
  <version>0.1.0</version>
  <description>The end-to-end demo of the stack and the process control it (and the tests) use.</description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>lfd_task_planner</exec_depend>
  <exec_depend>lfd_scene_sync</exec_depend>
  <exec_depend>lfd_robot_control</exec_depend>
  <exec_depend>lfd_bridge</exec_depend>
</package>

<?xml version="1.0"?>
<package format="2">
  <name>lfd_bridge</name>
  <version>0.1.0</version>
  <description>TCP bridge for external recorders (ROS-TCP-Connector protocol) and the server-side task recorder.</description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
</package>

"""lfd_demo: process control for a ROS graph and the end-to-end demo."""

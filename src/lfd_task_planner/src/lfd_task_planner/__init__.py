"""lfd_task_planner: ROS-free core modules (importable without a ROS master)."""

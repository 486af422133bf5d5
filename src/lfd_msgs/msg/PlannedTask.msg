# A successful plan of task_planner_node (topic planned_task, latched: the last plan), with
# the scene changes its execution makes (lfd_msgs own type). scene_follower_node
# (lfd_scene_sync) applies them as the control server executes the trajectory.
# header.stamp: when it was planned; header.frame_id: the planning frame (the robot's root
# link) of the events' object poses
std_msgs/Header header
trajectory_msgs/JointTrajectory trajectory
TrajectorySegment[] segments
# in trajectory order
PlannedSceneEvent[] events

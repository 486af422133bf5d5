# Trajectory for visualisation; wire-identical to moveit_msgs/DisplayTrajectory 0.11.4.
string model_id
RobotTrajectory[] trajectory
RobotState trajectory_start

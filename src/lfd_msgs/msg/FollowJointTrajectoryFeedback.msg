# Trajectory tracking progress; wire-identical to control_msgs/FollowJointTrajectoryFeedback 1.5.2.
std_msgs/Header header
string[] joint_names
trajectory_msgs/JointTrajectoryPoint desired
trajectory_msgs/JointTrajectoryPoint actual
trajectory_msgs/JointTrajectoryPoint error

# Joint and multi-DOF trajectory pair; wire-identical to moveit_msgs/RobotTrajectory 0.11.4.
trajectory_msgs/JointTrajectory joint_trajectory
trajectory_msgs/MultiDOFJointTrajectory multi_dof_joint_trajectory

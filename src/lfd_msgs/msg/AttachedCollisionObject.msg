# Object attached to a robot link; wire-identical to moveit_msgs/AttachedCollisionObject 0.11.4.
string link_name
CollisionObject object
string[] touch_links
trajectory_msgs/JointTrajectory detach_posture
float64 weight

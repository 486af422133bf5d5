# One row of the collision matrix; wire-identical to moveit_msgs/AllowedCollisionEntry 0.11.4.
bool[] enabled

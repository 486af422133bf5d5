# Bound on one joint; wire-identical to moveit_msgs/JointConstraint 0.11.4.
string joint_name
float64 position
float64 tolerance_above
float64 tolerance_below
float64 weight

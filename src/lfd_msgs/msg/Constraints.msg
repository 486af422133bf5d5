# Set of motion constraints; wire-identical to moveit_msgs/Constraints 0.11.4.
string name
JointConstraint[] joint_constraints
PositionConstraint[] position_constraints
OrientationConstraint[] orientation_constraints
VisibilityConstraint[] visibility_constraints

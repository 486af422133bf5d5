# Scale for a link; wire-identical to moveit_msgs/LinkScale 0.11.4.
string link_name
float64 scale

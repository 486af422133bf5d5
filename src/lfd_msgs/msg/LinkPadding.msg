# Padding for a link; wire-identical to moveit_msgs/LinkPadding 0.11.4.
string link_name
float64 padding

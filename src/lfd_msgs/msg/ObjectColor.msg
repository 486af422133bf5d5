# Colour for a named object; wire-identical to moveit_msgs/ObjectColor 0.11.4.
string id
std_msgs/ColorRGBA color

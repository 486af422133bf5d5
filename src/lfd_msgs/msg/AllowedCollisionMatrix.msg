# Pairs allowed to touch; wire-identical to moveit_msgs/AllowedCollisionMatrix 0.11.4.
string[] entry_names
AllowedCollisionEntry[] entry_values
string[] default_entry_names
bool[] default_entry_values

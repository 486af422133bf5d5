# Serialized octree; wire-identical to octomap_msgs/Octomap 0.3.5.
std_msgs/Header header
bool binary
string id
float64 resolution
int8[] data

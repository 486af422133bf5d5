# Octree with its origin; wire-identical to octomap_msgs/OctomapWithPose 0.3.5.
std_msgs/Header header
geometry_msgs/Pose origin
Octomap octomap

# World part of a planning scene; wire-identical to moveit_msgs/PlanningSceneWorld 0.11.4.
CollisionObject[] collision_objects
OctomapWithPose octomap

# Region made of shapes; wire-identical to moveit_msgs/BoundingVolume 0.11.4.
shape_msgs/SolidPrimitive[] primitives
geometry_msgs/Pose[] primitive_poses
shape_msgs/Mesh[] meshes
geometry_msgs/Pose[] mesh_poses

"""The robot and cell description, ROS-free:

- `model`: the robot model (URDF or xacro, links with primitive or mesh geometry, joints and
  limits, chains with fixed joints folded, FK of every link), with `xacro_compat` (ROS 1
  xacro as today's support packages use it) and `srdf` (MoveIt's semantic description);
- `cell`: a cell as the nodes load it (its files from parameters, a path or an lfd_robots
  name; the default start);
- `cell_generator`: a whole cell from a support package (`generate_cell`), `cell_setup` its
  MoveIt Setup Assistant step (groups, end effector, allowed collisions), and
  `joint_space_cover` the links' leaf-box cover and the certified collision-free regions of
  a link pair's joint space that speed that step up;
- `joint_convention`: how a controller's axis values relate to the URDF's.

The modules are imported by name (`from lfd_task_planner.description import cell`); this
file imports none of them, so the collision checker can use `model` without loading the
cell generator. The old flat paths (`lfd_task_planner.robot_model`, `.cell`, ...) are the
same modules under their former names."""

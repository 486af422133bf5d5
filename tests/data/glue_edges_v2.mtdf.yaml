# MTDF v2: the thesis use case (its places converted to the ROS frame), then a glue nozzle
# (glue_scene.yaml) goes round the top face of the stack's top box (green), its tip 5 mm above
# the edges, at 20 mm/s, and is put back. Relative to the use case's task origin.
version: 2
frame: ros
name: stack four boxes, then glue the top box's edges
object_descriptors: [red_box, green_box, blue_box, yellow_box, glue_nozzle]
keyframes:
- {type: pick, object_descriptor: blue_box}
- type: place
  object_descriptor: blue_box
  place_pose:
    position: [0.321, -0.534, 0.0237]
    orientation: [-0.0, 0.0, -0.0, 1.0]
- {type: pick, object_descriptor: yellow_box}
- type: place
  object_descriptor: yellow_box
  place_pose:
    position: [0.3241, -0.5332, 0.069]
    orientation: [0.0006999597254760608, 0.0006999597254760608, -0.5796666469406749, 0.8148531147006313]
- {type: pick, object_descriptor: red_box}
- type: place
  object_descriptor: red_box
  place_pose:
    position: [0.3279, -0.5345, 0.0988]
    orientation: [-0.00040001830925703164, 0.0005000228865712895, -0.9934454710398379, 0.11430523187019678]
- {type: pick, object_descriptor: green_box}
- type: place
  object_descriptor: green_box
  place_pose:
    position: [0.329, -0.536, 0.1329]
    orientation: [0.27671105482746494, -0.6510260090086002, 0.27501098690839487, 0.6511260130038397]
- {type: pick, object_descriptor: glue_nozzle}
- type: trajectory
  object_descriptor: glue_nozzle
  poses:
  - position: [0.3620813219976276, -0.5262724140058791, 0.2038]
    orientation: [0.0, 0.0, 0.926938, 0.375215]
  - position: [0.33765484472209334, -0.502622017459195, 0.2038]
    orientation: [0.0, 0.0, 0.926938, 0.375215]
  - position: [0.2959186780023724, -0.545727585994121, 0.2038]
    orientation: [0.0, 0.0, 0.926938, 0.375215]
  - position: [0.3203451552779067, -0.5693779825408051, 0.2038]
    orientation: [0.0, 0.0, 0.926938, 0.375215]
  - position: [0.3620813219976276, -0.5262724140058791, 0.2038]
    orientation: [0.0, 0.0, 0.926938, 0.375215]
  speed: 0.02
  tolerance:
    position: [0.001, 0.001, 0.001]
    rotation: [0.01, 0.01, free]
- type: place
  object_descriptor: glue_nozzle
  place_pose:
    position: [0.25100000000000006, -0.254, 0.04]
    orientation: [0.0, 0.0, 0.0, 1.0]

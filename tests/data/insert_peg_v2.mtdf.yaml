# MTDF v2: the peg (peg_scene.yaml) taken to 1 cm above the hole, pushed 4 cm down into it at
# 10 mm/s (its bottom 3 cm deep in the 4 cm block), and let go.
version: 2
frame: ros
name: put the peg in the hole
object_descriptors: [peg]
keyframes:
- {type: pick, object_descriptor: peg}
- type: trajectory
  object_descriptor: peg
  poses:
  - position: [0.6, -0.15, 0.12]
    orientation: [0.0, 0.0, 0.0, 1.0]
  - position: [0.6, -0.15, 0.09]
    orientation: [0.0, 0.0, 0.0, 1.0]
  speed: 0.1
  tolerance:
    position: [0.001, 0.001, 0.001]
    rotation: [0.01, 0.01, free]
- type: insert
  object_descriptor: peg
  direction: [0.0, 0.0, -1.0]
  depth: 0.04
  speed: 0.01
- {type: release, object_descriptor: peg}

# The drawing example's scene (MTDF v2 trajectory keyframe): a marker 12 cm tall standing
# on the table, its tip (the box's bottom face) on the table top.
name: drawing
description: a table and a marker standing on it
frame: base_link
task_origin:
  position: [0.0, 0.0, -0.001]
  orientation: [0.0, 0.0, 0.0, 1.0]
objects:
- id: table
  type: table
  color: brown
  pose:
    position: [0.2, 0.0, -0.376]
  shapes:
  - box: [1.2, 1.4, 0.75]
- id: marker
  type: marker
  color: black
  pose:
    position: [0.4, 0.3, 0.059]
  shapes:
  - box: [0.034, 0.034, 0.12]

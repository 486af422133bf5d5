# The valve example's scene (MTDF v2 articulate keyframe): a lever lying on a valve body, its
# pivot the body's vertical axis at (0.60, 0.15), the lever's centre 4 cm out along x.
name: valve
description: a table, a valve body and its lever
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
- id: valve_body
  type: valve
  color: gray
  pose:
    position: [0.6, 0.15, 0.029]
  shapes:
  - box: [0.08, 0.08, 0.06]
- id: valve_lever
  type: lever
  color: red
  pose:
    position: [0.64, 0.15, 0.069]
  shapes:
  - box: [0.1, 0.036, 0.02]

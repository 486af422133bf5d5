# The glue example's scene: the use-case workcell and a glue nozzle standing on the table.
name: usecase_glue
description: Thesis use case - table and the red, green, blue and yellow boxes (appendix C).
frame: base_link
task_origin:
  position: [0.309, 0.534, -0.001]
  orientation: [0.0, 0.0, 0.0, 1.0]
objects:
- id: table
  type: table
  color: brown
  pose:
    position: [0.2, 0.0, -0.376]
  shapes:
  - box: [1.2, 1.4, 0.75]
- id: blue_box
  type: box
  color: blue
  pose:
    position: [0.45, 0.3, 0.0227]
  shapes:
  - box: [0.04, 0.05, 0.0474]
- id: yellow_box
  type: box
  color: yellow
  pose:
    position: [0.45, -0.3, 0.0206]
  shapes:
  - box: [0.036, 0.06, 0.0432]
- id: red_box
  type: box
  color: red
  pose:
    position: [0.3, 0.47, 0.0072]
  shapes:
  - box: [0.038, 0.07, 0.0164]
- id: green_box
  type: box
  color: green
  pose:
    position: [0.3, -0.47, 0.0249]
    orientation: [0.0, -0.7071067811865476, 0.0, 0.7071067811865476]
  shapes:
  - box: [0.0518, 0.034, 0.06]
- id: glue_nozzle
  type: nozzle
  color: white
  pose:
    position: [0.56, 0.28, 0.039]
  shapes:
  - box: [0.034, 0.034, 0.08]

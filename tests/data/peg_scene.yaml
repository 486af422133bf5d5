# The insert example's scene (MTDF v2 insert keyframe): a peg (3.4 cm square, 8 cm long) standing on
# the table and a block 4 cm high with a 4 cm square hole at (0.60, -0.15), made of four walls.
name: peg
description: a table, a peg and a block with a 4 cm square hole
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
- id: peg
  type: peg
  color: yellow
  pose:
    position: [0.4, 0.3, 0.039]
  shapes:
  - box: [0.034, 0.034, 0.08]
- id: block_a
  type: block
  color: gray
  pose:
    position: [0.635, -0.15, 0.019]
  shapes:
  - box: [0.03, 0.1, 0.04]
- id: block_b
  type: block
  color: gray
  pose:
    position: [0.565, -0.15, 0.019]
  shapes:
  - box: [0.03, 0.1, 0.04]
- id: block_c
  type: block
  color: gray
  pose:
    position: [0.6, -0.115, 0.019]
  shapes:
  - box: [0.04, 0.03, 0.04]
- id: block_d
  type: block
  color: gray
  pose:
    position: [0.6, -0.185, 0.019]
  shapes:
  - box: [0.04, 0.03, 0.04]

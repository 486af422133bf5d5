# A 4 cm cube on the table and a 10 cm pedestal whose edge towards the robot is at x = 0.55
# (the physics check's known answers: a cube set down with 60 % of its base over that edge
# falls off, one with 20 % stands; both pass the geometric place check). Frame: base_link.
name: overhang
description: a table, a pedestal and a cube
frame: base_link
task_origin:
  position: [0.0, 0.0, 0.0]
  orientation: [0.0, 0.0, 0.0, 1.0]
objects:
- id: table
  type: table
  color: brown
  pose: {position: [0.2, 0.0, -0.376]}
  shapes:
  - box: [1.2, 1.4, 0.75]
- id: pedestal
  type: fixture
  color: gray
  pose: {position: [0.6, 0.0, 0.049]}
  shapes:
  - box: [0.1, 0.2, 0.1]
- id: cube
  type: box
  color: red
  pose: {position: [0.45, 0.3, 0.019]}
  shapes:
  - box: [0.04, 0.04, 0.04]

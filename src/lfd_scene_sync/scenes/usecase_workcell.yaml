# The thesis use-case workcell (section 6, appendix C): a table and four boxes that the
# demonstration stacks at one spot in the order blue, yellow, red, green. One file for both
# cells (robots/gp8, robots/irb1600): every pick, every place and 5 cm above each is
# reachable with a top-down grasp by both arms (tests/test_scene_core.py checks the IK).
#
# Frame: base_link. The robot stands on the table; the table top is at z = -0.001, so the
# table does not touch base_link.
#
# task_origin: the pose (in base_link) of the frame the recorder's place poses are
# relative to. Unity (x, y, z) -> ROS (z, -x, y), so the recorded stack spot Unity
# (0.534, y, 0.321) is ROS (0.321, -0.534) from the origin; with the origin at
# (0.309, 0.534, -0.001), level with the table top and not rotated, the stack stands at
# about (0.63, 0.0) in base_link, 0.63 m in front of the robot: top-down grasps up to
# 0.22 m above the table reach there for both arms (the GP8 reaches out to about 0.70 m,
# the IRB 1600 reaches that high only from about 0.60 m out).
#
# Box sizes [x, y, z] along each box's own axes, derived from the recorded (physics-
# settled) centre heights above the task origin (= the table top), each box resting on
# the one below:
#   blue   centre 0.0237 (first orientation, invalid as printed, taken as identity)
#          -> z extent 2 * 0.0237 = 0.0474, top at 0.0474
#   yellow centre 0.0690, turned about the vertical only (about 71 deg)
#          -> z extent 2 * (0.0690 - 0.0474) = 0.0432, top at 0.0906
#   red    centre 0.0988, turned about the vertical only (about 167 deg)
#          -> z extent 2 * (0.0988 - 0.0906) = 0.0164, top at 0.1070
#   green  centre 0.1329, laid on another face: its recorded quaternion turns the box's
#          own x axis to the vertical -> x extent 2 * (0.1329 - 0.1070) = 0.0518
# The other extents are chosen so that each box has one horizontal width the gripper
# grasps (0.030 .. 0.044 m; the fingers open to 0.049): blue 0.040 (x), yellow 0.036 (x),
# red 0.038 (x), green 0.034 (y).
#
# Initial poses: on the table, centres at half their height above the table top, apart
# from each other and from the stack spot; green already lies on the face it is placed on
# (own x up), so a top-down grasp at the pick is a top-down grasp at the place.
#
# Each object has a type (CollisionObject.type.key) and a colour name (drawn as
# lfd_task_planner.task.rules.color_rgba gives it), so MTDF v2 rule descriptors can find the
# boxes by what they are ({type: box, color: red}) wherever they stand.
name: usecase_workcell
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
    position: [0.2, 0.0, -0.376]      # top at -0.376 + 0.375 = -0.001
  shapes:
  - box: [1.2, 1.4, 0.75]
- id: blue_box
  type: box
  color: blue
  pose:
    position: [0.45, 0.30, 0.0227]    # -0.001 + 0.0474 / 2
  shapes:
  - box: [0.04, 0.05, 0.0474]
- id: yellow_box
  type: box
  color: yellow
  pose:
    position: [0.45, -0.30, 0.0206]      # -0.001 + 0.0432 / 2
  shapes:
  - box: [0.036, 0.06, 0.0432]
- id: red_box
  type: box
  color: red
  pose:
    position: [0.30, 0.47, 0.0072]   # -0.001 + 0.0164 / 2
  shapes:
  - box: [0.038, 0.07, 0.0164]
- id: green_box
  type: box
  color: green
  pose:
    position: [0.30, -0.47, 0.0249]     # -0.001 + 0.0518 / 2
    orientation: [0.0, -0.7071067811865476, 0.0, 0.7071067811865476]   # own x up
  shapes:
  - box: [0.0518, 0.034, 0.06]

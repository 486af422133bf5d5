# Recorded by lfd_bridge 2026-12-22T15:18:23Z: 8 keyframes; place poses relative to the task origin, ROS frame
version: 1
frame: ros
name: use case
object_descriptors:
- blue_box
- yellow_box
- red_box
- green_box
keyframes:
- {type: pick, object_descriptor: blue_box}
- {type: place, object_descriptor: blue_box, place_pose: {position: [0.321, -0.534, 0.0237], orientation: [0.0, 0.0, 0.0, 1.0]}}
- {type: pick, object_descriptor: yellow_box}
- {type: place, object_descriptor: yellow_box, place_pose: {position: [0.3241, -0.5332, 0.069], orientation: [0.00069996, 0.00069996, -0.579666647, 0.814853115]}}
- {type: pick, object_descriptor: red_box}
- {type: place, object_descriptor: red_box, place_pose: {position: [0.3279, -0.5345, 0.0988], orientation: [-0.000400018, 0.000500023, -0.993445471, 0.114305232]}}
- {type: pick, object_descriptor: green_box}
- {type: place, object_descriptor: green_box, place_pose: {position: [0.329, -0.536, 0.1329], orientation: [0.276711055, -0.651026009, 0.275010987, 0.651126013]}}

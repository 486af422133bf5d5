# The thesis's recorded task (appendix C) made valid: the commas between position and
# orientation restored, the first orientation (norm 6.29 as printed) replaced by the
# identity, and the frame stated (the recorder wrote Unity coordinates).
version: 1
frame: unity
name: stack four boxes (thesis use case)
object_descriptors:
- red_box
- green_box
- blue_box
- yellow_box
keyframes:
- { type: pick, object_descriptor: blue_box }
- { type: place, object_descriptor: blue_box, place_pose: { position: [0.534, 0.0237, 0.321], orientation: [0.0, 0.0, 0.0, 1.0] } }
- { type: pick, object_descriptor: yellow_box }
- { type: place, object_descriptor: yellow_box, place_pose: { position: [0.5332, 0.069, 0.3241], orientation: [0.0007, 0.5797, -0.0007, 0.8149] } }
- { type: pick, object_descriptor: red_box }
- { type: place, object_descriptor: red_box, place_pose: { position: [0.5345, 0.0988, 0.3279], orientation: [0.0005, 0.9934, 0.0004, 0.1143] } }
- { type: pick, object_descriptor: green_box }
- { type: place, object_descriptor: green_box, place_pose: { position: [0.5360, 0.1329, 0.3290], orientation: [-0.651, -0.275, -0.2767, 0.6511] } }

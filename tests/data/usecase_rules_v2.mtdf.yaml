# MTDF v2: the thesis use case with its boxes found by what they are (a box of a colour),
# not by their scene ids, so it plans wherever the boxes stand.
version: 2
frame: ros
name: stack four boxes, found by colour
object_descriptors:
- name: the_blue_box
  rule: {type: box, color: blue}
- name: the_yellow_box
  rule: {type: box, color: yellow}
- name: the_red_box
  rule: {type: box, color: red}
- name: the_green_box
  rule: {type: box, color: green}
keyframes:
- {type: pick, object_descriptor: the_blue_box}
- type: place
  object_descriptor: the_blue_box
  place_pose:
    position: [0.321, -0.534, 0.0237]
    orientation: [-0.0, 0.0, -0.0, 1.0]
- {type: pick, object_descriptor: the_yellow_box}
- type: place
  object_descriptor: the_yellow_box
  place_pose:
    position: [0.3241, -0.5332, 0.069]
    orientation: [0.0006999597254760608, 0.0006999597254760608, -0.5796666469406749, 0.8148531147006313]
- {type: pick, object_descriptor: the_red_box}
- type: place
  object_descriptor: the_red_box
  place_pose:
    position: [0.3279, -0.5345, 0.0988]
    orientation: [-0.00040001830925703164, 0.0005000228865712895, -0.9934454710398379, 0.11430523187019678]
- {type: pick, object_descriptor: the_green_box}
- type: place
  object_descriptor: the_green_box
  place_pose:
    position: [0.329, -0.536, 0.1329]
    orientation: [0.27671105482746494, -0.6510260090086002, 0.27501098690839487, 0.6511260130038397]

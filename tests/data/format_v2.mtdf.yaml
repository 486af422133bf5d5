# MTDF version 2 format example (docs/mtdf.md): every keyframe kind and rule descriptors.
# A format example only (the parts need not exist in any scene; the planning examples are
# separate files).
version: 2
frame: ros
name: every kind of keyframe
object_descriptors:
- marker                    # an object id, as in version 1
- name: red_part            # a rule: the one red box of this size in the region
  rule:
    type: box
    color: red
    size: {min: [0.03, 0.03, 0.01], max: [0.06, 0.06, 0.06]}
    region:
      box: {center: [0.2, 0.0, 0.05], size: [0.4, 0.6, 0.1]}
- name: valve               # the valve handle nearest to a point
  rule: {type: valve_handle, nearest_to: [0.3, 0.2, 0.1], rank: 0}
- name: peg                 # the second-farthest peg from the origin, in a cylinder
  rule:
    type: peg
    region: {cylinder: {center: [0.1, -0.2, 0.05], radius: 0.15, height: 0.1}}
    farthest_from: [0.0, 0.0, 0.0]
    rank: 1
keyframes:
- {type: pick, object_descriptor: red_part}
- {type: place, object_descriptor: red_part,
   place_pose: {position: [0.25, 0.1, 0.02], orientation: [0.0, 0.0, 0.0, 1.0]}}
- {type: pick, object_descriptor: marker}
- type: trajectory          # draw a 10 cm square at 50 mm/s, the marker's own axis free
  object_descriptor: marker
  poses:
  - {position: [0.30, 0.00, 0.10], orientation: &down [1.0, 0.0, 0.0, 0.0]}
  - {position: [0.40, 0.00, 0.10], orientation: *down}
  - {position: [0.40, 0.10, 0.10], orientation: *down}
  - {position: [0.30, 0.10, 0.10], orientation: *down}
  - {position: [0.30, 0.00, 0.10], orientation: *down}
  speed: 0.05
  tolerance: {position: [0.001, 0.001, 0.001], rotation: [0.01, 0.01, free]}
- type: trajectory          # the same marker back over two strokes, timed
  object_descriptor: marker
  poses:
  - {position: [0.30, 0.00, 0.10], orientation: *down}
  - {position: [0.35, 0.05, 0.12], orientation: *down}
  - {position: [0.30, 0.10, 0.10], orientation: *down}
  times: [0.0, 1.5, 3.0]
- {type: place, object_descriptor: marker,
   place_pose: {position: [0.45, -0.1, 0.01], orientation: [0.0, 0.0, 0.0, 1.0]}}
- {type: pick, object_descriptor: valve}
- {type: articulate, object_descriptor: valve,
   axis: {point: [0.3, 0.2, 0.1], direction: [0.0, 0.0, 1.0]}, angle: 1.5707963267948966, speed: 0.5}
- {type: release, object_descriptor: valve}
- {type: pick, object_descriptor: peg}
- {type: insert, object_descriptor: peg, direction: [0.0, 0.0, -1.0], depth: 0.03, speed: 0.01}
- {type: release, object_descriptor: peg}

# MTDF v2: the marker (drawing_scene.yaml) draws a 10 cm square on the table at 50 mm/s, its tip
# on the table (the marker's centre 6 cm above it), free to turn about its own axis, and is put back.
version: 2
frame: ros
name: draw a 10 cm square
object_descriptors: [marker]
keyframes:
- {type: pick, object_descriptor: marker}
- type: trajectory
  object_descriptor: marker
  poses:
  - position: [0.55, -0.05, 0.06]
    orientation: [0.0, 0.0, 0.0, 1.0]
  - position: [0.65, -0.05, 0.06]
    orientation: [0.0, 0.0, 0.0, 1.0]
  - position: [0.65, 0.05, 0.06]
    orientation: [0.0, 0.0, 0.0, 1.0]
  - position: [0.55, 0.05, 0.06]
    orientation: [0.0, 0.0, 0.0, 1.0]
  - position: [0.55, -0.05, 0.06]
    orientation: [0.0, 0.0, 0.0, 1.0]
  speed: 0.05
  tolerance:
    position: [0.001, 0.001, 0.001]
    rotation: [0.01, 0.01, free]
- type: place
  object_descriptor: marker
  place_pose:
    position: [0.4, 0.3, 0.06]
    orientation: [0.0, 0.0, 0.0, 1.0]

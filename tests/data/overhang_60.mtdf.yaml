# The cube of overhang_scene.yaml set on the pedestal with 60 % of its base over its edge.
version: 1
object_descriptors: [cube]
keyframes:
- {type: pick, object_descriptor: cube}
- {type: place, object_descriptor: cube, place_pose: {position: [0.5460, 0.0, 0.119], orientation: [0.0, 0.0, 0.0, 1.0]}}

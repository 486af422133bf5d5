# MTDF v2: the valve lever (valve_scene.yaml) turned 90 degrees about the valve's vertical axis
# at 0.5 rad/s and let go where it is.
version: 2
frame: ros
name: turn the valve a quarter turn
object_descriptors: [valve_lever]
keyframes:
- {type: pick, object_descriptor: valve_lever}
- type: articulate
  object_descriptor: valve_lever
  axis:
    point: [0.6, 0.15, 0.061]
    direction: [0.0, 0.0, 1.0]
  angle: 1.5707963267948966
  speed: 0.5
- {type: release, object_descriptor: valve_lever}

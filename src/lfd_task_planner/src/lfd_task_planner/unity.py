"""Unity's frame (left-handed: X right, Y up, Z forward) to ROS's (right-handed: X forward,
Y left, Z up) and back. The axis map is ROS (x, y, z) = Unity (z, -x, y); a rotation maps
by the same axis permutation with the handedness flip: ROS quaternion = (-qz, qx, -qy, qw)."""
import numpy as np


def unity_to_ros_position(p):
    x, y, z = p
    return np.array([z, -x, y], dtype=float)


def ros_to_unity_position(p):
    x, y, z = p
    return np.array([-y, z, x], dtype=float)


def unity_to_ros_quaternion(q):
    x, y, z, w = q
    return np.array([-z, x, -y, w], dtype=float)


def ros_to_unity_quaternion(q):
    x, y, z, w = q
    return np.array([y, -z, -x, w], dtype=float)


def unity_to_ros_scale(s):
    """Extents along the object's own axes (sizes are unsigned, so no sign flip)."""
    x, y, z = s
    return np.array([z, x, y], dtype=float)

"""Unity's frame (left-handed: X right, Y up, Z forward) to ROS's (right-handed: X forward,
Y left, Z up) and back. The axis map is ROS (x, y, z) = Unity (z, -x, y); a rotation keeps
its angle and maps its axis the same way with the handedness flip, so a quaternion
(x, y, z, w) becomes (-z, x, -y, w). Values come back as tuples of floats."""


def unity_to_ros_position(p):
    x, y, z = p
    return (float(z), -float(x), float(y))


def ros_to_unity_position(p):
    x, y, z = p
    return (-float(y), float(z), float(x))


def unity_to_ros_quaternion(q):
    x, y, z, w = q
    return (-float(z), float(x), -float(y), float(w))


def ros_to_unity_quaternion(q):
    x, y, z, w = q
    return (float(y), -float(z), -float(x), float(w))


def unity_to_ros_scale(s):
    """Extents along the object's own X, Y, Z in Unity -> along its own x, y, z in ROS
    (sizes are unsigned: the permutation without the sign)."""
    x, y, z = s
    return (abs(float(z)), abs(float(x)), abs(float(y)))

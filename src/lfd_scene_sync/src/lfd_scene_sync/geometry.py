"""Rigid poses as plain tuples (position xyz, quaternion xyzw) with checked construction.

The scene stores thousands of poses and composes only a few per request, so a tiny pure
Python pose is faster here than numpy; validation raises SceneError naming the field.
"""
import math
from typing import NamedTuple

QUATERNION_TOLERANCE = 1e-3     # |norm - 1| above this is an error; below it is normalised
_RENORMALISE_ABOVE = 1e-12      # leave already-unit quaternions bit-exact (file round trips)


class SceneError(ValueError):
    """A bad scene input: the message names the object and the field."""

    def prefixed(self, prefix):
        return SceneError(f"{prefix}: {self}")


class Pose(NamedTuple):
    position: tuple = (0.0, 0.0, 0.0)
    orientation: tuple = (0.0, 0.0, 0.0, 1.0)

    def __mul__(self, other):
        """Composition: (self * other) maps other's frame through self."""
        return Pose(tuple(a + b for a, b in zip(self.position, rotate(self.orientation, other.position))),
                    quat_multiply(self.orientation, other.orientation))

    def inverse(self):
        qi = quat_conjugate(self.orientation)
        return Pose(tuple(-v for v in rotate(qi, self.position)), qi)

    def transform_point(self, p):
        r = rotate(self.orientation, p)
        return (r[0] + self.position[0], r[1] + self.position[1], r[2] + self.position[2])


IDENTITY = Pose()


def quat_multiply(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def quat_conjugate(q):
    return (-q[0], -q[1], -q[2], q[3])


def rotate(q, v):
    """Rotate vector v by unit quaternion q (xyzw)."""
    x, y, z, w = q
    vx, vy, vz = v
    # t = 2 * cross(q.xyz, v); v' = v + w t + cross(q.xyz, t)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def quat_to_matrix(q):
    """3x3 rotation (nested tuples, rows) of a unit quaternion."""
    x, y, z, w = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def matrix_to_pose(t):
    """Pose of a 4x4 homogeneous transform (numpy array or nested sequences)."""
    m = [[float(t[i][j]) for j in range(3)] for i in range(3)]
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        q = (0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s)
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        q = ((m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s)
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        q = ((m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s)
    n = math.sqrt(sum(c * c for c in q))
    return Pose((float(t[0][3]), float(t[1][3]), float(t[2][3])), tuple(c / n for c in q))


def pose_to_matrix(pose):
    """4x4 numpy matrix of a Pose."""
    import numpy as np
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(pose.orientation)
    t[:3, 3] = pose.position
    return t


def check_finite(values, field):
    for v in values:
        if not math.isfinite(v):
            raise SceneError(f"{field} has a non-finite value ({v})")


def check_quaternion(q, field):
    """A unit quaternion (x, y, z, w) from q: small norm errors are normalised, a zero or
    clearly non-unit quaternion is an error."""
    x, y, z, w = (float(c) for c in q)
    check_finite((x, y, z, w), field)
    n2 = x * x + y * y + z * z + w * w
    if n2 == 0.0:
        raise SceneError(f"{field} is a zero quaternion")
    n = math.sqrt(n2)
    if abs(n - 1.0) > QUATERNION_TOLERANCE:
        raise SceneError(f"{field} is not a unit quaternion (norm {n:.6g})")
    if abs(n - 1.0) > _RENORMALISE_ABOVE:
        return (x / n, y / n, z / n, w / n)
    return (x, y, z, w)


def make_pose(position, orientation, field="pose"):
    """Checked Pose: finite position, unit quaternion."""
    p = tuple(float(v) for v in position)
    if len(p) != 3:
        raise SceneError(f"{field}.position needs 3 values, got {len(p)}")
    check_finite(p, f"{field}.position")
    o = tuple(orientation)
    if len(o) != 4:
        raise SceneError(f"{field}.orientation needs 4 values (x, y, z, w), got {len(o)}")
    return Pose(p, check_quaternion(o, f"{field}.orientation"))

"""Rigid transforms as 4x4 numpy matrices: URDF rpy, axis rotations (also batched), and
poses as (position, quaternion xyzw), the order ROS messages use."""
import math

import numpy as np
from scipy.spatial.transform import Rotation


def rpy_matrix(roll, pitch, yaw):
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def make_transform(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)):
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(*rpy)
    t[:3, 3] = xyz
    return t


def axis_rotation(axis, angle):
    """Rotation matrix about a unit axis (Rodrigues)."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    v = 1.0 - c
    return np.array([
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
    ])


def axis_rotations(axis, angles):
    """Batched Rodrigues: (N,) angles about one unit axis -> (N, 3, 3)."""
    angles = np.asarray(angles, dtype=float)
    x, y, z = axis
    c, s = np.cos(angles), np.sin(angles)
    v = 1.0 - c
    out = np.empty(angles.shape + (3, 3))
    out[..., 0, 0] = c + x * x * v
    out[..., 0, 1] = x * y * v - z * s
    out[..., 0, 2] = x * z * v + y * s
    out[..., 1, 0] = y * x * v + z * s
    out[..., 1, 1] = c + y * y * v
    out[..., 1, 2] = y * z * v - x * s
    out[..., 2, 0] = z * x * v - y * s
    out[..., 2, 1] = z * y * v + x * s
    out[..., 2, 2] = c + z * z * v
    return out


def pose_to_matrix(position, quaternion_xyzw):
    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat(quaternion_xyzw).as_matrix()
    t[:3, 3] = position
    return t


def matrix_to_pose(t):
    """(position (3,), quaternion xyzw (4,)) of a 4x4 transform."""
    return np.array(t[:3, 3]), Rotation.from_matrix(t[:3, :3]).as_quat()


def invert(t):
    inv = np.eye(4)
    r = t[:3, :3]
    inv[:3, :3] = r.T
    inv[:3, 3] = -r.T @ t[:3, 3]
    return inv


def rotation_angle_between(r_a, r_b):
    """Angle (rad) of the rotation taking r_a to r_b."""
    c = (np.trace(r_a.T @ r_b) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))

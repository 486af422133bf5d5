"""`articulate`: the held handle, valve or lever turns about a given axis by an angle; the grasp
follows the circle. It starts where the object is (no lift after its pick: the handle is
fixed to what it turns)."""
import numpy as np
from scipy.spatial.transform import Rotation

from . import HeldPath, Kind, register

STEP = np.radians(2.0)            # rad between the poses of the circle


def object_path(keyframe, origin, t_now):
    point = origin[:3, :3] @ np.asarray(keyframe.axis_point, float) + origin[:3, 3]
    axis = origin[:3, :3] @ np.asarray(keyframe.axis_direction, float)
    axis /= np.linalg.norm(axis)
    angle = float(keyframe.angle)
    n = max(2, int(np.ceil(abs(angle) / STEP)) + 1)
    turns = np.linspace(0.0, angle, n)
    poses = []
    for a in turns:
        r = np.eye(4)
        r[:3, :3] = Rotation.from_rotvec(axis * a).as_matrix()
        r[:3, 3] = point - r[:3, :3] @ point
        poses.append(r @ t_now)
    return HeldPath(np.array(poses), np.abs(turns), speed=float(keyframe.speed or 0.5), unit="rad",
                    lift_first=False, label=lambda i: f"{np.degrees(turns[min(i, n - 1)]):.0f} deg into the turn")


register(Kind("articulate", "held", object_path))

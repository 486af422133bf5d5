"""`insert`: the held object (a peg, a connector) moves from where it is along a direction
relative to the task origin by a depth, slowly (default 10 mm/s)."""
import numpy as np

from . import HeldPath, Kind, register

STEP = 0.002                      # m between the poses of the line


def object_path(keyframe, origin, t_now):
    direction = origin[:3, :3] @ np.asarray(keyframe.direction, float)
    direction /= np.linalg.norm(direction)
    depth = float(keyframe.depth)
    n = max(2, int(np.ceil(depth / STEP)) + 1)
    along = np.linspace(0.0, depth, n)
    poses = np.repeat(t_now[None], n, axis=0).copy()
    poses[:, :3, 3] = t_now[:3, 3] + along[:, None] * direction
    return HeldPath(poses, along, speed=float(keyframe.speed or 0.01), unit="m",
                    label=lambda i: f"{1000 * along[min(i, n - 1)]:.0f} mm into the insertion")


register(Kind("insert", "held", object_path))

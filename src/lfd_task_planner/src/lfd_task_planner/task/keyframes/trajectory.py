"""`trajectory`: the held object (a marker, a glue nozzle, a deburring tool) follows a list of
poses relative to the task origin, at a speed along the path or at the given times, within
per-axis tolerances (a free rotation about an object axis the planner may choose). The path
is entered from `APPROACH` m straight above its first pose and left straight up from its last
(a marker set onto the paper and lifted off it), at the same speed."""
import numpy as np

from ...transforms import pose_to_matrix
from . import HeldPath, Kind, register


APPROACH = 0.03


def object_path(keyframe, origin, t_now):
    given = np.array([origin @ pose_to_matrix(p[:3], p[3:]) for p in np.asarray(keyframe.poses, float)])
    above, after = given[0].copy(), given[-1].copy()
    above[2, 3] += APPROACH
    after[2, 3] += APPROACH
    poses = np.concatenate([above[None], given, after[None]])
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    times = None
    if keyframe.times is not None:
        t = np.asarray(keyframe.times, float)
        lead = APPROACH / 0.05                      # the approach and the lift off at 50 mm/s
        times = np.concatenate([[0.0], t + lead, [t[-1] + 2 * lead]])
    rot = np.asarray(keyframe.tolerance_rotation if keyframe.tolerance_rotation is not None else np.full(3, 0.01))
    pos = np.asarray(keyframe.tolerance_position if keyframe.tolerance_position is not None else np.full(3, 0.001))
    return HeldPath(poses, along, speed=keyframe.speed, times=times, unit="m",
                    free_rotation=~np.isfinite(rot), tolerance=pos, touch=tuple(range(1, len(poses) - 1)),
                    label=lambda i, n=len(given): ("the approach to pose 0" if i <= 0 else
                                                  f"the lift-off after pose {n - 1}" if i > n else f"pose {i - 1}"))


register(Kind("trajectory", "held", object_path))

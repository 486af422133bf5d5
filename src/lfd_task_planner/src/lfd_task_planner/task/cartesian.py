"""Straight-line tool motions by dense IK: the tool moves on a line (orientation slerped)
in steps of a few millimetres, each step's IK seeded with the previous answer, and the
joint path is refused when a step jumps (a branch change or a singularity on the way)."""
import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def interpolate_poses(t_start, t_end, step):
    """Poses from t_start to t_end inclusive, no two more than `step` metres (or
    step/0.1 rad of turn) apart."""
    dist = float(np.linalg.norm(t_end[:3, 3] - t_start[:3, 3]))
    rots = Rotation.from_matrix(np.stack([t_start[:3, :3], t_end[:3, :3]]))
    angle = float((rots[0].inv() * rots[1]).magnitude())
    n = max(1, int(np.ceil(max(dist / step, angle / (step * 10.0)))))
    s = np.linspace(0.0, 1.0, n + 1)
    rs = Slerp([0.0, 1.0], rots)(s).as_matrix()
    out = np.repeat(np.eye(4)[None], n + 1, axis=0)
    out[:, :3, :3] = rs
    out[:, :3, 3] = t_start[:3, 3] + s[:, None] * (t_end[:3, 3] - t_start[:3, 3])
    return out


def straight_line(arm, q_start, t_end, link, step=0.005, max_joint_step=0.15, accept=None, report=None):
    """Joint path (K, dof) moving `link` straight from its pose at q_start to t_end, or
    None when a step has no IK answer near the previous one, jumps more than
    max_joint_step (rad) on a joint, or `accept(q)` refuses a configuration. With a dict
    `report`, a failure leaves there why ("unreachable", "jump" or "refused"), the
    configuration at fault ("q") and how far along the line it was ("distance", m).
    An `accept` with a `batch` attribute (configurations (N, dof) -> bool array, the same
    answers) is asked once for the whole line: the first refused configuration is still
    the one reported, before any IK failure further on."""
    q_start = np.asarray(q_start, dtype=float)
    poses = interpolate_poses(arm.fk(q_start, link), t_end, step)
    path = [q_start]
    batch = getattr(accept, "batch", None)

    def fail(why, q, t):
        if report is not None:
            report.update(why=why, q=q, distance=float(np.linalg.norm(t[:3, 3] - poses[0][:3, 3])))
        return None

    failure = None
    for t in poses[1:]:
        sols = arm.ik(t, link=link, seed=path[-1])
        if not sols:
            failure = ("unreachable", path[-1], t)
            break
        q = sols[0]
        if np.abs(q - path[-1]).max() > max_joint_step:
            failure = ("jump", q, t)
            break
        if accept is not None and batch is None and not accept(q):
            failure = ("refused", q, t)
            break
        path.append(q)
    if batch is not None and len(path) > 1:
        ok = np.asarray(batch(np.array(path[1:])), bool)
        if not ok.all():
            i = int(np.argmin(ok))
            return fail("refused", path[1 + i], poses[1 + i])
    if failure is not None:
        return fail(*failure)
    return np.array(path)

"""Time parameterisation of joint paths: time-optimal within velocity and acceleration
limits by TOPP-RA (toppra) on a spline through the path's points, starting and ending at
rest; plus rest-to-rest cubic moves for the gripper."""
import logging

import numpy as np

logging.getLogger("toppra").setLevel(logging.WARNING)


class TimingError(RuntimeError):
    """The path could not be time-parameterised (toppra found no feasible profile)."""


def _dedupe(path, eps=1e-9):
    keep = [0]
    for i in range(1, len(path)):
        if np.abs(path[i] - path[keep[-1]]).max() > eps:
            keep.append(i)
    return path[keep]


def parameterize(path, vmax, amax, dt=0.02):
    """Samples (times, q, qd, qdd) of the path at about dt spacing, at rest at both ends;
    vmax/amax are per-joint limits (positive). A single-point path gives one sample."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    path = _dedupe(np.asarray(path, dtype=float))
    dof = path.shape[1]
    if len(path) == 1:
        z = np.zeros((1, dof))
        return np.zeros(1), path.copy(), z, z.copy()
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    ss = chord / chord[-1]
    spline = ta.SplineInterpolator(ss, path, bc_type="clamped")
    vlim = np.stack([-np.asarray(vmax), np.asarray(vmax)], axis=1)
    alim = np.stack([-np.asarray(amax), np.asarray(amax)], axis=1)
    grid = max(50, min(1000, 4 * len(path)))
    inst = algo.TOPPRA([constraint.JointVelocityConstraint(vlim),
                        constraint.JointAccelerationConstraint(alim)], spline,
                       gridpoints=np.linspace(0.0, 1.0, grid + 1), parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise TimingError("no feasible time profile within the velocity and acceleration limits")
    n = max(2, int(np.ceil(traj.duration / dt)) + 1)
    ts = np.linspace(0.0, traj.duration, n)
    q, qd, qdd = traj(ts), traj(ts, 1), traj(ts, 2)
    q[0], q[-1] = path[0], path[-1]
    qd[0], qd[-1] = 0.0, 0.0
    return ts, q, qd, qdd


def cubic_move(q_from, q_to, vmax, amax, dt=0.02):
    """Rest-to-rest cubic from q_from to q_to, as fast as the limits allow."""
    q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
    d = np.abs(q_to - q_from)
    # cubic: peak velocity 1.5 d/T, peak acceleration 6 d/T^2
    duration = max(1e-3, float(np.max(np.maximum(1.5 * d / vmax, np.sqrt(6.0 * d / amax)))))
    n = max(2, int(np.ceil(duration / dt)) + 1)
    ts = np.linspace(0.0, duration, n)
    s = ts / duration
    pos = 3 * s ** 2 - 2 * s ** 3
    vel = (6 * s - 6 * s ** 2) / duration
    acc = (6 - 12 * s) / duration ** 2
    delta = q_to - q_from
    return ts, q_from + pos[:, None] * delta, vel[:, None] * delta, acc[:, None] * delta

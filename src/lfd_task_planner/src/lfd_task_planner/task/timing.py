"""Time parameterisation of joint paths: time-optimal within velocity and acceleration
limits by TOPP-RA (topp.py: its two passes for box limits, checked against toppra in the
tests) on a spline through the path's points, starting and ending at rest; plus rest-to-rest
cubic moves for the gripper."""
import numpy as np
from scipy.interpolate import CubicSpline

from . import topp


class TimingError(RuntimeError):
    """The path could not be time-parameterised (no feasible profile within the limits)."""


def _dedupe(path, eps=1e-9):
    keep = [0]
    for i in range(1, len(path)):
        if np.abs(path[i] - path[keep[-1]]).max() > eps:
            keep.append(i)
    return path[keep]


def corners(path, max_turn=0.35):
    """Indices of interior points where the path turns by more than max_turn (rad)."""
    d = np.diff(path, axis=0)
    n = np.linalg.norm(d, axis=1)
    out = []
    for i in range(1, len(d)):
        if n[i - 1] > 0 and n[i] > 0:
            c = float(np.dot(d[i - 1], d[i]) / (n[i - 1] * n[i]))
            if c < np.cos(max_turn):
                out.append(i)
    return out


def parameterize(path, vmax, amax, dt=0.02, max_turn=0.35):
    """Samples (times, q, qd, qdd) of the path at about dt spacing, at rest at both ends
    and at every sharp corner (a spline through a corner loops; stopping there keeps the
    motion on the path); vmax/amax are per-joint limits (positive)."""
    path = _dedupe(np.asarray(path, dtype=float))
    cuts = [0] + corners(path, max_turn) + [len(path) - 1]
    parts = [_parameterize_smooth(path[a:b + 1], vmax, amax, dt) for a, b in zip(cuts[:-1], cuts[1:])]
    if len(parts) == 1:
        return parts[0]
    ts, q, qd, qdd = [parts[0][0]], [parts[0][1]], [parts[0][2]], [parts[0][3]]
    for pt, pq, pqd, pqdd in parts[1:]:
        ts.append(ts[-1][-1] + pt[1:])
        q.append(pq[1:])
        qd.append(pqd[1:])
        qdd.append(pqdd[1:])
    return np.concatenate(ts), np.concatenate(q), np.concatenate(qd), np.concatenate(qdd)


def _straight(path, tol=1e-9):
    """Whether every point of the stretch lies on the line from its first to its last."""
    d = path[-1] - path[0]
    n = float(np.linalg.norm(d))
    if n == 0.0:
        return False
    rel = path - path[0]
    along = rel @ (d / n)
    return bool(np.all(np.diff(along) >= -tol) and
                np.linalg.norm(rel - np.outer(along, d / n), axis=1).max() <= tol * (1.0 + n))


def straight_move(q_from, q_to, vmax, amax, dt):
    """Time-optimal rest-to-rest motion along the straight joint line q_from -> q_to within
    per-joint velocity and acceleration limits: a trapezoid (or triangle) in the path
    parameter, exact, so no spline or TOPP-RA run is needed (a third of the use case's
    stretches, which cost 7 ms each through TOPP-RA)."""
    q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
    d = q_to - q_from
    moving = np.abs(d) > 0
    v = float(np.min(np.asarray(vmax, float)[moving] / np.abs(d[moving])))      # ds/dt, s in [0, 1]
    a = float(np.min(np.asarray(amax, float)[moving] / np.abs(d[moving])))
    t_acc = v / a
    if a * t_acc ** 2 >= 1.0:                       # triangle: never reaches v
        t_acc = np.sqrt(1.0 / a)
        v = a * t_acc
        cruise = 0.0
    else:
        cruise = (1.0 - a * t_acc ** 2) / v
    total = 2 * t_acc + cruise
    n = max(2, int(np.ceil(total / dt)) + 1)
    ts = np.linspace(0.0, total, n)
    up, down = ts < t_acc, ts > t_acc + cruise
    sv = np.where(up, a * ts, np.where(down, a * (total - ts), v))
    sa = np.where(up, a, np.where(down, -a, 0.0))
    ss = np.where(up, 0.5 * a * ts ** 2,
                  np.where(down, 1.0 - 0.5 * a * (total - ts) ** 2, 0.5 * a * t_acc ** 2 + v * (ts - t_acc)))
    ss[0], ss[-1], sv[0], sv[-1] = 0.0, 1.0, 0.0, 0.0
    return ts, q_from + ss[:, None] * d, sv[:, None] * d, sa[:, None] * d


def _parameterize_smooth(path, vmax, amax, dt):
    """One smooth stretch: exact for a straight joint line, else TOPP-RA along a clamped
    spline through the points."""
    if len(path) > 1 and _straight(path):
        return straight_move(path[0], path[-1], vmax, amax, dt)
    dof = path.shape[1]
    if len(path) == 1:
        z = np.zeros((1, dof))
        return np.zeros(1), path.copy(), z, z.copy()
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    ss = chord / chord[-1]
    spline = CubicSpline(ss, path, bc_type="clamped")
    grid = max(50, min(1000, 4 * len(path)))
    traj = topp.profile(spline, np.linspace(0.0, 1.0, grid + 1), vmax, amax)
    if traj is None:
        raise TimingError("no feasible time profile within the velocity and acceleration limits")
    # TOPP-RA holds the limits at its grid points; in between, the spline's curvature can
    # push a joint's acceleration over (by up to 17 % seen). Slowing time by k divides the
    # velocities by k and the accelerations by k^2, so the samples end within both limits.
    # (Re-running TOPP-RA with the offending limits lowered was tried: no shorter, slower.)
    fine = np.linspace(0.0, traj.duration, max(200, 4 * int(np.ceil(traj.duration / dt))))
    ratio = float(np.max(np.abs(traj(fine, 2)) / np.asarray(amax)))
    k = max(1.0, np.sqrt(ratio) * (1.0 + 1e-6))
    n = max(2, int(np.ceil(k * traj.duration / dt)) + 1)
    tau = np.linspace(0.0, traj.duration, n)
    q, qd, qdd = traj(tau), traj(tau, 1) / k, traj(tau, 2) / k ** 2
    # the reported samples lie between the fine ones: hold the limits on them too
    over = float(max(np.max(np.abs(qdd) / np.asarray(amax)), np.max(np.abs(qd) / np.asarray(vmax))))
    if over > 1.0:
        k2 = np.sqrt(over) * (1.0 + 1e-6)
        k *= k2
        tau = np.linspace(0.0, traj.duration, max(2, int(np.ceil(k * traj.duration / dt)) + 1))
        q, qd, qdd = traj(tau), traj(tau, 1) / k, traj(tau, 2) / k ** 2
    q[0], q[-1] = path[0], path[-1]
    qd[0], qd[-1] = 0.0, 0.0
    return tau * k, q, qd, qdd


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

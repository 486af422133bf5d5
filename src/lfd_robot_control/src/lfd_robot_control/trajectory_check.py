"""Validation of a commanded joint trajectory before anything moves.

`validate()` either returns a `Trajectory` in the server's joint order (every robot joint,
the ones the command does not name held at their current value) or raises
`TrajectoryRejected` whose message names the point index and the joint at fault.
"""
from dataclasses import dataclass

import numpy as np

POSITION_EPS = 1e-9         # rad or m of slack on the URDF position limits (rounding)
VELOCITY_EPS = 1e-9         # relative slack on the velocity limits (rounding)


class TrajectoryRejected(ValueError):
    def __init__(self, reason, point=None, joint=None):
        where = []
        if point is not None:
            where.append(f"point {point}" if not isinstance(point, str) else point)
        if joint is not None:
            where.append(f"joint '{joint}'")
        super().__init__(", ".join(where) + ": " + reason if where else reason)
        self.reason, self.point, self.joint = reason, point, joint


@dataclass
class Trajectory:
    """joint_names: the JointSet's names; times (N,) s from the start, strictly increasing;
    positions (N, J); velocities (N, J) or None (then interpolation is linear);
    commanded: which joints the command named (the others are held)."""
    joint_names: list
    times: np.ndarray
    positions: np.ndarray
    velocities: object = None
    commanded: object = None

    def __len__(self):
        return len(self.times)

    @property
    def duration(self):
        return float(self.times[-1])


def _rows(points, what, width, optional):
    """One sequence per point -> (N, width) float array. An optional field (velocities,
    accelerations) may be empty on every point (-> None); otherwise every point needs
    exactly one value per joint name."""
    lengths = [len(p) for p in points]
    if optional and not any(lengths):
        return None
    for i, k in enumerate(lengths):
        if k != width:
            hint = " (give none, or one per joint on every point)" if optional else ""
            raise TrajectoryRejected(f"{k} {what} for {width} joint names{hint}", point=i)
    return np.array(points, dtype=float).reshape(len(points), width)


def _first_bad(mask):
    """(point, column) of the first True entry of a 2-D mask, or None."""
    idx = np.argwhere(mask)
    return (int(idx[0][0]), int(idx[0][1])) if len(idx) else None


def validate(joints, joint_names, positions, velocities, times, current,
             start_tolerance=0.01, velocity_tolerance=0.0, max_points=100_000,
             accelerations=None):
    """joints: JointSet. joint_names: the command's names (any order). positions,
    velocities, accelerations: one sequence per point (velocities/accelerations may be
    empty for every point). times: time_from_start per point (s). current: the robot's
    positions (JointSet order). Raises TrajectoryRejected; never modifies anything."""
    n = len(times)
    if n == 0:
        raise TrajectoryRejected("the trajectory has no points")
    if n > max_points:
        raise TrajectoryRejected(f"{n} points; at most {max_points} are accepted (~max_points)")
    names = [str(x) for x in joint_names]
    if not names:
        raise TrajectoryRejected("the trajectory has no joint_names")
    known = set(joints.names)
    seen = set()
    for name in names:
        if name in seen:
            raise TrajectoryRejected("named twice in joint_names", joint=name)
        seen.add(name)
        if name not in known:
            raise TrajectoryRejected("not a movable joint of the robot "
                                     f"(robot joints: {', '.join(joints.names)})", joint=name)
    for name in joints.controller:
        if name not in seen:
            raise TrajectoryRejected("controller joint missing from the trajectory's joint_names",
                                     joint=name)
    width = len(names)
    if len(positions) != n or len(velocities) != n:
        raise TrajectoryRejected("internal: positions/velocities/times differ in length")
    pos = _rows(positions, "positions", width, optional=False)
    vel = _rows(velocities, "velocities", width, optional=True)
    if accelerations is not None:
        acc = _rows(accelerations, "accelerations", width, optional=True)
        if acc is not None:
            bad = _first_bad(~np.isfinite(acc))
            if bad:
                raise TrajectoryRejected(f"acceleration {acc[bad]} is not finite", bad[0], names[bad[1]])

    t = np.asarray(times, dtype=float)
    bad_t = np.flatnonzero(~np.isfinite(t))
    if len(bad_t):
        raise TrajectoryRejected(f"time_from_start {t[bad_t[0]]} is not finite", point=int(bad_t[0]))
    if t[0] < 0:
        raise TrajectoryRejected(f"time_from_start {t[0]:.6f} s is negative", point=0)
    if n > 1:
        dt = np.diff(t)
        bad = np.flatnonzero(dt <= 0)
        if len(bad):
            i = int(bad[0]) + 1
            raise TrajectoryRejected(f"time_from_start {t[i]:.6f} s is not after point {i - 1}'s "
                                     f"{t[i - 1]:.6f} s (must be strictly increasing)", point=i)

    cols = joints.index(names)
    lower, upper, vmax = joints.lower[cols], joints.upper[cols], joints.vmax[cols]
    bad = _first_bad(~np.isfinite(pos))
    if bad:
        raise TrajectoryRejected(f"position {pos[bad]} is not finite", bad[0], names[bad[1]])
    bad = _first_bad(pos < lower - POSITION_EPS)
    if bad:
        j = bad[1]
        raise TrajectoryRejected(f"position {pos[bad]:.6f} below the lower limit {lower[j]:.6f}",
                                 bad[0], names[j])
    bad = _first_bad(pos > upper + POSITION_EPS)
    if bad:
        j = bad[1]
        raise TrajectoryRejected(f"position {pos[bad]:.6f} above the upper limit {upper[j]:.6f}",
                                 bad[0], names[j])
    vlimit = vmax * (1.0 + float(velocity_tolerance) + VELOCITY_EPS)
    if vel is not None:
        bad = _first_bad(~np.isfinite(vel))
        if bad:
            raise TrajectoryRejected(f"velocity {vel[bad]} is not finite", bad[0], names[bad[1]])
        bad = _first_bad(np.abs(vel) > vlimit)
        if bad:
            j = bad[1]
            raise TrajectoryRejected(f"velocity {vel[bad]:.6f} exceeds the limit {vmax[j]:.6f} "
                                     f"{joints.unit(names[j])}/s", bad[0], names[j])
    if n > 1:
        implied = np.abs(np.diff(pos, axis=0)) / np.diff(t)[:, None]
        bad = _first_bad(implied > vlimit)
        if bad:
            i, j = bad[0] + 1, bad[1]
            unit = joints.unit(names[j])
            raise TrajectoryRejected(
                f"moving {pos[i, j] - pos[i - 1, j]:+.6f} {unit} from point {i - 1} in "
                f"{t[i] - t[i - 1]:.6f} s implies {implied[bad]:.6f} {unit}/s, beyond the "
                f"velocity limit {vmax[j]:.6f} {unit}/s", i, names[j])

    cur = np.asarray(current, dtype=float)[cols]
    off = np.abs(pos[0] - cur)
    far = np.flatnonzero(~(off <= start_tolerance))
    if len(far):
        j = int(far[0])
        raise TrajectoryRejected(
            f"position {pos[0, j]:.6f} is {off[j]:.6f} {joints.unit(names[j])} from the current "
            f"position {cur[j]:.6f} (start tolerance {start_tolerance})", 0, names[j])

    # into the server's joint order; joints the command does not name hold their position
    full_pos = np.repeat(np.asarray(current, dtype=float)[None, :], n, axis=0)
    full_pos[:, cols] = pos
    full_vel = None
    if vel is not None:
        full_vel = np.zeros_like(full_pos)
        full_vel[:, cols] = vel
    commanded = np.zeros(len(joints.names), dtype=bool)
    commanded[cols] = True
    return Trajectory(list(joints.names), t.copy(), full_pos, full_vel, commanded)


def from_arrays(joints, times, positions, velocities=None):
    """A Trajectory already in JointSet order (tests, benchmarks)."""
    p = np.asarray(positions, dtype=float)
    v = None if velocities is None else np.asarray(velocities, dtype=float)
    return Trajectory(list(joints.names), np.asarray(times, dtype=float), p, v,
                      np.ones(len(joints.names), dtype=bool))


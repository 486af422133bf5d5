"""Following a held object's path (keyframes.HeldPath) with a fixed grasp, and timing it.

The tool poses are the object's poses times the grasp; consecutive poses are joined by
straight tool lines of dense IK (cartesian.py), each step seeded with the one before, so the
joint path is continuous: a step that jumps (a branch flip, a wrist winding up at a
singularity) or collides refuses the path at that pose. Where the rotation about an object
axis is free, the planner tries the whole path turned about it by a few fixed angles.

Timing: at the given times (linear between poses), or at the requested speed along the
path, each stretch between corners (the tool turning by more than CORNER) from rest to rest
with a constant-acceleration ramp; a speed the joints cannot keep is refused with the
fastest they can."""
import numpy as np
from scipy.spatial.transform import Rotation

FREE_TURNS = np.radians([0.0, 90.0, -90.0, 180.0, 45.0, -45.0, 135.0, -135.0])
CORNER = np.radians(20.0)         # a turn of the tool's direction above this is a stop
RAMP = {"m": 0.5, "rad": 2.0}     # acceleration along the path (m/s^2, rad/s^2) of its ramps


class PathFailure(Exception):
    """The path cannot be followed: at pose `pose` (index into the keyframe's poses), why."""

    def __init__(self, pose, why):
        super().__init__(why)
        self.pose = int(pose)


def turns(free):
    """Constant object-frame rotations to try (identity first)."""
    axes = np.flatnonzero(free)
    if not len(axes):
        return [np.eye(4)]
    out = []
    for a in FREE_TURNS:
        r = np.eye(4)
        r[:3, :3] = Rotation.from_rotvec(np.eye(3)[axes[0]] * a).as_matrix()
        out.append(r)
    return out


def follow(p, path, g, q_seed, valid, fingers, allowed):
    """(joint path (K, dof), fractional pose index per point, object turn used)."""
    furthest = None
    for turn in turns(path.free_rotation):
        tcp = path.poses @ turn @ g
        try:
            q, idx = _follow(p, tcp, q_seed, valid, fingers, allowed)
            return q, idx, turn
        except PathFailure as f:
            if furthest is None or f.pose > furthest.pose:
                furthest = f
    raise furthest


def _follow(p, tcp, q_seed, valid, fingers, allowed):
    sols = p._iks(tcp[0], q_seed, valid)
    if not sols:
        raise PathFailure(0, "no collision-free IK solution for the path's first pose: "
                          + p._no_ik_reason(tcp[0], q_seed, fingers, allowed))
    furthest = None
    for q0 in sols:
        pts, idx = [np.asarray(q0, float)], [0.0]
        for i in range(len(tcp) - 1):
            report = {}
            seg = p._line(pts[-1], tcp[i + 1], valid, report)
            if seg is None:
                f = PathFailure(i + 1, p._blocked(report, fingers, allowed))
                if furthest is None or f.pose > furthest.pose:
                    furthest = f
                break
            n = len(seg) - 1
            pts.extend(seg[1:])
            idx.extend(i + np.arange(1, n + 1) / max(n, 1))
        else:
            return np.array(pts), np.array(idx)
    raise furthest


def _pose_at(idx):
    return int(np.clip(np.round(idx), 0, None))


def time_path(q, idx, path, x, vmax, amax, dt, joint_names):
    """(ts, q, qd, qdd) of the joint path q (its fractional pose indices idx, tool positions
    x), at rest at both ends; PathFailure when the joints cannot keep the speed or times."""
    k = np.arange(len(path.along))
    along = np.interp(idx, k, path.along)
    if path.times is not None:
        t_pts = np.interp(idx, k, path.times)
        ts = np.arange(0.0, t_pts[-1], dt)
        ts = np.append(ts, t_pts[-1]) if t_pts[-1] - ts[-1] > 1e-9 else ts
        qs = np.column_stack([np.interp(ts, t_pts, q[:, j]) for j in range(q.shape[1])])
        qd = np.gradient(qs, ts, axis=0)
        over = np.abs(qd) / vmax
        if over.max() > 1.0 + 1e-6:
            n, j = np.unravel_index(np.argmax(over), over.shape)
            pose = _pose_at(np.interp(ts[n], t_pts, idx))
            raise PathFailure(pose, f"the path's times ask joint '{joint_names[j]}' for {abs(qd[n, j]):.2f} rad/s "
                                    f"(limit {vmax[j]:.2f}); give it {over.max():.2f} x the time")
    else:
        rate = np.abs(np.diff(q, axis=0)) / np.maximum(np.diff(along), 1e-12)[:, None]
        need = rate.max(axis=0) * path.speed
        if np.any(need > vmax * (1 + 1e-9)):
            j = int(np.argmax(need / vmax))
            fastest = path.speed * float(np.min(vmax / np.maximum(need, 1e-12)))
            n = int(np.argmax(rate[:, j]))
            pose = _pose_at(idx[n])
            raise PathFailure(pose, f"speed {path.speed:g} {path.unit}/s is not reachable: joint '{joint_names[j]}' "
                                    f"would need {need[j]:.2f} rad/s (limit {vmax[j]:.2f}); the "
                                    f"fastest this arm follows the path is {fastest:.4f} {path.unit}/s")
        cuts = [0] + _corners(x, along) + [len(q) - 1]
        t_all, q_all = [np.zeros(1)], [q[:1]]
        for a, b in zip(cuts[:-1], cuts[1:]):
            s = along[a:b + 1] - along[a]
            st = _ramp_profile(s[-1], path.speed, RAMP[path.unit], dt)
            seg = np.column_stack([np.interp(st[1:, 1], s, q[a:b + 1, j]) for j in range(q.shape[1])])
            t_all.append(t_all[-1][-1] + st[1:, 0])
            q_all.append(seg)
        ts, qs = np.concatenate(t_all), np.concatenate(q_all)
        qd = np.gradient(qs, ts, axis=0) if len(ts) > 1 else np.zeros_like(qs)
    qd[0] = 0.0
    qd[-1] = 0.0
    qdd = np.gradient(qd, ts, axis=0) if len(ts) > 1 else np.zeros_like(qs)
    return ts, qs, qd, qdd


def _corners(x, along):
    """Joint-path points where the tool's direction of travel turns by more than CORNER."""
    out = []
    d = np.diff(x, axis=0)
    n = np.linalg.norm(d, axis=1)
    keep = np.flatnonzero(n > 1e-9)
    for a, b in zip(keep[:-1], keep[1:]):
        c = float(d[a] @ d[b] / (n[a] * n[b]))
        if c < np.cos(CORNER):
            out.append(int(b))
    return sorted(set(out))


def _ramp_profile(length, v, a, dt):
    """(t, s) samples of a rest-to-rest move over `length` at cruise speed v, ramps at a."""
    if length <= 0:
        return np.array([[0.0, 0.0], [dt, 0.0]])
    t_ramp = v / a
    if a * t_ramp * t_ramp >= length:          # no cruise: a triangle
        t_ramp = np.sqrt(length / a)
        v = a * t_ramp
        total = 2 * t_ramp
    else:
        total = 2 * t_ramp + (length - a * t_ramp * t_ramp) / v
    t = np.arange(0.0, total, dt)
    t = np.append(t, total) if total - t[-1] > 1e-9 else t
    s = np.where(t < t_ramp, 0.5 * a * t * t,
                 np.where(t <= total - t_ramp, 0.5 * a * t_ramp * t_ramp + v * (t - t_ramp),
                          length - 0.5 * a * (total - t) ** 2))
    return np.column_stack([t, np.clip(s, 0.0, length)])

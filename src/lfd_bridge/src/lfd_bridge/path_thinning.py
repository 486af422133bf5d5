"""Thinning a recorded path (the poses of a held object while it moves) to a tolerance, so
that a drawing keeps its corners and a straight stroke becomes two poses.

Douglas-Peucker along the path, on positions and orientations together: between two kept
poses a and b, each pose in between is compared with the pose the thinned path has there
(its position's nearest point on the segment a-b, and the orientation slerped from a to b
by the same fraction of the segment; by the index fraction where a and b coincide). The pose
that deviates most (position error / position tolerance against rotation error / rotation
tolerance, whichever is larger) is kept when it deviates beyond its tolerance, and both
halves are thinned again. The first and the last pose are always kept. So every dropped pose
lies within the position tolerance of the thinned path (as a polyline) and within the
rotation tolerance of its interpolated orientation.

No ROS here; numpy only. Iterative (no recursion), O(n log n) for ordinary paths and at most
O(n k) for n poses of which k are kept.
"""
import numpy as np


def _slerp(qa, qb, t):
    """Rows of quaternions from qa to qb (unit, xyzw) at fractions t (m,)."""
    d = float(np.dot(qa, qb))
    if d < 0:
        qb, d = -qb, -d
    t = np.asarray(t, float)[:, None]
    if d > 0.9995:                      # nearly the same: normalised lerp
        q = qa + t * (qb - qa)
    else:
        theta = np.arccos(min(d, 1.0))
        s = np.sin(theta)
        q = (np.sin((1 - t) * theta) * qa + np.sin(t * theta) * qb) / s
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _angle(q, r):
    """Angles (rad) between rows of unit quaternions q and r."""
    d = np.abs(np.sum(q * r, axis=1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def deviations(positions, quaternions, a, b):
    """(position error m, rotation error rad) of the poses strictly between a and b from the
    segment a-b (nearest point) and the slerp of its end orientations."""
    P = np.asarray(positions, float)
    Q = np.asarray(quaternions, float)
    idx = np.arange(a + 1, b)
    chord = P[b] - P[a]
    length2 = float(np.dot(chord, chord))
    if length2 > 1e-18:
        t = np.clip((P[idx] - P[a]) @ chord / length2, 0.0, 1.0)
    else:
        t = (idx - a) / float(b - a)
    nearest = P[a] + t[:, None] * chord
    dpos = np.linalg.norm(P[idx] - nearest, axis=1)
    drot = _angle(Q[idx], _slerp(Q[a], Q[b], t))
    return dpos, drot


def thin(positions, quaternions, position_tolerance, rotation_tolerance):
    """Indices (ascending) of the poses kept; positions (n, 3), quaternions (n, 4) xyzw unit."""
    n = len(positions)
    if n <= 2:
        return list(range(n))
    keep = {0, n - 1}
    stack = [(0, n - 1)]
    tp = max(float(position_tolerance), 1e-12)
    tr = max(float(rotation_tolerance), 1e-12)
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        dpos, drot = deviations(positions, quaternions, a, b)
        err = np.maximum(dpos / tp, drot / tr)
        k = int(np.argmax(err))
        if err[k] > 1.0:
            m = a + 1 + k
            keep.add(m)
            stack.append((a, m))
            stack.append((m, b))
    return sorted(keep)


def max_deviation(positions, quaternions, kept):
    """(largest position error m, largest rotation error rad) of every pose from the thinned
    path through the kept indices (for tests and messages)."""
    worst_p, worst_r = 0.0, 0.0
    for a, b in zip(kept, kept[1:]):
        if b - a >= 2:
            dpos, drot = deviations(positions, quaternions, a, b)
            worst_p, worst_r = max(worst_p, float(dpos.max())), max(worst_r, float(drot.max()))
    return worst_p, worst_r

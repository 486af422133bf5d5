"""Reducing a dense joint trajectory to few via points: keep the first and the last point
and as few others as needed so that moving joint-linearly in time between consecutive kept
points (what a controller's joint move with a move time does) passes every dropped point
within a tolerance on each joint. Douglas-Peucker in (time, joints), iterative."""
import numpy as np


def deviation(times, positions, a, b):
    """Per dropped point between a and b: the largest joint deviation from the time-linear
    interpolation of points a and b."""
    if b - a < 2:
        return np.zeros(0)
    t = times[a + 1:b]
    s = ((t - times[a]) / (times[b] - times[a]))[:, None]
    line = positions[a] + s * (positions[b] - positions[a])
    return np.max(np.abs(positions[a + 1:b] - line), axis=1)


def reduce(times, positions, tolerance, required=()):
    """Sorted indices of the points to keep (always 0, n-1 and `required`), each dropped
    point within `tolerance` (rad or m, per joint) of the time-linear path through the kept
    ones."""
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float).reshape(len(times), -1)
    n = len(times)
    if n <= 2:
        return list(range(n))
    keep = sorted({0, n - 1} | {int(i) for i in required if 0 <= int(i) < n})
    stack = list(zip(keep[:-1], keep[1:]))
    keep = set(keep)
    while stack:
        a, b = stack.pop()
        dev = deviation(times, positions, a, b)
        if len(dev) == 0:
            continue
        k = int(np.argmax(dev))
        if dev[k] > tolerance:
            m = a + 1 + k
            keep.add(m)
            stack.append((a, m))
            stack.append((m, b))
    return sorted(keep)


def motion_boundaries(positions):
    """Indices where a set of joints (columns) starts or stops moving: the via points at
    which, e.g., a gripper acts must be kept so the arm is exactly there."""
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] == 0 or len(positions) < 2:
        return []
    moving = np.any(np.diff(positions, axis=0) != 0, axis=1)
    change = np.flatnonzero(moving[1:] != moving[:-1]) + 1
    return [int(i) for i in change]


def max_deviation(times, positions, keep):
    """The largest deviation of any dropped point from the path through `keep` (0 if none)."""
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float).reshape(len(times), -1)
    worst = 0.0
    for a, b in zip(keep[:-1], keep[1:]):
        dev = deviation(times, positions, a, b)
        if len(dev):
            worst = max(worst, float(dev.max()))
    return worst


def standstill(positions, velocities=None, eps=1e-9):
    """Indices of points at which the joints stand still: zero velocity where velocities are
    given, else the same position as a neighbour (the arm waiting)."""
    positions = np.asarray(positions, dtype=float)
    if velocities is not None:
        return [int(i) for i in np.flatnonzero(np.all(np.abs(np.asarray(velocities)) <= eps, axis=1))]
    same = np.all(np.abs(np.diff(positions, axis=0)) <= eps, axis=1)
    still = np.zeros(len(positions), dtype=bool)
    still[1:] |= same
    still[:-1] |= same
    return [int(i) for i in np.flatnonzero(still)]


def chunks(n, size, preferred=(), speed=None):
    """Index ranges (first, last), inclusive, of at most `size` points each, covering 0..n-1;
    each range starts at the previous one's last point (the robot is there when it starts, and
    stops there). A boundary at a `preferred` index (where the robot stands anyway) costs
    nothing; any other boundary is a stop. The ranges make the fewest such stops and, among
    those, put them where `speed` (one value per point) is lowest (the stop costs least
    there); ties go to the later boundary (each range as long as it can be)."""
    if size < 2:
        raise ValueError("a chunk needs room for at least 2 points")
    if n <= size:
        return [(0, n - 1)] if n > 0 else []
    free = np.zeros(n, dtype=bool)
    free[[int(i) for i in preferred if 0 <= int(i) < n]] = True
    free[n - 1] = True
    speed = np.zeros(n) if speed is None else np.asarray(speed, dtype=float)
    stop_cost = np.where(free, 0, 1)
    speed_cost = np.where(free, 0.0, speed)
    # best[i]: (stops, speed sum) to get from a boundary at i to the end; nxt[i]: its next boundary
    stops = np.zeros(n, dtype=np.int64)
    slow = np.zeros(n)
    nxt = np.zeros(n, dtype=np.int64)
    for i in range(n - 2, -1, -1):
        k = np.arange(i + 1, min(i + size - 1, n - 1) + 1)
        a = stop_cost[k] + stops[k]
        b = speed_cost[k] + slow[k]
        order = np.lexsort((-k, b, a))      # fewest stops, then slowest, then latest
        best = int(k[order[0]])
        stops[i], slow[i], nxt[i] = stop_cost[best] + stops[best], speed_cost[best] + slow[best], best
    out, first = [], 0
    while first < n - 1:
        out.append((first, int(nxt[first])))
        first = int(nxt[first])
    return out


def point_speeds(times, positions):
    """Per point, the largest joint speed of the moves before and after it (rad/s or m/s):
    low where the path is slow, 0 where it stands."""
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float).reshape(len(times), -1)
    if len(times) < 2:
        return np.zeros(len(times))
    seg = np.max(np.abs(np.diff(positions, axis=0)), axis=1) / np.diff(times)
    out = np.empty(len(times))
    out[0], out[-1] = seg[0], seg[-1]
    out[1:-1] = np.maximum(seg[:-1], seg[1:])
    return out

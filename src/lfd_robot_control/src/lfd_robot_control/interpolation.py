"""Sampling a trajectory at any time: cubic Hermite between points when every point has
velocities, linear otherwise. Before the first point the first position is held, after the
last point the last one (velocity zero)."""
import numpy as np


class Sampler:
    def __init__(self, times, positions, velocities=None):
        self.times = np.asarray(times, dtype=float)
        self.positions = np.asarray(positions, dtype=float)
        self.velocities = None if velocities is None else np.asarray(velocities, dtype=float)
        if self.times.ndim != 1 or len(self.times) == 0:
            raise ValueError("a sampler needs at least one point")
        if self.positions.shape[0] != len(self.times):
            raise ValueError("one row of positions per time")
        if len(self.times) > 1 and not np.all(np.diff(self.times) > 0):
            raise ValueError("times must be strictly increasing")
        self._zero = np.zeros(self.positions.shape[1])

    @property
    def hermite(self):
        return self.velocities is not None

    @property
    def start_time(self):
        return float(self.times[0])

    @property
    def end_time(self):
        return float(self.times[-1])

    def segment(self, t):
        """Index k of the segment [times[k], times[k+1]) holding t (clamped)."""
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        return min(max(k, 0), len(self.times) - 2)

    def sample(self, t):
        """(positions, velocities) at time t (same time base as `times`)."""
        ts = self.times
        if t >= ts[-1]:
            return self.positions[-1].copy(), self._zero.copy()
        if t < ts[0]:
            return self.positions[0].copy(), self._zero.copy()
        k = self.segment(t)
        h = ts[k + 1] - ts[k]
        s = (t - ts[k]) / h
        p0, p1 = self.positions[k], self.positions[k + 1]
        if self.velocities is None:
            return p0 + s * (p1 - p0), (p1 - p0) / h
        v0, v1 = self.velocities[k], self.velocities[k + 1]
        s2, s3 = s * s, s * s * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
        pos = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
        d00, d10, d01, d11 = (6 * s2 - 6 * s) / h, 3 * s2 - 4 * s + 1, (6 * s - 6 * s2) / h, 3 * s2 - 2 * s
        vel = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1
        return pos, vel


def from_current(times, positions, velocities, current):
    """(times, positions, velocities) of a trajectory whose first point has a time > 0, with
    the robot's current position at rest prepended at time 0 (the move to the first point
    starts where the robot stands); unchanged when the first time is 0."""
    if times[0] <= 0:
        return times, positions, velocities
    times = np.concatenate([[0.0], times])
    positions = np.vstack([current, positions])
    if velocities is not None:
        velocities = np.vstack([np.zeros(len(current)), velocities])
    return times, positions, velocities

"""The move to a trajectory's first point: never faster than a stated joint speed.

A controller takes a first point that differs from where the robot stands as a move (RAPID:
a MoveAbsJ in the point's duration; MotoROS: the segment from its start point). When the
command gives it no time (time_from_start 0), a client that fills in "as fast as possible"
sends a full-speed jerk (RAPID `\\T` of a few ms). Here such a first point gets at least the
time its largest joint offset needs at `speed` x that joint's velocity limit, and the rest of
the trajectory is shifted by the same amount.
"""
import math
from dataclasses import replace

import numpy as np

DEFAULT_SPEED = 0.1          # fraction of each joint's URDF velocity limit
UNLIMITED_SPEED = 0.1        # rad/s (or m/s) for a joint whose URDF gives no velocity limit


def approach_time(start, target, vmax, speed=DEFAULT_SPEED, tolerance=0.0):
    """Seconds the move start -> target needs at `speed` x vmax per joint; 0 when every joint
    is within `tolerance` (the controller then takes the point as the current position)."""
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"approach speed must be a positive fraction of the velocity limits, not {speed!r}")
    gap = np.abs(np.asarray(target, float) - np.asarray(start, float))
    if not np.any(gap > tolerance):
        return 0.0
    v = np.where(np.isfinite(vmax), np.asarray(vmax, float) * speed, UNLIMITED_SPEED)
    return float(np.max(gap / v))


def with_approach(trajectory, current, vmax, speed=DEFAULT_SPEED, tolerance=0.0):
    """(trajectory, shift s): the trajectory with every time moved later by `shift` so that
    its first point is reached from `current` no faster than approach_time() allows."""
    need = approach_time(current, trajectory.positions[0], vmax, speed, tolerance)
    shift = max(0.0, need - float(trajectory.times[0]))
    if shift <= 0.0:
        return trajectory, 0.0
    return replace(trajectory, times=trajectory.times + shift), shift

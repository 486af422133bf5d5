"""The simulated controller back-end: the robot moves in real time along the trajectory
(every joint of the JointSet, the gripper fingers included), interpolated by `Sampler`.

The state is a function of the clock, evaluated whenever it is asked for, so there is no
control thread to fall behind; stop() freezes the robot where it is at that instant.
"""
import threading
import time

import numpy as np

from .backend import MODE_AUTO, TRI_FALSE, TRI_TRUE, Backend, RobotState, RobotStatus
from .interpolation import Sampler, from_current


class SimulatedBackend(Backend):
    name = "simulated"

    def __init__(self, joints, initial=None, clock=time.monotonic):
        self.joints = joints
        self.clock = clock
        self._lock = threading.Lock()
        self._pos = joints.clip(np.asarray(initial, dtype=float)) if initial is not None \
            else joints.default_positions()
        self._vel = np.zeros(len(joints.names))
        self._run = None            # (Sampler, start time on self.clock)

    def _advance(self, now):
        """Update the current state to `now`; returns the running sampler's time or None."""
        if self._run is None:
            return None
        sampler, t0 = self._run
        t = now - t0
        if t >= sampler.end_time:
            self._pos = self.joints.clip(sampler.positions[-1])
            self._vel = np.zeros_like(self._vel)
            self._run = None
            return None
        pos, vel = sampler.sample(t)
        self._pos, self._vel = self.joints.clip(pos), vel
        return t

    def start(self, trajectory):
        with self._lock:
            now = self.clock()
            self._advance(now)
            times, pos, vel = trajectory.times, trajectory.positions, trajectory.velocities
            # move from where the robot is (at rest: the server stops before starting)
            times, pos, vel = from_current(times, pos, vel, self._pos)
            self._run = (Sampler(times, pos, vel), now)

    def stop(self):
        with self._lock:
            self._advance(self.clock())
            self._run = None
            self._vel = np.zeros_like(self._vel)
        return True

    def busy(self):
        with self._lock:
            return self._advance(self.clock()) is not None

    def state(self):
        with self._lock:
            t = self._advance(self.clock())
            moving = t is not None
            desired_p = desired_v = None
            if moving:
                desired_p, desired_v = self._pos.copy(), self._vel.copy()
            status = RobotStatus(in_motion=int(moving), motion_possible=TRI_TRUE, in_error=TRI_FALSE,
                                 error_code=0, e_stopped=TRI_FALSE, drives_powered=TRI_TRUE,
                                 mode=MODE_AUTO)
            return RobotState(self._pos.copy(), self._vel.copy(), status, desired_p, desired_v,
                              t or 0.0)

    def info(self):
        return "lfd_robot_control simulated controller", "in-process"

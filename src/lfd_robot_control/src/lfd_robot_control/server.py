"""The control logic the node wraps, independent of ROS and of the back-end.

- execute(): validate the command against the robot (names in any order, reordered to the
  server's joint order; limits; times; velocities; start near the current state), then run
  it. A first point away from where the robot stands (beyond the controller's own
  tolerance) is approached no faster than `approach_speed` x each joint's velocity limit
  (approach.py): the trajectory is shifted later when its first time is shorter.
  An empty trajectory means stop (as in industrial_robot_client).
- A new trajectory while one runs: the new one is validated against the robot's current
  (moving) state first; if it is bad it is rejected and the running one continues untouched.
  If it is good the running one is stopped (as stop_motion does), the server waits until the
  controller reports the robot standing, validates the new one again against where the robot
  actually stopped, and starts it from there (approached as above); if the robot stopped
  beyond the start tolerance, or never reported standing, the new one is refused and the
  robot stays where it stopped. The log says what happened to both.
- stop(): halt now; the back-end confirms. It does not wait for a command in progress (a
  trajectory waiting for the controller to take its first point is cancelled by it).
Trajectory commands are serialised: one execute() at a time.
"""
import logging
import threading
from dataclasses import dataclass

from .approach import DEFAULT_SPEED, with_approach
from .backend import BackendError
from .trajectory_check import TrajectoryRejected, validate

log = logging.getLogger("lfd_robot_control.server")


@dataclass
class CommandResult:
    ok: bool
    message: str
    preempted: bool = False
    trajectory: object = None       # the Trajectory started (server joint order, approach included)


class ControlServer:
    def __init__(self, joints, backend, start_tolerance=0.01, velocity_tolerance=0.0,
                 max_points=100_000, approach_speed=DEFAULT_SPEED, standstill_timeout=2.0):
        self.joints = joints
        self.backend = backend
        self.start_tolerance = float(start_tolerance)
        self.velocity_tolerance = float(velocity_tolerance)
        self.max_points = int(max_points)
        self.approach_speed = float(approach_speed)
        if not self.approach_speed > 0:
            raise ValueError(f"approach_speed must be a positive fraction of the velocity limits, "
                             f"not {approach_speed!r}")
        self.standstill_timeout = float(standstill_timeout)
        self._lock = threading.Lock()

    def _validate(self, joint_names, positions, velocities, times, accelerations, current):
        return validate(self.joints, joint_names, positions, velocities, times, current,
                        self.start_tolerance, self.velocity_tolerance, self.max_points, accelerations)

    def execute(self, joint_names, positions, velocities, times, accelerations=None):
        """One trajectory: per point a positions sequence, a velocities sequence (may be
        empty) and time_from_start in s. Returns a CommandResult; never raises for bad input."""
        with self._lock:
            if len(times) == 0:
                ok = self.backend.stop()
                return CommandResult(ok, "empty trajectory: motion stopped" if ok else
                                     "empty trajectory: stopping failed (controller did not confirm)")
            ready, why = self.backend.ready()
            if not ready:
                return CommandResult(False, f"trajectory rejected: {why}")
            state = self.backend.state()
            if not state.known:
                return CommandResult(False, "trajectory rejected: the robot's position is not known yet")
            try:
                traj = self._validate(joint_names, positions, velocities, times, accelerations,
                                      state.positions)
            except TrajectoryRejected as exc:
                return CommandResult(False, f"trajectory rejected: {exc}")
            preempted = False
            if self.backend.busy():
                preempted = True
                log.info("a new trajectory replaces the running one (%.3f s into it): stopping it first",
                         state.trajectory_time)
                if not self.backend.stop():
                    return CommandResult(False, "trajectory rejected: the running trajectory could not be "
                                                "stopped (controller did not confirm)", True)
                if not self.backend.wait_standstill(self.standstill_timeout):
                    return CommandResult(False, "trajectory rejected: the running trajectory was stopped, "
                                                "but the controller did not report the robot standing within "
                                                f"{self.standstill_timeout:.1f} s; the robot stays where it stopped",
                                         True)
                state = self.backend.state()
                try:
                    traj = self._validate(joint_names, positions, velocities, times, accelerations,
                                          state.positions)
                except TrajectoryRejected as exc:
                    return CommandResult(False, f"trajectory rejected: the running trajectory was stopped, and "
                                                f"where the robot stopped the new one does not fit: {exc}; the "
                                                f"robot stays where it stopped", True)
            traj, shift = with_approach(traj, state.positions, self.joints.vmax, self.approach_speed,
                                        self.backend.start_point_tolerance)
            try:
                note = self.backend.start(traj)
            except BackendError as exc:
                why = f"trajectory rejected: {exc}"
                if preempted:
                    why += " (the running trajectory was stopped first; the robot stays where it stopped)"
                return CommandResult(False, why, preempted)
            msg = f"executing {len(traj)} points over {traj.duration:.3f} s"
            if shift > 0:
                msg += (f" (the first point approached in {float(traj.times[0]):.3f} s at "
                        f"{self.approach_speed:g} x the velocity limits: {shift:.3f} s added)")
            if note:
                msg += f"; {note}"
            if preempted:
                msg += " (the running trajectory was stopped first; the new one starts where the robot stopped)"
            return CommandResult(True, msg, preempted, traj)

    def stop(self):
        ok = self.backend.stop()
        return CommandResult(ok, "stopped" if ok else "stop not confirmed by the controller")

    def state(self):
        return self.backend.state()

    def close(self):
        self.backend.close()

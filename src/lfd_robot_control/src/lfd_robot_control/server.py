"""The control logic the node wraps, independent of ROS and of the back-end.

- execute(): validate the command against the robot (names in any order, reordered to the
  server's joint order; limits; times; velocities; start near the current state), then run
  it. An empty trajectory means stop (as in industrial_robot_client). A new trajectory while
  one runs: the new one is validated against the robot's current (moving) state first; if
  it is bad it is rejected and the running one continues untouched; if it is good the
  running one is stopped (as stop_motion does) and the new one starts from where the robot
  stopped.
- stop(): halt now; the back-end confirms. It does not wait for a command in progress (a
  trajectory waiting for the controller to take its first point is cancelled by it).
Trajectory commands are serialised: one execute() at a time.
"""
import logging
import threading
from dataclasses import dataclass

from .backend import BackendError
from .trajectory_check import TrajectoryRejected, validate

log = logging.getLogger("lfd_robot_control.server")


@dataclass
class CommandResult:
    ok: bool
    message: str
    preempted: bool = False


class ControlServer:
    def __init__(self, joints, backend, start_tolerance=0.01, velocity_tolerance=0.0,
                 max_points=100_000):
        self.joints = joints
        self.backend = backend
        self.start_tolerance = float(start_tolerance)
        self.velocity_tolerance = float(velocity_tolerance)
        self.max_points = int(max_points)
        self._lock = threading.Lock()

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
                traj = validate(self.joints, joint_names, positions, velocities, times, state.positions,
                                self.start_tolerance, self.velocity_tolerance, self.max_points,
                                accelerations)
            except TrajectoryRejected as exc:
                return CommandResult(False, f"trajectory rejected: {exc}")
            preempted = False
            if self.backend.busy():
                preempted = True
                if not self.backend.stop():
                    return CommandResult(False, "trajectory rejected: the running trajectory could not be "
                                                "stopped (controller did not confirm)", True)
            try:
                self.backend.start(traj)
            except BackendError as exc:
                return CommandResult(False, f"trajectory rejected: {exc}", preempted)
            msg = f"executing {len(traj)} points over {traj.duration:.3f} s"
            if preempted:
                msg += " (the running trajectory was stopped first)"
            return CommandResult(True, msg, preempted)

    def stop(self):
        ok = self.backend.stop()
        return CommandResult(ok, "stopped" if ok else "stop not confirmed by the controller")

    def state(self):
        return self.backend.state()

    def close(self):
        self.backend.close()

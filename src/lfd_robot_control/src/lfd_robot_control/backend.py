"""What every controller back-end offers the server, and the state it reports."""
from dataclasses import dataclass, field

import numpy as np



class BackendError(RuntimeError):
    """The back-end cannot take the command now (e.g. no connection to the controller)."""


TRI_UNKNOWN, TRI_FALSE, TRI_TRUE = -1, 0, 1      # industrial_msgs/TriState
MODE_UNKNOWN, MODE_MANUAL, MODE_AUTO = -1, 1, 2  # industrial_msgs/RobotMode


@dataclass
class RobotStatus:
    """industrial_msgs/RobotStatus values (TriState -1/0/1, RobotMode -1/1/2)."""
    in_motion: int = TRI_UNKNOWN
    motion_possible: int = TRI_UNKNOWN
    in_error: int = TRI_UNKNOWN
    error_code: int = 0
    e_stopped: int = TRI_UNKNOWN
    drives_powered: int = TRI_UNKNOWN
    mode: int = MODE_UNKNOWN

    def as_tuple(self):
        return (self.in_motion, self.motion_possible, self.in_error, self.error_code,
                self.e_stopped, self.drives_powered, self.mode)


@dataclass
class RobotState:
    """positions/velocities in JointSet order (velocities None when the controller does
    not report them); desired_* = where the running trajectory wants the robot now (None
    when idle); known False until the controller reported a first position."""
    positions: np.ndarray
    velocities: object = None
    status: RobotStatus = field(default_factory=RobotStatus)
    desired_positions: object = None
    desired_velocities: object = None
    trajectory_time: float = 0.0
    known: bool = True


class Backend:
    """Interface: start(trajectory) begins a validated Trajectory from the current state
    (the server stops a running one first) and may return a note for the log; stop() halts
    now and returns whether the controller confirmed; wait_standstill() waits until the
    controller reports the robot standing after a stop; busy() says whether a trajectory
    runs; state() -> RobotState; ready() says whether commands can be taken (with the reason
    when not)."""
    name = "abstract"
    # How close (rad or m, every joint) a first point must be to the robot's position for the
    # controller to take it as "already there"; farther, the first point is a move (approach.py).
    start_point_tolerance = 1e-6

    def ready(self):
        return True, ""

    def start(self, trajectory):
        raise NotImplementedError

    def stop(self):
        raise NotImplementedError

    def busy(self):
        raise NotImplementedError

    def state(self):
        raise NotImplementedError

    def wait_standstill(self, timeout):
        """After a stop: True once the robot stands (its state is then where it stopped)."""
        return True

    def info(self):
        """(controller model, address) for get_robot_info."""
        return self.name, ""

    def fault(self):
        """(error_code, reason) of the last refusal or abort, None when there is none."""
        return None

    def enable(self):
        """robot_enable: make the controller take motion commands; (ok, message)."""
        return True, f"{self.name}: no enabling needed"

    def disable(self):
        """robot_disable: stop, and make the controller refuse motion where it can; (ok, message)."""
        ok = self.stop()
        return ok, "stopped" if ok else "stop not confirmed by the controller"

    def close(self):
        pass

"""The robot's joints as the control server sees them: names, limits, and which of them
the controller drives (ROS-Industrial's `controller_joint_names`)."""
import math
from dataclasses import dataclass

import numpy as np


class JointConfigError(ValueError):
    """controller_joint_names does not fit robot_description."""


@dataclass
class JointSet:
    """names: every joint the server reports and accepts, controller joints first (in
    controller order), then the robot's other movable joints (in URDF order).
    controller_slots: controller_joint_names as given, "" entries being placeholder slots
    (sent as 0.0, never reported). lower/upper/vmax: arrays aligned with names (inf where
    the URDF gives no limit; a URDF velocity of 0 counts as unknown)."""
    names: list
    controller_slots: list
    lower: np.ndarray
    upper: np.ndarray
    vmax: np.ndarray
    types: list

    @property
    def controller(self):
        return [n for n in self.controller_slots if n]

    @property
    def auxiliary(self):
        """Movable joints of the robot that the controller does not drive (the gripper fingers)."""
        ctrl = set(self.controller)
        return [n for n in self.names if n not in ctrl]

    def index(self, names):
        pos = {n: i for i, n in enumerate(self.names)}
        return [pos[n] for n in names]

    def clip(self, positions):
        return np.minimum(np.maximum(positions, self.lower), self.upper)

    def default_positions(self):
        """Zero, moved into the limits where zero is outside them."""
        return self.clip(np.zeros(len(self.names)))

    @classmethod
    def from_model(cls, model, controller_joint_names=None):
        """`model` is a lfd_task_planner RobotModel (anything with .joints[name] having
        .type/.lower/.upper/.velocity and .joint_names = movable joints)."""
        movable = list(model.joint_names)
        if controller_joint_names is None or len(controller_joint_names) == 0:
            slots = list(movable)
        else:
            slots = [str(n) for n in controller_joint_names]
        named = [n for n in slots if n]
        if not named:
            raise JointConfigError("controller_joint_names has no joint names (only placeholders)")
        seen = set()
        for n in named:
            if n in seen:
                raise JointConfigError(f"controller_joint_names lists '{n}' twice")
            seen.add(n)
            if n not in model.joints:
                raise JointConfigError(f"controller joint '{n}' is not a joint of robot_description")
            if n not in movable:
                raise JointConfigError(f"controller joint '{n}' is a {model.joints[n].type} joint, not movable")
        names = named + [n for n in movable if n not in seen]
        lower, upper, vmax, types = [], [], [], []
        for n in names:
            j = model.joints[n]
            lo, hi = float(j.lower), float(j.upper)
            if j.type == "continuous" or not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                lo, hi = -math.inf, math.inf
            v = float(j.velocity)
            if not (math.isfinite(v) and v > 0):
                v = math.inf
            lower.append(lo)
            upper.append(hi)
            vmax.append(v)
            types.append(j.type)
        return cls(names, slots, np.array(lower), np.array(upper), np.array(vmax), types)

    def unit(self, name):
        return "m" if self.types[self.names.index(name)] == "prismatic" else "rad"

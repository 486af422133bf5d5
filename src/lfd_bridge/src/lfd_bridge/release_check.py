"""Is a demonstrated place one the robot can do? The check of a release, in words a person
without ROS understands, with the planner's own message as the detail.

The verdict comes from the cell's planner (compute_motion_plan_from_task): the recording so
far, up to and including the place, is planned as it would be on Plan, so every grasp
candidate of the cell's grasp data is tried with IK at the pick and the place, and the
place is checked physically (something under the object, no penetration of the table or
another box; the boxes placed before are where the demonstration put them). This module
only builds that request and turns the answer into a verdict:

    {"keyframe": 3, "state": "ok" | "problem" | "unchecked",
     "text": "the robot cannot reach this spot: 12 cm too far",      # plain words
     "detail": "keyframe 3 (place 'red_box'): no collision-free IK solution ..."}

`ReachGauge` gives the figure in "N cm too far": the arm's reach (the largest shoulder to
wrist-centre distance within the joint limits, as lfd_task_planner.task.figures) against
the distance from the shoulder, turned towards the place, to the object, less the tool's
length (wrist centre to tcp). It is a lower bound: no grasp can be shorter than that.
No ROS here.
"""
import math
import re

import numpy as np

OK, PROBLEM, UNCHECKED = "ok", "problem", "unchecked"
SUCCESS, START_STATE_INVALID, TIMED_OUT, COMMUNICATION_FAILURE = 1, -26, -6, -25


def _object_words(name):
    """'table' -> 'the table', 'blue_box' -> 'blue_box'."""
    return "the table" if name == "table" else name


class ReachGauge:
    """How far a point (base frame) lies beyond the arm's reach, from the robot model."""

    def __init__(self, model, base, tip, tcp=None, samples=3000, seed=0):
        chain = model.chain(base, tip)
        self.model, self.names = model, chain.joint_names
        joints = chain.joints
        self.shoulder_link = joints[1].child
        self.wrist_link = joints[min(4, len(joints) - 1)].child
        lo = np.where(np.isfinite(chain.lower), chain.lower, -math.pi)
        hi = np.where(np.isfinite(chain.upper), chain.upper, math.pi)
        qs = np.random.default_rng(seed).uniform(lo, hi, size=(samples, len(lo)))
        tf = model.link_transforms_batch(self.names, qs)
        self.reach = float(np.linalg.norm(tf[self.wrist_link][:, :3, 3] - tf[self.shoulder_link][:, :3, 3],
                                          axis=1).max())
        zero = model.link_transforms_batch(self.names, np.zeros((1, len(self.names))))
        end = tcp if tcp in zero else tip
        self.tool = float(np.linalg.norm(zero[end][0, :3, 3] - zero[self.wrist_link][0, :3, 3]))

    @classmethod
    def from_description(cls, urdf_xml, srdf_xml="", group="manipulator"):
        from lfd_task_planner.description import cell
        robot = cell.load_robot(urdf_xml, srdf_xml)
        if group not in robot.groups:
            raise ValueError(f"no planning group '{group}' in the robot description")
        base, tip = robot.groups[group]
        return cls(robot.model, base, tip, tcp="tcp")

    def beyond(self, point):
        """m by which `point` (x, y, z in the base frame) is farther from the shoulder than
        the arm reaches with the tool (negative: within)."""
        p = np.asarray(point, float)
        q = np.zeros((1, len(self.names)))
        q[0, 0] = math.atan2(p[1], p[0])
        shoulder = self.model.link_transforms_batch(self.names, q)[self.shoulder_link][0, :3, 3]
        return float(np.linalg.norm(p - shoulder)) - self.reach - self.tool




_PENETRATION = re.compile(r"puts '([^']+)' ([0-9.]+) mm into '([^']+)'")
_KEYFRAME = re.compile(r"^keyframe (\d+) \((pick|place|trajectory) '([^']+)'\): ")


def verdict(keyframe, obj, code, message, failed_keyframe, place_position=None, gauge=None, pick=None,
            paths=()):
    """The verdict of the place at `keyframe` from the planner's answer to the recording up
    to that keyframe; its pick is keyframe `pick` (default keyframe - 1), `paths` the
    indices of the trajectory keyframes between them (the object carried along a path)."""
    pick = keyframe - 1 if pick is None else pick
    out = {"keyframe": keyframe, "detail": message or ""}
    if code == SUCCESS:
        return {**out, "state": OK, "text": "the robot can pick it up and put it here"}
    if code in (START_STATE_INVALID, COMMUNICATION_FAILURE) or failed_keyframe < 0:
        why = "the planner is not reachable" if code == COMMUNICATION_FAILURE else \
            "the robot is moving" if code == START_STATE_INVALID and "moving" in (message or "") else \
            "the robot's state is not known" if code == START_STATE_INVALID else "the planner gave no keyframe"
        return {**out, "state": UNCHECKED, "text": f"not checked: {why}"}
    if failed_keyframe < pick:
        return {**out, "state": UNCHECKED,
                "text": f"not checked: keyframe {failed_keyframe} before it cannot be done"}
    if code == TIMED_OUT:
        return {**out, "state": UNCHECKED, "text": "not checked: the check ran out of time"}
    why = _KEYFRAME.sub("", message or "")
    if failed_keyframe in paths:
        return {**out, "state": PROBLEM, "text": plain_path(why)}
    at_pick = failed_keyframe == pick
    return {**out, "state": PROBLEM, "text": plain(why, obj, at_pick, place_position, gauge)}


def plain_path(why):
    """The planner's reason for a path it cannot follow, in plain words."""
    if "is not reachable" in why or "rad/s" in why:
        return "the robot cannot move the box along this path that fast (see the detail)"
    if "out of reach" in why or "no IK" in why or "no collision-free IK" in why:
        return "the robot cannot reach every point of this path"
    if "collides" in why or "collision" in why:
        return "the robot would hit something along this path"
    return "the robot cannot follow this path (see the detail)"


def plain(why, obj, at_pick=False, place_position=None, gauge=None):
    """The planner's reason in plain words."""
    where = "where it was picked" if at_pick else "this spot"
    m = _PENETRATION.search(why)
    if m:
        return f"the box would sink {float(m.group(2)):.0f} mm into {_object_words(m.group(3))}"
    if "resting on nothing" in why:
        return "nothing under the box: set it down on the table or on another box"
    if "out of reach" in why:
        text = f"the robot cannot reach {where}"
        if not at_pick and place_position is not None and gauge is not None:
            far = gauge.beyond(place_position)
            if far > 0.005:
                return f"{text}: {round(far * 100):.0f} cm too far"
            if math.hypot(place_position[0], place_position[1]) < 0.3:
                return f"{text}: too close to the robot's base"
        return f"{text} with the gripper on the box"
    if "every IK solution collides" in why:
        pair = re.search(r"collides \(([^)]*)\)", why)
        return f"the robot would hit something to get to {where}" + (f" ({pair.group(1)})" if pair else "")
    if "no straight" in why or "leaves the reachable workspace" in why:
        return f"the gripper cannot move straight {'up from' if at_pick else 'down to'} {where}: " \
               f"something is in the way"
    if "no grasp of" in why and "fits the gripper" in why:
        return "the gripper cannot hold this box (too wide or too narrow)"
    if "collision-free path" in why or "no path" in why:
        return f"the robot finds no way to {where} without hitting something"
    if "not in the planning scene" in why:
        return "this box is not in the robot's scene"
    return f"the robot cannot do this {'pick' if at_pick else 'place'} (see the detail)"

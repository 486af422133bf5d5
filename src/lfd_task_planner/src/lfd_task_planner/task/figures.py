"""Figures of a planned program that tell robots apart on one task: cycle time, joint
travel, peak wrist angle, the smallest clearance of the arm to the scene along the way and
how far the task's poses stay inside the arm's reach."""
import math
from dataclasses import dataclass

import numpy as np

from ..transforms import invert


@dataclass
class ProgramFigures:
    cycle_time: float            # s
    joint_travel: float          # rad, arm joints summed
    peak_wrist: float            # rad, largest |joint| of the last arm joint
    min_clearance: float         # m, arm links (not the gripper) to the scene; inf if nothing near
    clearance_pair: tuple        # (link, object) of the smallest clearance
    reach_margin: float          # m, arm reach minus the farthest shoulder-wrist distance at a grasp or release


def _arm_points(arm, qs):
    """(shoulder, wrist centre) points of configurations qs (N, dof): the frames of the
    links that the second joint and the last but one move (joints 2 and 5 of a 6-axis arm,
    2 and 6 of a 7-axis one such as the iiwa: on those joints' axes in ROS-Industrial's layout)."""
    chain = arm.chain
    tf = arm.model.link_transforms_batch(chain.joint_names, qs)
    return tf[chain.joints[1].child][:, :3, 3], tf[chain.joints[max(1, chain.dof - 2)].child][:, :3, 3]


def arm_reach(arm, samples=3000, seed=0):
    """The arm's reach: the largest shoulder to wrist-centre distance over random
    configurations within the limits (both points move with joint 1)."""
    lo = np.where(np.isfinite(arm.chain.lower), arm.chain.lower, -math.pi)
    hi = np.where(np.isfinite(arm.chain.upper), arm.chain.upper, math.pi)
    qs = np.random.default_rng(seed).uniform(lo, hi, size=(samples, len(lo)))
    shoulder, wrist = _arm_points(arm, qs)
    return float(np.linalg.norm(wrist - shoulder, axis=1).max())


def figures(planner, result, objects, reach=None, stride=5):
    """ProgramFigures of a successful PlanResult for `planner` in `objects` (id ->
    WorldObject, the scene the task was planned in); reach = arm_reach(...) to reuse."""
    traj = result.trajectory
    n_arm = len(planner.arm_joints)
    q = traj.positions[:, :n_arm]
    travel = float(np.abs(np.diff(q, axis=0)).sum())
    wrist = float(np.abs(q[:, -1]).max())
    clearance, pair = _clearance(planner, traj, result.events, objects, stride)
    margin = reach_margin(planner, result, reach or arm_reach(planner.arm))
    return ProgramFigures(traj.duration, travel, wrist, clearance, pair, margin)


def reach_margin(planner, result, radius):
    """Arm reach minus the farthest shoulder-wrist distance at a grasp or release (m)."""
    traj = result.trajectory
    at = [s.last_point for s in traj.segments if s.stage.removeprefix("regrasp_") in ("close", "release")]
    if not at:
        return radius
    shoulders, wrists = _arm_points(planner.arm, traj.positions[at, :len(planner.arm_joints)])
    return radius - float(np.linalg.norm(wrists - shoulders, axis=1).max())


def _clearance(planner, traj, events, objects, stride):
    """Smallest distance of the arm's moving links (the gripper and what it holds left out:
    they touch the objects by design; the base stands on the table) to the scene's objects over every stride-th point, with
    each object where the task has put it by then."""
    from ..collision.checker import CollisionChecker
    model = planner.model
    checker = CollisionChecker(model, planner.disabled_pairs)
    poses = {k: v.pose.copy() for k, v in objects.items()}
    root = model.link_order[0]
    still = [l for l in checker.collision_links if model.rigidly_attached(l)[0] == root]   # base, pedestal
    for oid, obj in objects.items():
        checker.set_object(oid, obj.shapes, poses[oid])
        for link in list(planner.gripper_links) + still:
            if link in checker.collision_links:
                checker.allow(link, oid)
    held, best, best_pair = {}, math.inf, None
    by_point = {}
    for e in events:
        by_point.setdefault(e[0], []).append(e)
    names = traj.joint_names
    for k in range(len(traj.times)):
        state = dict(zip(names, traj.positions[k]))
        if k % stride == 0 or k in by_point:
            d, p = checker.min_distance(state)
            if d < best:
                best, best_pair = d, p
        for _, kind, oid, link in by_point.get(k, ()):
            t_link = model.link_transforms(state)[link]
            if kind == "attach":                  # in the hand: out of the scene until released
                held[oid] = (link, invert(t_link) @ poses[oid])
                checker.remove_object(oid)
            else:
                link, to_obj = held.pop(oid)
                poses[oid] = t_link @ to_obj
                checker.set_object(oid, objects[oid].shapes, poses[oid])
    return best, best_pair

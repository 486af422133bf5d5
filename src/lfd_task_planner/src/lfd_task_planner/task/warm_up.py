"""Start-up warm-up of a TaskPlanner: the first plan of a fresh process used to cost ~3 s
more than the next (numba loading or compiling its kernels, the first imports of TOPP-RA,
which imports matplotlib, trimesh and OMPL, FCL's distance proxies). `warm_up(planner)` runs
every one of them once, on a synthetic scene of the planner's own cell, so that a node can
do it before it says it is ready:

1. the pieces, each on its own: FK and IK, single and batched collision checks, contacts,
   distances (objects_near), attach and detach, a straight tool line, a free motion that
   has to go through OMPL (a blocked joint line), TOPP-RA timing and a gripper move;
2. a whole plan: one box picked from a plate and set down on another where the arm reaches
   both from above (spots found by IK), with verification; a cell where no such spot is
   found skips it (step 1 still warmed every kernel).

numba's kernels are compiled with cache=True, so after the first start on a machine they
are loaded from __pycache__ rather than compiled. The planner keeps nothing of the
synthetic scene that matters: every plan sets its world anew."""
import math
import time
from dataclasses import dataclass

import numpy as np

from .. import mtdf
from . import free_motion, timing
from .cartesian import straight_line

BOX, PLATE = "__warm_up_box", "__warm_up_plate"


@dataclass
class WarmUp:
    seconds: float
    planned: bool          # the synthetic pick and place succeeded
    note: str = ""


def warm_up(planner, budget=5.0):
    """Warm `planner` (a TaskPlanner) up; WarmUp with the time it took and whether the
    synthetic plan succeeded. Never raises for a cell it cannot build a task for."""
    from .planner import WorldObject
    t0 = time.perf_counter()
    q0 = _free_configuration(planner)
    _pieces(planner, q0, WorldObject)
    task = _synthetic_task(planner, q0, WorldObject)
    if task is None:
        return WarmUp(time.perf_counter() - t0, False, "no spot reached from above: the whole plan was skipped")
    objects, parsed, start = task
    result = planner.plan(parsed, objects, np.eye(4), start, budget=budget)
    return WarmUp(time.perf_counter() - t0, result.code == 1, result.message)


def _limits(planner):
    lo, hi = planner.arm.chain.lower.copy(), planner.arm.chain.upper.copy()
    lo[~np.isfinite(lo)], hi[~np.isfinite(hi)] = -math.pi, math.pi
    return lo, hi


def _free_configuration(planner):
    """An arm configuration free of collisions in the empty cell: the zero configuration
    (clipped into the limits) or else the first free one of a seeded sample."""
    lo, hi = _limits(planner)
    planner.checker.set_world({})
    valid = planner._valid(planner._open())
    q = np.clip(np.zeros(len(lo)), lo, hi)
    rng = np.random.default_rng(0)
    for _ in range(200):
        if valid(q):
            return q
        q = rng.uniform(lo, hi)
    return q


def _pieces(planner, q0, WorldObject):
    lo, hi = _limits(planner)
    fingers = planner._open()
    t_tcp = planner.arm.fk(q0, planner.tcp)
    planner.arm.ik(t_tcp, link=planner.tcp, seed=q0, all_solutions=True)
    planner.arm.chain.fk_batch(np.array([q0, q0]))
    far = np.eye(4)
    far[:3, 3] = t_tcp[:3, 3] + (0.0, 0.0, 3.0)            # out of the way, but in the world
    objects = {BOX: WorldObject(BOX, far, [("box", (0.04, 0.04, 0.04), np.eye(4))])}
    for world in (planner.checker, planner.verifier):
        world.set_world(objects)
        valid, batch = planner._valid(fingers), planner._valid_batch(fingers)
        state = planner._state(q0, fingers)
        world.in_collision(state)
        world.in_collision_batch(np.array([planner.full(q0, fingers)] * 2), planner.joint_names)
        world.contacts(state)
        world.objects_near(BOX, far, planner.cfg.support_distance)
        world.bounding_radius(BOX)
    grip = {(BOX, link) for link in planner.gripper_links}
    ck = planner.checker
    ck.attach(BOX, planner.attach_link, np.eye(4), touch_links=planner.gripper_links)
    planner._valid(fingers, grip)(q0)
    ck.detach(BOX, far)
    # a straight tool line of a centimetre, up or down, whichever is reachable
    for dz in (0.01, -0.01):
        target = t_tcp.copy()
        target[2, 3] += dz
        if straight_line(planner.arm, q0, target, planner.tcp, planner.cfg.cartesian_step, accept=valid) is not None:
            break
    # a free motion through OMPL: the joint line to a neighbour is blocked in its middle
    step = np.zeros(len(q0))
    j = int(np.argmax(hi - lo))
    step[j] = 0.3 if q0[j] + 0.3 <= hi[j] else -0.3
    q1, mid = q0 + step, q0 + step / 2.0

    def blocked(q):
        return valid(q) and np.abs(np.asarray(q) - mid).max() > 0.03

    def blocked_batch(qs):
        qs = np.asarray(qs)
        return batch(qs) & (np.abs(qs - mid).max(axis=1) > 0.03)

    path = free_motion.plan(q0, q1, blocked, lo, hi, 1.0, planner.cfg.joint_step, valid_batch=blocked_batch)
    if path is None:
        path = np.array([q0, q1])
    dense = free_motion.densify(path, planner.cfg.path_step)
    timing.parameterize(dense, planner.vmax_arm, planner.amax_arm, planner.cfg.sample_dt)
    if len(planner.finger_joints):
        timing.cubic_move(fingers, np.array(planner.gd.grasp_posture, float), planner.vmax_fingers,
                          planner.amax_fingers, planner.cfg.sample_dt)


def _synthetic_task(planner, q0, WorldObject):
    """(objects, task, start) of one box moved between two plates where the arm reaches
    the box from above at both, or None."""
    gd = planner.gd
    width = (gd.min_finger_width + gd.max_grasp_width) / 2.0 if gd.end_effector_type == "finger" else 0.04
    size = (width, width, width)
    lo, hi = _limits(planner)
    rng = np.random.default_rng(1)
    tips = planner.arm.chain.fk_batch(rng.uniform(lo, hi, (200, len(lo))))[:, :3, 3]
    reach = float(np.hypot(tips[:, 0], tips[:, 1]).max())
    down = np.diag([1.0, -1.0, -1.0])
    fingers = planner._open()
    planner.checker.set_world({})
    valid = planner._valid(fingers)

    def reachable(x, y, z):
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = down, (x, y, z + width / 2.0)
        return bool(planner.arm.ik(t, link=planner.tcp, seed=q0, accept=valid))

    for radius in (0.55, 0.45, 0.65, 0.35):
        for height in (0.0, 0.15, -0.15, 0.3):
            r, z = radius * reach, height * reach
            a = math.radians(20.0)
            pick, place = (r * math.cos(a), r * math.sin(a), z), (r * math.cos(a), -r * math.sin(a), z)
            if not (reachable(*pick) and reachable(*place)):
                continue
            objects = {}
            for name, (x, y, zz) in ((BOX + "_plate_a", pick), (BOX + "_plate_b", place)):
                t = np.eye(4)
                t[:3, 3] = (x, y, zz - width / 2.0 - 0.005)
                objects[name] = WorldObject(name, t, [("box", (0.12, 0.12, 0.01), np.eye(4))])
            t = np.eye(4)
            t[:3, 3] = pick
            objects[BOX] = WorldObject(BOX, t, [("box", size, np.eye(4))])
            planner.checker.set_world(objects)
            if planner.checker.in_collision(planner._state(q0, fingers)):
                continue
            text = (f"object_descriptors: [{BOX}]\nkeyframes:\n- {{type: pick, object_descriptor: {BOX}}}\n"
                    f"- {{type: place, object_descriptor: {BOX}, place_pose: {{position: "
                    f"[{place[0]:.4f}, {place[1]:.4f}, {place[2]:.4f}], orientation: [0, 0, 0, 1]}}}}\n")
            start = dict(zip(planner.arm_joints, q0.tolist()))
            start.update(zip(planner.finger_joints, fingers.tolist()))
            return objects, mtdf.parse(text, scene_objects=set(objects)), start
    return None

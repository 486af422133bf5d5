"""What the four writers share: program names, speed shares in percent, the comment text of
each step, the joint convention's header text and the controller's axis values, and the
tool frame in each vendor's angle convention."""
import math
import re
import textwrap

import numpy as np

from .plan_input import ExportError
from .waypoints import GripperAction, Move


def program_name(preferred, fallback, limit, upper=True, what="program"):
    """A controller name: letters, digits and _, starting with a letter, at most `limit`."""
    name = str(preferred or fallback)
    name = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if upper:
        name = name.upper()
    if not name or not name[0].isalpha():
        raise ExportError(f"{what} name '{preferred or fallback}' must start with a letter")
    if len(name) > limit:
        raise ExportError(f"{what} name '{name}' is longer than the {limit} characters this format allows")
    return name


def percent(fraction, lo, hi, decimals=0):
    """fraction (0..1] of the maximum speed as a percentage, rounded up (never slower than
    planned), within [lo, hi]."""
    scale = 10 ** decimals
    p = math.ceil(fraction * 100.0 * scale - 1e-9) / scale
    return min(hi, max(lo, p))


def ascii_text(text):
    """Comments stay ASCII (controllers read their programs as ASCII)."""
    return "".join(c if 32 <= ord(c) < 127 else "?" for c in str(text))


def describe(step):
    """Text of a step for the program's comments."""
    return ascii_text(_describe(step))


def _describe(step):
    if isinstance(step, Move):
        if step.first:
            return "start: from where the robot stands (not checked)"
        return f"kf {step.keyframe} {step.keyframe_type} {step.object_id}: {step.stage}"
    return f"gripper {step.action} ({step.stage} {step.object_id})"


def short(step, limit=32):
    """Comment text of a step within `limit` characters (INFORM and TP comments)."""
    if isinstance(step, Move):
        text = "START: FROM ROBOT, UNCHECKED" if step.first else \
            f"KF{step.keyframe} {step.object_id} {step.stage.replace('move_to_', 'to_')}"
    else:
        text = f"GRIP {step.action.upper()} {step.object_id}"
    return ascii_text(text)[:limit]


def outputs_for(action, cfg):
    """[(output number, state)] that perform a gripper action, in number order."""
    states = cfg.gripper.close if action == "close" else cfg.gripper.open
    return sorted(states.items())


def quaternion_wxyz(r):
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0."""
    m = np.asarray(r, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    q[np.abs(q) < 1e-12] = 0.0
    first = q[np.flatnonzero(q)[0]]          # the sign that makes the first non-zero part positive
    return q if first > 0 else -q


def euler_zyx_deg(r):
    """(A, B, C) in degrees with R = Rz(A) Ry(B) Rx(C) (KUKA's ABC)."""
    m = np.asarray(r, float)
    b = math.asin(max(-1.0, min(1.0, -m[2, 0])))
    if abs(m[2, 0]) < 1 - 1e-9:
        a = math.atan2(m[1, 0], m[0, 0])
        c = math.atan2(m[2, 1], m[2, 2])
    else:                                   # gimbal lock: put it all in A
        a = math.atan2(-m[0, 1], m[1, 1])
        c = 0.0
    return tuple(math.degrees(x) for x in (a, b, c))


def fixed_xyz_deg(r):
    """(W, P, R) in degrees with R = Rz(R) Ry(P) Rx(W) (rotations about the fixed x, y, z)."""
    a, b, c = euler_zyx_deg(r)
    return c, b, a


def header_lines(reduction, cell, source):
    """The facts every program states at its top, as plain sentences."""
    st = reduction.stats
    return [
        ascii_text(f"Exported by lfd_task_planner export_program, cell {cell.name}, from {source}."),
        f"{st.moves} joint moves ({st.blended} blended), {st.gripper_actions} gripper actions.",
        f"Every move and corner was checked collision-free ({st.checked_configurations} states),",
        f"held object attached; clearance kept at least {1000 * st.clearance_m:.1f} mm,",
        f"largest deviation from the plan {1000 * st.max_deviation_m:.1f} mm (TCP).",
        "The first move, from where the robot stands to the start, is not checked.",
        convention_line(cell),
    ]


def convention_line(cell):
    """The joint convention the joint values are written in (the cell's controller.yaml)."""
    return ascii_text(f"Joint values as the controller counts its axes: {cell.convention.describe()}.")


def convention_comments(cell, limit):
    """convention_line cut into comments of at most `limit` characters (INFORM, TP)."""
    text = ascii_text(f"JOINTS: {cell.convention.describe()}")
    return textwrap.wrap(text, limit, break_long_words=True, break_on_hyphens=False)


def controller_degrees(cell, q):
    """The controller's axis values in degrees of URDF arm joint values q (rad)."""
    return np.degrees(cell.controller_values(q))


def steps_with_index(reduction):
    """(number of the move from 0, step) for Moves and (None, step) for GripperActions."""
    out, n = [], 0
    for s in reduction.steps:
        if isinstance(s, Move):
            out.append((n, s))
            n += 1
        elif isinstance(s, GripperAction):
            out.append((None, s))
    return out

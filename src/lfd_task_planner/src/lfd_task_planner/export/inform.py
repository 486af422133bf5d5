"""Yaskawa INFORM job (.JBI): joint positions in pulses (C00000 ... in the position section,
///POSTYPE PULSE), MOVJ with VJ (per cent of the axes' maximum speed, the share the move's
leading axis needs to keep the planned time), PL=0 where the arm must stop and the
configured positioning level elsewhere, the gripper as DOUT OT#() followed by TIMER (the
settle time).

Pulses are the controller's axis values (the URDF's after the cell's joint convention, named
in the job's first comments) times the per-axis ratios of the cell's export.yaml (inform.pulses_per_degree or
pulses_per_radian: the controller's parameters, as MotoROS converts with them); without them
the export is refused, since a guess would move the robot somewhere else.

Linear moves (the path stages): MOVL to a position in rectangular robot coordinates
(///POSTYPE ROBOT, ///RECTAN: X, Y, Z in mm, Rx, Ry, Rz in degrees about the fixed axes,
R = Rz Ry Rx, of the tool ///TOOL in the robot's base frame) with ///RCONF of the planned
configuration (flip: B >= 0, upper arm: the wrist centre in front of the lower arm, front: in
front of the S axis, then R, T, S beyond 180 degrees), V= the path speed in mm/s, PL=0 where
the plan stops and inform.path_pl (1) elsewhere. The position section switches between
///PULSE and ///RECTAN as the moves do; the job's comments give the tool's values."""
import datetime

import numpy as np

from .common import (convention_comments, fixed_xyz_deg, short, outputs_for, percent, posture, program_name,
                     speed_mm_s, steps_with_index, target_mm)
from .plan_input import ExportError
from .waypoints import Move

EXTENSION = ".JBI"
NAME_LIMIT = 8
COMMENT_LIMIT = 32


def ratios(cell):
    """Pulses per radian of each arm axis, from the cell's export settings."""
    inf = cell.config.inform
    n = len(cell.arm_joints)
    if "pulses_per_radian" in inf:
        r = np.array(inf["pulses_per_radian"], float)
    elif "pulses_per_degree" in inf:
        r = np.degrees(1.0) * np.array(inf["pulses_per_degree"], float)
    else:
        raise ExportError(
            f"INFORM export of cell '{cell.name}' refused: {cell.config.source} gives no pulse ratios. A Yaskawa "
            f"job holds joint positions in encoder pulses, and pulses per degree differ per axis and per "
            f"robot model; copy them from the controller's parameters into inform.pulses_per_degree "
            f"(S, L, U, R, B, T) of the cell's export.yaml")
    if len(r) != n:
        raise ExportError(f"{cell.config.source}: inform pulse ratios: {len(r)} values for the {n} arm axes "
                          f"{', '.join(cell.arm_joints)}")
    return r


def _comment(text):
    text = text.replace("'", "").replace("\n", " ")
    return "'" + text[:COMMENT_LIMIT]


def name_for(cell, name=None):
    """The job name (upper case, at most 8 characters): `name`, else inform.job, else the name."""
    return program_name(name or cell.config.inform.get("job"), cell.config.name, NAME_LIMIT, what="INFORM job")


def write(reduction, cell, name=None, source="the plan", date=None):
    cfg = cell.config
    inf = cfg.inform
    job = name_for(cell, name)
    per_rad = ratios(cell)
    outs = cfg.outputs("inform")
    pl = inf.get("pl", 3)
    path_pl = inf.get("path_pl", 1)
    date = date or datetime.datetime.now()
    positions, inst = [], []
    if inf.get("pulses_example", False):
        inst.append(_comment("EXAMPLE PULSES: NOT FOR A ROBOT"))
    inst += [_comment(text) for text in convention_comments(cell, COMMENT_LIMIT)]
    if reduction.stats.linear_moves:
        inst += [_comment(text) for text in tool_comments(cell, inf.get("tool", 0))]
    kind = "PULSE"                           # of the positions being written
    for n, step in steps_with_index(reduction):
        if isinstance(step, Move) and step.linear:
            pos, rot = target_mm(step)
            conf = "///RCONF " + ",".join(str(c) for c in rconf(cell, step.q))
            if kind != conf:
                positions += ([] if kind.startswith("///RCONF") else ["///POSTYPE ROBOT", "///RECTAN"]) + [conf]
                kind = conf
            positions.append(f"C{n:05d}=" + ",".join(f"{round(x, 3) + 0.0:.3f}" for x in pos) + ","
                             + ",".join(f"{round(x, 4) + 0.0:.4f}" for x in fixed_xyz_deg(rot)))
            inst.append(_comment(short(step)))
            inst.append(f"MOVL C{n:05d} V={speed_mm_s(step):.1f} PL={0 if step.stop else path_pl}")
        elif isinstance(step, Move):
            if kind != "PULSE":
                positions += ["///POSTYPE PULSE", "///PULSE"]
                kind = "PULSE"
            pulses = np.rint(cell.controller_values(step.q) * per_rad).astype(np.int64)
            if np.any(np.abs(pulses) > 2 ** 31 - 1):
                raise ExportError(f"move {n}: a pulse count is out of range; check the pulse ratios")
            positions.append(f"C{n:05d}=" + ",".join(str(int(p)) for p in pulses))
            inst.append(_comment(short(step)))
            if step.first:
                vj = max(0.01, min(100.0, round(cfg.first_move_percent, 2)))
            else:
                vj = percent(step.speed, 0.01, cfg.max_speed_percent, decimals=2)
            inst.append(f"MOVJ C{n:05d} VJ={vj:.2f} PL={0 if step.stop else pl}")
        else:
            inst.append(_comment(short(step)))
            for out, state in outputs_for(step.action, cfg):
                inst.append(f"DOUT OT#({outs[out]}) {'ON' if state else 'OFF'}")
            inst.append(f"TIMER T={cfg.gripper.settle_s:.2f}")
    count = sum(1 for line in positions if line.startswith("C"))
    lines = ["/JOB", f"//NAME {job}", "//POS", f"///NPOS {count},0,0,0,0,0",
             f"///TOOL {inf.get('tool', 0)}", "///POSTYPE PULSE", "///PULSE"]
    lines += positions
    lines += ["//INST", f"///DATE {date:%Y/%m/%d %H:%M}", f"///COMM {('LFD ' + cell.name).upper()[:COMMENT_LIMIT]}",
              "///ATTR SC,RW", "///GROUP1 RB1", "NOP"]
    lines += inst
    lines.append("END")
    return {EXTENSION: "\r\n".join(lines) + "\r\n"}


def rconf(cell, q):
    """///RCONF flags of URDF arm joint values q: flip (0) / no flip (1), upper (0) / lower
    (1) arm, front (0) / back (1), R, T, S at 180 degrees or beyond (1), two unused."""
    pose = posture(cell, q)
    deg = pose.degrees
    return [0 if pose.wrist_positive else 1, 0 if pose.above else 1, 0 if pose.front else 1,
            int(abs(deg[3]) >= 180.0), int(abs(deg[5]) >= 180.0), int(abs(deg[0]) >= 180.0), 0, 0]


def tool_comments(cell, tool):
    """The tool's values (the TCP in the flange) for the tool file the job selects."""
    t = cell.flange_to_tcp
    rx, ry, rz = fixed_xyz_deg(t[:3, :3])
    def z(v):
        return f"{round(v, 1) + 0.0:.1f}"
    return [f"TOOL {tool}: X{z(1000 * t[0, 3])} Y{z(1000 * t[1, 3])} Z{z(1000 * t[2, 3])}",
            f"TOOL {tool}: RX{z(rx)} RY{z(ry)} RZ{z(rz)}",
            f"MOVL: ROBOT FRAME '{cell.base_link}'"]

"""Fanuc TP program in its ASCII form (.ls: /PROG, /ATTR, /MN, /POS, /END): numbered lines in
/MN, joint moves `J P[n] x% FINE` where the arm must stop and `CNTn` elsewhere (x: per cent
of the axes' maximum speed, the share the move's leading axis needs to keep the planned
time), the gripper as DO[]=ON/OFF followed by WAIT (sec), and the positions in joint
representation (J1-J6 in degrees as the controller counts them: the cell's joint convention,
e.g. fanuc_driver's J2/J3 linkage, is applied and named in the header comments). LINE_COUNT
in /ATTR is the number of /MN lines. The tool frame cannot be defined in a TP program: its
values are given in a comment for the UTOOL the program selects.

Linear moves (the path stages): `L P[n] v mm/sec FINE` where the plan stops and `CNTn`
(tp.path_cnt, 10) elsewhere, v the path speed; the position in Cartesian representation in
UFRAME 0 (the world frame, the robot's base frame: ROS-Industrial's `base` link), X, Y, Z in
mm, W, P, R in degrees (R = Rz(R) Ry(P) Rx(W)), with CONFIG 'F/N U/D T/B, t1, t4, t6' of the
planned configuration (flip: J5 >= 0, up: the wrist centre in front of the lower arm, T: in
front of the J1 axis; the turn numbers of J1, J4, J6: 0 for -179..179 deg, 1 for 180..539,
-1 for -539..-180)."""
import datetime
import math


from .common import (controller_degrees, convention_comments, short, fixed_xyz_deg, outputs_for, percent, posture,
                     program_name, speed_mm_s, steps_with_index, target_mm)
from .waypoints import Move

EXTENSION = ".ls"
NAME_LIMIT = 8
COMMENT_LIMIT = 32


def _z(v, digits=1):
    """v with `digits` decimals, never '-0.0'."""
    return f"{round(v, digits) + 0.0:.{digits}f}"


def _comment(text):
    return "!" + text.replace(";", ",")[:COMMENT_LIMIT] + " ;"


def name_for(cell, name=None):
    """The program name (upper case, at most 8 characters): `name`, else tp.name, else the name."""
    return program_name(name or cell.config.tp.get("name"), cell.config.name, NAME_LIMIT, what="TP program")


def write(reduction, cell, name=None, source="the plan", date=None):
    cfg = cell.config
    tc = cfg.tp
    prog = name_for(cell, name)
    outs = cfg.outputs("tp")
    cnt = tc.get("cnt", 20)
    uf, ut = tc.get("uframe", 0), tc.get("utool", 1)
    date = date or datetime.datetime.now()
    t = cell.flange_to_tcp
    w, p, r = fixed_xyz_deg(t[:3, :3])
    st = reduction.stats
    mn = [_comment(f"LfD export, cell {cell.name}"),
          _comment(f"{st.moves} moves, checked"),
          _comment("FIRST MOVE IS NOT CHECKED"),
          _comment(f"UTOOL {ut}: X{_z(1000 * t[0, 3])} Y{_z(1000 * t[1, 3])} Z{_z(1000 * t[2, 3])}"),
          _comment(f"UTOOL {ut}: W{_z(w)} P{_z(p)} R{_z(r)}")]
    mn += [_comment(text) for text in convention_comments(cell, COMMENT_LIMIT)]
    if st.linear_moves:
        mn.append(_comment(f"L: UFRAME {uf} = BASE {cell.base_link}"))
    mn += [f"UFRAME_NUM={uf} ;", f"UTOOL_NUM={ut} ;"]
    pos = []
    path_cnt = tc.get("path_cnt", 10)
    for n, step in steps_with_index(reduction):
        if isinstance(step, Move) and step.linear:
            k = n + 1
            mn.append(_comment(short(step)))
            mm_s = max(1, int(round(speed_mm_s(step, 0))))
            mn.append(f"L P[{k}] {mm_s}mm/sec {'FINE' if step.stop else f'CNT{path_cnt}'} ;")
            pos.append(cartesian_position(cell, step, k, uf, ut))
        elif isinstance(step, Move):
            k = n + 1
            speed = int(cfg.first_move_percent) if step.first else int(percent(step.speed, 1, cfg.max_speed_percent))
            mn.append(_comment(short(step)))
            mn.append(f"J P[{k}] {max(1, speed)}% {'FINE' if step.stop else f'CNT{cnt}'} ;")
            deg = controller_degrees(cell, step.q)
            joints = [f"J{i + 1}={round(v, 3) + 0.0:10.3f} deg" for i, v in enumerate(deg)]
            rows = [",\t".join(joints[i:i + 3]) for i in range(0, len(joints), 3)]
            pos.append(f"P[{k}]{{\n   GP1:\n\tUF : {uf}, UT : {ut},\t\n\t" + ",\n\t".join(rows) + "\n};")
        else:
            mn.append(_comment(short(step)))
            for out, state in outputs_for(step.action, cfg):
                mn.append(f"DO[{outs[out]}]={'ON' if state else 'OFF'} ;")
            mn.append(f"WAIT {cfg.gripper.settle_s:.2f}(sec) ;")
    stamp = f"DATE {date:%y-%m-%d}  TIME {date:%H:%M:%S}"
    lines = [f"/PROG  {prog}", "/ATTR", "OWNER\t\t= MNEDITOR;", f'COMMENT\t\t= "{("LfD " + cell.name)[:16]}";',
        "PROG_SIZE\t= 0;", f"CREATE\t\t= {stamp};", f"MODIFIED\t= {stamp};", "FILE_NAME\t= ;", "VERSION\t\t= 0;",
        f"LINE_COUNT\t= {len(mn)};", "MEMORY_SIZE\t= 0;", "PROTECT\t\t= READ_WRITE;",
        "TCD:  STACK_SIZE\t= 0,", "      TASK_PRIORITY\t= 50,", "      TIME_SLICE\t= 0,",
        "      BUSY_LAMP_OFF\t= 0,", "      ABORT_REQUEST\t= 0,", "      PAUSE_REQUEST\t= 0;",
        "DEFAULT_GROUP\t= 1,*,*,*,*;", "CONTROL_CODE\t= 00000000 00000000;", "/MN"]
    for i, text in enumerate(mn, start=1):
        lines.append(f"{i:4d}:{text}" if text.startswith(("J ", "L ")) else f"{i:4d}:  {text}")
    lines.append("/POS")
    lines += pos
    lines.append("/END")
    return {EXTENSION: "\n".join(lines) + "\n"}


def turn_number(deg):
    """Fanuc's turn number of an axis value: 0 for -179..179 deg, 1 for 180..539, -1 for -539..-180."""
    return int(math.copysign(math.floor((abs(deg) + 180.0) / 360.0), deg))


def config(cell, q):
    """The CONFIG string of URDF arm joint values q."""
    pose = posture(cell, q)
    deg = pose.degrees
    letters = f"{'F' if pose.wrist_positive else 'N'} {'U' if pose.above else 'D'} {'T' if pose.front else 'B'}"
    return f"{letters}, {turn_number(deg[0])}, {turn_number(deg[3])}, {turn_number(deg[5])}"


def cartesian_position(cell, step, k, uf, ut):
    """The /POS entry of a linear move's target."""
    pos, rot = target_mm(step)
    w, p, r = fixed_xyz_deg(rot)
    xyz = ",\t".join(f"{axis} = {round(v, 3) + 0.0:9.3f}  mm" for axis, v in zip("XYZ", pos))
    wpr = ",\t".join(f"{axis} = {round(v, 3) + 0.0:9.3f} deg" for axis, v in zip("WPR", (w, p, r)))
    return (f"P[{k}]{{\n   GP1:\n\tUF : {uf}, UT : {ut},\t\tCONFIG : '{config(cell, step.q)}',\n"
            f"\t{xyz},\n\t{wpr}\n}};")

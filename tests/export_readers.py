"""Independent readers of the four exported program formats, for tests/test_export_program.py.

Written apart from lfd_task_planner.export (nothing is imported from it): each reader parses
the text with its own rules of the vendor's published grammar, raises GrammarError naming
the line when a rule is broken, and returns a Program: the joint targets in radians (after
the format's unit conversion: the controller's axis values, before any joint convention)
with their stop / blend flag and speed, the gripper actions as the output states they set,
in program order, and the header comments (those before the first motion). A linear move's
target has no joint values: its `pose` is the TCP in the robot's base frame (4x4 nested
lists, metres, read by the format's own angle convention), with its TCP speed (m/s) and the
configuration data as written.

Rules checked, per format:
- RAPID (.mod): MODULE .. ENDMODULE around declarations and routines; identifiers (a letter
  first, letters, digits, _, at most 32 characters, no reserved word); CONST/PERS data with
  a type and an aggregate of the type's shape (jointtarget: 6 robot axes, 6 external axes;
  tooldata: robhold, tframe with a unit quaternion, tload with a positive mass); every
  statement ends with ';'; MoveAbsJ ToJointPos, Speed [\\T:=time], Zone, Tool with declared
  data, a predefined speeddata and fine or a predefined zonedata; SetDO signal, 0|1;
  WaitTime [\\InPos,] time; a PROC main. Linear moves: robtarget [[x,y,z],[q1..q4] unit,
  [cf1,cf4,cf6,cfx] whole numbers with cfx 0..7, [6 external axes 9E9]]; speeddata
  [v_tcp > 0, v_ori, v_leax, v_reax]; MoveL ToPoint, Speed (predefined or declared), Zone,
  Tool [\\WObj:=wobj0]; ConfL \\On|\\Off (MoveL needs \\On: the configuration is kept).
- INFORM (.JBI): /JOB, //NAME (at most 8 characters), //POS, ///NPOS C,BC,EC,P,BP,EX with
  the position counts as listed, ///TOOL, ///POSTYPE PULSE, ///PULSE, C00000.. numbered from 0
  without gaps, //INST, ///DATE YYYY/MM/DD HH:MM, ///ATTR from the known attributes, ///GROUP1,
  NOP first and END last; MOVJ Cnnnnn VJ=0.01..100.00 [PL=0..8] on defined positions (each
  used), DOUT OT#(n) ON|OFF, TIMER T=s, comments (') at most 32 characters; CRLF lines.
  Linear moves: the position section switches with ///POSTYPE PULSE + ///PULSE and
  ///POSTYPE ROBOT + ///RECTAN + ///RCONF (eight flags 0|1) before the positions of each
  kind; a rectangular position is X,Y,Z (mm), Rx,Ry,Rz (deg, R = Rz Ry Rx); MOVL Cnnnnn
  V=0.1..1500.0 [PL=0..8] on a rectangular position, MOVJ on a pulse position.
- KRL (.src + .dat): optional & header lines; DEF name() .. END and DEFDAT name .. ENDDAT with
  the name of the file (at most 24 characters); declarations before the first statement;
  FOR .. ENDFOR balanced; E6AXIS aggregates with A1..A6 (and E1..E6) in the data list; the
  first motion an exact PTP to a full axis position (the BCO run); $VEL_AXIS and $ACC_AXIS
  1..100; an advance run stop (WAIT SEC 0) between the last motion and each $OUT; no C_PTP on
  the motion before a gripper action. Linear moves: LIN to a FRAME of the data list (A, B, C:
  R = Rz(A) Ry(B) Rx(C)), never the first motion, after $BASE and $VEL.CP (0 < v <= 3 m/s)
  are set; C_DIS needs $APO.CDIS, and is not allowed on the motion before a gripper action.
- TP (.ls): /PROG name (at most 8), /ATTR with LINE_COUNT equal to the /MN lines, /MN lines
  numbered 1..n without gaps, each ending with ';'; J P[n] 1..100% FINE|CNT0..100; DO[n]=ON|OFF;
  WAIT t(sec); comments (!) at most 32 characters; /POS with one joint-representation entry
  (J1..J6 in deg, UF and UT as selected by UFRAME_NUM / UTOOL_NUM) per referenced P and none
  unreferenced; /END last. Linear moves: L P[n] 1..2000mm/sec FINE|CNT0..100 on a Cartesian
  position (CONFIG : 'F|N U|D T|B, t1, t4, t6', X Y Z in mm, W P R in deg: R = Rz(R) Ry(P)
  Rx(W)); J moves on joint positions.
"""
import math
import re
from dataclasses import dataclass, field


class GrammarError(AssertionError):
    pass


@dataclass
class Target:
    q: list                   # radians, robot axes in controller order (None for a linear move)
    stop: bool                # exact stop (fine, PL=0, no C_PTP / C_DIS, FINE)
    speed: float = None       # per cent of the axes' maximum speed (None: given as time or a named speed)
    time: float = None        # RAPID \T
    linear: bool = False      # a linear move (MoveL, MOVL, LIN, L) to `pose`
    pose: list = None         # the TCP in the robot's base frame: 4x4 nested lists, metres
    tcp_speed: float = None   # m/s
    config: tuple = None      # the configuration as written (confdata, RCONF flags, CONFIG string)


@dataclass
class Program:
    name: str
    targets: list = field(default_factory=list)
    steps: list = field(default_factory=list)          # ("move", index) | ("outputs", {out: bool}, wait s)
    tool: dict = None
    header: list = field(default_factory=list)         # the comments before the first motion, in order


def _header(lines, comment, motion):
    """Texts of the comment lines (regex `comment`, group 1) before the first line matching `motion`."""
    out = []
    for line in lines:
        if re.match(motion, line):
            break
        m = re.match(comment, line)
        if m:
            out.append(m.group(1).strip())
    return out


def _fail(where, why):
    raise GrammarError(f"{where}: {why}")


def _rot(axis, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    if axis == "x":
        return [[1, 0, 0], [0, c, -s], [0, s, c]]
    if axis == "y":
        return [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def _mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _pose(mm, rotation):
    """4x4 nested lists of a position in mm and a 3x3 rotation."""
    return [rotation[i] + [mm[i] / 1000.0] for i in range(3)] + [[0.0, 0.0, 0.0, 1.0]]


def _zyx(z, y, x):
    """Rz(z) Ry(y) Rx(x), degrees."""
    return _mul(_mul(_rot("z", z), _rot("y", y)), _rot("x", x))


def _quaternion(q, where):
    """Rotation of a unit quaternion (w, x, y, z)."""
    if abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-5:
        _fail(where, f"the quaternion {q} is not a unit quaternion")
    w, x, y, z = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


# ------------------------------------------------------------------------------------ RAPID
RAPID_RESERVED = {"ALIAS", "AND", "BACKWARD", "CASE", "CONNECT", "CONST", "DEFAULT", "DIV", "DO", "ELSE",
                  "ELSEIF", "ENDFOR", "ENDFUNC", "ENDIF", "ENDMODULE", "ENDPROC", "ENDRECORD", "ENDTEST",
                  "ENDTRAP", "ENDWHILE", "ERROR", "EXIT", "FALSE", "FOR", "FROM", "FUNC", "GOTO", "IF", "INOUT",
                  "LOCAL", "MOD", "MODULE", "NOSTEPIN", "NOT", "NOVIEW", "OR", "PERS", "PROC", "RAISE",
                  "READONLY", "RECORD", "RETRY", "RETURN", "STEP", "SYSMODULE", "TEST", "THEN", "TO", "TRAP",
                  "TRUE", "TRYNEXT", "UNDO", "VAR", "VIEWONLY", "WHILE", "WITH", "XOR"}
RAPID_SPEEDS = {f"v{n}" for n in (5, 10, 20, 30, 40, 50, 60, 80, 100, 150, 200, 300, 400, 500, 600, 800, 1000,
                                  1500, 2000, 2500, 3000, 4000, 5000, 6000, 7000)} | {"vmax"}
RAPID_ZONES = {f"z{n}" for n in (0, 1, 5, 10, 15, 20, 30, 40, 50, 60, 80, 100, 150, 200)}
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*$")
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[Ee][-+]?\d+)?"


def _rapid_ident(name, where):
    if not _IDENT.match(name) or len(name) > 32 or name.upper() in RAPID_RESERVED:
        _fail(where, f"'{name}' is not a RAPID identifier")
    return name


def _aggregate(text, where):
    """Parse a RAPID aggregate [..] of numbers, TRUE/FALSE and nested aggregates."""
    tokens = re.findall(r"\[|\]|,|TRUE|FALSE|" + _NUM + r"|\S", text)
    pos = 0

    def value():
        nonlocal pos
        tok = tokens[pos]
        pos += 1
        if tok == "[":
            items = [value()]
            while tokens[pos] == ",":
                pos += 1
                items.append(value())
            if tokens[pos] != "]":
                _fail(where, f"expected ']' in the aggregate, got '{tokens[pos]}'")
            pos += 1
            return items
        if tok in ("TRUE", "FALSE"):
            return tok == "TRUE"
        if re.fullmatch(_NUM, tok):
            return float(tok)
        _fail(where, f"unexpected '{tok}' in an aggregate")

    try:
        v = value()
    except IndexError:
        _fail(where, "unterminated aggregate")
    if pos != len(tokens):
        _fail(where, "text after the aggregate")
    return v


def _shape(v, shape):
    """Whether aggregate v has the nested shape (ints: numbers list of that length; 'b': bool)."""
    if shape == "n":
        return isinstance(v, float)
    if shape == "b":
        return isinstance(v, bool)
    return isinstance(v, list) and len(v) == len(shape) and all(_shape(x, s) for x, s in zip(v, shape))


JOINTTARGET = (("n",) * 6, ("n",) * 6)
ROBTARGET = (("n",) * 3, ("n",) * 4, ("n",) * 4, ("n",) * 6)
SPEEDDATA = ("n",) * 4
TOOLDATA = ("b", (("n",) * 3, ("n",) * 4), ("n", ("n",) * 3, ("n",) * 4, "n", "n", "n"))


def read_rapid(text, signals):
    """Program of a RAPID module; `signals` maps a digital output name to its output number."""
    lines = text.split("\n")
    body = []
    for i, raw in enumerate(lines, start=1):
        code = raw.split("!", 1)[0].strip()        # no strings in these programs: '!' starts a comment
        if code:
            body.append((i, code))
    if not body or not re.fullmatch(r"MODULE\s+(\w+)(\s*\([A-Z, ]+\))?", body[0][1]):
        _fail("line 1", "a module starts with MODULE <name>")
    name = _rapid_ident(body[0][1].split()[1], f"line {body[0][0]}")
    if body[-1][1] != "ENDMODULE":
        _fail(f"line {body[-1][0]}", "a module ends with ENDMODULE")
    data, prog = {}, Program(name)
    k, procs = 1, {}
    while k < len(body) - 1:
        ln, code = body[k]
        m = re.fullmatch(r"(CONST|PERS|VAR)\s+(\w+)\s+(\w+)\s*:=\s*(.*);", code)
        if m:
            kind, typ, ident, agg = m.groups()
            _rapid_ident(ident, f"line {ln}")
            if ident in data:
                _fail(f"line {ln}", f"'{ident}' declared twice")
            v = _aggregate(agg, f"line {ln}")
            if typ == "jointtarget" and not _shape(v, JOINTTARGET):
                _fail(f"line {ln}", "a jointtarget is [[6 robot axes],[6 external axes]]")
            if typ == "tooldata" and not _shape(v, TOOLDATA):
                _fail(f"line {ln}", "a tooldata is [robhold,[[x,y,z],[q1,q2,q3,q4]],[mass,[cog],[aom],ix,iy,iz]]")
            if typ == "robtarget":
                if not _shape(v, ROBTARGET):
                    _fail(f"line {ln}", "a robtarget is [[x,y,z],[q1,q2,q3,q4],[cf1,cf4,cf6,cfx],[6 external axes]]")
                _quaternion(v[1], f"line {ln}")
                if any(c != int(c) for c in v[2]) or not 0 <= v[2][3] <= 7:
                    _fail(f"line {ln}", "confdata holds whole numbers, cfx 0 to 7")
                if any(abs(e) < 8.9e9 for e in v[3]):
                    _fail(f"line {ln}", "external axes of a robot without them are 9E9")
            if typ == "speeddata" and (not _shape(v, SPEEDDATA) or v[0] <= 0 or min(v) < 0):
                _fail(f"line {ln}", "a speeddata is [v_tcp > 0, v_ori, v_leax, v_reax]")
            data[ident] = (typ, v)
            k += 1
            continue
        m = re.fullmatch(r"PROC\s+(\w+)\s*\(\s*\)", code)
        if m:
            pname = _rapid_ident(m.group(1), f"line {ln}")
            end = next((j for j in range(k + 1, len(body)) if body[j][1] == "ENDPROC"), None)
            if end is None:
                _fail(f"line {ln}", f"PROC {pname} without ENDPROC")
            procs[pname] = body[k + 1:end]
            k = end + 1
            continue
        _fail(f"line {ln}", f"not a declaration or routine: {code}")
    if "main" not in procs:
        _fail(name, "no PROC main()")
    for typ, v in data.values():
        if typ == "tooldata":
            q = v[1][1]
            if abs(math.sqrt(sum(x * x for x in q)) - 1.0) > 1e-5:
                _fail(name, f"the tool's quaternion {q} is not a unit quaternion")
            if v[2][0] <= 0:
                _fail(name, "a tool's load needs a mass above 0")
            prog.tool = {"trans_mm": v[1][0], "quat": q, "mass": v[2][0]}
    confl = True                      # ConfL \On is the default after the program pointer is set to main
    for ln, code in procs["main"]:
        if not code.endswith(";"):
            _fail(f"line {ln}", "a statement ends with ';'")
        stmt = code[:-1].strip()
        m = re.fullmatch(r"ConfL\s*\\(On|Off)", stmt)
        if m:
            confl = m.group(1) == "On"
            continue
        m = re.fullmatch(r"MoveL\s+(\w+)\s*,\s*(\w+)\s*,\s*(\w+)\s*,\s*(\w+)\s*(\\WObj\s*:=\s*(\w+))?", stmt)
        if m:
            target, speed, zone, tool, _, wobj = m.groups()
            if data.get(target, ("",))[0] != "robtarget":
                _fail(f"line {ln}", f"'{target}' is not a declared robtarget")
            if speed in RAPID_SPEEDS:
                v_tcp = None if speed == "vmax" else float(speed[1:])
            elif data.get(speed, ("",))[0] == "speeddata":
                v_tcp = data[speed][1][0]
            else:
                _fail(f"line {ln}", f"'{speed}' is neither a predefined nor a declared speeddata")
            if zone != "fine" and zone not in RAPID_ZONES:
                _fail(f"line {ln}", f"'{zone}' is neither fine nor a predefined zonedata")
            if data.get(tool, ("",))[0] != "tooldata":
                _fail(f"line {ln}", f"'{tool}' is not a declared tooldata")
            if wobj not in (None, "wobj0"):
                _fail(f"line {ln}", f"'{wobj}' is not a work object of this program (wobj0)")
            if not confl:
                _fail(f"line {ln}", "MoveL with ConfL \\Off: the configuration would not be kept")
            rt = data[target][1]
            prog.targets.append(Target(None, zone == "fine", linear=True, pose=_pose(rt[0], _quaternion(rt[1], target)),
                                       tcp_speed=None if v_tcp is None else v_tcp / 1000.0,
                                       config=tuple(int(c) for c in rt[2])))
            prog.steps.append(("move", len(prog.targets) - 1))
            continue
        m = re.fullmatch(r"MoveAbsJ\s+(\w+)\s*,\s*(\w+)\s*(?:\\T\s*:=\s*(" + _NUM + r"))?\s*,\s*(\w+)\s*,"
                         r"\s*(\w+)", stmt)
        if m:
            target, speed, t, zone, tool = m.groups()
            if data.get(target, ("",))[0] != "jointtarget":
                _fail(f"line {ln}", f"'{target}' is not a declared jointtarget")
            if speed not in RAPID_SPEEDS:
                _fail(f"line {ln}", f"'{speed}' is not a predefined speeddata")
            if zone != "fine" and zone not in RAPID_ZONES:
                _fail(f"line {ln}", f"'{zone}' is neither fine nor a predefined zonedata")
            if data.get(tool, ("",))[0] != "tooldata":
                _fail(f"line {ln}", f"'{tool}' is not a declared tooldata")
            if t is not None and float(t) <= 0:
                _fail(f"line {ln}", "\\T needs a time above 0")
            robax = data[target][1][0]
            if any(abs(e) < 8.9e9 for e in data[target][1][1]):
                _fail(f"line {ln}", "external axes of a robot without them are 9E9")
            prog.targets.append(Target([math.radians(x) for x in robax], zone == "fine",
                                       time=None if t is None else float(t)))
            prog.steps.append(("move", len(prog.targets) - 1))
            continue
        m = re.fullmatch(r"SetDO\s+(\w+)\s*,\s*([01])", stmt)
        if m:
            sig, val = m.groups()
            if sig not in signals:
                _fail(f"line {ln}", f"'{sig}' is not a gripper output of the cell")
            _outputs(prog).update({signals[sig]: val == "1"})
            continue
        m = re.fullmatch(r"WaitTime\s*(\\InPos\s*,)?\s*(" + _NUM + ")", stmt)
        if m:
            _wait(prog, float(m.group(2)), f"line {ln}")
            continue
        _fail(f"line {ln}", f"not a statement this reader knows: {stmt}")
    prog.header = _header(text.split("\n"), r"[^!]*!(.*)$", r"\s*MoveAbsJ\b")
    return prog


def _outputs(prog):
    """The output states of the gripper action being written (a new one after a move)."""
    if not prog.steps or prog.steps[-1][0] != "outputs" or prog.steps[-1][2] is not None:
        prog.steps.append(("outputs", {}, None))
    return prog.steps[-1][1]


def _wait(prog, seconds, where):
    if not prog.steps or prog.steps[-1][0] != "outputs" or prog.steps[-1][2] is not None:
        _fail(where, "a wait that follows no output switching")
    prog.steps[-1] = ("outputs", prog.steps[-1][1], seconds)


# ----------------------------------------------------------------------------------- INFORM
INFORM_ATTRS = {"JD", "DD", "SC", "RO", "WO", "RW", "RJ"}


def read_inform(raw, pulses_per_rad):
    """Program of an INFORM job; pulses_per_rad: per axis (the controller's ratios)."""
    if "\r\n" not in raw or raw.replace("\r\n", "").count("\n"):
        _fail("job", "INFORM job lines end with CR LF")
    lines = raw.split("\r\n")
    if lines[-1] == "":
        lines.pop()
    it = iter(enumerate(lines, start=1))

    def nxt(pattern, what):
        i, line = next(it, (len(lines) + 1, ""))
        m = re.fullmatch(pattern, line)
        if not m:
            _fail(f"line {i}", f"expected {what}, got '{line}'")
        return i, m

    nxt(r"/JOB", "/JOB")
    _, m = nxt(r"//NAME ([A-Z0-9_]{1,8})", "//NAME with at most 8 characters")
    prog = Program(m.group(1))
    nxt(r"//POS", "//POS")
    _, m = nxt(r"///NPOS (\d+),(\d+),(\d+),(\d+),(\d+),(\d+)", "///NPOS C,BC,EC,P,BP,EX")
    npos = [int(x) for x in m.groups()]
    if any(npos[1:]):
        _fail("///NPOS", "this job has robot positions only")
    i, m = nxt(r"///TOOL (\d+)", "///TOOL n")
    if int(m.group(1)) > 63:
        _fail(f"line {i}", "tool numbers are 0 to 63")
    positions, kind, rconf = {}, None, None       # C number -> ("pulse", q) | ("rectan", pose, rconf)
    for n in range(npos[0]):
        while True:
            i, line = next(it, (len(lines) + 1, ""))
            m = re.fullmatch(r"///POSTYPE (PULSE|ROBOT)", line)
            if m:
                i, line = next(it, (len(lines) + 1, ""))
                want = "///PULSE" if m.group(1) == "PULSE" else "///RECTAN"
                if line != want:
                    _fail(f"line {i}", f"expected {want} after ///POSTYPE {m.group(1)}, got '{line}'")
                kind, rconf = ("pulse", None) if m.group(1) == "PULSE" else ("rectan", None)
                continue
            m = re.fullmatch(r"///RCONF ([01](?:,[01]){7})", line)
            if m:
                if kind != "rectan":
                    _fail(f"line {i}", "///RCONF belongs to rectangular positions")
                rconf = tuple(int(x) for x in m.group(1).split(","))
                continue
            break
        if kind is None:
            _fail(f"line {i}", "a position before ///POSTYPE says what kind it is")
        if kind == "pulse":
            m = re.fullmatch(r"C(\d{5})=(-?\d+(?:,-?\d+)*)", line)
        else:
            m = re.fullmatch(r"C(\d{5})=(" + _NUM + r"(?:," + _NUM + r"){5})", line)
        if not m:
            _fail(f"line {i}", f"expected {'a pulse' if kind == 'pulse' else 'a rectangular'} position C{n:05d}, "
                  f"got '{line}'")
        if int(m.group(1)) != n:
            _fail(f"line {i}", f"positions are numbered from C00000 without gaps, got C{m.group(1)}")
        if kind == "pulse":
            pulses = [int(x) for x in m.group(2).split(",")]
            if len(pulses) != len(pulses_per_rad):
                _fail(f"line {i}", f"{len(pulses)} axes, the robot has {len(pulses_per_rad)}")
            positions[m.group(1)] = ("pulse", [p / r for p, r in zip(pulses, pulses_per_rad)])
        else:
            if rconf is None:
                _fail(f"line {i}", "a rectangular position needs ///RCONF (the robot's form) before it")
            x, y, z, rx, ry, rz = (float(v) for v in m.group(2).split(","))
            positions[m.group(1)] = ("rectan", _pose([x, y, z], _zyx(rz, ry, rx)), rconf)
    nxt(r"//INST", f"//INST after the {npos[0]} positions that ///NPOS counts")
    nxt(r"///DATE \d{4}/(0[1-9]|1[0-2])/(0[1-9]|[12]\d|3[01]) ([01]\d|2[0-3]):[0-5]\d", "///DATE YYYY/MM/DD HH:MM")
    i, line = next(it)
    if line.startswith("///COMM "):
        if len(line) - 8 > 32:
            _fail(f"line {i}", "a job comment has at most 32 characters")
        i, line = next(it)
    m = re.fullmatch(r"///ATTR ([A-Z]{2}(?:,[A-Z]{2})*)", line)
    if not m or not set(m.group(1).split(",")) <= INFORM_ATTRS:
        _fail(f"line {i}", f"expected ///ATTR with {sorted(INFORM_ATTRS)}, got '{line}'")
    nxt(r"///GROUP1 RB\d", "///GROUP1 RBn")
    nxt(r"NOP", "NOP first")
    used = set()
    end = False
    for i, line in it:
        if end:
            _fail(f"line {i}", "nothing follows END")
        if line == "END":
            end = True
            continue
        if line.startswith("'"):
            if len(line) - 1 > 32:
                _fail(f"line {i}", "a comment has at most 32 characters")
            continue
        m = re.fullmatch(r"MOVJ C(\d{5}) VJ=(\d{1,3}\.\d{2})(?: PL=([0-8]))?", line)
        if m:
            c, vj, pl = m.groups()
            if c not in positions:
                _fail(f"line {i}", f"C{c} is not in the position section")
            if positions[c][0] != "pulse":
                _fail(f"line {i}", f"this reader reads MOVJ to pulse positions; C{c} is rectangular")
            if not 0.01 <= float(vj) <= 100.0:
                _fail(f"line {i}", "VJ is 0.01 to 100.00 %")
            used.add(c)
            prog.targets.append(Target(positions[c][1], pl is None or pl == "0", speed=float(vj)))
            prog.steps.append(("move", len(prog.targets) - 1))
            continue
        m = re.fullmatch(r"MOVL C(\d{5}) V=(\d{1,4}\.\d)(?: PL=([0-8]))?", line)
        if m:
            c, v, pl = m.groups()
            if c not in positions:
                _fail(f"line {i}", f"C{c} is not in the position section")
            if positions[c][0] != "rectan":
                _fail(f"line {i}", f"this reader reads MOVL to rectangular positions; C{c} is in pulses")
            if not 0.1 <= float(v) <= 1500.0:
                _fail(f"line {i}", "V is 0.1 to 1500.0 mm/s")
            used.add(c)
            _, pose, rc = positions[c]
            prog.targets.append(Target(None, pl is None or pl == "0", linear=True, pose=pose,
                                       tcp_speed=float(v) / 1000.0, config=rc))
            prog.steps.append(("move", len(prog.targets) - 1))
            continue
        m = re.fullmatch(r"DOUT OT#\((\d+)\) (ON|OFF)", line)
        if m:
            _outputs(prog).update({int(m.group(1)): m.group(2) == "ON"})
            continue
        m = re.fullmatch(r"TIMER T=(\d+\.\d{2})", line)
        if m:
            _wait(prog, float(m.group(1)), f"line {i}")
            continue
        _fail(f"line {i}", f"not an instruction this reader knows: '{line}'")
    if not end:
        _fail("job", "a job ends with END")
    if used != set(positions):
        _fail("job", f"positions never used: {sorted(set(positions) - used)}")
    prog.header = _header(lines, r"'(.*)$", r"MOV[JL]\b")
    return prog


# -------------------------------------------------------------------------------------- KRL
def _krl_lines(text):
    out = []
    for i, raw in enumerate(text.split("\n"), start=1):
        code = raw.split(";", 1)[0].strip()
        if code:
            out.append((i, code))
    return out


def read_krl(src, dat, stem, outputs):
    """Program of a KRL .src / .dat pair named `stem`; outputs: $OUT number -> gripper output."""
    name_rule = r"[A-Za-z_$][A-Za-z0-9_$]{0,23}"
    s = [x for x in _krl_lines(src) if not x[1].startswith("&")]
    d = [x for x in _krl_lines(dat) if not x[1].startswith("&")]
    m = re.fullmatch(r"DEF\s+(" + name_rule + r")\s*\(\s*\)", s[0][1]) if s else None
    if not m:
        _fail(".src", "the program starts with DEF name()")
    if m.group(1).lower() != stem.lower():
        _fail(".src", f"DEF {m.group(1)} must be named like the file ({stem})")
    if s[-1][1] != "END":
        _fail(f".src line {s[-1][0]}", "the program ends with END")
    m = re.fullmatch(r"DEFDAT\s+(" + name_rule + r")(\s+PUBLIC)?", d[0][1]) if d else None
    if not m or m.group(1).lower() != stem.lower():
        _fail(".dat", f"the data list starts with DEFDAT {stem}")
    if d[-1][1] != "ENDDAT":
        _fail(f".dat line {d[-1][0]}", "the data list ends with ENDDAT")
    axes_re = re.compile(r"DECL\s+E6AXIS\s+(\w+)\s*=\s*\{(.*)\}")
    frame_re = re.compile(r"DECL\s+FRAME\s+(\w+)\s*=\s*\{(.*)\}")
    points, frames = {}, {}
    for ln, code in d[1:-1]:
        m = axes_re.fullmatch(code)
        if m:
            comps = dict(_krl_components(m.group(2), f".dat line {ln}"))
            need = [f"A{i}" for i in range(1, 7)]
            if any(k not in comps for k in need) or set(comps) - set(need) - {f"E{i}" for i in range(1, 7)}:
                _fail(f".dat line {ln}", "an E6AXIS has A1..A6 and E1..E6")
            points[m.group(1).upper()] = [math.radians(comps[k]) for k in need]
            continue
        m = frame_re.fullmatch(code)
        if m:
            comps = dict(_krl_components(m.group(2), f".dat line {ln}"))
            if set(comps) != {"X", "Y", "Z", "A", "B", "C"}:
                _fail(f".dat line {ln}", "a FRAME has X, Y, Z, A, B, C")
            frames[m.group(1).upper()] = comps
            continue
        _fail(f".dat line {ln}", f"not a declaration this reader knows: {code}")
    prog = Program(stem)
    decls_done, depth, vel, acc = False, 0, None, None
    base, vel_cp, cdis, tool = None, None, None, None
    ints = set()
    since_motion_stop = True          # an advance run stop since the last motion
    pending_ptp = None                # the last motion (must be exact before a gripper action)
    for ln, code in s[1:-1]:
        m = re.fullmatch(r"DECL\s+INT\s+(\w+)", code)
        if m:
            if decls_done:
                _fail(f".src line {ln}", "declarations come before the first statement")
            ints.add(m.group(1).upper())
            continue
        decls_done = True
        m = re.fullmatch(r"FOR\s+(\w+)\s*=\s*1\s+TO\s+6", code)
        if m:
            if m.group(1).upper() not in ints:
                _fail(f".src line {ln}", f"loop variable {m.group(1)} is not declared")
            depth += 1
            continue
        if code == "ENDFOR":
            depth -= 1
            if depth < 0:
                _fail(f".src line {ln}", "ENDFOR without FOR")
            continue
        m = re.fullmatch(r"\$(VEL_AXIS|ACC_AXIS)\[(\w+)\]\s*=\s*(\d+)", code)
        if m:
            if not 1 <= int(m.group(3)) <= 100:
                _fail(f".src line {ln}", f"${m.group(1)} is 1 to 100 %")
            if not (depth == 1 and m.group(2).upper() in ints):
                _fail(f".src line {ln}", "this program sets the axes in a FOR loop over them")
            if m.group(1) == "VEL_AXIS":
                vel = int(m.group(3))
            else:
                acc = int(m.group(3))
            continue
        m = re.fullmatch(r"\$APO\.CPTP\s*=\s*(\d+)", code)
        if m:
            if not 1 <= int(m.group(1)) <= 100:
                _fail(f".src line {ln}", "$APO.CPTP is 1 to 100 %")
            continue
        if re.fullmatch(r"\$TOOL\s*=\s*(\w+)", code):
            tool = code.split("=")[1].strip().upper()
            if tool not in frames:
                _fail(f".src line {ln}", "the tool frame is not in the data list")
            prog.tool = frames[tool]
            continue
        m = re.fullmatch(r"\$BASE\s*=\s*(\$NULLFRAME|\w+)", code)
        if m:
            base = m.group(1).upper()
            if base != "$NULLFRAME" and base not in frames:
                _fail(f".src line {ln}", "the base frame is not in the data list")
            continue
        if re.fullmatch(r"\$ORI_TYPE\s*=\s*#(VAR|CONSTANT|JOINT)", code):
            continue
        m = re.fullmatch(r"\$APO\.CDIS\s*=\s*(" + _NUM + ")", code)
        if m:
            cdis = float(m.group(1))
            if cdis <= 0:
                _fail(f".src line {ln}", "$APO.CDIS is a distance above 0 mm")
            continue
        m = re.fullmatch(r"\$VEL\.CP\s*=\s*(" + _NUM + ")", code)
        if m:
            vel_cp = float(m.group(1))
            if not 0 < vel_cp <= 3.0:
                _fail(f".src line {ln}", "$VEL.CP is above 0 and at most 3 m/s")
            continue
        m = re.fullmatch(r"LIN\s+(\w+)(\s+C_DIS)?", code)
        if m:
            point = m.group(1).upper()
            if point not in frames or point == tool:
                _fail(f".src line {ln}", f"{point} is not a FRAME target of the data list")
            if not prog.targets:
                _fail(f".src line {ln}", "the first motion (BCO run) is a PTP to a full axis position")
            if base is None or vel_cp is None:
                _fail(f".src line {ln}", "a LIN before $BASE and $VEL.CP are set")
            if m.group(2) and cdis is None:
                _fail(f".src line {ln}", "C_DIS before $APO.CDIS is set")
            f = frames[point]
            prog.targets.append(Target(None, m.group(2) is None, linear=True,
                                       pose=_pose([f["X"], f["Y"], f["Z"]], _zyx(f["A"], f["B"], f["C"])),
                                       tcp_speed=vel_cp, config=None))
            prog.steps.append(("move", len(prog.targets) - 1))
            since_motion_stop, pending_ptp = False, (ln, m.group(2) is None)
            continue
        if re.fullmatch(r"\$LOAD\.M\s*=\s*" + _NUM, code):
            if float(code.split("=")[1]) <= 0:
                _fail(f".src line {ln}", "the load needs a mass above 0")
            continue
        if re.fullmatch(r"\$LOAD\.CM\s*=\s*\{.*\}", code):
            continue
        m = re.fullmatch(r"PTP\s+(\w+)(\s+C_PTP)?", code)
        if m:
            point = m.group(1).upper()
            if point not in points:
                _fail(f".src line {ln}", f"{point} is not an E6AXIS of the data list")
            if vel is None or acc is None:
                _fail(f".src line {ln}", "a PTP before $VEL_AXIS and $ACC_AXIS are set")
            if not prog.targets and m.group(2):
                _fail(f".src line {ln}", "the first motion (BCO run) is an exact PTP")
            prog.targets.append(Target(points[point], m.group(2) is None, speed=float(vel)))
            prog.steps.append(("move", len(prog.targets) - 1))
            since_motion_stop, pending_ptp = False, (ln, m.group(2) is None)
            continue
        m = re.fullmatch(r"WAIT\s+SEC\s+(" + _NUM + ")", code)
        if m:
            if float(m.group(1)) == 0.0:
                since_motion_stop = True
            else:
                _wait(prog, float(m.group(1)), f".src line {ln}")
            continue
        m = re.fullmatch(r"\$OUT\[(\d+)\]\s*=\s*(TRUE|FALSE)", code)
        if m:
            if not since_motion_stop:
                _fail(f".src line {ln}", "an output after a motion needs an advance run stop (WAIT SEC 0) first, "
                      "or it switches before the robot arrives")
            if pending_ptp and not pending_ptp[1]:
                _fail(f".src line {pending_ptp[0]}", "the motion before a gripper action is approximated (C_PTP / C_DIS)")
            n = int(m.group(1))
            if n not in outputs:
                _fail(f".src line {ln}", f"$OUT[{n}] is not a gripper output of the cell")
            _outputs(prog).update({outputs[n]: m.group(2) == "TRUE"})
            continue
        _fail(f".src line {ln}", f"not a statement this reader knows: {code}")
    if depth:
        _fail(".src", "FOR without ENDFOR")
    prog.header = _header(src.split("\n"), r"[^;]*;(.*)$", r"\s*(PTP|LIN)\b")
    return prog


def _krl_components(body, where):
    out = []
    for part in body.split(","):
        m = re.fullmatch(r"\s*([A-Z]\d?)\s+(" + _NUM + r")\s*", part)
        if not m:
            _fail(where, f"'{part}' is not 'NAME value'")
        out.append((m.group(1), float(m.group(2))))
    return out


# --------------------------------------------------------------------------------------- TP
def read_tp(text, outputs):
    """Program of a Fanuc TP ASCII (.ls) file; outputs: DO number -> gripper output."""
    lines = text.split("\n")
    if lines[-1] == "":
        lines.pop()
    m = re.fullmatch(r"/PROG\s+([A-Z][A-Z0-9_]{0,7})", lines[0])
    if not m:
        _fail("line 1", "/PROG with a name of at most 8 characters (a letter first)")
    prog = Program(m.group(1))
    try:
        i_attr, i_mn, i_pos = lines.index("/ATTR"), lines.index("/MN"), lines.index("/POS")
    except ValueError:
        _fail("program", "sections /ATTR, /MN and /POS are required")
    if not 0 < i_attr < i_mn < i_pos or lines[-1] != "/END":
        _fail("program", "sections in the order /PROG /ATTR /MN /POS /END")
    attr = "\n".join(lines[i_attr + 1:i_mn])
    m = re.search(r"^LINE_COUNT\s*=\s*(\d+);$", attr, re.M)
    if not m:
        _fail("/ATTR", "LINE_COUNT is missing")
    mn = lines[i_mn + 1:i_pos]
    if int(m.group(1)) != len(mn):
        _fail("/ATTR", f"LINE_COUNT = {m.group(1)} but /MN has {len(mn)} lines")
    for key in ("OWNER", "PROTECT", "DEFAULT_GROUP"):
        if not re.search(rf"^{key}\s*=\s*[^;]*;$", attr, re.M):
            _fail("/ATTR", f"{key} is missing")
    refs, uf, ut = [], None, None
    for n, line in enumerate(mn, start=1):
        m = re.fullmatch(r"\s*(\d+):(.*);", line)
        if not m or int(m.group(1)) != n:
            _fail(f"/MN line {n}", f"lines are numbered 1.. without gaps and end with ';': '{line}'")
        body = m.group(2).strip()
        if body.startswith("!"):
            if len(body) - 1 > 32:
                _fail(f"/MN line {n}", "a comment has at most 32 characters")
            continue
        mm = re.fullmatch(r"J P\[(\d+)\] (\d+)% (FINE|CNT(\d+))", body)
        if mm:
            k, speed, term, cnt = mm.groups()
            if not 1 <= int(speed) <= 100 or (cnt is not None and int(cnt) > 100):
                _fail(f"/MN line {n}", "joint speed 1-100 %, CNT 0-100")
            refs.append(int(k))
            prog.targets.append((int(k), term == "FINE", float(speed), False))
            prog.steps.append(("move", len(prog.targets) - 1))
            continue
        mm = re.fullmatch(r"L P\[(\d+)\] (\d+)mm/sec (FINE|CNT(\d+))", body)
        if mm:
            k, speed, term, cnt = mm.groups()
            if not 1 <= int(speed) <= 2000 or (cnt is not None and int(cnt) > 100):
                _fail(f"/MN line {n}", "linear speed 1-2000 mm/sec, CNT 0-100")
            refs.append(int(k))
            prog.targets.append((int(k), term == "FINE", float(speed), True))
            prog.steps.append(("move", len(prog.targets) - 1))
            continue
        mm = re.fullmatch(r"DO\[(\d+)\]=(ON|OFF)", body)
        if mm:
            d = int(mm.group(1))
            if d not in outputs:
                _fail(f"/MN line {n}", f"DO[{d}] is not a gripper output of the cell")
            _outputs(prog).update({outputs[d]: mm.group(2) == "ON"})
            continue
        mm = re.fullmatch(r"WAIT\s+(\d*\.\d+|\d+)\(sec\)", body)
        if mm:
            _wait(prog, float(mm.group(1)), f"/MN line {n}")
            continue
        mm = re.fullmatch(r"(UFRAME_NUM|UTOOL_NUM)=(\d+)", body)
        if mm:
            if mm.group(1) == "UFRAME_NUM":
                uf = int(mm.group(2))
            else:
                ut = int(mm.group(2))
            continue
        _fail(f"/MN line {n}", f"not an instruction this reader knows: '{body}'")
    pos_text = "\n".join(lines[i_pos + 1:-1])
    entries = re.findall(r"P\[(\d+)\]\{\s*GP1:\s*UF : (\d+), UT : (\d+),\s*(.*?)\s*\};", pos_text, re.S)
    defined = {}
    for k, e_uf, e_ut, joints in entries:
        if (int(e_uf), int(e_ut)) != (uf, ut):
            _fail(f"P[{k}]", f"UF {e_uf} / UT {e_ut}, the program selects UFRAME_NUM={uf}, UTOOL_NUM={ut}")
        if int(k) in defined:
            _fail(f"P[{k}]", "defined twice")
        cm = re.match(r"CONFIG : '([FN]) ([UD]) ([TB]), (-?\d+), (-?\d+), (-?\d+)',\s*(.*)$", joints, re.S)
        if cm:
            vals = dict(re.findall(r"([XYZWPR]) =\s*(" + _NUM + r")\s*(?:mm|deg)", cm.group(7)))
            if sorted(vals) != sorted("XYZWPR") or len(re.findall(r"[XYZWPR] =", cm.group(7))) != 6:
                _fail(f"P[{k}]", "a Cartesian position has X, Y, Z (mm) and W, P, R (deg)")
            x, y, z, w, p, r = (float(vals[c]) for c in "XYZWPR")
            config = (cm.group(1), cm.group(2), cm.group(3)) + tuple(int(cm.group(i)) for i in (4, 5, 6))
            defined[int(k)] = ("cartesian", _pose([x, y, z], _zyx(r, p, w)), config)
            continue
        vals = re.findall(r"J(\d)=\s*(" + _NUM + r") deg", joints)
        if [int(j) for j, _ in vals] != [1, 2, 3, 4, 5, 6]:
            _fail(f"P[{k}]", "a joint-representation position has J1..J6 in deg")
        defined[int(k)] = ("joint", [math.radians(float(v)) for _, v in vals])
    if re.sub(r"P\[\d+\]\{.*?\};", "", pos_text, flags=re.S).strip():
        _fail("/POS", "text that is no position entry")
    if set(refs) != set(defined):
        _fail("/POS", f"positions referenced {sorted(set(refs))} but defined {sorted(defined)}")
    targets = []
    for k, stop, speed, linear in prog.targets:
        kind = defined[k][0]
        if linear and kind != "cartesian" or not linear and kind != "joint":
            _fail(f"P[{k}]", f"a{' linear' if linear else ' joint'} move to a {kind} position (this reader reads "
                  f"J moves to joint and L moves to Cartesian positions)")
        if linear:
            targets.append(Target(None, stop, linear=True, pose=defined[k][1], tcp_speed=speed / 1000.0,
                                  config=defined[k][2]))
        else:
            targets.append(Target(defined[k][1], stop, speed=speed))
    prog.targets = targets
    prog.header = _header(mn, r"\s*\d+:\s*!(.*);$", r"\s*\d+:[JL] P\[")
    return prog

"""The per-cell export settings (robots/<cell>/config/export.yaml): program name, gripper
outputs and settle time, load data, speeds, the safety check and the reduction tolerances,
and per format the names and numbers the controller uses. Every error names the file and
the key; unknown keys are refused (a misspelt key would otherwise be ignored silently)."""
import math
from dataclasses import dataclass, field

import yaml

FORMATS = ("rapid", "inform", "krl", "tp")


class ExportConfigError(ValueError):
    """The export settings cannot be used; the message names the file and the key."""


@dataclass
class GripperSettings:
    close: dict                       # output number -> state (True = on) that closes the gripper
    open: dict                        # output number -> state that opens it
    settle_s: float = 0.5             # wait after switching the outputs


@dataclass
class ExportConfig:
    name: str = "LFD_TASK"
    flange_link: str = ""             # the controller's zero-tool frame; "" = tool0, else the arm's tip
    base_link: str = ""               # the controller's base frame (Cartesian targets); "" = base, else the chain's base
    gripper: GripperSettings = None
    tool_mass_kg: float = 1.0
    tool_cog_m: tuple = (0.0, 0.0, 0.05)
    first_move_percent: float = 10.0
    max_speed_percent: float = 100.0
    blend: bool = True
    clearance_m: float = 0.02
    clearance_slack_m: float = 0.001
    max_motion_m: float = 0.005
    straight_tolerance_m: float = 0.002
    free_tolerance_m: float = 0.02
    path_tolerance_m: float = 0.001       # linear moves of a path stage: TCP from the planned TCP path
    path_tolerance_rad: float = 0.01      # and the tool's orientation
    rapid: dict = field(default_factory=dict)
    inform: dict = field(default_factory=dict)
    krl: dict = field(default_factory=dict)
    tp: dict = field(default_factory=dict)
    source: str = "<defaults>"
    examples: tuple = ()              # sections whose values are examples (generate_cell's vendor defaults)

    def outputs(self, fmt):
        """Gripper output number -> the number (INFORM, KRL, TP) or signal name (RAPID) of
        that output in format `fmt`."""
        section = getattr(self, fmt)
        numbers = sorted(set(self.gripper.close) | set(self.gripper.open))
        given = section.get("outputs" if fmt != "rapid" else "signals", {})
        out = {}
        for n in numbers:
            if fmt == "rapid":
                out[n] = given.get(n, f"do_gripper_{n}")
            else:
                out[n] = given.get(n, n)
        return out


_TOP = {"name", "flange_link", "base_link", "examples", "gripper", "tool", "motion", "check", "reduction"} | set(FORMATS)
_SECTIONS = {
    "gripper": {"close", "open", "settle_s"},
    "tool": {"mass_kg", "cog_m"},
    "motion": {"first_move_percent", "max_speed_percent", "blend"},
    "check": {"clearance_m", "clearance_slack_m", "max_motion_m"},
    "reduction": {"straight_tolerance_m", "free_tolerance_m", "path_tolerance_m", "path_tolerance_rad"},
    "rapid": {"signals", "tool_name", "zone", "path_zone", "first_speed", "module"},
    "inform": {"pulses_per_degree", "pulses_per_radian", "pulses_example", "outputs", "tool", "pl", "path_pl", "job"},
    "krl": {"outputs", "cptp", "cdis", "acc_percent", "name"},
    "tp": {"outputs", "cnt", "path_cnt", "uframe", "utool", "name"},
}


def _fail(source, key, why):
    raise ExportConfigError(f"{source}: {key}: {why}")


def _number(source, key, value, lo=None, hi=None, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(source, key, f"must be a number, got {value!r}")
    if integer and int(value) != value:
        _fail(source, key, f"must be a whole number, got {value!r}")
    if lo is not None and value < lo or hi is not None and value > hi:
        _fail(source, key, f"must be within [{lo}, {hi}], got {value!r}")
    return int(value) if integer else float(value)


def _outputs_state(source, key, value):
    if not isinstance(value, dict) or not value:
        _fail(source, key, "must map output numbers to true (on) or false (off), e.g. {1: true, 2: false}")
    out = {}
    for n, state in value.items():
        n = _number(source, f"{key}.{n}", n, 1, 9999, integer=True)
        if not isinstance(state, bool):
            _fail(source, f"{key}.{n}", f"must be true (on) or false (off), got {state!r}")
        out[n] = state
    return out


def _number_map(source, key, value, names=False):
    if not isinstance(value, dict):
        _fail(source, key, "must map gripper output numbers to controller outputs")
    out = {}
    for n, v in value.items():
        n = _number(source, f"{key}.{n}", n, 1, 9999, integer=True)
        if names:
            if not isinstance(v, str) or not v.replace("_", "").isalnum() or not v[0].isalpha():
                _fail(source, f"{key}.{n}", f"must be a signal name (letters, digits, _), got {v!r}")
            out[n] = v
        else:
            out[n] = _number(source, f"{key}.{n}", v, 1, 9999, integer=True)
    return out


def parse(data, source="export.yaml"):
    """ExportConfig from the loaded YAML mapping (None or {} gives the defaults)."""
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ExportConfigError(f"{source}: the export settings must be a mapping")
    for k in data:
        if k not in _TOP:
            _fail(source, k, f"unknown key (known: {', '.join(sorted(_TOP))})")
    for sec, keys in _SECTIONS.items():
        value = data.get(sec, {})
        if value is None:
            value = {}
        if not isinstance(value, dict):
            _fail(source, sec, "must be a mapping")
        for k in value:
            if k not in keys:
                _fail(source, f"{sec}.{k}", f"unknown key (known: {', '.join(sorted(keys))})")
        data[sec] = value
    cfg = ExportConfig(source=source)
    if "name" in data:
        name = data["name"]
        if not isinstance(name, str) or not name or not name.replace("_", "").isalnum() or not name[0].isalpha():
            _fail(source, "name", f"must start with a letter and hold only letters, digits and _, got {name!r}")
        cfg.name = name
    if "flange_link" in data:
        cfg.flange_link = str(data["flange_link"])
    if "base_link" in data:
        cfg.base_link = str(data["base_link"])
    examples = data.get("examples") or []
    if not isinstance(examples, list) or any(e not in _TOP - {"examples", "name"} for e in examples):
        _fail(source, "examples", f"must list the sections whose values are examples (of "
              f"{', '.join(sorted(_TOP - {'examples', 'name'}))}), got {examples!r}")
    cfg.examples = tuple(examples)
    g = data["gripper"]
    close = _outputs_state(source, "gripper.close", g.get("close", {1: True}))
    opened = _outputs_state(source, "gripper.open", g.get("open", {1: False}))
    if close == opened:
        _fail(source, "gripper", "close and open set the same output states")
    cfg.gripper = GripperSettings(close, opened, _number(source, "gripper.settle_s", g.get("settle_s", 0.5), 0, 60))
    t = data["tool"]
    cfg.tool_mass_kg = _number(source, "tool.mass_kg", t.get("mass_kg", cfg.tool_mass_kg), 0.001, 1000)
    cog = t.get("cog_m", list(cfg.tool_cog_m))
    if not isinstance(cog, list) or len(cog) != 3:
        _fail(source, "tool.cog_m", "must be [x, y, z] in metres (flange frame)")
    cfg.tool_cog_m = tuple(_number(source, "tool.cog_m", c, -2, 2) for c in cog)
    m = data["motion"]
    cfg.first_move_percent = _number(source, "motion.first_move_percent", m.get("first_move_percent", 10), 1, 100)
    cfg.max_speed_percent = _number(source, "motion.max_speed_percent", m.get("max_speed_percent", 100), 1, 100)
    blend = m.get("blend", True)
    if not isinstance(blend, bool):
        _fail(source, "motion.blend", f"must be true or false, got {blend!r}")
    cfg.blend = blend
    c = data["check"]
    cfg.clearance_m = _number(source, "check.clearance_m", c.get("clearance_m", cfg.clearance_m), 0, 0.5)
    cfg.clearance_slack_m = _number(source, "check.clearance_slack_m",
                                    c.get("clearance_slack_m", cfg.clearance_slack_m), 0, 0.05)
    cfg.max_motion_m = _number(source, "check.max_motion_m", c.get("max_motion_m", cfg.max_motion_m), 0.0005, 0.02)
    r = data["reduction"]
    cfg.straight_tolerance_m = _number(source, "reduction.straight_tolerance_m",
                                       r.get("straight_tolerance_m", cfg.straight_tolerance_m), 0.0001, 1)
    cfg.free_tolerance_m = _number(source, "reduction.free_tolerance_m",
                                   r.get("free_tolerance_m", cfg.free_tolerance_m), 0.0001, 10)
    cfg.path_tolerance_m = _number(source, "reduction.path_tolerance_m",
                                   r.get("path_tolerance_m", cfg.path_tolerance_m), 0.00005, 0.1)
    cfg.path_tolerance_rad = _number(source, "reduction.path_tolerance_rad",
                                     r.get("path_tolerance_rad", cfg.path_tolerance_rad), 0.0001, 1)
    # per format -------------------------------------------------------------------------
    ra = dict(data["rapid"])
    if "signals" in ra:
        ra["signals"] = _number_map(source, "rapid.signals", ra["signals"], names=True)
    for key in ("tool_name", "module"):
        if key in ra:
            v = ra[key]
            if not isinstance(v, str) or not v.replace("_", "").isalnum() or not v[0].isalpha() or len(v) > 32:
                _fail(source, f"rapid.{key}", f"must be a RAPID name (letter first, letters, digits, _, "
                      f"at most 32), got {v!r}")
    for key in ("zone", "path_zone"):
        if key in ra and not _rapid_zone(ra[key]):
            _fail(source, f"rapid.{key}", f"must be a predefined zone z0 .. z200, got {ra[key]!r}")
    if "first_speed" in ra and not _rapid_speed(ra["first_speed"]):
        _fail(source, "rapid.first_speed", f"must be a predefined speed v5 .. v7000, got {ra['first_speed']!r}")
    cfg.rapid = ra
    inf = dict(data["inform"])
    for key in ("pulses_per_degree", "pulses_per_radian"):
        if key in inf:
            v = inf[key]
            if not isinstance(v, list) or not v:
                _fail(source, f"inform.{key}", "must be a list with one ratio per arm axis (S, L, U, R, B, T)")
            inf[key] = [_number(source, f"inform.{key}[{i}]", x) for i, x in enumerate(v)]
            if any(x == 0 for x in inf[key]):
                _fail(source, f"inform.{key}", "a ratio of 0 would put every position at pulse 0")
    if "pulses_per_degree" in inf and "pulses_per_radian" in inf:
        _fail(source, "inform", "give pulses_per_degree or pulses_per_radian, not both")
    if "pulses_example" in inf and not isinstance(inf["pulses_example"], bool):
        _fail(source, "inform.pulses_example", "must be true or false")
    if "outputs" in inf:
        inf["outputs"] = _number_map(source, "inform.outputs", inf["outputs"])
    if "tool" in inf:
        inf["tool"] = _number(source, "inform.tool", inf["tool"], 0, 63, integer=True)
    for key in ("pl", "path_pl"):
        if key in inf:
            inf[key] = _number(source, f"inform.{key}", inf[key], 0, 8, integer=True)
    if "job" in inf:
        _check_name(source, "inform.job", inf["job"], 8)
    cfg.inform = inf
    kr = dict(data["krl"])
    if "outputs" in kr:
        kr["outputs"] = _number_map(source, "krl.outputs", kr["outputs"])
    if "cptp" in kr:
        kr["cptp"] = _number(source, "krl.cptp", kr["cptp"], 1, 100, integer=True)
    if "cdis" in kr:
        kr["cdis"] = _number(source, "krl.cdis", kr["cdis"], 0.1, 100)
    if "acc_percent" in kr:
        kr["acc_percent"] = _number(source, "krl.acc_percent", kr["acc_percent"], 1, 100, integer=True)
    if "name" in kr:
        _check_name(source, "krl.name", kr["name"], 24)
    cfg.krl = kr
    tp = dict(data["tp"])
    if "outputs" in tp:
        tp["outputs"] = _number_map(source, "tp.outputs", tp["outputs"])
    for key in ("cnt", "path_cnt"):
        if key in tp:
            tp[key] = _number(source, f"tp.{key}", tp[key], 0, 100, integer=True)
    for key in ("uframe", "utool"):
        if key in tp:
            tp[key] = _number(source, f"tp.{key}", tp[key], 0, 10, integer=True)
    if "name" in tp:
        _check_name(source, "tp.name", tp["name"], 8)
    cfg.tp = tp
    return cfg


def _check_name(source, key, value, limit):
    if not isinstance(value, str) or not value or not value[0].isalpha() or \
            not value.replace("_", "").isalnum() or len(value) > limit:
        _fail(source, key, f"must start with a letter, hold letters, digits and _ only and be at most "
              f"{limit} long, got {value!r}")


def _rapid_zone(z):
    return isinstance(z, str) and z in RAPID_ZONES


def _rapid_speed(v):
    return isinstance(v, str) and v in RAPID_SPEEDS


# RAPID's predefined zonedata and speeddata names (fine is a stop point, not a zone)
RAPID_ZONES = ("z0", "z1", "z5", "z10", "z15", "z20", "z30", "z40", "z50", "z60", "z80", "z100", "z150", "z200")
RAPID_SPEEDS = ("v5", "v10", "v20", "v30", "v40", "v50", "v60", "v80", "v100", "v150", "v200", "v300", "v400",
                "v500", "v600", "v800", "v1000", "v1500", "v2000", "v2500", "v3000", "v4000", "v5000", "v6000",
                "v7000")


def load(path):
    """ExportConfig of a YAML file."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise ExportConfigError(f"{path}: cannot read the export settings ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ExportConfigError(f"{path}: not valid YAML: {exc}") from None
    return parse(data, str(path))

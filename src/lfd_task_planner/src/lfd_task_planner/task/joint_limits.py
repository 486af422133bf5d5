"""Per-joint velocity, acceleration (and jerk) limits of a cell in MoveIt's
`joint_limits.yaml` convention (the file MoveIt loads into `robot_description_planning`):

```yaml
joint_limits:
  joint_1:
    has_velocity_limits: true
    max_velocity: 2.618          # rad/s (m/s for a prismatic joint)
    has_acceleration_limits: true
    max_acceleration: 5.236      # rad/s^2
    has_jerk_limits: false       # optional (MoveIt >= 1.1)
    max_jerk: 0
```

A joint the file does not list, or lists with `has_..._limits: false`, falls back to the
URDF's velocity and to the planner's default acceleration. The file may carry `source:`
(top level, a mapping of free text per quantity) saying where the values come from: MoveIt
reads only the keys above and ignores it.

`write_joint_limits(cell_dir, model, source)` writes a cell's file (the cell generator
calls it); `read_joint_limits(path)` and `from_mapping(data)` read one; `arm_limits(...)`
turns them into the planner's velocity and acceleration arrays. ROS-free, PyYAML only.
"""
import math
from dataclasses import dataclass
from pathlib import Path

import yaml

# No support package states an acceleration: their MoveIt configs (the Setup Assistant's
# joint_limits.yaml) say has_acceleration_limits: false, max_acceleration: 0, and the
# vendors publish joint speeds, not accelerations. Until the integrator puts in the
# controller's values, each joint is assumed to reach its maximum speed in this time.
TIME_TO_MAX_VELOCITY = 0.5        # s
DEFAULT_ACCELERATION = 4.0        # rad/s^2 where nothing is known (no velocity limit either)

PLACEHOLDER_NOTE = ("placeholder: MoveIt configs made for the support package (Setup Assistant) carry "
                    "has_acceleration_limits: false, max_acceleration: 0, and the vendor publishes no joint "
                    "accelerations; estimated as max_velocity / {t:g} s (full speed in {t:g} s). Replace with "
                    "the controller's values (e.g. the axis acceleration parameters of the robot controller) "
                    "before relying on cycle times")


class JointLimitsError(ValueError):
    """A joint_limits.yaml that does not follow the convention; the message names the key."""


@dataclass
class JointLimit:
    max_velocity: float = None        # None: no limit given here
    max_acceleration: float = None
    max_jerk: float = None


def _number(where, value, positive=True):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise JointLimitsError(f"{where}: expected a finite number, got {value!r}")
    if positive and float(value) <= 0.0:
        raise JointLimitsError(f"{where}: must be > 0 when its limit is on, got {value!r}")
    return float(value)


def _flag(where, value):
    if not isinstance(value, bool):
        raise JointLimitsError(f"{where}: expected true or false, got {value!r}")
    return value


def from_mapping(data, where="joint_limits.yaml"):
    """{joint name: JointLimit} from the file's content (a mapping with `joint_limits`)."""
    if not isinstance(data, dict) or not isinstance(data.get("joint_limits"), dict):
        raise JointLimitsError(f"{where}: expected a mapping with a 'joint_limits' mapping of joints")
    out = {}
    for name, entry in data["joint_limits"].items():
        at = f"{where}: joint_limits.{name}"
        if not isinstance(entry, dict):
            raise JointLimitsError(f"{at}: expected a mapping (has_velocity_limits, max_velocity, ...)")
        limit = JointLimit()
        for quantity, attr in (("velocity", "max_velocity"), ("acceleration", "max_acceleration"),
                               ("jerk", "max_jerk")):
            flag_key, value_key = f"has_{quantity}_limits", f"max_{quantity}"
            on = _flag(f"{at}.{flag_key}", entry[flag_key]) if flag_key in entry else False
            if on:
                if value_key not in entry:
                    raise JointLimitsError(f"{at}.{value_key}: missing ({flag_key} is true)")
                setattr(limit, attr, _number(f"{at}.{value_key}", entry[value_key]))
            elif value_key in entry:
                _number(f"{at}.{value_key}", entry[value_key], positive=False)
        out[str(name)] = limit
    return out


def read_joint_limits(path):
    """{joint name: JointLimit} of a joint_limits.yaml file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise JointLimitsError(f"{path}: not YAML: {exc}") from None
    return from_mapping(data, str(path))


def arm_limits(model, joint_names, limits=None, velocity_scaling=1.0, acceleration=None,
               acceleration_scaling=1.0):
    """(vmax, amax) arrays for the joints: the file's max_velocity (else the URDF's) times
    velocity_scaling, and the file's max_acceleration (else DEFAULT_ACCELERATION) times
    acceleration_scaling; `acceleration` (a number) overrides every joint's acceleration.
    A velocity above the URDF's is refused: the control server checks against the URDF."""
    limits = limits or {}
    vmax, amax = [], []
    for j in joint_names:
        urdf = float(model.joints[j].velocity)
        lim = limits.get(j, JointLimit())
        v = urdf if lim.max_velocity is None else lim.max_velocity
        if v > urdf * (1 + 1e-9):
            raise JointLimitsError(f"joint_limits.{j}.max_velocity: {v} is above the URDF's {urdf} "
                                   "(the control server accepts trajectories within the URDF's limits)")
        vmax.append(v * velocity_scaling)
        if acceleration is not None:
            amax.append(float(acceleration))
        else:
            a = DEFAULT_ACCELERATION if lim.max_acceleration is None else lim.max_acceleration
            amax.append(a * acceleration_scaling)
    return vmax, amax


def estimated_acceleration(max_velocity, time_to_max_velocity=TIME_TO_MAX_VELOCITY):
    """The placeholder acceleration: full speed in time_to_max_velocity seconds."""
    return float(max_velocity) / float(time_to_max_velocity)


def joint_limits_document(model, joints, source, accelerations=None,
                          time_to_max_velocity=TIME_TO_MAX_VELOCITY):
    """The joint_limits.yaml text for these joints: velocities from the URDF, accelerations
    given ({joint: rad/s^2}, e.g. the controller's) or the documented placeholder."""
    accelerations = dict(accelerations or {})
    placeholder = [j for j in joints if j not in accelerations]
    lines = ["# Per-joint limits in MoveIt's joint_limits.yaml convention (robot_description_planning).",
             "# Read by lfd_task_planner.task.joint_limits; written by write_joint_limits.",
             f"# max_velocity: {source.get('velocity', 'the URDF limit')}"]
    if placeholder:
        lines.append("# max_acceleration of " + ", ".join(placeholder) + ": "
                     + PLACEHOLDER_NOTE.format(t=time_to_max_velocity))
    if accelerations:
        lines.append("# max_acceleration of " + ", ".join(j for j in joints if j in accelerations) + ": "
                     + source.get("acceleration", "given by the integrator"))
    lines.append("# jerk: not limited (has_jerk_limits: false); the planner's profiles are not jerk limited.")
    doc = {"source": {"velocity": source.get("velocity", "the URDF limit"),
                      "acceleration": (source.get("acceleration", "given by the integrator")
                                       if not placeholder else PLACEHOLDER_NOTE.format(t=time_to_max_velocity)),
                      "jerk": "not limited"},
           "joint_limits": {}}
    for j in joints:
        v = float(model.joints[j].velocity)
        if not math.isfinite(v) or v <= 0:
            raise JointLimitsError(f"joint '{j}': the URDF gives no velocity limit; give one")
        a = accelerations.get(j, estimated_acceleration(v, time_to_max_velocity))
        # 6 decimals, rounded down: never above the URDF's limit (the control server's)
        doc["joint_limits"][j] = {"has_velocity_limits": True, "max_velocity": math.floor(v * 1e6) / 1e6,
                                  "has_acceleration_limits": True, "max_acceleration": round(float(a), 6),
                                  "has_jerk_limits": False, "max_jerk": 0}
    return "\n".join(lines) + "\n" + yaml.safe_dump(doc, sort_keys=False, width=100000)


def write_joint_limits(cell_dir, model, source, joints=None, accelerations=None,
                       time_to_max_velocity=TIME_TO_MAX_VELOCITY):
    """Write CELL_DIR/config/joint_limits.yaml for the arm's joints (default: every
    non-fixed joint of the model that has a velocity limit) and return its path.

    `source` says where the values come from: a string (the velocities' origin, e.g.
    "motoman_gp8_support gp8_macro.xacro (URDF limits = the datasheet's axis speeds)") or
    a mapping {"velocity": ..., "acceleration": ...}; `accelerations` ({joint: rad/s^2})
    puts in known values (the controller's), the others get the documented placeholder."""
    if isinstance(source, str):
        source = {"velocity": source}
    if joints is None:
        joints = [n for n, j in model.joints.items()
                  if j.type in ("revolute", "prismatic", "continuous") and j.mimic is None
                  and math.isfinite(float(j.velocity)) and float(j.velocity) > 0]
    path = Path(cell_dir) / "config" / "joint_limits.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(joint_limits_document(model, list(joints), source, accelerations, time_to_max_velocity))
    return path

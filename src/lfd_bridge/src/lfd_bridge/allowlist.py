"""What a bridge client may do, one allow-list per right:

    subscribe   receive a ROS topic                       (__subscribe)
    publish     publish on a ROS topic                    (__publish, then topic data)
    call        call a ROS service                        (__ros_service, then __request)
    provide     offer a service to ROS, served by the client (__unity_service)

Patterns match fully resolved ROS names: `*` matches within one name segment (no "/"),
`**` matches anything (also across segments), every other character matches itself.
Profile names are given relative and allowed both at the root and under one namespace
segment (`joint_states` -> `/joint_states`, `/*/joint_states`, e.g. `/gp8/joint_states`).

Profiles:

- `recorder` (the default): what a VR recorder needs. Reads robot state, the planning
  scene and the planning action's answers; calls the planning-scene, kinematics, planning
  and recorder / task library services (not delete_task), get_robot_info and the cell
  manager's list_robot_cells; publishes
  only the planning action's goal and cancel. No publishing of robot state or commands,
  no motion services, provides nothing.
- `operator`: the recorder's rights plus motion: joint_path_command (service and topic),
  robot_enable, robot_disable, stop_motion, delete_task, and the cell manager's
  add_robot_cell and remove_robot_cell (lfd_cells: a cell generated and started on request).
- `none`: nothing (give every right explicitly).

Wherever a motion right is granted (a call or publish pattern ending in a motion name,
also through extra parameters), stop_motion of the same namespace is granted with it.
"""
import re

RIGHTS = ("subscribe", "publish", "call", "provide")
_VERB = {"subscribe": "subscribe to", "publish": "publish on", "call": "call", "provide": "provide"}

STATE_TOPICS = ("joint_states", "robot_status", "feedback_states", "monitored_planning_scene",
                "planning_scene_markers", "tf", "tf_static")
PLAN_ACTION_RESULTS = ("plan_task/status", "plan_task/feedback", "plan_task/result")
PLAN_ACTION_REQUESTS = ("plan_task/goal", "plan_task/cancel")
SCENE_SERVICES = ("apply_planning_scene", "get_planning_scene")
PLANNING_SERVICES = ("compute_ik", "compute_fk", "compute_motion_plan_from_task")
ROBOT_INFO_SERVICES = ("get_robot_info",)
RECORDING_SERVICES = ("start_recording", "record_event", "record_path", "describe_object", "finish_recording",
                      "list_tasks", "get_task", "save_task", "plan_stored_task")
LIBRARY_ADMIN_SERVICES = ("delete_task",)
CELL_LIST_SERVICES = ("list_robot_cells",)                       # lfd_cells cell_manager_node
CELL_ADMIN_SERVICES = ("add_robot_cell", "remove_robot_cell")
STOP_SERVICE = "stop_motion"
MOTION_SERVICES = ("joint_path_command", "robot_enable", "robot_disable")
MOTION_TOPICS = ("joint_path_command",)


def with_namespaces(names):
    """Each relative name at the root and under one namespace segment."""
    out = []
    for n in names:
        n = n.strip("/")
        out += [f"/{n}", f"/*/{n}"]
    return out


PROFILES = {
    "recorder": {
        "subscribe": with_namespaces(STATE_TOPICS + PLAN_ACTION_RESULTS),
        "publish": with_namespaces(PLAN_ACTION_REQUESTS),
        "call": with_namespaces(SCENE_SERVICES + PLANNING_SERVICES + ROBOT_INFO_SERVICES + RECORDING_SERVICES
                                + CELL_LIST_SERVICES),
        "provide": [],
    },
    "none": {right: [] for right in RIGHTS},
}
PROFILES["operator"] = {
    "subscribe": list(PROFILES["recorder"]["subscribe"]),
    "publish": PROFILES["recorder"]["publish"] + with_namespaces(MOTION_TOPICS),
    "call": PROFILES["recorder"]["call"] + with_namespaces(MOTION_SERVICES + (STOP_SERVICE,) + LIBRARY_ADMIN_SERVICES
                                                           + CELL_ADMIN_SERVICES),
    "provide": [],
}
DEFAULT_PROFILE = "recorder"


def _compile(pattern):
    if not isinstance(pattern, str) or not pattern:
        raise ValueError(f"allow-list pattern must be a non-empty string, got {pattern!r}")
    out, i = [], 0
    while i < len(pattern):
        if pattern.startswith("**", i):
            out.append(".*")
            i += 2
        elif pattern[i] == "*":
            out.append("[^/]*")
            i += 1
        else:
            out.append(re.escape(pattern[i]))
            i += 1
    return re.compile("".join(out) + r"\Z")


def _last_segment(name):
    return name.rstrip("/").rsplit("/", 1)[-1]


def is_motion(right, resolved):
    """A name whose use moves (or powers) a robot."""
    last = _last_segment(resolved)
    return (right == "call" and last in MOTION_SERVICES) or (right == "publish" and last in MOTION_TOPICS)


class AllowList:
    """Patterns per right. `profile` is the name the patterns came from (for messages)."""

    def __init__(self, subscribe=(), publish=(), call=(), provide=(), profile="custom"):
        self.profile = profile
        self.patterns = {"subscribe": list(subscribe), "publish": list(publish), "call": list(call),
                         "provide": list(provide)}
        # stop_motion wherever motion is allowed
        self.derived = []
        for right in ("call", "publish"):
            motion = MOTION_SERVICES if right == "call" else MOTION_TOPICS
            for p in list(self.patterns[right]):
                if "/" not in p:
                    continue
                prefix, seg = p[:p.rfind("/") + 1], p[p.rfind("/") + 1:]
                if seg and any(_compile(seg).match(m) for m in motion):
                    stop = prefix + STOP_SERVICE
                    if stop not in self.patterns["call"] and stop not in self.derived:
                        self.derived.append(stop)
        self.patterns["call"] += self.derived
        self._compiled = {right: [_compile(p) for p in ps] for right, ps in self.patterns.items()}

    @classmethod
    def profile_named(cls, name=DEFAULT_PROFILE):
        if name not in PROFILES:
            raise ValueError(f"unknown bridge profile {name!r} (profiles: {', '.join(sorted(PROFILES))})")
        return cls(profile=name, **{r: list(ps) for r, ps in PROFILES[name].items()})

    @classmethod
    def from_params(cls, profile=DEFAULT_PROFILE, lists=None, extras=None):
        """The profile's lists, each replaced by lists[right] when given, plus extras[right]."""
        if profile not in PROFILES:
            raise ValueError(f"unknown bridge profile {profile!r} (profiles: {', '.join(sorted(PROFILES))})")
        lists, extras = lists or {}, extras or {}
        for key in list(lists) + list(extras):
            if key not in RIGHTS:
                raise ValueError(f"unknown right {key!r} (rights: {', '.join(RIGHTS)})")
        out = {}
        for right in RIGHTS:
            base = PROFILES[profile][right] if lists.get(right) is None else lists[right]
            out[right] = list(base) + [p for p in (extras.get(right) or ()) if p not in base]
        changed = any(lists.get(r) is not None for r in RIGHTS) or any(extras.get(r) for r in RIGHTS)
        return cls(profile=profile + (" + parameters" if changed else ""), **out)

    def allowed(self, right, resolved):
        return any(p.match(resolved) for p in self._compiled[right])

    # the former two-list interface (topics: subscribe or publish; services: call)
    def topic_allowed(self, resolved):
        return self.allowed("subscribe", resolved) or self.allowed("publish", resolved)

    def service_allowed(self, resolved):
        return self.allowed("call", resolved)

    def refusal(self, right, resolved):
        """The __error text for a refused use: names the right and the name."""
        if is_motion(right, resolved) and not self.profile.startswith("operator"):
            hint = "motion rights come with ~profile:=operator"
        elif (right == "call" and _last_segment(resolved) in CELL_ADMIN_SERVICES
              and not self.profile.startswith("operator")):
            hint = "adding and removing robot cells comes with ~profile:=operator"
        else:
            hint = f"~extra_{right} adds names"
        return (f"refused: no right to {_VERB[right]} {resolved}: it is not in the bridge's allow-list for "
                f"'{right}' (profile '{self.profile}'; {hint})")

    def summary(self):
        return ", ".join(f"{right} {len(self.patterns[right])}" for right in RIGHTS)

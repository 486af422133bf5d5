"""Which topics and services a bridge client may reach (subscribe, publish, call, provide).

Patterns match fully resolved ROS names: `*` matches within one name segment (no "/"),
`**` matches anything (also across segments), every other character matches itself. The
default is the LfD API of this stack, each name both at the root and under one robot
namespace (`/compute_ik` and `/gp8/compute_ik`).
"""
import re

RECORDING_SERVICES = ("start_recording", "record_event", "finish_recording", "list_tasks",
                      "get_task", "save_task", "delete_task", "plan_stored_task")
API_SERVICES = ("apply_planning_scene", "get_planning_scene", "compute_ik", "compute_fk",
                "compute_motion_plan_from_task", "joint_path_command", "stop_motion") + RECORDING_SERVICES
API_TOPICS = ("joint_states", "robot_status", "joint_path_command",
              "plan_task/goal", "plan_task/cancel", "plan_task/status", "plan_task/feedback",
              "plan_task/result")


def with_namespaces(names):
    """Each relative name at the root and under one namespace segment."""
    out = []
    for n in names:
        n = n.strip("/")
        out += [f"/{n}", f"/*/{n}"]
    return out


DEFAULT_SERVICES = with_namespaces(API_SERVICES)
DEFAULT_TOPICS = with_namespaces(API_TOPICS)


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


class AllowList:
    def __init__(self, topics=DEFAULT_TOPICS, services=DEFAULT_SERVICES):
        self.topic_patterns = list(topics)
        self.service_patterns = list(services)
        self._topics = [_compile(p) for p in self.topic_patterns]
        self._services = [_compile(p) for p in self.service_patterns]

    @classmethod
    def from_params(cls, topics=None, services=None, extra_topics=(), extra_services=()):
        topics = list(DEFAULT_TOPICS if topics is None else topics) + list(extra_topics or ())
        services = list(DEFAULT_SERVICES if services is None else services) + list(extra_services or ())
        return cls(topics, services)

    def topic_allowed(self, resolved):
        return any(p.match(resolved) for p in self._topics)

    def service_allowed(self, resolved):
        return any(p.match(resolved) for p in self._services)

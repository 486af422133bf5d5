"""Type names as a Unity app sends them ("package/Type") -> genpy classes.

moveit_msgs, industrial_msgs, control_msgs, octomap_msgs and object_recognition_msgs are
not installed here: their types that this stack speaks exist in lfd_msgs as wire-identical
copies (same layout, same md5sum), and the upstream names resolve to those. Everything
else resolves by importing `package.msg` / `package.srv` (the standard packages of Debian,
lfd_msgs itself). "package/msg/Type" and "package/srv/Type" (ROS 2 spelling, which the
Connector's message browser can produce) are accepted too.
"""
import importlib
import re
import threading
from dataclasses import dataclass

# upstream package -> names of its types that lfd_msgs copies (tests/test_wire_md5.py
# pins their md5sums against the upstream definitions)
ALIASES = {
    "moveit_msgs": {
        "msg": {"AllowedCollisionEntry", "AllowedCollisionMatrix", "AttachedCollisionObject",
                "BoundingVolume", "CollisionObject", "Constraints", "DisplayTrajectory",
                "JointConstraint", "LinkPadding", "LinkScale", "MoveItErrorCodes", "ObjectColor",
                "OrientationConstraint", "PlanningScene", "PlanningSceneComponents",
                "PlanningSceneWorld", "PositionConstraint", "PositionIKRequest", "RobotState",
                "RobotTrajectory", "VisibilityConstraint"},
        "srv": {"ApplyPlanningScene", "GetPlanningScene", "GetPositionIK", "GetPositionFK"},
    },
    "industrial_msgs": {
        "msg": {"DebugLevel", "DeviceInfo", "RobotMode", "RobotStatus", "ServiceReturnCode", "TriState"},
        "srv": {"CmdJointTrajectory", "GetRobotInfo", "SetDrivePower", "StopMotion"},
    },
    "control_msgs": {"msg": {"FollowJointTrajectoryFeedback"}, "srv": set()},
    "octomap_msgs": {"msg": {"Octomap", "OctomapWithPose"}, "srv": set()},
    "object_recognition_msgs": {"msg": {"ObjectType"}, "srv": set()},
}
ALIAS_PACKAGE = "lfd_msgs"
_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv)/)?([A-Za-z][A-Za-z0-9_]*)$")


class UnknownType(ValueError):
    """The name does not resolve; the text says why."""


@dataclass(frozen=True)
class MessageType:
    name: str            # as the client sent it (normalised), e.g. moveit_msgs/CollisionObject
    ros_type: str        # the class's own type, e.g. lfd_msgs/CollisionObject
    md5sum: str
    cls: type

    def deserialize(self, data):
        return self.cls().deserialize(bytes(data))


@dataclass(frozen=True)
class ServiceType:
    name: str
    ros_type: str
    md5sum: str
    cls: type
    request: type
    response: type

    @property
    def request_md5sum(self):
        return self.request._md5sum

    @property
    def response_md5sum(self):
        return self.response._md5sum


_cache = {}
_lock = threading.Lock()


def split_name(name):
    """(package, kind or None, Type) of a type name; UnknownType for a malformed one."""
    if not isinstance(name, str):
        raise UnknownType(f"type name must be a string, got {name!r}")
    m = _NAME.match(name.strip())
    if not m:
        raise UnknownType(f"'{name}' is not a type name of the form package/Type")
    return m.group(1), m.group(2), m.group(3)


def _load(package, kind, type_name, requested):
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError:
        raise UnknownType(f"unknown type '{requested}': no {kind} package '{package}' is installed") from None
    cls = getattr(module, type_name, None)
    if cls is None:
        raise UnknownType(f"unknown type '{requested}': {package} has no {kind} '{type_name}'")
    return cls


def _resolve(name, kind):
    package, given_kind, type_name = split_name(name)
    if given_kind and given_kind != kind:
        raise UnknownType(f"'{name}' names a {given_kind} type where a {kind} type is expected")
    normal = f"{package}/{type_name}"
    if package in ALIASES:
        if type_name not in ALIASES[package][kind]:
            known = ", ".join(sorted(ALIASES[package][kind])) or "none"
            raise UnknownType(f"unknown type '{normal}': this stack has no wire-identical copy of it "
                              f"(its {package} {kind} types: {known})")
        cls = _load(ALIAS_PACKAGE, kind, type_name, normal)
    else:
        cls = _load(package, kind, type_name, normal)
    if kind == "msg":
        import genpy
        if not (isinstance(cls, type) and issubclass(cls, genpy.Message)) or not hasattr(cls, "_md5sum"):
            raise UnknownType(f"'{normal}' is not a message type")
        return MessageType(normal, cls._type, cls._md5sum, cls)
    if not hasattr(cls, "_request_class") or not hasattr(cls, "_response_class"):
        raise UnknownType(f"'{normal}' is not a service type (give the service, not its Request or Response)")
    return ServiceType(normal, cls._type, cls._md5sum, cls, cls._request_class, cls._response_class)


def resolve(name, kind="msg"):
    """MessageType (kind "msg") or ServiceType (kind "srv") of a client's type name."""
    key = (name.strip() if isinstance(name, str) else name, kind)
    with _lock:
        hit = _cache.get(key)
    if hit is not None:
        return hit
    result = _resolve(name, kind)
    with _lock:
        _cache[key] = result
    return result


def resolve_message(name):
    return resolve(name, "msg")


def resolve_service(name):
    return resolve(name, "srv")


def upstream_name(ros_type):
    """The name a Unity app knows a type by: lfd_msgs copies map back to their upstream
    package (lfd_msgs/PlanningScene -> moveit_msgs/PlanningScene); other names unchanged."""
    package, _, type_name = ros_type.partition("/")
    if package == ALIAS_PACKAGE:
        for upstream, kinds in ALIASES.items():
            if type_name in kinds["msg"] or type_name in kinds["srv"]:
                return f"{upstream}/{type_name}"
    return ros_type

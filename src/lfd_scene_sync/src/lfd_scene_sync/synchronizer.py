"""Recorder-side scene synchronizer (the thesis's MoveItSceneSynchronizer): mirrors only
the registered objects into a planning scene server, and after the first upload sends
only what changed (MOVE for a new pose, ADD for new geometry or a new type, REMOVE for an
object no longer registered, colours that changed); when nothing changed it sends nothing.
An object's type travels as CollisionObject.type.key, its colour as an ObjectColor: MoveIt's
own fields, so a server or client that knows neither still works.

The transport is any callable `send(ApplyPlanningSceneRequest) -> bool`;
`service_transport()` wraps a rospy ServiceProxy. A request that fails leaves the
synchronizer's record of the server untouched, so the next sync sends it again.
"""
import io
from dataclasses import dataclass, field

from .scene import ADD, MOVE, REMOVE, ObjectOp, SceneDiff, SceneObject


@dataclass
class SyncResult:
    sent: bool = False              # a request went out
    success: bool = True            # ... and the server applied it (True when nothing to send)
    added: list = field(default_factory=list)
    moved: list = field(default_factory=list)
    removed: list = field(default_factory=list)
    colored: list = field(default_factory=list)
    request: object = None          # the ApplyPlanningSceneRequest sent
    bytes: int = 0                  # its serialized size


def request_size(request):
    """Bytes of a genpy message serialized as on the wire (without the 4-byte length)."""
    buff = io.BytesIO()
    request.serialize(buff)
    return buff.tell()


def _current(source):
    """(SceneObject, colour or None) of a registered source now; a colour is (r, g, b, a) or
    a colour name (lfd_task_planner.task.rules.COLOR_NAMES)."""
    obj = source() if callable(source) and not hasattr(source, "scene_object") else source
    color = getattr(obj, "color", None)
    if hasattr(obj, "scene_object"):
        obj = obj.scene_object()
    if not isinstance(obj, SceneObject):
        raise TypeError(f"a synchronized source must give a SceneObject, got {type(obj).__name__}")
    if isinstance(color, str):
        from lfd_task_planner.task.rules import color_rgba
        color = color_rgba(color)
    return obj, (tuple(float(c) for c in color) if color is not None else None)


class SceneSynchronizer:
    """Keeps a planning scene server in step with the registered objects.

    Sources are SceneObjects, objects with a `scene_object()` method (UnityObject), or
    zero-argument callables returning either; they are read at every sync()."""

    def __init__(self, send, frame_id="base_link", scene_name=""):
        self.send = send
        self.frame_id = frame_id
        self.scene_name = scene_name
        self._sources = {}          # id -> source
        self._synced = {}           # id -> SceneObject as the server has it
        self._colors = {}           # id -> rgba as the server has it

    # -- selection -----------------------------------------------------------------------
    def register(self, source, object_id=None):
        obj, _ = _current(source)
        oid = object_id or obj.id
        if oid != obj.id:
            raise ValueError(f"source gives object '{obj.id}', registered as '{oid}'")
        self._sources[oid] = source
        return oid

    def unregister(self, object_id):
        """Stop mirroring an object; the next sync removes it from the server."""
        self._sources.pop(object_id, None)

    @property
    def registered(self):
        return list(self._sources)

    def reset(self):
        """Forget what the server has (e.g. after it restarted): the next sync uploads all."""
        self._synced.clear()
        self._colors.clear()

    # -- syncing -------------------------------------------------------------------------
    def pending(self):
        """(SceneDiff, current objects, current colours, SyncResult) of what a sync would send."""
        diff = SceneDiff(is_diff=True, name=self.scene_name)
        result = SyncResult()
        objects, colors = {}, {}
        for oid, source in self._sources.items():
            obj, color = _current(source)
            objects[oid] = obj
            old = self._synced.get(oid)
            if old is None or not (old.shapes == obj.shapes and old.subframes == obj.subframes
                                   and old.type == obj.type):
                diff.objects.append(ObjectOp(ADD, oid, self.frame_id, obj.pose, obj.shapes,
                                             obj.subframes, obj.type, label=oid))
                result.added.append(oid)
            elif old.pose != obj.pose:
                diff.objects.append(ObjectOp(MOVE, oid, self.frame_id, obj.pose, label=oid))
                result.moved.append(oid)
            if color is not None:
                colors[oid] = color
                if self._colors.get(oid) != color:
                    diff.colors.append((oid, color, oid))
                    result.colored.append(oid)
        for oid in self._synced:
            if oid not in self._sources:
                diff.objects.append(ObjectOp(REMOVE, oid, label=oid))
                result.removed.append(oid)
        return diff, objects, colors, result

    def sync(self):
        """Send what changed since the last successful sync; SyncResult says what went."""
        from lfd_msgs.srv import ApplyPlanningSceneRequest

        from .messages import scene_diff_to_msg
        diff, objects, colors, result = self.pending()
        if not (diff.objects or diff.colors):
            return result
        result.request = ApplyPlanningSceneRequest(scene=scene_diff_to_msg(diff, self.frame_id))
        result.bytes = request_size(result.request)
        result.sent = True
        try:
            result.success = bool(self.send(result.request))
        except Exception:           # a transport failure is a failed sync, retried next time
            result.success = False
        if result.success:
            self._synced = objects
            self._colors = colors
        return result


def service_transport(service="apply_planning_scene", timeout=10.0):
    """send(request) -> bool over a rospy ServiceProxy (the caller has run rospy.init_node);
    a lost connection is re-established on the next call."""
    import rospy
    from lfd_msgs.srv import ApplyPlanningScene

    rospy.wait_for_service(service, timeout)
    state = {"proxy": rospy.ServiceProxy(service, ApplyPlanningScene, persistent=True)}

    def send(request):
        try:
            return bool(state["proxy"](request).success)
        except (rospy.ServiceException, OSError) as exc:
            rospy.logwarn("scene sync via %s failed: %s", service, exc)
            state["proxy"].close()
            state["proxy"] = rospy.ServiceProxy(service, ApplyPlanningScene, persistent=True)
            return False

    return send

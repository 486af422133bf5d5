"""The recording and task library services of the bridge node (rospy). All logic is in
recorder.py and task_library.py; this module only translates messages.

Services (in the bridge node's namespace): start_recording, record_event,
finish_recording, list_tasks, get_task, save_task, delete_task, plan_stored_task, and for
MTDF version 2 recordings record_path (lfd_msgs/RecordPath: the poses of the held object
while it moves) and describe_object (lfd_msgs/DescribeObject: an object named by a rule;
with from_scene its type and colour are read from the planning scene). record_event's
type is unchanged (its md5sum too): paths and rules are services of their own.
Refusals answer success false with a message that says why; nothing raises to the caller.

get_task with the name `recording/<recording_id>` (no task name has a "/") answers what
that recording holds, in progress or recently ended, so that a page reloaded in the middle
of a demonstration gets it back: `event_log` is its event log so far, each release line
with a "check" (release_check.verdict: can the robot do this place, in plain words, with the
planner's message as the detail), `mtdf` the completed MTDF (empty while in progress) and
`message` its state (`recording 3fa2b1c0 of 'web_demo': open, 4 keyframes`). The checks
run when asked for (a recorder that never asks costs the planner nothing), one planner
call per place not yet checked, each answer kept by the recording's text up to that
place, so an undo or a reload does not plan it again.
"""
import collections
import io
import json
import threading

import rospy
from lfd_msgs.msg import MoveItErrorCodes
from lfd_msgs.srv import (DeleteTask, DeleteTaskResponse, DescribeObject, DescribeObjectResponse, FinishRecording,
                          FinishRecordingResponse, GetPlanningScene, GetPlanningSceneRequest,
                          GetPlanningSceneResponse, GetTask, GetTaskResponse, ListTasks, ListTasksResponse,
                          PlanStoredTask, PlanStoredTaskResponse, RecordEvent, RecordEventResponse, RecordPath,
                          RecordPathResponse, SaveTask, SaveTaskResponse, StartRecording, StartRecordingResponse,
                          TaskPlanning, TaskPlanningRequest, TaskPlanningResponse)

from lfd_task_planner import mtdf

from . import event_log, release_check
from .recorder import GRAB, RELEASE, RecorderError, RecordingManager, ros_pose
from .task_library import LibraryError
from .tcpros import ServiceCallError

PLANNER_SERVICE = "compute_motion_plan_from_task"
SCENE_SERVICE = "get_planning_scene"
SCENE_TIMEOUT = 10.0                # s: describe_object's from_scene
# PlanningSceneComponents: the objects' names, geometry (with their types) and colours
SCENE_COMPONENTS = 4 | 8 | 512
RECORDING_PREFIX = "recording/"
CHECK_PLANNING_TIME = 5.0           # s of planning budget per place check
CHECK_CACHE = 256                   # verdicts kept (by the task text up to the place)


def _pose(msg):
    return ((msg.position.x, msg.position.y, msg.position.z),
            (msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w))


class RecordingServices:
    def __init__(self, library, caller, planner_service=PLANNER_SERVICE, planner_timeout=120.0):
        self.library = library
        self.manager = RecordingManager(library)
        self.caller = caller
        self.planner_service = planner_service
        self.planner_timeout = planner_timeout
        self._checks = collections.OrderedDict()        # (origin, task text) -> verdict
        self._check_lock = threading.Lock()
        self._gauge = None
        self.services = [
            rospy.Service("start_recording", StartRecording, self.start_recording),
            rospy.Service("record_event", RecordEvent, self.record_event),
            rospy.Service("record_path", RecordPath, self.record_path),
            rospy.Service("describe_object", DescribeObject, self.describe_object),
            rospy.Service("finish_recording", FinishRecording, self.finish_recording),
            rospy.Service("list_tasks", ListTasks, self.list_tasks),
            rospy.Service("get_task", GetTask, self.get_task),
            rospy.Service("save_task", SaveTask, self.save_task),
            rospy.Service("delete_task", DeleteTask, self.delete_task),
            rospy.Service("plan_stored_task", PlanStoredTask, self.plan_stored_task),
        ]

    # -- recording -----------------------------------------------------------------------
    def start_recording(self, req):
        position, orientation = _pose(req.task_origin)
        try:
            rid, message = self.manager.start(req.task_name, position, orientation, req.unity_frame, req.overwrite)
        except (RecorderError, LibraryError) as exc:
            rospy.logwarn("start_recording refused: %s", exc)
            return StartRecordingResponse(False, str(exc), "")
        rospy.loginfo("%s", message)
        return StartRecordingResponse(True, message, rid)

    def record_event(self, req):
        kind = {RecordEvent._request_class.GRAB: GRAB, RecordEvent._request_class.RELEASE: RELEASE}.get(req.event)
        position, orientation = _pose(req.pose)
        try:
            if kind is None:
                raise RecorderError(f"event {req.event} is neither GRAB ({RecordEvent._request_class.GRAB}) "
                                    f"nor RELEASE ({RecordEvent._request_class.RELEASE})")
            index, count, message = self.manager.event(req.recording_id, kind, req.object_id, position,
                                                       orientation, req.unity_frame)
        except RecorderError as exc:
            rospy.logwarn("record_event refused: %s", exc)
            return RecordEventResponse(False, str(exc), -1, self._count(req.recording_id))
        rospy.loginfo("recording: %s", message)
        return RecordEventResponse(True, message, index, count)

    def record_path(self, req):
        poses = [_pose(p) for p in req.poses]
        try:
            index, count, received, kept, message = self.manager.path(
                req.recording_id, req.object_id, poses, list(req.times), req.speed,
                (req.position_tolerance, req.rotation_tolerance), req.unity_frame)
        except RecorderError as exc:
            rospy.logwarn("record_path refused: %s", exc)
            return RecordPathResponse(False, str(exc), -1, self._count(req.recording_id), 0, 0)
        rospy.loginfo("recording: %s", message)
        return RecordPathResponse(True, message, index, count, received, kept)

    def describe_object(self, req):
        try:
            rule = self._rule_of(req)
            name, written, message = self.manager.describe(req.recording_id, req.object_id, rule, req.name or None,
                                                           req.unity_frame)
        except RecorderError as exc:
            rospy.logwarn("describe_object refused: %s", exc)
            return DescribeObjectResponse(False, str(exc), "", "")
        rospy.loginfo("recording: %s", message)
        return DescribeObjectResponse(True, message, name, json.dumps(written) if written else "")

    def _rule_of(self, req):
        """The rule mapping of a DescribeObject request (type and colour, the rule text, and
        with from_scene what the planning scene says of the object)."""
        rule = {}
        if req.rule.strip():
            import yaml
            try:
                rule = yaml.safe_load(req.rule)
            except yaml.YAMLError as exc:
                raise RecorderError(f"rule: not a YAML or JSON mapping ({str(exc).splitlines()[0]})") from None
            if not isinstance(rule, dict):
                raise RecorderError(f"rule: must be a mapping of rule keys, got {req.rule.strip()[:60]!r}")
        for key in ("type", "color"):
            value = getattr(req, key).strip()
            if value:
                if key in rule and rule[key] != value:
                    raise RecorderError(f"{key} '{value}' and the rule's {key} {rule[key]!r} differ")
                rule[key] = value
        if req.from_scene:
            found = self._scene_properties(req.object_id.strip(), req.robot)
            for key, value in found.items():
                rule.setdefault(key, value)
        return rule

    def _scene_properties(self, object_id, robot):
        """{type, color} (those it has) of an object of the planning scene."""
        from lfd_task_planner.task.scene_messages import color_names
        robot = robot.strip().strip("/")
        service = f"/{robot}/{SCENE_SERVICE}" if robot else rospy.resolve_name(SCENE_SERVICE)
        req = GetPlanningSceneRequest()
        req.components.components = SCENE_COMPONENTS
        buff = io.BytesIO()
        req.serialize(buff)
        try:
            body = self.caller.call(service, GetPlanningScene._md5sum, buff.getvalue(), SCENE_TIMEOUT)
            scene = GetPlanningSceneResponse().deserialize(bytes(body)).scene
        except ServiceCallError as exc:
            raise RecorderError(f"from_scene: the planning scene {service}: {exc}") from None
        objects = {co.id: co for co in scene.world.collision_objects}
        if object_id not in objects:
            raise RecorderError(f"from_scene: '{object_id}' is not an object of the planning scene {service} "
                                f"({', '.join(sorted(objects)) or 'it has none'})")
        found = {}
        if objects[object_id].type.key:
            found["type"] = objects[object_id].type.key
        color = color_names(scene).get(object_id, "")
        if color:
            found["color"] = color
        if not found:
            raise RecorderError(f"from_scene: '{object_id}' has neither a type nor a colour in the planning scene "
                                f"{service}; give the rule")
        return found

    def _count(self, recording_id):
        active = self.manager.active()
        for rec in active:
            if rec.recording_id == recording_id or (not recording_id and len(active) == 1):
                return len(rec.keyframes)
        return 0

    def finish_recording(self, req):
        try:
            rec, text, path, message = self.manager.finish(req.recording_id, req.abort)
        except RecorderError as exc:
            rospy.logwarn("finish_recording refused: %s", exc)
            return FinishRecordingResponse(False, str(exc), "", "", "")
        rospy.loginfo("%s", message)
        return FinishRecordingResponse(True, message, rec.task_name, text, path)

    # -- a recording as it stands, with the checks of its places -------------------------
    def get_recording(self, recording_id):
        try:
            view = self.manager.view(recording_id)
        except RecorderError as exc:
            return GetTaskResponse(False, str(exc), "", "")
        checks = {}
        if view["state"] != "abort":
            for k, (kind, obj, _place) in enumerate(view["keyframes"]):
                if kind == "place":
                    checks[k] = self.check_place(view, k)
        lines, place = [], 0
        for e in view["events"]:
            if e["event"] == RELEASE:
                while place < len(view["keyframes"]) and view["keyframes"][place][0] != "place":
                    place += 1
                if place in checks:
                    e["check"] = checks[place]
                e["keyframe"] = place
                place += 1
            lines.append(json.dumps(e, separators=(", ", ": ")))
        state = {"open": "in progress", "complete": "completed", "abort": "aborted"}[view["state"]]
        held = f", holding '{view['holding']}'" if view["holding"] else ""
        message = (f"recording {view['id']} of '{view['task_name']}': {state}, {len(view['keyframes'])} "
                   f"keyframes{held}")
        return GetTaskResponse(True, message, view["mtdf"], "".join(line + "\n" for line in lines))

    def _reach_gauge(self):
        if self._gauge is None:
            try:
                self._gauge = release_check.ReachGauge.from_description(
                    rospy.get_param("robot_description"), rospy.get_param("robot_description_semantic", ""))
            except Exception as exc:   # noqa: BLE001 - no or a broken description: no figure
                rospy.logwarn("release checks: no reach figure (%s)", exc)
                self._gauge = False
        return self._gauge or None

    def check_place(self, view, k):
        """The verdict of the place at keyframe k of a recording view."""
        kind, obj, place = view["keyframes"][k]
        if view["frame"] != "ros":
            return {"keyframe": k, "state": release_check.UNCHECKED, "detail": "",
                    "text": "not checked: recorded in Unity's frame, not the robot's"}
        from .recorder import Recording
        rec = Recording(view["task_name"])
        rec.keyframes = [kf.copy() for kf in view["recorded"][:k + 1]]     # with their paths; objects by id
        rec.objects = list(dict.fromkeys(o for _, o, _ in view["keyframes"][:k + 1]))
        pick = max(j for j in range(k) if view["keyframes"][j][0] == "pick")
        paths = tuple(j for j in range(pick + 1, k) if view["keyframes"][j][0] == "trajectory")
        try:
            text = rec.mtdf_text().split("\n", 1)[1]          # without the time-stamped comment
        except RecorderError as exc:
            return {"keyframe": k, "state": release_check.UNCHECKED, "detail": str(exc), "text": "not checked"}
        origin = view["origin"]
        key = (tuple(origin.position), tuple(origin.orientation), text)
        with self._check_lock:                  # one check at a time: the planner is shared
            if key in self._checks:
                self._checks.move_to_end(key)
                return dict(self._checks[key], keyframe=k)
            code, message, failed = self._plan_text(text, origin)
            world = origin * place
            result = release_check.verdict(k, obj, code, message, failed, world.position,
                                           self._reach_gauge(), pick=pick, paths=paths)
            if result["state"] != release_check.UNCHECKED or code == MoveItErrorCodes.SUCCESS:
                self._checks[key] = result
                while len(self._checks) > CHECK_CACHE:
                    self._checks.popitem(last=False)
        rospy.loginfo("release check of keyframe %d ('%s'): %s%s", k, obj, result["text"],
                      f" ({message})" if result["state"] != release_check.OK else "")
        return result

    def _plan_text(self, text, origin):
        """(error code, message, failed keyframe) of the planner for an MTDF text."""
        service = rospy.resolve_name(self.planner_service)
        pose = TaskPlanningRequest().task_origin
        pose.position.x, pose.position.y, pose.position.z = origin.position
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = origin.orientation
        buff = io.BytesIO()
        TaskPlanningRequest(text, pose, CHECK_PLANNING_TIME).serialize(buff)
        try:
            body = self.caller.call(service, TaskPlanning._md5sum, buff.getvalue(), 2 * CHECK_PLANNING_TIME + 10)
            planned = TaskPlanningResponse().deserialize(bytes(body))
        except ServiceCallError as exc:
            return MoveItErrorCodes.COMMUNICATION_FAILURE, f"planner {service}: {exc}", -1
        return planned.error_code.val, planned.message, planned.failed_keyframe

    # -- library ---------------------------------------------------------------------------
    def list_tasks(self, _req):
        tasks = self.library.list()
        return ListTasksResponse([t.name for t in tasks], [t.keyframes for t in tasks],
                                 [t.modified for t in tasks], [r.task_name for r in self.manager.active()])

    def get_task(self, req):
        if req.name.startswith(RECORDING_PREFIX):
            return self.get_recording(req.name[len(RECORDING_PREFIX):].strip())
        try:
            return GetTaskResponse(True, f"task '{req.name}'", self.library.fetch(req.name),
                                   self.library.event_log(req.name))
        except LibraryError as exc:
            return GetTaskResponse(False, str(exc), "", "")

    def save_task(self, req):
        try:
            task = mtdf.parse(req.mtdf)
        except mtdf.MtdfError as exc:
            return SaveTaskResponse(False, f"not valid MTDF: {exc}", "")
        try:
            path = self.library.save(req.name, req.mtdf, None, overwrite=req.overwrite)
        except (LibraryError, OSError) as exc:
            return SaveTaskResponse(False, str(exc), "")
        rospy.loginfo("task '%s' saved: %d keyframes, %s", req.name, len(task.keyframes), path)
        return SaveTaskResponse(True, f"saved '{req.name}' ({len(task.keyframes)} keyframes)", path)

    def delete_task(self, req):
        try:
            self.library.delete(req.name)
        except LibraryError as exc:
            return DeleteTaskResponse(False, str(exc))
        rospy.loginfo("task '%s' deleted", req.name)
        return DeleteTaskResponse(True, f"deleted '{req.name}'")

    # -- planning --------------------------------------------------------------------------
    def _recorded_origin(self, name):
        log = self.library.event_log(name)
        if not log:
            raise LibraryError(f"task '{name}' has no event log, so no recorded task origin; "
                               f"give task_origin")
        events = event_log.parse(log)
        if not events or events[0][1]["event"] != "start":
            raise LibraryError(f"the event log of task '{name}' does not begin with a start event")
        start = events[0][1]
        return ros_pose(start["origin"]["position"], start["origin"]["orientation"],
                        start.get("frame") == "unity", "recorded task origin")

    def plan_stored_task(self, req):
        res = PlanStoredTaskResponse()
        res.failed_keyframe = -1
        try:
            text = self.library.fetch(req.name)
            origin = req.task_origin
            if req.use_recorded_origin:
                pose = self._recorded_origin(req.name)
                origin.position.x, origin.position.y, origin.position.z = pose.position
                (origin.orientation.x, origin.orientation.y, origin.orientation.z,
                 origin.orientation.w) = pose.orientation
        except (LibraryError, RecorderError, event_log.EventLogError) as exc:
            res.error_code.val = MoveItErrorCodes.FAILURE
            res.message = str(exc)
            return res
        robot = req.robot.strip().strip("/")
        service = f"/{robot}/{PLANNER_SERVICE}" if robot else rospy.resolve_name(self.planner_service)
        buff = io.BytesIO()
        TaskPlanningRequest(text, origin, req.planning_time).serialize(buff)
        timeout = max(self.planner_timeout, 2.0 * req.planning_time + 10.0)
        try:
            body = self.caller.call(service, TaskPlanning._md5sum, buff.getvalue(), timeout)
            planned = TaskPlanningResponse().deserialize(bytes(body))
        except ServiceCallError as exc:
            res.error_code.val = MoveItErrorCodes.COMMUNICATION_FAILURE
            res.message = f"planner {service}: {exc}"
            rospy.logwarn("plan_stored_task '%s': %s", req.name, res.message)
            return res
        for slot in TaskPlanningResponse.__slots__:
            setattr(res, slot, getattr(planned, slot))
        rospy.loginfo("plan_stored_task '%s' on %s: %s", req.name, service, planned.message or planned.error_code.val)
        return res

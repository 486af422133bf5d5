"""The recording and task library services of the bridge node (rospy). All logic is in
recorder.py and task_library.py; this module only translates messages.

Services (in the bridge node's namespace): start_recording, record_event,
finish_recording, list_tasks, get_task, save_task, delete_task, plan_stored_task.
Refusals answer success false with a message that says why; nothing raises to the caller.
"""
import io

import rospy
from lfd_msgs.msg import MoveItErrorCodes
from lfd_msgs.srv import (DeleteTask, DeleteTaskResponse, FinishRecording, FinishRecordingResponse, GetTask,
                          GetTaskResponse, ListTasks, ListTasksResponse, PlanStoredTask, PlanStoredTaskResponse,
                          RecordEvent, RecordEventResponse, SaveTask, SaveTaskResponse, StartRecording,
                          StartRecordingResponse, TaskPlanning, TaskPlanningRequest, TaskPlanningResponse)

from lfd_task_planner import mtdf

from . import event_log
from .recorder import GRAB, RELEASE, RecorderError, RecordingManager, ros_pose
from .task_library import LibraryError
from .tcpros import ServiceCallError

PLANNER_SERVICE = "compute_motion_plan_from_task"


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
        self.services = [
            rospy.Service("start_recording", StartRecording, self.start_recording),
            rospy.Service("record_event", RecordEvent, self.record_event),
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

    # -- library ---------------------------------------------------------------------------
    def list_tasks(self, _req):
        tasks = self.library.list()
        return ListTasksResponse([t.name for t in tasks], [t.keyframes for t in tasks],
                                 [t.modified for t in tasks], [r.task_name for r in self.manager.active()])

    def get_task(self, req):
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

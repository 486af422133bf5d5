"""The server-side task recorder (the thesis's MtdfRecorder and MtdfManager, thesis 5.4),
so that a thin client records a demonstration without knowing MTDF: it reports the task
origin once and then each grab and release of a scene object with the object's pose at
that moment. A grab becomes a pick keyframe; a release becomes a place keyframe whose
place pose is the object's pose relative to the task origin.

Poses are given in one world frame (a Unity scene, or the robot's base_link ...); each
pose may be in Unity's left-handed frame (X right, Y up, Z forward) and is then changed to
ROS axes first, exactly (ROS (x, y, z) = Unity (z, -x, y)). The relative pose is the same
whichever axes it is computed in, so the MTDF is always written in the ROS frame.

Errors that say so: a release of an object never grabbed (or already released), a
release of another object than the held one, a grab while holding, and completing while
an object is still held (the recording then stays open: release it, or abort).
"""
import datetime
import secrets
import threading

import yaml

from lfd_scene_sync.geometry import Pose, SceneError, make_pose
from lfd_scene_sync.unity import position_to_ros, quaternion_to_ros
from lfd_task_planner import mtdf

from . import event_log
from .task_library import LibraryError, check_name

GRAB, RELEASE = "grab", "release"


class RecorderError(ValueError):
    """The event is refused; the recording is unchanged."""


def ros_pose(position, orientation, unity_frame, field):
    """Checked Pose in ROS axes of a pose given in ROS or Unity axes."""
    try:
        pose = make_pose(position, orientation, field)
    except SceneError as exc:
        raise RecorderError(str(exc)) from None
    if unity_frame:
        pose = Pose(position_to_ros(pose.position), quaternion_to_ros(pose.orientation))
    return pose


def _ended(finished):
    return {"complete": "completed", "abort": "aborted"}.get(finished, str(finished))


def _canonical(q):
    """The quaternion with w >= 0 (the same rotation)."""
    return tuple(-c for c in q) if q[3] < 0 else tuple(q)


class Keyframe:
    __slots__ = ("type", "object", "place")

    def __init__(self, kind, obj, place=None):
        self.type, self.object, self.place = kind, obj, place


class Recording:
    def __init__(self, task_name, origin_position=(0, 0, 0), origin_orientation=(0, 0, 0, 1),
                 unity_frame=False, overwrite=False, recording_id="", time=None):
        try:
            self.task_name = check_name(task_name)
        except LibraryError as exc:
            raise RecorderError(str(exc)) from None
        self.frame = "unity" if unity_frame else "ros"
        self.origin = ros_pose(origin_position, origin_orientation, unity_frame, "task_origin")
        self.overwrite = overwrite
        self.recording_id = recording_id
        self.keyframes = []
        self.objects = []               # in the order of their first grab
        self.holding = None
        self.held_since = -1
        self.released = {}              # object -> index of its last place
        self.finished = None            # "complete" / "abort"
        self.mtdf = ""                  # the MTDF once completed
        self.events = [event_log.start_event(task_name, origin_position, origin_orientation, self.frame, time)]
        if overwrite:
            self.events[0]["overwrite"] = True

    # -- events --------------------------------------------------------------------------
    def _check_open(self):
        if self.finished:
            raise RecorderError(f"the recording of '{self.task_name}' is already {_ended(self.finished)}")

    @staticmethod
    def _object(object_id):
        if not isinstance(object_id, str) or not object_id.strip():
            raise RecorderError("object id is missing")
        return object_id.strip()

    def grab(self, object_id, position, orientation, unity_frame=None, time=None):
        """Pick keyframe; returns its index."""
        self._check_open()
        obj = self._object(object_id)
        unity = self.frame == "unity" if unity_frame is None else unity_frame
        ros_pose(position, orientation, unity, f"grab of '{obj}': pose")      # checked, logged only
        if self.holding is not None:
            again = "again, it is already held" if self.holding == obj else f"while holding '{self.holding}'"
            raise RecorderError(f"grab of '{obj}' {again} (grabbed at keyframe {self.held_since}); "
                                f"release it first")
        self.keyframes.append(Keyframe("pick", obj))
        if obj not in self.objects:
            self.objects.append(obj)
        self.holding, self.held_since = obj, len(self.keyframes) - 1
        self.events.append(event_log.object_event(GRAB, obj, position, orientation,
                                                  "unity" if unity else "ros", time))
        return self.held_since

    def release(self, object_id, position, orientation, unity_frame=None, time=None):
        """Place keyframe with the pose relative to the task origin; returns its index."""
        self._check_open()
        obj = self._object(object_id)
        unity = self.frame == "unity" if unity_frame is None else unity_frame
        pose = ros_pose(position, orientation, unity, f"release of '{obj}': pose")
        if self.holding is None:
            if obj in self.released:
                raise RecorderError(f"release of '{obj}', which is not held (it was already released at "
                                    f"keyframe {self.released[obj]})")
            raise RecorderError(f"release of '{obj}', which was never grabbed")
        if self.holding != obj:
            raise RecorderError(f"release of '{obj}' while holding '{self.holding}' "
                                f"(grabbed at keyframe {self.held_since})")
        relative = self.origin.inverse() * pose
        relative = Pose(relative.position, _canonical(relative.orientation))
        self.keyframes.append(Keyframe("place", obj, relative))
        self.holding = None
        self.released[obj] = len(self.keyframes) - 1
        self.events.append(event_log.object_event(RELEASE, obj, position, orientation,
                                                  "unity" if unity else "ros", time))
        return len(self.keyframes) - 1

    # -- end -------------------------------------------------------------------------------
    def mtdf_text(self):
        """The MTDF of what is recorded (checked with the planner's parser)."""
        if self.holding is not None:
            raise RecorderError(f"cannot complete '{self.task_name}': '{self.holding}' (grabbed at keyframe "
                                f"{self.held_since}) is still held; release it or abort the recording")
        if not self.keyframes:
            raise RecorderError(f"cannot complete '{self.task_name}': nothing was grabbed and released")
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        head = yaml.safe_dump({"version": mtdf.FORMAT_VERSION, "frame": "ros", "name": self.task_name,
                               "object_descriptors": list(self.objects)},
                              sort_keys=False, default_flow_style=False, allow_unicode=True)
        lines = [f"# Recorded by lfd_bridge {stamp}: {len(self.keyframes)} keyframes; place poses relative "
                 f"to the task origin, ROS frame", head.rstrip("\n"), "keyframes:"]
        for kf in self.keyframes:
            entry = {"type": kf.type, "object_descriptor": kf.object}
            if kf.place is not None:
                # nanometre / 1e-9 rounding: exact for any purpose, and readable
                entry["place_pose"] = {"position": [round(float(v), 9) + 0.0 for v in kf.place.position],
                                       "orientation": [round(float(v), 9) + 0.0 for v in kf.place.orientation]}
            lines.append("- " + yaml.safe_dump(entry, sort_keys=False, default_flow_style=True,
                                               width=10 ** 6).strip())
        text = "\n".join(lines) + "\n"
        try:
            mtdf.parse(text)
        except mtdf.MtdfError as exc:       # would be a recorder bug; never write such a file
            raise RecorderError(f"the recorded task is not valid MTDF: {exc}") from None
        return text

    def complete(self, time=None):
        text = self.mtdf_text()
        self.finished = "complete"
        e = {"event": "complete"}
        if time is not None:
            e["time"] = round(float(time), 6)
        self.events.append(e)
        return text

    def abort(self):
        self.finished = "abort"
        self.events.append({"event": "abort"})

    def event_log_text(self):
        return "".join(event_log.dumps_event(e) + "\n" for e in self.events)

    def summary(self):
        return f"'{self.task_name}': {len(self.keyframes)} keyframes" + \
            (f", holding '{self.holding}'" if self.holding else "")


def replay(text, task_name=None):
    """(Recording, MTDF text) of an event log; EventLogError names the failing line."""
    events = event_log.parse(text)
    if not events:
        raise event_log.EventLogError("the log holds no events")
    line, first = events[0]
    if first["event"] != "start":
        raise event_log.EventLogError(f"line {line}: the log must begin with a start event, got {first['event']}")
    try:
        rec = Recording(task_name or first["task_name"], first["origin"]["position"],
                        first["origin"]["orientation"], first.get("frame", "ros") == "unity",
                        first.get("overwrite", False), time=first.get("time"))
    except RecorderError as exc:
        raise event_log.EventLogError(f"line {line}: {exc}") from None
    for line, e in events[1:]:
        kind = e["event"]
        try:
            if rec.finished:
                raise RecorderError(f"{kind} after the recording was {_ended(rec.finished)}")
            if kind == "start":
                raise RecorderError("a second start event")
            if kind in (GRAB, RELEASE):
                unity = e["frame"] == "unity" if "frame" in e else None
                getattr(rec, kind)(e["object"], e["position"], e["orientation"], unity, e.get("time"))
            elif kind == "complete":
                rec.mtdf_text()             # raises when something is still held
                rec.finished = "complete"
            else:
                rec.abort()
        except RecorderError as exc:
            raise event_log.EventLogError(f"line {line}: {exc}") from None
    if rec.finished == "abort":
        raise event_log.EventLogError(f"line {line}: the recording was aborted; no task")
    try:
        return rec, rec.mtdf_text()
    except RecorderError as exc:
        raise event_log.EventLogError(f"end of the log: {exc}") from None


class RecordingManager:
    """The recordings in progress (by id) and the task library they complete into.
    Thread-safe (the ROS services run concurrently).

    Each start is a recording of its own, whatever its task name: two recorders (two
    browser tabs, two headsets) recording a task of the same name each keep theirs and
    each completes into the library with its own keyframes (the later completion replaces
    the earlier file when overwrite is set). At most `max_recordings` are open at once
    (a start beyond that discards the oldest), and the last `max_recordings` completed or
    aborted ones are remembered for `view` (a page reloaded after Plan)."""

    def __init__(self, library, max_recordings=16, clock=None):
        import time as _time
        self.library = library
        self.max_recordings = max_recordings
        self.clock = clock or _time.time
        self._active = {}               # id -> Recording, in start order
        self._ended = {}                # id -> Recording, completed or aborted, oldest first
        self._lock = threading.Lock()

    def start(self, task_name, position, orientation, unity_frame=False, overwrite=False):
        """(recording id, message)."""
        with self._lock:
            rec = Recording(task_name, position, orientation, unity_frame, overwrite, time=self.clock())
            if not overwrite and self.library.exists(rec.task_name):
                raise RecorderError(f"a task named '{rec.task_name}' is already in the library "
                                    f"(set overwrite to replace it)")
            notes = []
            same = [rid for rid, other in self._active.items() if other.task_name == rec.task_name]
            if same:
                notes.append(f"{len(same)} other recording{'s' if len(same) > 1 else ''} of '{rec.task_name}' "
                             f"in progress ({', '.join(same)}), each kept apart")
            while len(self._active) >= self.max_recordings:
                rid = next(iter(self._active))
                old = self._active.pop(rid)
                old.abort()
                self._remember(old)
                notes.append(f"the oldest recording {rid} ({old.summary()}) was discarded "
                             f"(at most {self.max_recordings} at once)")
            rid = secrets.token_hex(4)
            while rid in self._active or rid in self._ended:
                rid = secrets.token_hex(4)
            rec.recording_id = rid
            self._active[rid] = rec
        text = f"recording {rid} of '{rec.task_name}' started ({rec.frame} frame)"
        return rid, "; ".join([text] + notes)

    def _remember(self, rec):
        self._ended[rec.recording_id] = rec
        while len(self._ended) > self.max_recordings:
            del self._ended[next(iter(self._ended))]

    def _get(self, recording_id):
        if recording_id:
            rec = self._active.get(recording_id)
            if rec is None:
                ended = self._ended.get(recording_id)
                if ended is not None:
                    raise RecorderError(f"no recording {recording_id} in progress (it was "
                                        f"{_ended(ended.finished)}: {ended.summary()})")
                raise RecorderError(f"no recording {recording_id} in progress")
            return rec
        if not self._active:
            raise RecorderError("no recording in progress (call start_recording first)")
        if len(self._active) > 1:
            raise RecorderError(f"{len(self._active)} recordings are in progress "
                                f"({', '.join(self._active)}); give the recording_id")
        return next(iter(self._active.values()))

    def event(self, recording_id, kind, object_id, position, orientation, unity_frame=None):
        """(keyframe index, keyframe count, message)."""
        with self._lock:
            rec = self._get(recording_id)
            if kind == GRAB:
                i = rec.grab(object_id, position, orientation, unity_frame, self.clock())
            elif kind == RELEASE:
                i = rec.release(object_id, position, orientation, unity_frame, self.clock())
            else:
                raise RecorderError(f"unknown event {kind!r} (grab or release)")
            kf = rec.keyframes[i]
            return i, len(rec.keyframes), f"keyframe {i}: {kf.type} '{kf.object}'"

    def finish(self, recording_id, abort=False):
        """(Recording, MTDF text or "", path or "", message)."""
        with self._lock:
            rec = self._get(recording_id)
            if abort:
                rec.abort()
                del self._active[rec.recording_id]
                self._remember(rec)
                return rec, "", "", f"recording {rec.recording_id} of '{rec.task_name}' aborted"
            text = rec.mtdf_text()
            rec.complete(self.clock())
            try:
                path = self.library.save(rec.task_name, text, rec.event_log_text(), overwrite=rec.overwrite)
            except (LibraryError, OSError) as exc:
                rec.finished = None
                rec.events.pop()
                raise RecorderError(f"cannot store '{rec.task_name}': {exc}") from None
            del self._active[rec.recording_id]
            rec.mtdf = text
            self._remember(rec)
        return rec, text, path, f"'{rec.task_name}' recorded: {len(rec.keyframes)} keyframes, written to {path}"

    def view(self, recording_id):
        """A copy of what recording `recording_id` holds, in progress or recently ended:
        dict with id, task_name, frame, origin (Pose, ROS axes), state ("open",
        "complete", "abort"), holding, keyframes [(type, object, place Pose or None)],
        events (the event log's dicts) and mtdf (the completed MTDF, or "")."""
        with self._lock:
            rec = self._active.get(recording_id) or self._ended.get(recording_id)
            if rec is None:
                raise RecorderError(f"no recording {recording_id!r} in progress or recently ended "
                                    f"(the last {self.max_recordings} are kept)")
            return {"id": rec.recording_id, "task_name": rec.task_name, "frame": rec.frame, "origin": rec.origin,
                    "state": rec.finished or "open", "holding": rec.holding,
                    "keyframes": [(k.type, k.object, k.place) for k in rec.keyframes],
                    "events": [dict(e) for e in rec.events], "mtdf": rec.mtdf}

    def active(self):
        with self._lock:
            return list(self._active.values())

"""The server-side task recorder (the thesis's MtdfRecorder and MtdfManager, thesis 5.4),
so that a thin client records a demonstration without knowing MTDF: it reports the task
origin once and then each grab and release of a scene object with the object's pose at
that moment. A grab becomes a pick keyframe; a release becomes a place keyframe whose
place pose is the object's pose relative to the task origin.

MTDF version 2 (issue 25.5), only when a recording uses it (a recording of grabs and
releases alone is the version 1 file it always was):

- path events: while an object is held, the poses it passes through (in one or several
  events, each pose with its time, or a speed), thinned to a tolerance (path_thinning:
  Douglas-Peucker along the path, position and orientation; default 1 mm and 0.01 rad), so
  a drawing keeps its corners. The path events between a grab and its release become one
  `trajectory` keyframe between the pick and the place, with `times` from the poses' time
  stamps (from the path's first pose), or the `speed` given.
- rule descriptors: an object may be named by a rule (type, colour, size, region, nearest
  to / farthest from a point; lfd_task_planner.mtdf's rule keys) instead of its id; the task
  then finds it by what it is. The object's keyframes use the rule's name.

Limits (each refusal names the event's index in the event log, and changes nothing):
MAX_EVENT_PATH_POSES poses in one path event, MAX_PATH_POSES received for one trajectory
keyframe and MAX_RECORDING_PATH_POSES in a whole recording (before thinning), and, after
thinning, MAX_KEPT_POSES in one keyframe (the MTDF reader's limit) and
MAX_RECORDING_KEPT_POSES in the recording (what the reader's node limit leaves room for).

Poses are given in one world frame (a Unity scene, or the robot's base_link ...); each
pose may be in Unity's left-handed frame (X right, Y up, Z forward) and is then changed to
ROS axes first, exactly (ROS (x, y, z) = Unity (z, -x, y)). The relative pose is the same
whichever axes it is computed in, so the MTDF is always written in the ROS frame.

Errors that say so: a release of an object never grabbed (or already released), a
release of another object than the held one, a grab while holding, and completing while
an object is still held (the recording then stays open: release it, or abort).
"""
import datetime
import math
import re
import secrets
import threading

import numpy as np
import yaml

from lfd_scene_sync.geometry import Pose, SceneError, make_pose
from lfd_scene_sync.unity import position_to_ros, quaternion_to_ros
from lfd_task_planner import mtdf

from . import event_log, path_thinning
from .task_library import LibraryError, check_name

GRAB, RELEASE, PATH, RULE = "grab", "release", "path", "rule"

MAX_EVENT_PATH_POSES = 1000          # poses in one path event
MAX_PATH_POSES = 20000               # poses received for one trajectory keyframe (before thinning)
MAX_RECORDING_PATH_POSES = 50000     # poses received in one recording (before thinning)
MAX_KEPT_POSES = mtdf.MAX_TRAJECTORY_POSES      # poses of one trajectory keyframe after thinning
MAX_RECORDING_KEPT_POSES = 1200      # poses of all trajectory keyframes of a recording after thinning
MAX_RULES = 100                      # rule descriptors in a recording
DEFAULT_POSITION_TOLERANCE = 0.001   # m: thinning
DEFAULT_ROTATION_TOLERANCE = 0.01    # rad: thinning
TIME_RESOLUTION = 1e-6               # s: a path's times are written to the microsecond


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


def _round(values):
    # nanometre / 1e-9 rounding: exact for any purpose, and readable
    return [round(float(v), 9) + 0.0 for v in values]


def _finite(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class Keyframe:
    """One recorded keyframe. A trajectory keyframe keeps the poses received (relative to
    the task origin, ROS axes) with their times, and the thinned path made of them."""
    __slots__ = ("type", "object", "place", "raw", "stamps", "speed", "tolerances", "poses", "times")

    def __init__(self, kind, obj, place=None):
        self.type, self.object, self.place = kind, obj, place
        self.raw, self.stamps = [], []          # trajectory: received Poses; each one's time (s) or None
        self.speed = None                       # trajectory: m/s, the last one given (then no times)
        self.tolerances = (None, None)          # trajectory: the finest (m, rad) given for the thinning
        self.poses, self.times = [], None       # trajectory: the thinned path and its times (s from the first)

    def copy(self):
        k = Keyframe(self.type, self.object, self.place)
        k.raw, k.stamps, k.speed, k.tolerances = list(self.raw), list(self.stamps), self.speed, self.tolerances
        k.poses, k.times = list(self.poses), None if self.times is None else list(self.times)
        return k

    @property
    def tolerance(self):
        """(m, rad) the path is thinned to."""
        p, r = self.tolerances
        return (DEFAULT_POSITION_TOLERANCE if p is None else p, DEFAULT_ROTATION_TOLERANCE if r is None else r)


def relative_times(stamps):
    """A path's times from its first pose, to the microsecond (None when a pose has none)."""
    if not stamps or any(t is None for t in stamps):
        return None
    return [round(t - stamps[0], 6) + 0.0 for t in stamps]


def thinned(raw, times, tolerance):
    """(kept Poses, their times or None) of a path."""
    positions = np.array([p.position for p in raw], float)
    quats = np.array([p.orientation for p in raw], float)
    kept = path_thinning.thin(positions, quats, *tolerance)
    return [raw[i] for i in kept], (None if times is None else [times[i] for i in kept])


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
        self.rules = {}                 # object -> (descriptor name, rule mapping in ROS axes)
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

    def _rule_named(self, name, other_than=None):
        """The object whose rule has this descriptor name (other than `other_than`), or None."""
        return next((o for o, (n, _) in self.rules.items() if n == name and o != other_than), None)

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
        named = self._rule_named(obj, other_than=obj)
        if named is not None:
            raise RecorderError(f"grab of '{obj}': '{obj}' is the name of the rule that finds '{named}'; "
                                f"give that rule another name first")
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

    def path_poses(self):
        """(poses received, poses kept after thinning) of all trajectory keyframes."""
        paths = [k for k in self.keyframes if k.type == "trajectory"]
        return sum(len(k.raw) for k in paths), sum(len(k.poses) for k in paths)

    def path(self, object_id, poses, times=None, speed=None, tolerance=None, unity_frame=None, time=None):
        """Poses of the held object while it moves, in the world frame of the origin as for
        grab and release: `poses` [(position, orientation)], `times` one per pose (s, any
        clock, increasing along the path) or None, `speed` (m/s along the path; None or 0:
        the times), `tolerance` (m, rad) of the thinning (None or 0 for either: the default;
        a path is thinned to the finest it was given). The path events of one holding make
        one trajectory keyframe after the pick, with the last speed given, else the times
        (then every pose needs one); returns its index. Refused as a whole, naming this
        event's index in the event log."""
        self._check_open()
        obj = self._object(object_id)
        where = f"path event {len(self.events)} ('{obj}')"
        unity = self.frame == "unity" if unity_frame is None else unity_frame
        if self.holding is None:
            raise RecorderError(f"{where}: '{obj}' is not held; a path is recorded between a grab and its release")
        if self.holding != obj:
            raise RecorderError(f"{where}: '{obj}' is not the held object ('{self.holding}', grabbed at "
                                f"keyframe {self.held_since})")
        if not isinstance(poses, (list, tuple)) or not poses:
            raise RecorderError(f"{where}: no poses")
        if len(poses) > MAX_EVENT_PATH_POSES:
            raise RecorderError(f"{where}: {len(poses):,} poses; one path event carries at most "
                                f"{MAX_EVENT_PATH_POSES:,} (send the path in several events)")
        last = self.keyframes[-1]
        kf = last if last.type == "trajectory" and last.object == obj else None
        if kf is None and len(poses) < 2:
            raise RecorderError(f"{where}: a path starts with at least 2 poses, got 1")
        checked = []
        for k, pose in enumerate(poses):
            try:
                position, orientation = pose
            except (TypeError, ValueError):
                raise RecorderError(f"{where}: pose {k} must be (position, orientation)") from None
            checked.append(ros_pose(position, orientation, unity, f"{where}: pose {k}"))
        if speed is not None and speed != 0:
            if not _finite(speed) or not 0 < speed <= mtdf.MAX_TRAJECTORY_SPEED:
                raise RecorderError(f"{where}: speed {speed!r} m/s; must be more than 0 and at most "
                                    f"{mtdf.MAX_TRAJECTORY_SPEED:g} (0: the times)")
            speed = float(speed)
        else:
            speed = None
        prior = kf.stamps if kf is not None else []
        stamps = [None] * len(poses)
        if times is not None and len(times):
            if len(times) != len(poses):
                raise RecorderError(f"{where}: {len(times)} times for {len(poses)} poses (one per pose, or none)")
            bad = next((k for k, t in enumerate(times) if not _finite(t)), None)
            if bad is not None:
                raise RecorderError(f"{where}: time {bad} is {times[bad]!r}, not a number of seconds")
            t0 = next((t for t in prior if t is not None), float(times[0]))
            before = next((t for t in reversed(prior) if t is not None), None)
            previous = None if before is None else round(before - t0, 6)
            for k, t in enumerate(times):
                rel = round(float(t) - t0, 6)
                if previous is not None and rel <= previous:
                    after = f"time {k - 1}" if k else "the path's previous time"
                    raise RecorderError(f"{where}: time {k} ({float(t)!r} s) is not after {after}; a path's "
                                        f"times increase by at least {TIME_RESOLUTION:g} s")
                previous = rel
            stamps = [float(t) for t in times]
        stamps = prior + stamps
        path_speed = speed if speed is not None else kf.speed if kf is not None else None
        rel_times = relative_times(stamps)
        if path_speed is None and rel_times is None:
            raise RecorderError(f"{where}: the path has neither a time for every pose nor a speed; a trajectory "
                                f"keyframe needs one of them")
        tolerances = list(kf.tolerances) if kf is not None else [None, None]
        for j, value in enumerate((None, None) if tolerance is None else tuple(tolerance)):
            if value is None or value == 0:
                continue
            if not _finite(value) or value < 0:
                raise RecorderError(f"{where}: {('position', 'rotation')[j]} tolerance {value!r} "
                                    f"{('m', 'rad')[j]}; must be positive (0: the default)")
            tolerances[j] = float(value) if tolerances[j] is None else min(tolerances[j], float(value))
        inv = self.origin.inverse()
        raw = (kf.raw if kf is not None else []) + [inv * pose for pose in checked]
        received, kept_all = self.path_poses()
        if len(raw) > MAX_PATH_POSES:
            raise RecorderError(f"{where}: the path of '{obj}' would have {len(raw):,} poses; one trajectory "
                                f"keyframe takes at most {MAX_PATH_POSES:,} before thinning (release it and record "
                                f"the rest as another path)")
        if received + len(poses) > MAX_RECORDING_PATH_POSES:
            raise RecorderError(f"{where}: the recording would have {received + len(poses):,} path poses; a "
                                f"recording takes at most {MAX_RECORDING_PATH_POSES:,} before thinning")
        candidate = Keyframe("trajectory", obj)
        candidate.raw, candidate.stamps, candidate.speed = raw, stamps, path_speed
        candidate.tolerances = tuple(tolerances)
        candidate.poses, candidate.times = thinned(raw, None if path_speed is not None else rel_times,
                                                   candidate.tolerance)
        tp, tr = candidate.tolerance
        if len(candidate.poses) > MAX_KEPT_POSES:
            raise RecorderError(f"{where}: the path of '{obj}' keeps {len(candidate.poses):,} poses after thinning "
                                f"to {tp * 1000:g} mm / {tr:g} rad; one trajectory keyframe holds at most "
                                f"{MAX_KEPT_POSES:,} (a coarser tolerance, or release it and record the rest as "
                                f"another path)")
        kept = kept_all - (len(kf.poses) if kf is not None else 0) + len(candidate.poses)
        if kept > MAX_RECORDING_KEPT_POSES:
            raise RecorderError(f"{where}: the recording's paths would keep {kept:,} poses after thinning; a "
                                f"recording holds at most {MAX_RECORDING_KEPT_POSES:,}")
        # accepted; nothing above changed the recording
        if kf is None:
            self.keyframes.append(candidate)
        else:
            self.keyframes[-1] = candidate
        self.events.append(event_log.path_event(obj, poses, times, speed, tolerance, "unity" if unity else "ros",
                                                time))
        return len(self.keyframes) - 1

    def describe(self, object_id, rule, name=None, unity_frame=None, time=None):
        """Name `object_id` by a rule (a mapping of lfd_task_planner.mtdf's rule keys: type,
        color, size, region, nearest_to / farthest_from with rank; points and regions relative
        to the task origin, in the recording's axes unless unity_frame says) instead of its
        id; `name` is the descriptor's name in the MTDF (default: the object id). An empty
        rule names the object by its id again. Before or after its grab; a later rule for the
        same object replaces the earlier one. Returns (name, the rule in ROS axes, or {})."""
        self._check_open()
        obj = self._object(object_id)
        where = f"rule event {len(self.events)} ('{obj}')"
        unity = self.frame == "unity" if unity_frame is None else unity_frame
        if rule is None:
            rule = {}
        if not isinstance(rule, dict):
            raise RecorderError(f"{where}: a rule is a mapping ({', '.join(mtdf.RULE_KEYS)}), got {rule!r}")
        name = obj if name is None or (isinstance(name, str) and not name.strip()) else name
        if not isinstance(name, str):
            raise RecorderError(f"{where}: the descriptor name must be text, got {name!r}")
        name = name.strip()
        if not rule:
            self.rules.pop(obj, None)
            self.events.append(event_log.rule_event(obj, {}, None, time))
            return obj, {}
        if len(name) > mtdf.MAX_NAME_CHARS:
            raise RecorderError(f"{where}: the name has {len(name):,} characters; at most {mtdf.MAX_NAME_CHARS}")
        if obj not in self.rules and len(self.rules) >= MAX_RULES:
            raise RecorderError(f"{where}: a recording holds at most {MAX_RULES} rule descriptors")
        other = self._rule_named(name, other_than=obj)
        if other is not None:
            raise RecorderError(f"{where}: the name '{name}' is already the rule that finds '{other}'")
        if name != obj and name in self.objects:
            raise RecorderError(f"{where}: the name '{name}' is the id of a recorded object; choose another")
        ros_rule = canonical_rule(rule, name, unity, where)
        self.rules[obj] = (name, ros_rule)
        self.events.append(event_log.rule_event(obj, ros_rule, None if name == obj else name, time))
        return name, ros_rule

    def descriptor(self, obj):
        """The name the MTDF gives an object: its rule's, else its id."""
        return self.rules[obj][0] if obj in self.rules else obj

    def uses_version_2(self):
        return any(k.type not in mtdf.V1_KINDS for k in self.keyframes) or \
            any(o in self.rules for o in self.objects)

    # -- end -------------------------------------------------------------------------------
    def mtdf_text(self, time=None):
        """The MTDF of what is recorded (checked with the planner's parser); version 2 only
        when it holds a path or a rule. Its comment says when (`time`, seconds since the
        epoch, the completion's; default now)."""
        if self.holding is not None:
            raise RecorderError(f"cannot complete '{self.task_name}': '{self.holding}' (grabbed at keyframe "
                                f"{self.held_since}) is still held; release it or abort the recording")
        if not self.keyframes:
            raise RecorderError(f"cannot complete '{self.task_name}': nothing was grabbed and released")
        when = datetime.datetime.now(datetime.timezone.utc) if time is None else \
            datetime.datetime.fromtimestamp(float(time), datetime.timezone.utc)
        stamp = when.strftime("%Y-%m-%dT%H:%M:%SZ")
        v2 = self.uses_version_2()
        descriptors = [{"name": self.rules[o][0], "rule": self.rules[o][1]} if o in self.rules else o
                       for o in self.objects]
        head = yaml.safe_dump({"version": 2 if v2 else mtdf.FORMAT_VERSION, "frame": "ros", "name": self.task_name,
                               "object_descriptors": descriptors},
                              sort_keys=False, default_flow_style=False, allow_unicode=True)
        what = "place and path poses" if v2 else "place poses"
        lines = [f"# Recorded by lfd_bridge {stamp}: {len(self.keyframes)} keyframes; {what} relative "
                 f"to the task origin, ROS frame", head.rstrip("\n"), "keyframes:"]
        flow = dict(sort_keys=False, default_flow_style=True, width=10 ** 9, allow_unicode=True)
        for kf in self.keyframes:
            entry = {"type": kf.type, "object_descriptor": self.descriptor(kf.object)}
            if kf.type == "trajectory":
                lines.append("- " + yaml.safe_dump(entry, sort_keys=False, default_flow_style=False,
                                                   allow_unicode=True).strip().replace("\n", "\n  "))
                lines.append("  poses:")
                for pose in kf.poses:
                    lines.append("  - " + yaml.safe_dump({"position": _round(pose.position),
                                                          "orientation": _round(_canonical(pose.orientation))},
                                                         **flow).strip())
                if kf.speed is not None:
                    lines.append("  speed: " + yaml.safe_dump(kf.speed, **flow).strip().removesuffix("\n..."))
                else:
                    lines.append("  times: " + yaml.safe_dump([float(t) for t in kf.times], **flow).strip())
                continue
            if kf.place is not None:
                entry["place_pose"] = {"position": _round(kf.place.position),
                                       "orientation": _round(kf.place.orientation)}
            lines.append("- " + yaml.safe_dump(entry, sort_keys=False, default_flow_style=True,
                                               width=10 ** 6).strip())
        text = "\n".join(lines) + "\n"
        try:
            mtdf.parse(text)
        except mtdf.MtdfError as exc:       # would be a recorder bug; never write such a file
            raise RecorderError(f"the recorded task is not valid MTDF: {exc}") from None
        return text

    def complete(self, time=None):
        text = self.mtdf_text(time)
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


def canonical_rule(rule, name, unity, where):
    """The rule as the MTDF writes it (ROS axes, sizes sorted, rank only with an order),
    checked by the planner's reader; RecorderError naming `where` and the field."""
    probe = {"version": 2, "frame": "unity" if unity else "ros", "name": "rule check",
             "object_descriptors": [{"name": name, "rule": rule}],
             "keyframes": [{"type": "pick", "object_descriptor": name},
                           {"type": "place", "object_descriptor": name,
                            "place_pose": {"position": [0.0, 0.0, 0.0], "orientation": [0.0, 0.0, 0.0, 1.0]}}]}
    try:
        text = yaml.safe_dump(probe, sort_keys=False)
    except yaml.YAMLError as exc:
        raise RecorderError(f"{where}: the rule is not plain data ({exc})") from None
    try:
        task = mtdf.parse(text)
    except mtdf.MtdfError as exc:
        problems = "; ".join(re.sub(r"^task \(line \d+\): ", "", p.text).replace("object_descriptors[0].", "")
                             for p in exc.errors[:5])
        raise RecorderError(f"{where}: {problems}") from None
    written = yaml.safe_load(mtdf.dump(task))["object_descriptors"][0]
    return written["rule"]


def replay(text, task_name=None):
    """(Recording, MTDF text) of an event log; EventLogError names the failing line. The MTDF
    is the one the recording gave (its comment's time is the complete event's)."""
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
    completed = None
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
            elif kind == PATH:
                unity = e["frame"] == "unity" if "frame" in e else None
                tol = e.get("tolerance", {})
                rec.path(e["object"], [(p[:3], p[3:]) for p in e["poses"]], e.get("times"), e.get("speed"),
                         (tol.get("position"), tol.get("rotation")), unity, e.get("time"))
            elif kind == RULE:
                rec.describe(e["object"], e["rule"], e.get("name"), False, e.get("time"))
            elif kind == "complete":
                completed = e.get("time")
                rec.mtdf_text(completed)    # raises when something is still held
                rec.finished = "complete"
            else:
                rec.abort()
        except RecorderError as exc:
            raise event_log.EventLogError(f"line {line}: {exc}") from None
    if rec.finished == "abort":
        raise event_log.EventLogError(f"line {line}: the recording was aborted; no task")
    try:
        return rec, rec.mtdf_text(completed)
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

    def path(self, recording_id, object_id, poses, times=None, speed=None, tolerance=None, unity_frame=None):
        """(keyframe index, keyframe count, poses received, poses kept, message) of a path event."""
        with self._lock:
            rec = self._get(recording_id)
            i = rec.path(object_id, poses, times, speed, tolerance, unity_frame, self.clock())
            kf = rec.keyframes[i]
            timing = f"{kf.speed:g} m/s" if kf.speed is not None else f"{kf.times[-1]:.3f} s"
            return i, len(rec.keyframes), len(kf.raw), len(kf.poses), \
                (f"keyframe {i}: trajectory '{kf.object}': {len(kf.raw)} poses received, {len(kf.poses)} kept "
                 f"(within {kf.tolerance[0] * 1000:g} mm, {kf.tolerance[1]:g} rad), {timing}")

    def describe(self, recording_id, object_id, rule, name=None, unity_frame=None):
        """(descriptor name, rule in ROS axes or {}, message) of a rule event."""
        with self._lock:
            rec = self._get(recording_id)
            name, written = rec.describe(object_id, rule, name, unity_frame, self.clock())
            obj = object_id.strip()
            if not written:
                return name, written, f"'{obj}' is named by its id"
            later = "" if obj in rec.objects else " (it applies once the object is grabbed)"
            shown = ", ".join(f"{k} {v}" for k, v in written.items())
            return name, written, f"'{obj}' is found by the rule '{name}': {shown}{later}"

    def finish(self, recording_id, abort=False):
        """(Recording, MTDF text or "", path or "", message)."""
        with self._lock:
            rec = self._get(recording_id)
            if abort:
                rec.abort()
                del self._active[rec.recording_id]
                self._remember(rec)
                return rec, "", "", f"recording {rec.recording_id} of '{rec.task_name}' aborted"
            now = self.clock()
            text = rec.mtdf_text(now)
            rec.complete(now)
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
        recorded (copies of the Keyframes, with their paths), rules (object -> (name, rule)),
        events (the event log's dicts) and mtdf (the completed MTDF, or "")."""
        with self._lock:
            rec = self._active.get(recording_id) or self._ended.get(recording_id)
            if rec is None:
                raise RecorderError(f"no recording {recording_id!r} in progress or recently ended "
                                    f"(the last {self.max_recordings} are kept)")
            return {"id": rec.recording_id, "task_name": rec.task_name, "frame": rec.frame, "origin": rec.origin,
                    "state": rec.finished or "open", "holding": rec.holding,
                    "keyframes": [(k.type, k.object, k.place) for k in rec.keyframes],
                    "recorded": [k.copy() for k in rec.keyframes], "rules": dict(rec.rules),
                    "events": [dict(e) for e in rec.events], "mtdf": rec.mtdf}

    def active(self):
        with self._lock:
            return list(self._active.values())

"""The recorder's event log: one JSON object per line (JSON Lines), in the order the
events happened. Blank lines and lines starting with # are ignored.

    {"event": "start", "task_name": "stack", "frame": "unity",
     "origin": {"position": [x, y, z], "orientation": [x, y, z, w]}}
    {"event": "grab", "object": "blue_box", "position": [x, y, z], "orientation": [x, y, z, w]}
    {"event": "release", "object": "blue_box", "position": [...], "orientation": [...]}
    {"event": "complete"}

and, in recordings of MTDF version 2 features (issue 25.5):

    {"event": "rule", "object": "blue_box", "name": "blue_part", "rule": {"type": "box", "color": "blue"}}
    {"event": "path", "object": "marker", "poses": [[x, y, z, qx, qy, qz, qw], ...],
     "times": [t0, t1, ...], "speed": 0.05, "tolerance": {"position": 0.001, "rotation": 0.01}}

- `start` comes first, once. `frame` is "ros" (default) or "unity" (Unity's left-handed
  X right, Y up, Z forward); it applies to the origin and is the default of later events.
- `grab` / `release`: the object id and its pose at that moment in the world frame of the
  origin; an event may carry its own "frame".
- `path`: poses of the held object while it moves (world frame, as grab / release; each
  [x, y, z, qx, qy, qz, qw]) as they were received, before thinning; optional "times" (one
  per pose, s), "speed" (m/s) and "tolerance" (the thinning's, m and rad) as given.
- `rule`: the object is named by a rule (lfd_task_planner.mtdf's rule keys, in ROS axes
  relative to the task origin); "name" the descriptor's name when it is not the object id;
  an empty rule names the object by its id again.
- `complete` or `abort` ends the log (without either, the end of the file completes it).
- Every line may carry "time" (seconds since the epoch, informative only); other keys are
  errors, so a typo does not pass silently.
"""
import json

FRAMES = ("ros", "unity")
_KEYS = {
    "start": {"event", "task_name", "frame", "origin", "time", "overwrite"},
    "grab": {"event", "object", "position", "orientation", "frame", "time"},
    "release": {"event", "object", "position", "orientation", "frame", "time"},
    "path": {"event", "object", "poses", "times", "speed", "tolerance", "frame", "time"},
    "rule": {"event", "object", "name", "rule", "time"},
    "complete": {"event", "time"},
    "abort": {"event", "time"},
}


class EventLogError(ValueError):
    """A line of the log is not a valid event; the text names the line."""


def dumps_event(event):
    return json.dumps(event, separators=(", ", ": "))


def start_event(task_name, position, orientation, frame, time=None):
    e = {"event": "start", "task_name": task_name, "frame": frame,
         "origin": {"position": [float(v) for v in position], "orientation": [float(v) for v in orientation]}}
    if time is not None:
        e["time"] = round(float(time), 6)
    return e


def object_event(kind, object_id, position, orientation, frame, time=None):
    e = {"event": kind, "object": object_id, "position": [float(v) for v in position],
         "orientation": [float(v) for v in orientation], "frame": frame}
    if time is not None:
        e["time"] = round(float(time), 6)
    return e


def path_event(object_id, poses, times, speed, tolerance, frame, time=None):
    """A path event as received: poses [(position, orientation)], times or None, speed or
    None, tolerance (m, rad) or None (either may be None / 0: the default)."""
    e = {"event": "path", "object": object_id,
         "poses": [[float(v) for v in p] + [float(v) for v in q] for p, q in poses]}
    if times is not None and len(times):
        e["times"] = [float(t) for t in times]
    if speed:
        e["speed"] = float(speed)
    if tolerance is not None:
        given = {k: float(v) for k, v in zip(("position", "rotation"), tolerance) if v}
        if given:
            e["tolerance"] = given
    e["frame"] = frame
    if time is not None:
        e["time"] = round(float(time), 6)
    return e


def rule_event(object_id, rule, name=None, time=None):
    e = {"event": "rule", "object": object_id}
    if name is not None:
        e["name"] = name
    e["rule"] = rule
    if time is not None:
        e["time"] = round(float(time), 6)
    return e


def _numbers(value, n, what, line):
    if not isinstance(value, list) or len(value) != n or \
            not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise EventLogError(f"line {line}: {what} must be a list of {n} numbers, got {value!r}")
    return [float(v) for v in value]


def parse_line(text, line):
    """The event of one line (a dict with checked fields), or None for blank / comment."""
    s = text.strip()
    if not s or s.startswith("#"):
        return None
    try:
        event = json.loads(s)
    except ValueError as exc:
        raise EventLogError(f"line {line}: not JSON ({exc})") from None
    if not isinstance(event, dict):
        raise EventLogError(f"line {line}: an event must be a JSON object")
    kind = event.get("event")
    if kind not in _KEYS:
        raise EventLogError(f"line {line}: unknown event {kind!r} (start, grab, release, path, rule, complete, "
                            f"abort)")
    extra = sorted(set(event) - _KEYS[kind])
    if extra:
        raise EventLogError(f"line {line}: unknown key(s) {', '.join(extra)} for a {kind} event")
    if "frame" in event and event["frame"] not in FRAMES:
        raise EventLogError(f"line {line}: frame must be 'ros' or 'unity', got {event['frame']!r}")
    if kind == "start":
        if not isinstance(event.get("task_name"), str) or not event["task_name"]:
            raise EventLogError(f"line {line}: start needs task_name (a string)")
        origin = event.get("origin", {"position": [0, 0, 0], "orientation": [0, 0, 0, 1]})
        if not isinstance(origin, dict) or set(origin) - {"position", "orientation"}:
            raise EventLogError(f"line {line}: origin must be {{position: [x, y, z], orientation: [x, y, z, w]}}")
        event["origin"] = {"position": _numbers(origin.get("position"), 3, "origin.position", line),
                           "orientation": _numbers(origin.get("orientation"), 4, "origin.orientation", line)}
    elif kind in ("grab", "release"):
        if not isinstance(event.get("object"), str) or not event["object"].strip():
            raise EventLogError(f"line {line}: {kind} needs object (the object id)")
        event["position"] = _numbers(event.get("position"), 3, "position", line)
        event["orientation"] = _numbers(event.get("orientation"), 4, "orientation", line)
    elif kind == "path":
        if not isinstance(event.get("object"), str) or not event["object"].strip():
            raise EventLogError(f"line {line}: path needs object (the object id)")
        poses = event.get("poses")
        if not isinstance(poses, list) or not poses:
            raise EventLogError(f"line {line}: path needs poses, a list of [x, y, z, qx, qy, qz, qw]")
        event["poses"] = [_numbers(p, 7, f"poses[{k}]", line) for k, p in enumerate(poses)]
        if "times" in event:
            times = event["times"]
            if not isinstance(times, list):
                raise EventLogError(f"line {line}: times must be a list of numbers (s), got {times!r}")
            event["times"] = _numbers(times, len(times), "times", line)
        if "speed" in event:
            event["speed"] = _numbers([event["speed"]], 1, "speed", line)[0]
        if "tolerance" in event:
            tol = event["tolerance"]
            if not isinstance(tol, dict) or set(tol) - {"position", "rotation"}:
                raise EventLogError(f"line {line}: tolerance must be {{position: m, rotation: rad}}, got {tol!r}")
            event["tolerance"] = {k: _numbers([v], 1, f"tolerance.{k}", line)[0] for k, v in tol.items()}
    elif kind == "rule":
        if not isinstance(event.get("object"), str) or not event["object"].strip():
            raise EventLogError(f"line {line}: rule needs object (the object id)")
        if not isinstance(event.get("rule"), dict):
            raise EventLogError(f"line {line}: rule needs rule, a mapping of the MTDF rule keys")
        if "name" in event and (not isinstance(event["name"], str) or not event["name"].strip()):
            raise EventLogError(f"line {line}: name must be text (the descriptor's name), got {event['name']!r}")
    return event


def parse(text):
    """[(line number, event)] of a whole log."""
    out = []
    for i, raw in enumerate(text.splitlines(), start=1):
        event = parse_line(raw, i)
        if event is not None:
            out.append((i, event))
    return out

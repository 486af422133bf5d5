"""The recorder's event log: one JSON object per line (JSON Lines), in the order the
events happened. Blank lines and lines starting with # are ignored.

    {"event": "start", "task_name": "stack", "frame": "unity",
     "origin": {"position": [x, y, z], "orientation": [x, y, z, w]}}
    {"event": "grab", "object": "blue_box", "position": [x, y, z], "orientation": [x, y, z, w]}
    {"event": "release", "object": "blue_box", "position": [...], "orientation": [...]}
    {"event": "complete"}

- `start` comes first, once. `frame` is "ros" (default) or "unity" (Unity's left-handed
  X right, Y up, Z forward); it applies to the origin and is the default of later events.
- `grab` / `release`: the object id and its pose at that moment in the world frame of the
  origin; an event may carry its own "frame".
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
        raise EventLogError(f"line {line}: unknown event {kind!r} (start, grab, release, complete, abort)")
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
    return event


def parse(text):
    """[(line number, event)] of a whole log."""
    out = []
    for i, raw in enumerate(text.splitlines(), start=1):
        event = parse_line(raw, i)
        if event is not None:
            out.append((i, event))
    return out

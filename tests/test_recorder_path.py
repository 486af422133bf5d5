"""The recorder's MTDF version 2 events (issue 25.5), without ROS: path events (the poses of
a held object while it moves, thinned to a tolerance) become one trajectory keyframe between
the pick and the place, rule descriptors name objects by what they are; the bounds, each
refusal naming the event's index and changing nothing; a recording of grabs and releases is
the version 1 file it always was; a replayed event log gives the same MTDF."""
import copy
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lfd_bridge import event_log, path_thinning, recorder, release_check
from lfd_bridge.recorder import Recording, RecorderError, RecordingManager, replay
from lfd_bridge.task_library import TaskLibrary
from lfd_scene_sync.geometry import Pose
from lfd_task_planner import mtdf
from test_recorder import UNITY_ORIGIN, unity_demonstration

REPO = Path(__file__).resolve().parents[1]
GOLDEN_MTDF = REPO / "tests/data/recorded_usecase_v1.mtdf.yaml"
GOLDEN_LOG = REPO / "tests/data/recorded_usecase_v1.events.jsonl"
IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
ORIGIN = Pose((0.3, 0.5, 0.0), (0.0, 0.0, math.sin(math.radians(20)), math.cos(math.radians(20))))
CORNERS = [(0.55, -0.05), (0.65, -0.05), (0.65, 0.05), (0.55, 0.05), (0.55, -0.05)]   # relative to the origin
HEIGHT = 0.06


def yaw(deg):
    return (0.0, 0.0, math.sin(math.radians(deg) / 2), math.cos(math.radians(deg) / 2))


def square(step=0.001, noise=0.0003, seed=1):
    """Relative positions of a hand-drawn 10 cm square: a point every `step` m, up to
    `noise` m off the lines (never at the corners)."""
    rng = np.random.default_rng(seed)
    pts = []
    for (x0, y0), (x1, y1) in zip(CORNERS, CORNERS[1:]):
        n = int(round(math.hypot(x1 - x0, y1 - y0) / step))
        for k in range(n):
            f = k / n
            off = 0.0 if k == 0 else rng.uniform(-noise, noise)
            nx, ny = -(y1 - y0) / 0.1, (x1 - x0) / 0.1          # unit normal of this side
            pts.append((x0 + (x1 - x0) * f + nx * off, y0 + (y1 - y0) * f + ny * off, HEIGHT))
    pts.append((*CORNERS[-1], HEIGHT))
    return pts


def world(rel_position, q=(0.0, 0.0, 0.0, 1.0), origin=ORIGIN):
    w = origin * Pose(tuple(rel_position), tuple(q))
    return (w.position, w.orientation)


def drawing(rec, chunks=3, times=True, t0=100.0, dt=0.02, **kw):
    """The square drawn with the marker (grab, path in `chunks` events, release)."""
    rec.grab("marker", *world((0.4, 0.3, HEIGHT)))
    poses = [world(p) for p in square()]
    stamps = [t0 + dt * k for k in range(len(poses))]
    size = -(-len(poses) // chunks)
    for i in range(0, len(poses), size):
        rec.path("marker", poses[i:i + size], stamps[i:i + size] if times else None, **kw)
    rec.release("marker", *world((0.4, 0.3, HEIGHT)))
    return poses, stamps


# -- thinning --------------------------------------------------------------------------------
def test_thinning_keeps_the_corners_of_a_square_within_tolerance():
    pts = np.array(square())
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(pts), 1))
    kept = path_thinning.thin(pts, quats, 0.001, 0.01)
    assert len(pts) == 401 and len(kept) == 5, kept
    assert np.allclose(pts[kept][:, :2], CORNERS, atol=1e-12)               # the corners themselves
    dp, dr = path_thinning.max_deviation(pts, quats, kept)
    assert 0.0002 < dp <= 0.001 and dr == 0.0
    # a finer tolerance than the hand's wobble keeps more, still within it
    fine = path_thinning.thin(pts, quats, 0.0001, 0.01)
    assert len(fine) > 50 and all(k in fine for k in kept)
    assert path_thinning.max_deviation(pts, quats, fine)[0] <= 0.0001
    # a rounded corner (radius 3 mm) is kept as the few poses it takes to stay within 1 mm
    arc = [(0.1 + 0.003 * math.sin(a), 0.003 * (1 - math.cos(a)), 0.0) for a in np.linspace(0, math.pi / 2, 30)]
    line = [(x, 0.0, 0.0) for x in np.linspace(0.0, 0.1, 50)] + arc[1:] + \
        [(0.103, y, 0.0) for y in np.linspace(0.003, 0.1, 50)[1:]]
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(line), 1))
    k = path_thinning.thin(np.array(line), q, 0.001, 0.01)
    assert 3 <= len(k) <= 5 and path_thinning.max_deviation(np.array(line), q, k)[0] <= 0.001


def test_thinning_keeps_turns_within_the_rotation_tolerance():
    """A box carried straight while it is turned by 90 degrees near the middle, and turned
    in place at the end: positions alone would keep 2 poses."""
    n = 101
    pts = np.array([(0.001 * k, 0.0, 0.0) for k in range(n)] + [(0.1, 0.0, 0.0)] * 10)
    angles = [0.0] * 40 + list(np.linspace(0, 90, 21)) + [90.0] * 40 + list(np.linspace(90, 120, 11))[1:]
    quats = np.array([yaw(a) for a in angles])
    kept = path_thinning.thin(pts, quats, 0.001, 0.01)
    assert kept == [0, 40, 60, 100, 110], kept              # where the turns begin and end
    assert path_thinning.max_deviation(pts, quats, kept)[1] <= 0.01
    assert path_thinning.thin(pts[:40], quats[:40], 0.001, 0.01) == [0, 39]     # straight, not turning


# -- path events -----------------------------------------------------------------------------
def test_a_drawing_becomes_one_trajectory_keyframe_between_pick_and_place():
    rec = Recording("draw", ORIGIN.position, ORIGIN.orientation, time=50.0)
    poses, stamps = drawing(rec)
    assert [k.type for k in rec.keyframes] == ["pick", "trajectory", "place"]
    text = rec.complete(1700000000.0)
    assert text.startswith("# Recorded by lfd_bridge 2023-11-14T22:13:20Z: 3 keyframes; place and path poses")
    task = mtdf.parse(text)
    assert task.version == 2 and [k.type for k in task.keyframes] == ["pick", "trajectory", "place"]
    kf = task.keyframes[1]
    assert kf.object == "marker" and kf.speed is None and kf.poses.shape == (5, 7)
    assert np.allclose(kf.poses[:, :2], CORNERS, atol=1e-8) and np.allclose(kf.poses[:, 2], HEIGHT)
    assert np.allclose(kf.poses[:, 3:], [0, 0, 0, 1], atol=1e-8)                 # relative to the turned origin
    assert np.allclose(kf.times, [0.0, 2.0, 4.0, 6.0, 8.0])                     # the kept poses' stamps
    assert np.allclose(task.keyframes[2].position, [0.4, 0.3, HEIGHT])
    # chunked or in one event: the same keyframe
    one = Recording("draw", ORIGIN.position, ORIGIN.orientation, time=50.0)
    drawing(one, chunks=1)
    assert one.complete(1700000000.0) == text
    # the log holds the poses as received (before thinning)
    path_lines = [e for e in rec.events if e["event"] == "path"]
    assert len(path_lines) == 3 and sum(len(e["poses"]) for e in path_lines) == len(poses) == 401
    assert path_lines[0]["times"][0] == 100.0 and path_lines[0]["frame"] == "ros"


def test_speed_when_asked_and_the_finest_tolerance_given():
    rec = Recording("draw")
    rec.grab("marker", *IDENTITY)
    pts = square()
    rec.path("marker", [world(p, origin=Pose()) for p in pts[:200]], speed=0.05, tolerance=(0.002, 0))
    rec.path("marker", [world(p, origin=Pose()) for p in pts[200:]], tolerance=(0.0001, 0.02))
    kf = rec.keyframes[-1]
    assert kf.speed == 0.05 and kf.times is None and kf.tolerance == (0.0001, 0.02) and len(kf.poses) > 50
    rec.release("marker", *IDENTITY)
    task = mtdf.parse(rec.complete())
    assert task.keyframes[1].speed == 0.05 and task.keyframes[1].times is None
    # times and a speed: the speed
    rec = Recording("both")
    rec.grab("m", *IDENTITY)
    rec.path("m", [((0, 0, 0), (0, 0, 0, 1)), ((0.1, 0, 0), (0, 0, 0, 1))], [1.0, 2.0], speed=0.2)
    assert rec.keyframes[-1].speed == 0.2 and rec.keyframes[-1].times is None


def test_unity_frame_paths_are_written_in_ros_axes():
    rec = Recording("unity", UNITY_ORIGIN.position, UNITY_ORIGIN.orientation, unity_frame=True)
    rec.grab("marker", *IDENTITY)
    from lfd_scene_sync.unity import position_to_ros
    # along Unity's x (ROS -y) then up (Unity y, ROS z), relative to the Unity origin
    rel = [(0.01 * k, 0.0, 0.0) for k in range(11)] + [(0.1, 0.01 * k, 0.0) for k in range(1, 11)]
    poses = [((UNITY_ORIGIN * Pose(p, (0, 0, 0, 1))).position, UNITY_ORIGIN.orientation) for p in rel]
    rec.path("marker", poses, [0.1 * k for k in range(len(poses))])
    rec.release("marker", *poses[-1])
    kf = mtdf.parse(rec.complete()).keyframes[1]
    assert np.allclose(kf.poses[:, :3], [position_to_ros(p) for p in ((0, 0, 0), (0.1, 0, 0), (0.1, 0.1, 0))],
                       atol=1e-9)
    assert np.allclose(kf.times, [0.0, 1.0, 2.0])


def state(rec):
    return copy.deepcopy((rec.event_log_text(), [(k.type, k.object, len(k.raw), len(k.poses), k.speed, k.times)
                                                 for k in rec.keyframes], rec.holding, rec.rules))


def refused(rec, pattern, call, *args, **kw):
    before = state(rec)
    with pytest.raises(RecorderError, match=pattern):
        call(*args, **kw)
    assert state(rec) == before, "a refused event changed the recording"


def test_path_refusals_name_the_event_and_change_nothing():
    rec = Recording("t")
    two = [((0, 0, 0), (0, 0, 0, 1)), ((0.1, 0, 0), (0, 0, 0, 1))]
    refused(rec, r"path event 1 \('box'\): 'box' is not held", rec.path, "box", two, [0, 1])
    rec.grab("box", *IDENTITY)
    refused(rec, r"path event 2 \('cup'\): 'cup' is not the held object \('box', grabbed at keyframe 0\)",
            rec.path, "cup", two, [0, 1])
    refused(rec, r"path event 2 \('box'\): no poses", rec.path, "box", [], [])
    refused(rec, r"a path starts with at least 2 poses, got 1", rec.path, "box", two[:1], [0])
    refused(rec, r"2 times for 3 poses", rec.path, "box", two + two[:1], [0, 1])
    refused(rec, r"time 1 \(1\.0 s\) is not after time 0", rec.path, "box", two, [1.0, 1.0])
    refused(rec, r"time 1 is nan, not a number", rec.path, "box", two, [0, float("nan")])
    refused(rec, r"neither a time for every pose nor a speed", rec.path, "box", two)
    refused(rec, r"speed 3 m/s; must be more than 0 and at most 2", rec.path, "box", two, speed=3)
    refused(rec, r"speed -0.1 m/s", rec.path, "box", two, speed=-0.1)
    refused(rec, r"rotation tolerance -1 rad; must be positive", rec.path, "box", two, [0, 1], tolerance=(0, -1))
    refused(rec, r"path event 2 \('box'\): pose 1.orientation is not a unit quaternion", rec.path, "box",
            [two[0], ((0, 0, 0), (0, 0, 0, 2))], [0, 1])
    refused(rec, r"pose 0 must be \(position, orientation\)", rec.path, "box", [(1, 2, 3)] * 2, [0, 1])
    assert rec.path("box", two, [5.0, 5.5]) == 1
    # a later part: its times go on from the path's, and an untimed part needs a speed
    refused(rec, r"path event 3 \('box'\): time 0 \(5\.2 s\) is not after the path's previous time",
            rec.path, "box", two, [5.2, 6.0])
    refused(rec, r"path event 3 \('box'\): the path has neither a time for every pose nor a speed", rec.path,
            "box", two)
    assert rec.path("box", two[:1], [6.0]) == 1                      # a later part may be one pose
    assert rec.path("box", two, speed=0.1) == 1                      # untimed, with a speed: the speed
    assert rec.keyframes[1].speed == 0.1 and len(rec.keyframes[1].raw) == 5
    rec.release("box", *IDENTITY)
    refused(rec, r"path event 6 \('box'\): 'box' is not held", rec.path, "box", two, [0, 1])
    rec.complete()
    refused(rec, r"already completed", rec.path, "box", two, [0, 1])


def test_bounds_per_event_keyframe_and_recording(monkeypatch):
    line = lambda n, x0=0.0: [((x0 + 0.001 * k, 0.0, 0.0), (0, 0, 0, 1)) for k in range(n)]      # noqa: E731
    zigzag = lambda n: [((0.002 * k, 0.003 * (k % 2), 0.0), (0, 0, 0, 1)) for k in range(n)]   # noqa: E731
    rec = Recording("t")
    rec.grab("box", *IDENTITY)
    n = recorder.MAX_EVENT_PATH_POSES
    refused(rec, rf"path event 2 \('box'\): {n + 1:,} poses; one path event carries at most {n:,}",
            rec.path, "box", line(n + 1), speed=0.1)
    rec.path("box", line(n), speed=0.1)                               # the bound itself is accepted
    assert len(rec.keyframes[-1].poses) == 2
    # smaller bounds for the rest, so the test stays quick
    monkeypatch.setattr(recorder, "MAX_PATH_POSES", 1500)
    monkeypatch.setattr(recorder, "MAX_RECORDING_PATH_POSES", 2500)
    monkeypatch.setattr(recorder, "MAX_KEPT_POSES", 40)
    monkeypatch.setattr(recorder, "MAX_RECORDING_KEPT_POSES", 60)
    refused(rec, r"path event 3 \('box'\): the path of 'box' would have 1,501 poses; one trajectory keyframe "
                 r"takes at most 1,500 before thinning", rec.path, "box", line(501, 1.0), speed=0.1)
    rec.path("box", line(500, 1.0), speed=0.1)
    rec.release("box", *IDENTITY)
    rec.grab("cup", *IDENTITY)
    refused(rec, r"path event 6 \('cup'\): the path of 'cup' keeps 41 poses after thinning to 1 mm / 0.01 rad; "
                 r"one trajectory keyframe holds at most 40", rec.path, "cup", zigzag(41), speed=0.1)
    rec.path("cup", zigzag(40), speed=0.1)
    assert rec.path_poses() == (1540, 42)
    rec.release("cup", *IDENTITY)
    rec.grab("pen", *IDENTITY)
    refused(rec, r"path event 9 \('pen'\): the recording's paths would keep 61 poses after thinning; a recording "
                 r"holds at most 60", rec.path, "pen", zigzag(19), speed=0.1)
    rec.path("pen", zigzag(16), speed=0.1)
    rec.path("pen", line(944, 2.0), speed=0.1)
    assert rec.path_poses()[0] == 2500
    refused(rec, r"path event 11 \('pen'\): the recording would have 2,501 path poses; a recording takes at most "
                 r"2,500", rec.path, "pen", line(1, 3.0), speed=0.1)
    rec.release("pen", *IDENTITY)
    assert mtdf.parse(rec.complete()).version == 2


def test_the_recording_bounds_fit_the_mtdf_reader():
    """MAX_RECORDING_KEPT_POSES timed poses (every one a corner) fit one MTDF with the
    reader's limits: the recorder never makes a file the reader refuses."""
    rec = Recording("big")
    left = recorder.MAX_RECORDING_KEPT_POSES
    k = 0
    while left:
        n = min(left, recorder.MAX_KEPT_POSES)
        rec.grab(f"box{k}", *IDENTITY)
        zig = [((0.002 * i, 0.003 * (i % 2), 0.0), yaw(i % 7)) for i in range(n)]
        for i in range(0, n, recorder.MAX_EVENT_PATH_POSES):
            rec.path(f"box{k}", zig[i:i + 1000], [1000.0 + 0.001 * j for j in range(i, min(n, i + 1000))])
        rec.release(f"box{k}", (0.1, 0.2, 0.3), yaw(45))
        left -= n
        k += 1
    assert rec.path_poses()[1] == recorder.MAX_RECORDING_KEPT_POSES
    text = rec.complete()
    assert len(text) < mtdf.MAX_DOCUMENT_CHARS
    assert sum(len(kf.poses) for kf in mtdf.parse(text).keyframes if kf.type == "trajectory") == \
        recorder.MAX_RECORDING_KEPT_POSES


# -- rules -----------------------------------------------------------------------------------
def test_rule_descriptors_name_objects_by_what_they_are():
    rec = Recording("rules", ORIGIN.position, ORIGIN.orientation)
    assert rec.describe("blue_box", {"type": "box", "color": "blue"}) == ("blue_box", {"type": "box",
                                                                                         "color": "blue"})
    rec.grab("blue_box", *IDENTITY)
    rec.release("blue_box", *world((0.3, 0.0, 0.02)))
    rec.grab("red_box", *IDENTITY)
    rec.release("red_box", *world((0.3, 0.0, 0.05)))
    rec.grab("yellow_box", *IDENTITY)
    rec.release("yellow_box", *world((0.3, 0.0, 0.08)))
    name, rule = rec.describe("red_box", {"color": "red", "size": {"max": [0.01, 0.06, 0.06]},
                                          "nearest_to": [0.1, 0.2, 0.0]}, name="red_part")
    assert name == "red_part" and rule == {"color": "red", "size": {"max": [0.06, 0.06, 0.01]},
                                           "nearest_to": [0.1, 0.2, 0.0], "rank": 0}
    text = rec.complete()
    task = mtdf.parse(text)
    assert task.version == 2 and task.object_descriptors == ["blue_box", "red_part", "yellow_box"]
    assert set(task.rules) == {"blue_box", "red_part"} and task.rules["red_part"].color == "red"
    assert [k.object for k in task.keyframes] == ["blue_box", "blue_box", "red_part", "red_part", "yellow_box",
                                                  "yellow_box"]
    assert "- name: red_part\n  rule:\n    color: red\n" in text
    # an empty rule names the object by its id again; a rule for an object never grabbed is not in the task
    rec = Recording("back")
    rec.describe("box", {"type": "box"})
    rec.describe("cup", {"type": "cup"})
    rec.describe("box", {})
    rec.grab("box", *IDENTITY)
    rec.release("box", *IDENTITY)
    text = rec.complete()
    assert mtdf.parse(text).version == 1 and "object_descriptors:\n- box\n" in text


def test_rule_refusals_name_the_event_and_the_field():
    rec = Recording("t")
    rec.grab("blue_box", *IDENTITY)
    refused(rec, r"rule event 2 \('blue_box'\): rule.color: 'teal' is not a colour name \(red, green",
            rec.describe, "blue_box", {"color": "teal"})
    refused(rec, r"rule event 2 \('blue_box'\): rule: unknown field 'shape'", rec.describe, "blue_box",
            {"type": "box", "shape": "cube"})
    refused(rec, r"rule event 2 \('blue_box'\): rule: names no property", rec.describe, "blue_box",
            {"nearest_to": [0, 0, 0]})
    refused(rec, r"rule.rank: needs nearest_to or farthest_from", rec.describe, "blue_box",
            {"type": "box", "rank": 1})
    refused(rec, r"a rule is a mapping", rec.describe, "blue_box", ["box"])
    rec.describe("blue_box", {"type": "box"}, name="part")
    refused(rec, r"rule event 3 \('red_box'\): the name 'part' is already the rule that finds 'blue_box'",
            rec.describe, "red_box", {"type": "box"}, name="part")
    refused(rec, r"the name 'blue_box' is the id of a recorded object", rec.describe, "red_box",
            {"type": "box"}, name="blue_box")
    rec.release("blue_box", *IDENTITY)
    refused(rec, r"grab of 'part': 'part' is the name of the rule that finds 'blue_box'", rec.grab, "part",
            *IDENTITY)


def test_unity_frame_rules_are_written_in_ros_axes():
    rec = Recording("u", unity_frame=True)
    rec.grab("box", *IDENTITY)
    rec.release("box", *IDENTITY)
    _, rule = rec.describe("box", {"type": "box", "nearest_to": [0.1, 0.2, 0.3],
                                   "region": {"box": {"center": [0.1, 0.2, 0.3], "size": [0.1, 0.2, 0.3]}}})
    assert rule["nearest_to"] == [0.3, -0.1, 0.2]
    assert rule["region"] == {"box": {"center": [0.3, -0.1, 0.2], "size": [0.3, 0.1, 0.2]}}


# -- version 1 unchanged, replay --------------------------------------------------------------
def manager_clock(start=1700000000.0):
    t = [start]

    def clock():
        t[0] += 0.25
        return t[0]
    return clock


def stamp_masked(text):
    return re.sub(r"^# Recorded by lfd_bridge \S+Z:", "# Recorded by lfd_bridge STAMP:", text)


def test_a_version_1_recording_is_the_file_it_always_was(tmp_path):
    """The use case recorded as before issue 25: the MTDF and the event log are byte for byte
    those of the recorder before it (tests/data/recorded_usecase_v1.*, written by it; the
    comment's time stamp is the completion's)."""
    m = RecordingManager(TaskLibrary(tmp_path), clock=manager_clock())
    rid, _ = m.start("use case", UNITY_ORIGIN.position, UNITY_ORIGIN.orientation, True)
    for kind, obj, (p, q) in unity_demonstration(UNITY_ORIGIN):
        m.event(rid, kind, obj, p, q)
    rec, text, _, _ = m.finish(rid)
    assert stamp_masked(text) == stamp_masked(GOLDEN_MTDF.read_text())
    assert text.startswith("# Recorded by lfd_bridge 2023-11-14T22:13:22Z:")      # the complete event's time
    assert rec.event_log_text() == GOLDEN_LOG.read_text()
    assert replay(GOLDEN_LOG.read_text())[1] == text


def record_v2(m):
    rid, _ = m.start("v2 demo", ORIGIN.position, ORIGIN.orientation)
    m.describe(rid, "marker", {"type": "marker", "color": "red"}, "red_marker")
    m.event(rid, "grab", "marker", *world((0.4, 0.3, HEIGHT)))
    pts = [world(p) for p in square()]
    for i in range(0, len(pts), 150):
        i_kf, count, received, kept, message = m.path(rid, "marker", pts[i:i + 150],
                                                      [20.0 + 0.01 * k for k in range(i, min(i + 150, len(pts)))])
    assert (i_kf, count, received, kept) == (1, 2, 401, 5)
    assert message == "keyframe 1: trajectory 'marker': 401 poses received, 5 kept (within 1 mm, 0.01 rad), 4.000 s"
    m.event(rid, "release", "marker", *world((0.4, 0.3, HEIGHT)))
    m.event(rid, "grab", "blue_box", *IDENTITY)
    m.event(rid, "release", "blue_box", *world((0.2, 0.0, 0.02), yaw(30)))
    m.describe(rid, "blue_box", {"color": "blue", "region": {"cylinder": {"center": [0, 0, 0], "radius": 1.0,
                                                                          "height": 1.0}}})
    return m.finish(rid)


def test_replaying_a_log_of_paths_and_rules_gives_the_same_mtdf(tmp_path):
    m = RecordingManager(TaskLibrary(tmp_path / "lib"), clock=manager_clock())
    rec, text, path, _ = record_v2(m)
    task = mtdf.parse(text)
    assert task.version == 2 and [k.type for k in task.keyframes] == ["pick", "trajectory", "place", "pick",
                                                                       "place"]
    assert task.object_descriptors == ["red_marker", "blue_box"] and set(task.rules) == {"red_marker", "blue_box"}
    log = TaskLibrary(tmp_path / "lib").event_log("v2 demo")
    kinds = [json.loads(line)["event"] for line in log.splitlines()]
    assert kinds == ["start", "rule", "grab"] + ["path"] * 3 + ["release", "grab", "release", "rule", "complete"]
    again_rec, again = replay(log)
    assert again == text and again_rec.event_log_text() == log.replace(log.splitlines()[-1] + "\n", "")
    # through the command line too
    (tmp_path / "log.jsonl").write_text(log)
    out = subprocess.run([sys.executable, "-m", "lfd_bridge.replay", str(tmp_path / "log.jsonl")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout == text, out.stderr


def test_event_log_path_and_rule_lines_are_checked():
    good = event_log.dumps_event(event_log.start_event("t", (0, 0, 0), (0, 0, 0, 1), "ros"))
    grab = '{"event": "grab", "object": "a", "position": [0,0,0], "orientation": [0,0,0,1]}'
    pose = "[0, 0, 0, 0, 0, 0, 1]"
    cases = [
        (f'{{"event": "path", "poses": [{pose}, {pose}]}}', "line 3: path needs object"),
        ('{"event": "path", "object": "a", "poses": []}', "line 3: path needs poses"),
        ('{"event": "path", "object": "a", "poses": [[0, 0, 0]]}', r"line 3: poses\[0\] must be a list of 7"),
        (f'{{"event": "path", "object": "a", "poses": [{pose}], "times": 3}}', "line 3: times must be a list"),
        (f'{{"event": "path", "object": "a", "poses": [{pose}], "speed": "fast"}}', "line 3: speed must be"),
        (f'{{"event": "path", "object": "a", "poses": [{pose}], "tolerance": {{"x": 1}}}}', "line 3: tolerance"),
        (f'{{"event": "path", "object": "a", "poses": [{pose}], "color": 1}}', r"line 3: unknown key\(s\) color"),
        (f'{{"event": "path", "object": "a", "poses": [{pose}], "times": [0]}}',
         r"line 3: path event 2 \('a'\): a path starts with at least 2 poses"),
        ('{"event": "rule", "object": "a"}', "line 3: rule needs rule"),
        ('{"event": "rule", "object": "a", "rule": {"color": "teal"}}', "line 3: rule event 2 .*'teal'"),
        ('{"event": "rule", "object": "a", "name": 3, "rule": {"type": "box"}}', "line 3: name must be text"),
    ]
    for line, needle in cases:
        with pytest.raises(event_log.EventLogError, match=needle):
            replay("\n".join([good, grab, line]))


def test_a_place_after_a_path_is_checked_as_such():
    """release_check: the pick is before the path; a failure on the path says so."""
    v = release_check.verdict(3, "marker", -1, "keyframe 2 (trajectory 'marker'): speed 0.5 m/s is not reachable: "
                              "joint 'joint_1' would need 9 rad/s", 2, pick=1, paths=(2,))
    assert v["state"] == "problem" and v["text"] == "the robot cannot move the box along this path that fast " \
                                                    "(see the detail)"
    v = release_check.verdict(3, "marker", -1, "keyframe 1 (pick 'marker'): out of reach (no IK solution)", 1,
                              pick=1, paths=(2,))
    assert v["text"] == "the robot cannot reach where it was picked with the gripper on the box"
    v = release_check.verdict(3, "marker", -1, "keyframe 0: ...", 0, pick=1, paths=(2,))
    assert v["text"] == "not checked: keyframe 0 before it cannot be done"
    v = release_check.verdict(3, "marker", -1, "the path's first pose: every IK solution collides", 2, pick=1,
                              paths=(2,))
    assert v["text"] == "the robot would hit something along this path"

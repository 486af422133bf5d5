"""The server-side recorder (MTDF from grab and release events), the task library and the
event log replay tool, without ROS."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_bridge import event_log
from lfd_bridge.recorder import Recording, RecorderError, RecordingManager, replay
from lfd_bridge.task_library import LibraryError, TaskLibrary
from lfd_scene_sync.geometry import Pose
from lfd_task_planner import mtdf

REPO = Path(__file__).resolve().parents[1]
USECASE = REPO / "tests/data/usecase_task.mtdf.yaml"
IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def unity_demonstration(origin):
    """(kind, object, world pose) events of the thesis use case in Unity's frame, with the
    task origin at `origin` (a Pose in the Unity world)."""
    events = []
    for kf in yaml.safe_load(USECASE.read_text())["keyframes"]:
        if kf["type"] == "pick":
            events.append(("grab", kf["object_descriptor"], IDENTITY))
        else:
            q = np.array(kf["place_pose"]["orientation"])
            world = origin * Pose(tuple(kf["place_pose"]["position"]), tuple(q / np.linalg.norm(q)))
            events.append(("release", kf["object_descriptor"], (world.position, world.orientation)))
    return events


def same_tasks(a, b):
    ta, tb = mtdf.parse(a), mtdf.parse(b)
    assert set(ta.object_descriptors) == set(tb.object_descriptors)
    assert [(k.type, k.object) for k in ta.keyframes] == [(k.type, k.object) for k in tb.keyframes]
    for x, y in zip(ta.keyframes, tb.keyframes):
        if x.type == "place":
            assert np.allclose(x.position, y.position, atol=1e-8)
            assert min(np.abs(x.orientation - y.orientation).max(),
                       np.abs(x.orientation + y.orientation).max()) < 1e-8


UNITY_ORIGIN = Pose((1.0, 0.8, -0.5), (0.0, math.sin(math.radians(15)), 0.0, math.cos(math.radians(15))))


def test_unity_demonstration_gives_the_use_case_task():
    rec = Recording("use case", UNITY_ORIGIN.position, UNITY_ORIGIN.orientation, unity_frame=True)
    for kind, obj, (p, q) in unity_demonstration(UNITY_ORIGIN):
        getattr(rec, kind)(obj, p, q)
    text = rec.complete()
    same_tasks(text, USECASE.read_text())
    task = mtdf.parse(text)
    assert task.frame == "ros" and task.name == "use case" and len(task.keyframes) == 8
    assert task.object_descriptors == ["blue_box", "yellow_box", "red_box", "green_box"]


def test_ros_frame_place_pose_is_relative_to_a_rotated_origin():
    yaw = math.radians(90)
    origin = Pose((0.3, 0.5, 0.0), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))
    rel = Pose((0.1, 0.0, 0.02), (0.0, 0.0, 0.0, 1.0))
    world = origin * rel
    rec = Recording("turned", *((origin.position, origin.orientation)))
    rec.grab("box", (0.7, 0.7, 0.7), (0.0, 0.0, 0.0, 1.0))
    rec.release("box", world.position, world.orientation)
    place = mtdf.parse(rec.complete()).keyframes[1]
    assert np.allclose(place.position, [0.1, 0.0, 0.02]) and np.allclose(place.orientation, [0, 0, 0, 1])
    assert np.allclose(world.position, [0.3, 0.6, 0.02])       # the origin's x is the world's y


def test_wrong_event_orders_are_errors_that_say_so():
    rec = Recording("t")
    with pytest.raises(RecorderError, match="release of 'box', which was never grabbed"):
        rec.release("box", *IDENTITY)
    rec.grab("box", *IDENTITY)
    with pytest.raises(RecorderError, match="grab of 'cup' while holding 'box' \\(grabbed at keyframe 0\\)"):
        rec.grab("cup", *IDENTITY)
    with pytest.raises(RecorderError, match="grab of 'box' again"):
        rec.grab("box", *IDENTITY)
    with pytest.raises(RecorderError, match="release of 'cup' while holding 'box'"):
        rec.release("cup", *IDENTITY)
    with pytest.raises(RecorderError, match="'box' \\(grabbed at keyframe 0\\) is still held"):
        rec.complete()
    assert len(rec.keyframes) == 1 and rec.holding == "box"        # refused events changed nothing
    rec.release("box", (0.1, 0.2, 0.0), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(RecorderError, match="which is not held \\(it was already released at keyframe 1\\)"):
        rec.release("box", *IDENTITY)
    with pytest.raises(RecorderError, match="zero quaternion"):
        rec.grab("box", (0, 0, 0), (0, 0, 0, 0))
    with pytest.raises(RecorderError, match="not a unit quaternion"):
        rec.grab("box", (0, 0, 0), (0, 0, 0, 2))
    rec.complete()
    with pytest.raises(RecorderError, match="already completed"):
        rec.grab("box", *IDENTITY)
    with pytest.raises(RecorderError, match="nothing was grabbed"):
        Recording("empty").complete()
    for bad in ("", "../up", ".hidden", "a/b", "x" * 101, "trailing "):
        with pytest.raises(RecorderError, match="not allowed"):
            Recording(bad)


def test_manager_writes_the_library_and_keeps_recordings_apart(tmp_path):
    lib = TaskLibrary(tmp_path / "lib")
    m = RecordingManager(lib, clock=lambda: 1700000000.0)
    a, _ = m.start("alpha", *IDENTITY)
    with pytest.raises(RecorderError, match="no recording nope"):
        m.event("nope", "grab", "box", *IDENTITY)
    m.event("", "grab", "box", *IDENTITY)                        # the only one: no id needed
    b, _ = m.start("beta", *IDENTITY)
    with pytest.raises(RecorderError, match="2 recordings are in progress"):
        m.event("", "release", "box", *IDENTITY)
    i, count, message = m.event(a, "release", "box", (0.1, 0.0, 0.0), (0, 0, 0, 1))
    assert (i, count) == (1, 2) and message == "keyframe 1: place 'box'"
    rec, text, path, message = m.finish(a)
    assert Path(path) == tmp_path / "lib/alpha.mtdf.yaml" and Path(path).read_text() == text
    log = lib.event_log("alpha")
    assert [json.loads(line)["event"] for line in log.splitlines()] == ["start", "grab", "release", "complete"]
    assert json.loads(log.splitlines()[0])["time"] == 1700000000.0
    _, again = replay(log)
    same_tasks(again, text)
    with pytest.raises(RecorderError, match="already in the library"):
        m.start("alpha", *IDENTITY)
    m.finish(b, abort=True)
    assert m.active() == [] and not lib.exists("beta")
    # a second recording of the same task is a recording of its own; the first stays
    c, _ = m.start("gamma", *IDENTITY)
    d, message = m.start("gamma", *IDENTITY)
    assert f"other recording of 'gamma' in progress ({c}), each kept apart" in message
    assert [r.recording_id for r in m.active()] == [c, d]
    m.event(d, "grab", "box", *IDENTITY)
    with pytest.raises(RecorderError, match="still held"):
        m.finish(d)
    with pytest.raises(RecorderError, match="2 recordings are in progress"):
        m.event("", "release", "box", *IDENTITY)                  # which one: give the id
    assert [r.recording_id for r in m.active()] == [c, d]        # still open
    m.finish(d, abort=True)
    m.finish(c, abort=True)
    with pytest.raises(RecorderError, match=f"no recording {c} in progress \\(it was aborted"):
        m.event(c, "grab", "box", *IDENTITY)
    assert m.view(c)["state"] == "abort"
    assert sorted(os.listdir(tmp_path / "lib")) == ["alpha.events.jsonl", "alpha.mtdf.yaml"]


def test_library_list_fetch_delete_and_atomic_writes(tmp_path, monkeypatch):
    lib = TaskLibrary(tmp_path)
    text = USECASE.read_text()
    lib.save("use case", text)
    lib.save("other", text.replace("stack four boxes", "other"), event_log="{}\n")
    assert [(t.name, t.keyframes) for t in lib.list()] == [("other", 8), ("use case", 8)]
    assert lib.fetch("use case") == text and lib.event_log("use case") == ""
    with pytest.raises(LibraryError, match="already in the library"):
        lib.save("use case", "changed")
    # a write that fails half-way leaves the old task and no temporary file behind
    def broken_replace(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        lib.save("use case", "changed", overwrite=True)
    monkeypatch.undo()
    assert lib.fetch("use case") == text
    assert sorted(os.listdir(tmp_path)) == ["other.events.jsonl", "other.mtdf.yaml", "use case.mtdf.yaml"]
    lib.save("other", "keyframes: [", overwrite=True)            # replaced, its old log removed
    assert [t.keyframes for t in lib.list()] == [-1, 8] and lib.event_log("other") == ""
    lib.delete("other")
    with pytest.raises(LibraryError, match="no task named 'other'"):
        lib.fetch("other")
    with pytest.raises(LibraryError, match="no task named 'other'"):
        lib.delete("other")
    with pytest.raises(LibraryError, match="not allowed"):
        lib.fetch("../etc/passwd")


def test_event_log_errors_name_the_line():
    good = event_log.dumps_event(event_log.start_event("t", (0, 0, 0), (0, 0, 0, 1), "ros"))
    cases = [
        ("", "holds no events"),
        ('{"event": "grab", "object": "a", "position": [0,0,0], "orientation": [0,0,0,1]}', "line 1: the log must "
                                                                                           "begin with a start"),
        (good + "\n# comment\n\n{nope", "line 4: not JSON"),
        (good + '\n{"event": "grab", "object": "a", "position": [0,0], "orientation": [0,0,0,1]}',
         "line 2: position must be a list of 3 numbers"),
        (good + '\n{"event": "grab", "object": "a", "position": [0,0,0], "orientation": [0,0,0,1], "speed": 3}',
         "line 2: unknown key\\(s\\) speed"),
        (good + '\n{"event": "jump"}', "line 2: unknown event 'jump'"),
        (good + '\n{"event": "release", "object": "a", "position": [0,0,0], "orientation": [0,0,0,1]}',
         "line 2: release of 'a', which was never grabbed"),
        (good + '\n{"event": "grab", "object": "a", "position": [0,0,0], "orientation": [0,0,0,1]}',
         "end of the log: cannot complete 't': 'a' \\(grabbed at keyframe 0\\) is still held"),
        (good + '\n{"event": "abort"}', "aborted"),
        (good + "\n" + good, "line 2: a second start event"),
    ]
    for text, needle in cases:
        with pytest.raises(event_log.EventLogError, match=needle):
            replay(text)


def write_log(path):
    rec = Recording("replayed", UNITY_ORIGIN.position, UNITY_ORIGIN.orientation, unity_frame=True)
    for kind, obj, (p, q) in unity_demonstration(UNITY_ORIGIN):
        getattr(rec, kind)(obj, p, q)
    text = rec.complete()
    path.write_text(rec.event_log_text())
    return text


def test_replay_cli(tmp_path):
    log = tmp_path / "demo.events.jsonl"
    expected = write_log(log)
    out = subprocess.run([sys.executable, "-m", "lfd_bridge.replay", str(log)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    same_tasks(out.stdout, expected)
    same_tasks(out.stdout, USECASE.read_text())
    # through rosrun, into a file and into a library
    target = tmp_path / "out.mtdf.yaml"
    out = subprocess.run(["rosrun", "lfd_bridge", "replay_events", str(log), "-o", str(target),
                          "--library", str(tmp_path / "lib"), "--name", "from the log"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "'from the log': 8 keyframes" in out.stderr
    same_tasks(target.read_text(), expected)
    assert TaskLibrary(tmp_path / "lib").event_log("from the log") == log.read_text()
    # a broken log: exit 1 and the line
    lines = log.read_text().splitlines()
    del lines[1]                                    # the first grab
    log.write_text("\n".join(lines) + "\n")
    out = subprocess.run([sys.executable, "-m", "lfd_bridge.replay", str(log)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 1 and out.stdout == ""
    assert "replay: line 2: release of 'blue_box', which was never grabbed" in out.stderr


def test_two_recorders_interleaving_moves_of_the_same_task_each_get_their_own(tmp_path):
    """Two browser tabs with the same task name, moves interleaved: each recording keeps
    its own keyframes and completes with them (issue 21, item 2)."""
    lib = TaskLibrary(tmp_path / "lib")
    m = RecordingManager(lib)
    a, _ = m.start("web_demo", *IDENTITY, overwrite=True)
    b, _ = m.start("web_demo", *IDENTITY, overwrite=True)
    m.event(a, "grab", "blue_box", *IDENTITY)
    m.event(b, "grab", "red_box", *IDENTITY)
    m.event(a, "release", "blue_box", (0.1, 0.2, 0.0), (0.0, 0.0, 0.0, 1.0))
    m.event(b, "release", "red_box", (0.3, 0.4, 0.0), (0.0, 0.0, 0.0, 1.0))
    m.event(b, "grab", "green_box", *IDENTITY)
    m.event(b, "release", "green_box", (0.5, 0.6, 0.0), (0.0, 0.0, 0.0, 1.0))
    view = m.view(a)
    assert view["state"] == "open" and [k[:2] for k in view["keyframes"]] == [("pick", "blue_box"),
                                                                              ("place", "blue_box")]
    _, text_a, _, _ = m.finish(a)
    _, text_b, _, _ = m.finish(b)
    ta, tb = mtdf.parse(text_a), mtdf.parse(text_b)
    assert [(k.type, k.object) for k in ta.keyframes] == [("pick", "blue_box"), ("place", "blue_box")]
    assert np.allclose(ta.keyframes[1].position, [0.1, 0.2, 0.0])
    assert [k.object for k in tb.keyframes] == ["red_box", "red_box", "green_box", "green_box"]
    assert np.allclose(tb.keyframes[3].position, [0.5, 0.6, 0.0])
    assert lib.fetch("web_demo") == text_b                       # the later completion is the file
    assert m.view(a)["mtdf"] == text_a and m.view(a)["state"] == "complete"
    with pytest.raises(RecorderError, match="no recording 'nope' in progress or recently ended"):
        m.view("nope")


def test_at_most_max_recordings_are_open_the_oldest_is_discarded(tmp_path):
    m = RecordingManager(TaskLibrary(tmp_path / "lib"), max_recordings=3)
    ids = [m.start("same", *IDENTITY)[0] for _ in range(3)]
    newest, message = m.start("same", *IDENTITY)
    assert f"the oldest recording {ids[0]}" in message and "at most 3 at once" in message
    assert [r.recording_id for r in m.active()] == ids[1:] + [newest]
    assert m.view(ids[0])["state"] == "abort"

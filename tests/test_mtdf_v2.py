"""MTDF version 2 (docs/mtdf.md): rule descriptors, the keyframe kinds trajectory, articulate,
insert and release, holding rules, Unity frame conversion, dump/parse round trip, and hostile
version 2 documents (Hypothesis, derandomized) read by the same strict reader: every refusal
names the keyframe index, the field and the YAML line."""
import importlib.util
import math
import random
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st
from scipy.spatial.transform import Rotation

from lfd_task_planner import mtdf
from lfd_task_planner.unity import unity_to_ros_position, unity_to_ros_quaternion

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "tests/data/format_v2.mtdf.yaml"
_spec = importlib.util.spec_from_file_location("mtdf_fuzz", REPO / "bench/mtdf_fuzz.py")
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)

SETTINGS = dict(derandomize=True, deadline=None, database=None, print_blob=False,
                suppress_health_check=list(HealthCheck))


def problems_of(text, **kw):
    with pytest.raises(mtdf.MtdfError) as info:
        mtdf.parse(text, **kw)
    errors = info.value.errors
    assert errors and all(len(p.text) <= mtdf.MAX_PROBLEM_CHARS for p in errors)
    return errors


def v2(*keyframes, descriptors="[a, b]", version="version: 2\n"):
    """A document whose keyframe k is on line 4 + k."""
    return f"{version}object_descriptors: {descriptors}\nkeyframes:\n" + "".join(keyframes)


PICK = "- {type: pick, object_descriptor: a}\n"
PICK_B = "- {type: pick, object_descriptor: b}\n"
RELEASE = "- {type: release, object_descriptor: a}\n"
PLACE = ("- {type: place, object_descriptor: a, place_pose: {position: [0.1, 0.2, 0.3], "
         "orientation: [0, 0, 0, 1]}}\n")
POSES = "[{position: [0.1, 0, 0.2], orientation: [0, 0, 0, 1]}, {position: [0.2, 0, 0.2], orientation: [0, 0, 0, 1]}]"
TRAJ = f"- {{type: trajectory, object_descriptor: a, poses: {POSES}, speed: 0.05}}\n"
ART = "- {type: articulate, object_descriptor: a, axis: {point: [0, 0, 0], direction: [0, 0, 1]}, angle: 1.5}\n"
INS = "- {type: insert, object_descriptor: a, direction: [0, 0, -1], depth: 0.02}\n"


# -- every kind, with its values ----------------------------------------------------------
def test_the_format_example_reads_every_kind_with_its_values():
    task = mtdf.parse(EXAMPLE.read_text())
    assert task.version == 2 and task.frame == "ros" and task.name == "every kind of keyframe"
    assert task.object_descriptors == ["marker", "red_part", "valve", "peg"]
    assert list(task.rules) == ["red_part", "valve", "peg"]
    assert [k.type for k in task.keyframes] == ["pick", "place", "pick", "trajectory", "trajectory", "place",
                                                "pick", "articulate", "release", "pick", "insert", "release"]
    assert task.places == {"red_part": 1, "marker": 5}

    red = task.rules["red_part"]
    assert (red.name, red.type, red.color, red.line) == ("red_part", "box", "red", 9)
    assert np.array_equal(red.size_min, [0.03, 0.03, 0.01]) and np.array_equal(red.size_max, [0.06, 0.06, 0.06])
    center, size = red.region["box"]
    assert np.array_equal(center, [0.2, 0.0, 0.05]) and np.array_equal(size, [0.4, 0.6, 0.1])
    assert red.nearest_to is None and red.farthest_from is None and red.rank == 0
    valve = task.rules["valve"]
    assert valve.type == "valve_handle" and np.array_equal(valve.nearest_to, [0.3, 0.2, 0.1]) and valve.rank == 0
    assert valve.color is None and valve.region is None and valve.size_min is None and valve.size_max is None
    peg = task.rules["peg"]
    center, radius, height = peg.region["cylinder"]
    assert np.array_equal(center, [0.1, -0.2, 0.05]) and (radius, height) == (0.15, 0.1)
    assert np.array_equal(peg.farthest_from, [0, 0, 0]) and peg.rank == 1 and peg.line == 18

    square = task.keyframes[3]
    assert square.object == "marker" and square.line == 29
    assert square.poses.shape == (5, 7) and square.poses.dtype == float
    assert np.array_equal(square.poses[:, :3], [[0.3, 0, 0.1], [0.4, 0, 0.1], [0.4, 0.1, 0.1], [0.3, 0.1, 0.1],
                                               [0.3, 0, 0.1]])
    assert np.array_equal(square.poses[:, 3:], [[1, 0, 0, 0]] * 5)           # through the anchor
    assert square.speed == 0.05 and square.times is None
    assert np.array_equal(square.tolerance_position, [0.001] * 3)
    assert np.array_equal(square.tolerance_rotation, [0.01, 0.01, math.inf])   # free about the marker's axis
    timed = task.keyframes[4]
    assert timed.speed is None and np.array_equal(timed.times, [0, 1.5, 3.0]) and timed.times.shape == (3,)
    assert np.array_equal(timed.tolerance_position, [mtdf.DEFAULT_POSITION_TOLERANCE] * 3)
    assert np.array_equal(timed.tolerance_rotation, [mtdf.DEFAULT_ROTATION_TOLERANCE] * 3)

    turn = task.keyframes[7]
    assert np.array_equal(turn.axis_point, [0.3, 0.2, 0.1]) and np.array_equal(turn.axis_direction, [0, 0, 1])
    assert turn.angle == math.pi / 2 and turn.speed == 0.5
    peg_in = task.keyframes[10]
    assert np.array_equal(peg_in.direction, [0, 0, -1]) and peg_in.depth == 0.03 and peg_in.speed == 0.01
    for kf in task.keyframes:                      # each kind's fields only
        used = {"pick": set(), "release": set(), "place": {"position", "orientation"},
                "trajectory": {"poses", "times", "speed", "tolerance_position", "tolerance_rotation"},
                "articulate": {"axis_point", "axis_direction", "angle", "speed"},
                "insert": {"direction", "depth", "speed"}}[kf.type]
        for name in fuzz._V2_FIELDS:
            if name not in used:
                assert getattr(kf, name) is None, (kf.type, name)
    assert fuzz.difference(task, EXAMPLE.read_text()) == ""


def test_defaults_and_normalisation():
    text = v2(PICK, TRAJ.replace("[0, 0, 0, 1]}]", "[0, 0, 0, 1.0009]}]"),
              "- {type: articulate, object_descriptor: a, axis: {point: [1, 2, 3], direction: [0, 3, 4]}, angle: -6.283185307179586}\n",
              "- {type: insert, object_descriptor: a, direction: [0, 0, -2.0e-6], depth: 0.5, speed: 0.1}\n", RELEASE)
    task = mtdf.parse(text)
    assert np.allclose(task.keyframes[1].poses[1, 3:], [0, 0, 0, 1], rtol=0, atol=1e-15)
    turn = task.keyframes[2]
    assert np.allclose(turn.axis_direction, [0, 0.6, 0.8]) and turn.angle == -2 * math.pi
    assert turn.speed == mtdf.DEFAULT_ARTICULATE_SPEED == 0.5
    push = task.keyframes[3]
    assert np.array_equal(push.direction, [0, 0, -1]) and push.depth == 0.5 and push.speed == 0.1
    assert mtdf.parse(v2(PICK, INS, RELEASE)).keyframes[1].speed == mtdf.DEFAULT_INSERT_SPEED == 0.01


def test_version_2_with_only_pick_and_place_and_version_1_unchanged():
    task = mtdf.parse(v2(PICK, PLACE))
    assert task.version == 2 and task.rules == {} and task.keyframes[1].poses is None
    v1 = mtdf.parse(v2(PICK, PLACE, version="version: 1\n"))
    assert v1.version == 1 and v1.rules == {}
    assert mtdf.dump(v1).startswith("version: 1\n")
    usecase = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text())
    assert mtdf.dump(usecase).startswith("version: 1\n") and not mtdf.uses_version_2(usecase)


def test_trajectory_pose_limit():
    pose = "  - {position: [0.1, 0.2, 0.3], orientation: [0, 0, 0, 1]}\n"
    head = ("version: 2\nobject_descriptors: [a]\nkeyframes:\n- {type: pick, object_descriptor: a}\n"
            "- type: trajectory\n  object_descriptor: a\n  speed: 0.1\n  poses:\n")
    tail = "- {type: release, object_descriptor: a}\n"
    task = mtdf.parse(head + pose * mtdf.MAX_TRAJECTORY_POSES + tail)
    assert task.keyframes[1].poses.shape == (1000, 7)
    errs = problems_of(head + pose * (mtdf.MAX_TRAJECTORY_POSES + 1) + tail)
    assert [e.text for e in errs] == ["keyframe 1 (line 9): poses: 1,001 poses; a trajectory keyframe is limited "
                                      "to 1,000 (thin the path, or split it into several keyframes)"]
    assert errs[0].keyframe == 1 and errs[0].line == 9          # where the list starts
    errs = problems_of(head + pose * 1700 + tail)                       # the node limit comes first
    assert "more than 20,000 YAML nodes" in errs[0].text and errs[0].keyframe == 1


# -- refusals: each kind's missing or bad field, with keyframe, field and line -------------
def traj(fields):
    return f"- {{type: trajectory, object_descriptor: a, {fields}}}\n"


BAD_FIELDS = [
    # trajectory
    (traj("speed: 0.05"), "poses: missing; needs a list of at least 2 poses"),
    (traj("poses: [{position: [0, 0, 0], orientation: [0, 0, 0, 1]}], speed: 0.05"),
     "poses: got [{'position': [0, 0, 0], 'orientation': …; needs a list of at least 2 poses"),
    (traj("poses: {position: [0, 0, 0]}, speed: 0.05"), "poses: got {'position': [0, 0, 0]}; needs a list"),
    (traj(f"poses: {POSES.replace('[0.2, 0, 0.2]', '[0.2, 0]')}, speed: 0.05"),
     "poses[1].position: must be 3 numbers, got [0.2, 0]"),
    (traj(f"poses: {POSES.replace('[0.1, 0, 0.2]', '[.nan, 0, 0.2]')}, speed: 0.05"),
     "poses[0].position: NaN or infinite value in [nan, 0.0, 0.2]"),
    (traj(f"poses: {POSES.replace('[0, 0, 0, 1]}]', '[0, 0, 0, 2]}]')}, speed: 0.05"),
     "poses[1].orientation: quaternion [0.0, 0.0, 0.0, 2.0] has norm 2.0000, not 1 (tolerance 0.001)"),
    (traj(f"poses: {POSES.replace('orientation: [0, 0, 0, 1]}, ', 'orientation: [0, 0, 1]}, ')}, speed: 0.05"),
     "poses[0].orientation: must be 4 numbers (x, y, z, w), got [0, 0, 1]"),
    (traj("poses: [{position: [0, 0, 0], orientation: [0, 0, 0, 1]}, [0, 0, 0]], speed: 0.05"),
     "poses[1]: must be a mapping with position [x, y, z] and orientation [x, y, z, w], got [0, 0, 0]"),
    (traj(f"poses: {POSES.replace('}, {', ', time: 1}, {')}, speed: 0.05"), "poses[0]: unknown field 'time'"),
    (traj(f"poses: {POSES}"), "needs speed (m/s along the path, at most 2) or times (s, one per pose)"),
    (traj(f"poses: {POSES}, speed: 0.05, times: [0, 1]"), "speed and times both given; a trajectory has one"),
    (traj(f"poses: {POSES}, speed: 0"), "speed: 0.0 m/s is out of range (more than 0, at most 2)"),
    (traj(f"poses: {POSES}, speed: 2.5"), "speed: 2.5 m/s is out of range (more than 0, at most 2)"),
    (traj(f"poses: {POSES}, speed: -0.1"), "speed: -0.1 m/s is out of range"),
    (traj(f"poses: {POSES}, speed: true"), "speed: must be a number, got True"),
    (traj(f"poses: {POSES}, speed: .nan"), "speed: NaN or infinite value nan"),
    (traj(f"poses: {POSES}, speed: {'9' * 400}"), "speed: 999999999999…(400 digits) is too large for a number"),
    (traj(f"poses: {POSES}, times: [0, 1, 2]"), "times: must be a list of 2 numbers (s, one per pose), got [0, 1, 2]"),
    (traj(f"poses: {POSES}, times: 3"), "times: must be a list of 2 numbers"),
    (traj(f"poses: {POSES}, times: [0.5, 1]"), "times: the first must be 0 (the path's start), got [0.5]"),
    (traj(f"poses: {POSES}, times: [0, 0]"), "times: must increase strictly; times[1] = 0.0 after 0.0"),
    (traj(f"poses: {POSES}, times: [0, '1']"), "times: must be numbers (s), got [0, '1']"),
    (traj(f"poses: {POSES}, times: [0, .inf]"), "times: NaN or infinite value in [0.0, inf]"),
    (traj(f"poses: {POSES}, speed: 1, tolerance: 0.001"), "tolerance: must be a mapping with position [x, y, z] (m)"),
    (traj(f"poses: {POSES}, speed: 1, tolerance: {{position: [0, -0.001, 0]}}"),
     "tolerance.position: [0.0, -0.001, 0.0] has a negative value"),
    (traj(f"poses: {POSES}, speed: 1, tolerance: {{position: [0, 0]}}"), "tolerance.position: must be 3 numbers"),
    (traj(f"poses: {POSES}, speed: 1, tolerance: {{rotation: [FREE, 0, 0]}}"),
     "tolerance.rotation: must be 3 numbers (rad, per axis of the object frame) or 'free', got ['FREE', 0, 0]"),
    (traj(f"poses: {POSES}, speed: 1, tolerance: {{rotation: [free, 0, -1]}}"),
     "tolerance.rotation: ['free', 0, -1] has a negative value"),
    (traj(f"poses: {POSES}, speed: 1, tolerance: {{rotation: [free, 0, .nan]}}"),
     "tolerance.rotation: NaN or infinite value in [0.0, 0.0, nan]"),
    (traj(f"poses: {POSES}, speed: 1, tolerance: {{across: 1}}"), "tolerance: unknown field 'across' (position, rotation)"),
    (traj(f"poses: {POSES}, speed: 1, angle: 1"), "unknown field 'angle' for a trajectory keyframe"),
    # articulate
    ("- {type: articulate, object_descriptor: a, angle: 1}\n",
     "axis: missing; needs point [x, y, z] and direction [x, y, z] relative to the task origin"),
    ("- {type: articulate, object_descriptor: a, axis: {point: [0, 0, 0]}, angle: 1}\n",
     "axis: got {'point': [0, 0, 0]}; needs point [x, y, z] and direction"),
    (ART.replace("direction: [0, 0, 1]", "direction: [0, 0, 0]"),
     "axis.direction: [0.0, 0.0, 0.0] has norm 0, too short to give a direction (at least 1e-06)"),
    (ART.replace("direction: [0, 0, 1]", "direction: [0, 0, 1.0e-7]"), "axis.direction: [0.0, 0.0, 1e-07] has norm 1e-07, too short"),
    (ART.replace("direction: [0, 0, 1]", "direction: [0, 1]"), "axis.direction: must be 3 numbers [x, y, z], got [0, 1]"),
    (ART.replace("point: [0, 0, 0]", "point: [0, 0, .inf]"), "axis.point: NaN or infinite value in [0.0, 0.0, inf]"),
    (ART.replace("direction: [0, 0, 1]}", "direction: [0, 0, 1], origin: 1}"), "axis: unknown field 'origin' (point, direction)"),
    (ART.replace(", angle: 1.5", ""), "angle: missing; the turn in rad (non-zero, at most 2 pi either way)"),
    (ART.replace("angle: 1.5", "angle: 0"), "angle: 0.0 rad; must be non-zero and at most 2 pi (6.283185) either way"),
    (ART.replace("angle: 1.5", "angle: -6.3"), "angle: -6.3 rad; must be non-zero and at most 2 pi"),
    (ART.replace("angle: 1.5", "angle: 90deg"), "angle: must be a number, got '90deg'"),
    (ART.replace("angle: 1.5", "angle: 1.5, speed: 0"), "speed: 0.0 rad/s is out of range (more than 0, at most 6.28319)"),
    (ART.replace("angle: 1.5", "angle: 1.5, speed: 7"), "speed: 7.0 rad/s is out of range"),
    (ART.replace("angle: 1.5", "angle: 1.5, depth: 1"), "unknown field 'depth' for an articulate keyframe"),
    # insert
    ("- {type: insert, object_descriptor: a, depth: 0.02}\n",
     "direction: missing; the insertion direction [x, y, z] relative to the task origin"),
    (INS.replace("[0, 0, -1]", "[0, 0, 0]"), "direction: [0.0, 0.0, 0.0] has norm 0, too short to give a direction"),
    (INS.replace("[0, 0, -1]", "[0, -1]"), "direction: must be 3 numbers [x, y, z], got [0, -1]"),
    (INS.replace(", depth: 0.02", ""), "depth: missing; the insertion depth in m (more than 0, at most 0.5)"),
    (INS.replace("depth: 0.02", "depth: 0"), "depth: 0.0 m is out of range (more than 0, at most 0.5)"),
    (INS.replace("depth: 0.02", "depth: 0.6"), "depth: 0.6 m is out of range"),
    (INS.replace("depth: 0.02", "depth: [0.02]"), "depth: must be a number, got [0.02]"),
    (INS.replace("depth: 0.02", "depth: 0.02, speed: 0.2"), "speed: 0.2 m/s is out of range (more than 0, at most 0.1)"),
    (INS.replace("depth: 0.02", "depth: 0.02, angle: 1"), "unknown field 'angle' for an insert keyframe"),
]


@pytest.mark.parametrize("keyframe,expected", BAD_FIELDS)
def test_each_bad_field_is_refused_with_keyframe_field_and_line(keyframe, expected):
    errs = problems_of(v2(PICK, keyframe, RELEASE))
    assert len(errs) == 1, [e.text for e in errs]
    assert errs[0].text.startswith(f"keyframe 1 (line 5): {expected}"), errs[0].text
    assert (errs[0].keyframe, errs[0].line) == (1, 5)


def test_release_takes_no_other_field():
    errs = problems_of(v2(PICK, RELEASE.replace("}", ", depth: 0.1}")))
    assert [e.text for e in errs] == ["keyframe 1 (line 5): unknown field 'depth' for a release keyframe"]


def test_block_style_fields_are_reported_at_their_own_line():
    text = ("version: 2\nobject_descriptors: [a]\nkeyframes:\n- {type: pick, object_descriptor: a}\n"
            "- type: trajectory\n"              # 5
            "  object_descriptor: a\n"
            "  poses:\n"
            "  - position: [0, 0, 0]\n"          # 8
            "    orientation: [0, 0, 0, 1]\n"
            "  - position: [0, 0]\n"             # 10
            "    orientation: [0, 0, 0, 1]\n"
            "  times: [0, 2]\n"
            "  tolerance:\n"                     # 13
            "    rotation: [0, 0, -1]\n"         # 14
            "- type: articulate\n"               # 15
            "  object_descriptor: a\n"
            "  axis:\n"
            "    point: [0, 0, 0]\n"
            "    direction: [0, 0, 0]\n"         # 19
            "  angle: 9\n"                       # 20
            "- {type: release, object_descriptor: a}\n")
    errs = problems_of(text)
    assert [(e.keyframe, e.line, e.text.split(": ")[1]) for e in errs] == [
        (1, 10, "poses[1].position"), (1, 14, "tolerance.rotation"), (2, 19, "axis.direction"), (2, 20, "angle")]
    assert errs[0].text.startswith("keyframe 1 (line 10): poses[1].position: must be 3 numbers")


# -- holding rules -------------------------------------------------------------------------
@pytest.mark.parametrize("keyframes,expected", [
    ((TRAJ,), ["keyframe 0 (line 4): moves 'a' along a path without holding it (holding nothing); a trajectory "
               "keyframe needs its object picked before"]),
    ((ART,), ["keyframe 0 (line 4): turns 'a' without holding it (holding nothing); an articulate keyframe needs "
              "its object picked before"]),
    ((INS,), ["keyframe 0 (line 4): inserts 'a' without holding it (holding nothing); an insert keyframe needs "
              "its object picked before"]),
    ((PICK_B, TRAJ, "- {type: release, object_descriptor: b}\n"),
     ["keyframe 1 (line 5): moves 'a' along a path without holding it (holding 'b'); a trajectory keyframe needs "
      "its object picked before"]),
    ((RELEASE,), ["keyframe 0 (line 4): releases 'a' without a preceding pick of it (holding nothing)"]),
    ((PICK_B, RELEASE), ["keyframe 1 (line 5): releases 'a' without a preceding pick of it (holding 'b')"]),
    ((PICK, RELEASE, RELEASE), ["keyframe 2 (line 6): releases 'a' without a preceding pick of it (holding nothing)"]),
    ((PICK, RELEASE, PLACE), ["keyframe 2 (line 6): places 'a' without a preceding pick of it (holding nothing)"]),
    ((PICK, TRAJ), ["keyframe 0 (line 4): the task ends while 'a' (picked at keyframe 0) is still held"]),
    ((PICK, INS, ART), ["keyframe 0 (line 4): the task ends while 'a' (picked at keyframe 0) is still held"]),
    ((PICK, INS, PICK_B), ["keyframe 2 (line 6): picks 'b' while still holding 'a' (picked at keyframe 0)",
                           "keyframe 2 (line 6): the task ends while 'b' (picked at keyframe 2) is still held"]),
    ((PICK, TRAJ, PICK), ["keyframe 2 (line 6): picks 'a' again: it is already held since keyframe 0",
                          "keyframe 2 (line 6): the task ends while 'a' (picked at keyframe 2) is still held"]),
])
def test_holding_rules(keyframes, expected):
    errs = problems_of(v2(*keyframes))
    assert [e.text for e in errs] == expected
    assert all(e.keyframe >= 0 and e.line >= 4 for e in errs)


@pytest.mark.parametrize("keyframes", [(PICK, TRAJ, ART, INS, RELEASE), (PICK, TRAJ, PLACE), (PICK, RELEASE),
                                       (PICK, INS, RELEASE, PICK, ART, TRAJ, PLACE), (PICK, PLACE, PICK, RELEASE)])
def test_holding_sequences_that_are_fine(keyframes):
    assert [k.type for k in mtdf.parse(v2(*keyframes)).keyframes] == [k.split(",")[0].split()[-1] for k in keyframes]


# -- version 2 in a version 1 document -----------------------------------------------------
@pytest.mark.parametrize("version", ["", "version: 1\n"])
@pytest.mark.parametrize("kind,keyframe", [("trajectory", TRAJ), ("articulate", ART), ("insert", INS)])
def test_version_2_kinds_in_a_version_1_document(version, kind, keyframe):
    errs = problems_of(v2(PICK, keyframe, RELEASE, version=version))
    line = 4 if version else 3
    assert [e.text for e in errs] == [
        f"keyframe 1 (line {line + 1}): type: {'an' if kind[0] in 'ai' else 'a'} {kind} keyframe needs version: 2",
        f"keyframe 2 (line {line + 2}): type: a release keyframe needs version: 2"]
    assert [(e.keyframe, e.line) for e in errs] == [(1, line + 1), (2, line + 2)]


def test_version_2_fields_and_rules_in_a_version_1_document():
    errs = problems_of(v2(PICK, PLACE.replace("place_pose", "speed: 1, place_pose"), version="version: 1\n"))
    assert [e.text for e in errs] == ["keyframe 1 (line 5): unknown field 'speed' for a place keyframe"]
    errs = problems_of(v2(PICK, PLACE, descriptors="[a, {name: r, rule: {color: red}}]", version="version: 1\n"))
    assert [e.text for e in errs] == ["task (line 2): object_descriptors: must be a non-empty list of object ids "
                                      "(strings) (rule descriptors need version: 2)"]
    errs = problems_of(v2(PICK, PLACE, descriptors="[a, {name: r, rule: {color: red}}]", version="version: 3\n"))
    assert errs[0].text == "task (line 1): version: 3 is not supported (this planner reads version 1 or 2, the integer)"


# -- rule descriptors ----------------------------------------------------------------------
def rule_doc(rule, name="r"):
    """The rule is descriptor 1, on line 5."""
    return ("version: 2\nobject_descriptors:\n- a\n"
            f"- name: {name}\n  rule: {rule}\n"
            "keyframes:\n- {type: pick, object_descriptor: r}\n- {type: release, object_descriptor: r}\n")


BAD_RULES = [
    ("{nearest_to: [0, 0, 0]}", "object_descriptors[1].rule: names no property; give at least one of type, color, "
                                "size, region"),
    ("{}", "object_descriptors[1].rule: names no property"),
    ("{nearest_to: [0, 0, 0], rank: 0}", "object_descriptors[1].rule: names no property"),
    ("{color: red, nearest_to: [0, 0, 0], farthest_from: [1, 0, 0]}",
     "object_descriptors[1].rule: nearest_to and farthest_from both given; a rule orders by one of them"),
    ("{color: red, nearest_to: [0, 0, 0], rank: -1}",
     "object_descriptors[1].rule.rank: must be an integer from 0 to 10,000 (0: the first in order), got -1"),
    ("{color: red, nearest_to: [0, 0, 0], rank: 1.0}", "object_descriptors[1].rule.rank: must be an integer"),
    ("{color: red, nearest_to: [0, 0, 0], rank: true}", "object_descriptors[1].rule.rank: must be an integer"),
    ("{color: red, nearest_to: [0, 0, 0], rank: 10001}", "object_descriptors[1].rule.rank: must be an integer"),
    ("{color: red, rank: 1}", "object_descriptors[1].rule.rank: needs nearest_to or farthest_from (the order"),
    ("{region: {box: {center: [0, 0, 0], size: [1, 1, 1]}, cylinder: {center: [0, 0, 0], radius: 1, height: 1}}}",
     "object_descriptors[1].rule.region: must be a mapping with one of box {center, size} or cylinder"),
    ("{region: {sphere: {center: [0, 0, 0], radius: 1}}}", "object_descriptors[1].rule.region: must be a mapping"),
    ("{region: [0, 0, 0]}", "object_descriptors[1].rule.region: must be a mapping with one of box"),
    ("{region: {box: {center: [0, 0, 0]}}}", "object_descriptors[1].rule.region.box: size is missing"),
    ("{region: {box: [0, 0, 0]}}", "object_descriptors[1].rule.region.box: must be a mapping with center, size"),
    ("{region: {box: {center: [0, 0, 0], size: [1, 0, 1]}}}",
     "object_descriptors[1].rule.region.box.size: [1.0, 0.0, 1.0] must be positive on every axis"),
    ("{region: {box: {center: [0, 0], size: [1, 1, 1]}}}",
     "object_descriptors[1].rule.region.box.center: must be 3 numbers [x, y, z] (m), got [0, 0]"),
    ("{region: {box: {center: [0, 0, 0], size: [1, 1, 1], angle: 1}}}",
     "object_descriptors[1].rule.region.box: unknown field 'angle' (center, size)"),
    ("{region: {cylinder: {center: [0, 0, 0], radius: -1, height: 1}}}",
     "object_descriptors[1].rule.region.cylinder.radius: -1.0 must be positive (m)"),
    ("{region: {cylinder: {center: [0, 0, 0], radius: 1}}}", "object_descriptors[1].rule.region.cylinder: height is missing"),
    ("{region: {cylinder: {center: [0, 0, 0], radius: 1, height: .inf}}}",
     "object_descriptors[1].rule.region.cylinder.height: NaN or infinite value inf"),
    ("{color: pink}", "object_descriptors[1].rule.color: 'pink' is not a colour name (red, green, blue, yellow, "
                      "orange, purple, cyan, magenta, white, black, gray, brown)"),
    ("{color: Red}", "object_descriptors[1].rule.color: 'Red' is not a colour name"),
    ("{color: [1, 0, 0]}", "object_descriptors[1].rule.color: [1, 0, 0] is not a colour name"),
    ("{type: 7}", "object_descriptors[1].rule.type: must be text (the scene object's type), got 7"),
    ("{type: ''}", "object_descriptors[1].rule.type: must be text"),
    ("{size: {min: [0.1, 0.1, 0.1], max: [0.2, 0.05, 0.2]}}",
     "object_descriptors[1].rule.size: min [0.1, 0.1, 0.1] exceeds max [0.2, 0.2, 0.05] (each sorted descending): "
     "it matches nothing"),
    ("{size: {min: [0.1, -0.1, 0.1]}}", "object_descriptors[1].rule.size.min: [0.1, -0.1, 0.1] has a negative extent"),
    ("{size: {max: [0.1, 0.1]}}", "object_descriptors[1].rule.size.max: must be 3 numbers (m), got [0.1, 0.1]"),
    ("{size: {}}", "object_descriptors[1].rule.size: must be a mapping with min and/or max"),
    ("{size: {mid: [1, 1, 1]}}", "object_descriptors[1].rule.size: must be a mapping with min and/or max"),
    ("{color: red, shape: box}", "object_descriptors[1].rule: unknown field 'shape' (type, color, size, region, "
                                 "nearest_to, farthest_from, rank)"),
    ("{color: red, nearest_to: [0, 0]}", "object_descriptors[1].rule.nearest_to: must be 3 numbers [x, y, z] (m)"),
    ("{color: red, farthest_from: [0, .nan, 0]}",
     "object_descriptors[1].rule.farthest_from: NaN or infinite value in [0.0, nan, 0.0]"),
    ("red", "object_descriptors[1].rule: must be a mapping, got 'red'; a rule has at least one of type, color, size, "
            "region"),
]


@pytest.mark.parametrize("rule,expected", BAD_RULES)
def test_each_bad_rule_is_refused_with_field_and_line(rule, expected):
    errs = problems_of(rule_doc(rule))
    assert len(errs) == 1, [e.text for e in errs]
    assert errs[0].text.startswith(f"task (line 5): {expected}"), errs[0].text
    assert (errs[0].keyframe, errs[0].line) == (-1, 5)


@pytest.mark.parametrize("descriptors,expected", [
    ("[a, {name: r}]", "task (line 2): object_descriptors[1].rule: missing; a rule has at least one of"),
    ("[a, {rule: {color: red}}]", "task (line 2): object_descriptors[1].name: missing or not a string"),
    ("[a, {name: 5, rule: {color: red}}]", "task (line 2): object_descriptors[1].name: missing or not a string "
                                           "(the name keyframes use in object_descriptor), got 5"),
    ("[a, {name: r, rule: {color: red}, why: x}]",
     "task (line 2): object_descriptors[1]: unknown field 'why' (a rule descriptor has name and rule)"),
    ("[a, {name: a, rule: {color: red}}]",
     "task (line 2): object_descriptors: 'a' is listed twice (object_descriptors[0] and [1])"),
    ("[a, r, {name: r, rule: {color: red}}]",
     "task (line 2): object_descriptors: 'r' is listed twice (object_descriptors[1] and [2])"),
    ("[a, 7]", "task (line 2): object_descriptors[1]: must be an object id (a string) or a rule ({name, rule}), got 7"),
    ("[a, '']", "task (line 2): object_descriptors[1]: must be an object id"),
    ("[]", "task (line 2): object_descriptors: must be a non-empty list of object ids (strings) and rules"),
    (f"[a, {'b' * 257}]", "task (line 2): object_descriptors[1]: 257 characters; an object id is limited to 256"),
    (f"[a, {{name: {'r' * 257}, rule: {{color: red}}}}]",
     "task (line 2): object_descriptors[1].name: 257 characters; a name is limited to 256"),
])
def test_bad_descriptors(descriptors, expected):
    errs = problems_of(v2(PICK, RELEASE, descriptors=descriptors))
    assert errs[0].text.startswith(expected), [e.text for e in errs]
    assert (errs[0].keyframe, errs[0].line) == (-1, 2)


def test_rule_fields_in_block_style_are_reported_at_their_lines():
    text = ("version: 2\nobject_descriptors:\n- a\n- name: r\n  rule:\n"
            "    color: teal\n"                          # 6
            "    region:\n"
            "      cylinder:\n"                          # 8
            "        center: [0, 0, 0]\n"
            "        radius: 0\n"                        # 10
            "        height: 1\n"
            "    rank: -2\n"                             # 12
            "keyframes:\n- {type: pick, object_descriptor: r}\n- {type: release, object_descriptor: r}\n")
    errs = problems_of(text)
    assert [(e.line, e.text.split(": ")[1]) for e in errs] == [
        (6, "object_descriptors[1].rule.color"), (10, "object_descriptors[1].rule.region.cylinder.radius"),
        (12, "object_descriptors[1].rule.rank")]


def test_keyframes_use_rule_names_and_rules_are_not_checked_against_the_scene():
    text = rule_doc("{color: red}")
    task = mtdf.parse(text, scene_objects={"a"})
    assert task.object_descriptors == ["a", "r"] and task.rules["r"].line == 4
    assert [k.object for k in task.keyframes] == ["r", "r"]
    errs = problems_of(text, scene_objects={"red_box"})
    assert [e.text for e in errs] == ["task (line 3): object_descriptors: 'a' is not an object of the planning scene"]
    errs = problems_of(text.replace("object_descriptor: r}\n- {type: release", "object_descriptor: z}\n- {type: release"))
    assert errs[0].text == "keyframe 0 (line 7): object_descriptor: 'z' is not declared in object_descriptors"


def test_every_rule_key_and_sorted_sizes():
    rule = ("{type: box, color: green, size: {min: [0.01, 0.03, 0.02], max: [0.05, 0.04, 0.06]}, "
            "region: {box: {center: [0.1, 0.2, 0.3], size: [0.4, 0.5, 0.6]}}, farthest_from: [1, 2, 3], rank: 3}")
    r = mtdf.parse(rule_doc(rule)).rules["r"]
    assert (r.type, r.color, r.rank) == ("box", "green", 3)
    assert list(r.size_min) == [0.03, 0.02, 0.01] and list(r.size_max) == [0.06, 0.05, 0.04]
    assert r.size_min.flags.writeable and r.size_min.strides == (8,)       # a plain array, not a view
    assert list(r.farthest_from) == [1, 2, 3] and r.nearest_to is None
    only_max = mtdf.parse(rule_doc("{size: {max: [0.1, 0.3, 0.2]}}")).rules["r"]
    assert only_max.size_min is None and list(only_max.size_max) == [0.3, 0.2, 0.1]
    assert set(mtdf.COLOR_NAMES) == {"red", "green", "blue", "yellow", "orange", "purple", "cyan", "magenta",
                                     "white", "black", "gray", "brown"}


# -- Unity frame ---------------------------------------------------------------------------
UNITY = """version: 2
frame: unity
object_descriptors:
- name: handle
  rule:
    type: valve_handle
    region: {box: {center: [0.1, 0.2, 0.3], size: [0.2, 0.4, 0.6]}}
    nearest_to: [1, 2, 3]
- name: peg
  rule: {type: peg, region: {cylinder: {center: [0.3, 0.05, 0.4], radius: 0.1, height: 0.2}}, farthest_from: [-1, 0, 2]}
keyframes:
- {type: pick, object_descriptor: handle}
- {type: articulate, object_descriptor: handle, axis: {point: [0.1, 0.2, 0.3], direction: [0.2, 0.9, -0.1]}, angle: 1.2}
- {type: trajectory, object_descriptor: handle, poses: [{position: [0.1, 0.2, 0.3], orientation: [0.1, 0.7, -0.1, 0.7]},
   {position: [0.2, 0.25, 0.3], orientation: [0.0, 0.6, 0.0, 0.8]}], speed: 0.1,
   tolerance: {position: [0.001, 0.002, 0.003], rotation: [free, 0.02, 0.03]}}
- {type: release, object_descriptor: handle}
- {type: pick, object_descriptor: peg}
- {type: insert, object_descriptor: peg, direction: [0, -1, 1], depth: 0.04}
- {type: release, object_descriptor: peg}
"""


def test_unity_conversion_of_every_version_2_field():
    task = mtdf.parse(UNITY)
    assert task.frame == "unity"
    handle, peg = task.rules["handle"], task.rules["peg"]
    center, size = handle.region["box"]
    assert np.array_equal(center, unity_to_ros_position([0.1, 0.2, 0.3]))
    assert np.array_equal(size, [0.6, 0.2, 0.4])                         # extents: (z, x, y), unsigned
    assert np.array_equal(handle.nearest_to, [3, -1, 2])
    center, radius, height = peg.region["cylinder"]
    assert np.array_equal(center, [0.4, -0.3, 0.05]) and (radius, height) == (0.1, 0.2)   # Unity's up is ROS's
    assert np.array_equal(peg.farthest_from, [2, 1, 0])

    turn, path, push = task.keyframes[1], task.keyframes[2], task.keyframes[5]
    assert np.array_equal(turn.axis_point, unity_to_ros_position([0.1, 0.2, 0.3]))
    d = np.array([0.2, 0.9, -0.1]) / np.linalg.norm([0.2, 0.9, -0.1])
    assert np.allclose(turn.axis_direction, [-d[2], d[0], -d[1]]) and turn.angle == 1.2   # a quaternion's axis
    for k, (p, q) in enumerate([([0.1, 0.2, 0.3], [0.1, 0.7, -0.1, 0.7]), ([0.2, 0.25, 0.3], [0.0, 0.6, 0.0, 0.8])]):
        q = np.array(q) / np.linalg.norm(q)
        assert np.array_equal(path.poses[k, :3], unity_to_ros_position(p))
        assert np.allclose(path.poses[k, 3:], unity_to_ros_quaternion(q), rtol=0, atol=1e-15)
    assert np.array_equal(path.tolerance_position, [0.003, 0.001, 0.002])   # per object axis: (z, x, y)
    assert np.array_equal(path.tolerance_rotation, [0.03, math.inf, 0.02])
    s = 1 / math.sqrt(2)
    assert np.allclose(push.direction, unity_to_ros_position([0, -s, s]))
    assert fuzz.difference(task, UNITY) == ""


def test_unity_articulation_and_insertion_are_the_same_motion_in_ros():
    """Turning a grasp about the axis in Unity's coordinates (Unity's rotation formula, as
    Quaternion.AngleAxis) and converting gives what turning the converted grasp about the
    converted axis by the read angle gives; the same for an insertion."""
    task = mtdf.parse(UNITY)
    turn, push = task.keyframes[1], task.keyframes[5]
    d_unity = np.array([0.2, 0.9, -0.1]) / np.linalg.norm([0.2, 0.9, -0.1])
    p_unity = np.array([0.1, 0.2, 0.3])
    turn_unity = Rotation.from_rotvec(1.2 * d_unity)
    turn_ros = Rotation.from_rotvec(turn.angle * turn.axis_direction)
    rng = np.random.default_rng(1)
    for _ in range(10):
        x_unity = rng.normal(size=3)
        q_unity = Rotation.random(random_state=int(rng.integers(1 << 30)))
        moved = turn_unity.apply(x_unity - p_unity) + p_unity
        x_ros = np.array(unity_to_ros_position(x_unity))
        assert np.allclose(unity_to_ros_position(moved), turn_ros.apply(x_ros - turn.axis_point) + turn.axis_point)
        q_end = unity_to_ros_quaternion((turn_unity * q_unity).as_quat())
        q_ros = Rotation.from_quat(unity_to_ros_quaternion(q_unity.as_quat()))
        assert np.allclose(Rotation.from_quat(q_end).as_matrix(), (turn_ros * q_ros).as_matrix())
        inserted = x_unity + 0.04 * np.array([0, -1, 1]) / math.sqrt(2)
        assert np.allclose(unity_to_ros_position(inserted), x_ros + push.depth * push.direction)


# -- dump / parse --------------------------------------------------------------------------
def same_task(a, b):
    """'' when two Tasks hold the same descriptors, rules and keyframes (to 1e-12)."""
    if a.object_descriptors != b.object_descriptors or list(a.rules) != list(b.rules) or a.name != b.name:
        return f"descriptors {a.object_descriptors} / {b.object_descriptors}, rules {list(a.rules)} / {list(b.rules)}"
    close = lambda x, y: (x is None and y is None) or (x is not None and y is not None and np.shape(x) == np.shape(y)  # noqa: E731
                                                       and np.allclose(x, y, rtol=1e-12, atol=1e-15))
    for name in a.rules:
        ra, rb = a.rules[name], b.rules[name]
        if (ra.name, ra.type, ra.color, ra.rank) != (rb.name, rb.type, rb.color, rb.rank):
            return f"rule {name}: {ra} / {rb}"
        for key in ("size_min", "size_max", "nearest_to", "farthest_from"):
            if not close(getattr(ra, key), getattr(rb, key)):
                return f"rule {name}.{key}"
        if (ra.region is None) != (rb.region is None) or (ra.region and (
                list(ra.region) != list(rb.region) or not all(close(x, y) for x, y in zip(*ra.region.values(),
                                                                                         *rb.region.values())))):
            return f"rule {name}.region: {ra.region} / {rb.region}"
    if len(a.keyframes) != len(b.keyframes):
        return "keyframe count"
    for ka, kb in zip(a.keyframes, b.keyframes):
        if (ka.index, ka.type, ka.object) != (kb.index, kb.type, kb.object):
            return f"keyframe {ka.index}: {ka.type} {ka.object} / {kb.type} {kb.object}"
        for key in fuzz._V2_FIELDS:
            if not close(getattr(ka, key), getattr(kb, key)):
                return f"keyframe {ka.index}.{key}: {getattr(ka, key)} / {getattr(kb, key)}"
    return ""


@pytest.mark.parametrize("text", [EXAMPLE.read_text(), UNITY, v2(PICK, TRAJ, ART, INS, RELEASE)])
def test_dump_round_trip(text):
    task = mtdf.parse(text)
    dumped = mtdf.dump(task)
    assert dumped.startswith("version: 2\nframe: ros\n")
    again = mtdf.parse(dumped)
    assert again.version == 2 and again.frame == "ros"
    assert same_task(task, again) == ""
    assert mtdf.dump(again) == dumped or same_task(again, mtdf.parse(mtdf.dump(again))) == ""


_finite = dict(allow_nan=False, allow_infinity=False)


def _vec(draw, lo=-2.0, hi=2.0, n=3):
    return draw(st.lists(st.floats(lo, hi, **_finite) | st.integers(math.ceil(lo), math.floor(hi)),
                         min_size=n, max_size=n))


def _quat(draw):
    q = draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: sum(v * v for v in q) > 0.01))
    norm = math.sqrt(sum(v * v for v in q))
    return [v / norm for v in q]


def _direction(draw):
    return draw(st.lists(st.floats(-3, 3), min_size=3, max_size=3).filter(lambda v: math.hypot(*v) > 1e-3))


@st.composite
def v2_data(draw):
    """A valid version 2 task as data: ids and rules in some order, each object picked, moved
    by 0 to 2 of trajectory / articulate / insert, then placed or released."""
    ids = draw(st.lists(st.sampled_from(["a", "b", "c"]) | st.text(min_size=1, max_size=6), max_size=2, unique=True))
    descriptors = list(ids)
    for j in range(draw(st.integers(0 if ids else 1, 2))):
        rule = {}
        for prop in draw(st.lists(st.sampled_from(mtdf.RULE_PROPERTIES), min_size=1, max_size=4, unique=True)):
            if prop == "type":
                rule["type"] = draw(st.sampled_from(["box", "peg", "valve_handle"]) | st.text(min_size=1, max_size=8))
            elif prop == "color":
                rule["color"] = draw(st.sampled_from(mtdf.COLOR_NAMES))
            elif prop == "size":
                low = _vec(draw, 0.0, 0.5)
                high = [x + d for x, d in zip(low, _vec(draw, 0.0, 0.5))]
                rule["size"] = draw(st.sampled_from([{"min": low}, {"max": high}, {"min": low, "max": high}]))
            elif draw(st.booleans()):
                rule["region"] = {"box": {"center": _vec(draw), "size": _vec(draw, 0.01, 2)}}
            else:
                rule["region"] = {"cylinder": {"center": _vec(draw), "radius": draw(st.floats(0.01, 2)),
                                               "height": draw(st.floats(0.01, 2))}}
        order = draw(st.sampled_from([None, "nearest_to", "farthest_from"]))
        if order:
            rule[order] = _vec(draw)
            if draw(st.booleans()):
                rule["rank"] = draw(st.integers(0, mtdf.MAX_RULE_RANK))
        name = f"rule_{j}"
        while name in descriptors:
            name += "_"
        descriptors.insert(draw(st.integers(0, len(descriptors))), {"name": name, "rule": rule})
    names = [d["name"] if isinstance(d, dict) else d for d in descriptors]
    keyframes = []
    for obj in draw(st.lists(st.sampled_from(names), min_size=1, max_size=3)):
        keyframes.append({"type": "pick", "object_descriptor": obj})
        for kind in draw(st.lists(st.sampled_from(mtdf.HOLDING_KINDS), max_size=2)):
            kf = {"type": kind, "object_descriptor": obj}
            if kind == "trajectory":
                n = draw(st.integers(2, 5))
                kf["poses"] = [{"position": _vec(draw), "orientation": _quat(draw)} for _ in range(n)]
                if draw(st.booleans()):
                    kf["speed"] = draw(st.floats(1e-3, mtdf.MAX_TRAJECTORY_SPEED))
                else:
                    steps = draw(st.lists(st.floats(1e-3, 10), min_size=n - 1, max_size=n - 1))
                    kf["times"] = [0] + list(np.cumsum(steps).tolist())
                if draw(st.booleans()):
                    tol = {}
                    if draw(st.booleans()):
                        tol["position"] = _vec(draw, 0.0, 0.1)
                    if draw(st.booleans()):
                        tol["rotation"] = [draw(st.sampled_from(["free", 0.01]) | st.floats(0, 3)) for _ in range(3)]
                    kf["tolerance"] = tol
            elif kind == "articulate":
                kf["axis"] = {"point": _vec(draw), "direction": _direction(draw)}
                kf["angle"] = draw(st.floats(1e-3, mtdf.MAX_ARTICULATE_ANGLE)) * draw(st.sampled_from([1, -1]))
                if draw(st.booleans()):
                    kf["speed"] = draw(st.floats(1e-3, mtdf.MAX_ARTICULATE_SPEED))
            else:
                kf["direction"] = _direction(draw)
                kf["depth"] = draw(st.floats(1e-4, mtdf.MAX_INSERT_DEPTH))
                if draw(st.booleans()):
                    kf["speed"] = draw(st.floats(1e-4, mtdf.MAX_INSERT_SPEED))
            keyframes.append(kf)
        if draw(st.booleans()):
            keyframes.append({"type": "release", "object_descriptor": obj})
        else:
            keyframes.append({"type": "place", "object_descriptor": obj,
                              "place_pose": {"position": _vec(draw), "orientation": _quat(draw)}})
    data = {"version": 2, "object_descriptors": descriptors, "keyframes": keyframes}
    for key, good in [("frame", st.sampled_from(["ros", "unity"])), ("name", st.text(max_size=20)),
                      ("description", st.text(max_size=20))]:
        if draw(st.booleans()):
            data[key] = draw(good)
    return data


def _write(draw, data):
    return yaml.safe_dump(data, sort_keys=draw(st.booleans()), allow_unicode=draw(st.booleans()),
                          default_flow_style=draw(st.sampled_from([None, True, False])))


@settings(max_examples=250, **SETTINGS)
@given(st.data())
def test_generated_version_2_documents_read_like_yaml_and_round_trip(data):
    text = _write(data.draw, data.draw(v2_data()))
    task = mtdf.parse(text)
    assert task.version == 2
    assert fuzz.difference(task, text) == ""          # what yaml.safe_load reads (bench/mtdf_fuzz.py)
    dumped = mtdf.dump(task)
    again = mtdf.parse(dumped)
    assert same_task(task, again) == "", dumped
    assert same_task(again, mtdf.parse(mtdf.dump(again))) == ""


_scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.integers(min_value=10 ** 300), st.floats(),
                     st.text(max_size=12), st.sampled_from(list(mtdf.KINDS) + list(mtdf.COLOR_NAMES) +
                                                           ["free", "a", "rule_0", "box", "cylinder", "<<", "~"]))
_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=5) |
                       st.dictionaries(st.sampled_from(fuzz.KEYS) | st.text(max_size=4), inner, max_size=4),
                       max_leaves=12)


@settings(max_examples=300, **SETTINGS)
@given(st.data())
def test_version_2_documents_with_anything_in_places_only_raise_mtdf_errors(data):
    """0 to 3 places of a valid version 2 task replaced by anything (or deleted): parse
    returns the task YAML reads or raises MtdfError, fast, with short messages."""
    doc = data.draw(v2_data())
    for _ in range(data.draw(st.integers(1, 3))):
        slots, todo = [], [doc]
        while todo:
            c = todo.pop()
            for k in (list(c) if isinstance(c, dict) else range(len(c))):
                slots.append((c, k))
                if isinstance(c[k], (dict, list)):
                    todo.append(c[k])
        c, k = slots[data.draw(st.integers(0, len(slots) - 1))]
        if isinstance(c, dict) and data.draw(st.integers(0, 4)) == 0:
            del c[k]
        else:
            c[k] = data.draw(_values)
    r = fuzz.check(_write(data.draw, doc))
    assert r["outcome"] in ("accepted", "refused") and not r["wrong"], r["wrong"]
    assert r["seconds"] < 1.0


@settings(max_examples=300, **SETTINGS)
@given(st.randoms(use_true_random=True))
def test_version_2_mutations_only_raise_mtdf_errors(rng):
    """bench/mtdf_fuzz.py's version 2 mutation (m_v2), then maybe another, on every base."""
    text = rng.choice(fuzz.BASES)
    for _ in range(rng.choice([1, 1, 2])):
        text = fuzz.m_v2(rng, text) if rng.random() < 0.7 else rng.choice(fuzz.MUTATIONS)[0](rng, text)
    r = fuzz.check(text)
    assert r["outcome"] in ("accepted", "refused") and not r["wrong"], r["wrong"]
    assert r["seconds"] < 1.0


def test_the_fuzz_bench_covers_version_2():
    rng = random.Random(0)
    outcomes = {"accepted": 0, "refused": 0}
    for _ in range(200):
        text = fuzz.m_v2(rng, rng.choice(fuzz.BASES[6:]))
        r = fuzz.check(text)
        assert r["outcome"] in outcomes and not r["wrong"], r["wrong"]
        outcomes[r["outcome"]] += 1
    assert outcomes["accepted"] > 20 and outcomes["refused"] > 80, outcomes
    assert all(mtdf.parse(b).version == 2 for b in fuzz.BASES[6:])
    kinds = {k.type for b in fuzz.BASES[6:] for k in mtdf.parse(b).keyframes}
    assert kinds == set(mtdf.KINDS)

"""MTDF parsing and validation: every error names the keyframe, field and line."""
import math
from pathlib import Path

import numpy as np
import pytest

from lfd_task_planner import mtdf
from lfd_task_planner.unity import (ros_to_unity_position, ros_to_unity_quaternion,
                                    unity_to_ros_position, unity_to_ros_quaternion)

REPO = Path(__file__).resolve().parents[1]
USECASE = REPO / "tests/data/usecase_task.mtdf.yaml"


def errors_of(text, **kw):
    with pytest.raises(mtdf.MtdfError) as info:
        mtdf.parse(text, **kw)
    return [p.text for p in info.value.errors]


def test_usecase_task_parses_in_ros_frame():
    task = mtdf.parse(USECASE.read_text())
    assert task.frame == "unity"
    assert [k.type for k in task.keyframes] == ["pick", "place"] * 4
    assert [k.object for k in task.keyframes[::2]] == ["blue_box", "yellow_box", "red_box", "green_box"]
    blue = task.keyframes[1]
    assert np.allclose(blue.position, [0.321, -0.534, 0.0237])      # Unity (x,y,z) -> (z,-x,y)
    heights = [k.position[2] for k in task.keyframes[1::2]]
    assert heights == sorted(heights)                              # the stack rises box by box
    for k in task.keyframes[1::2]:
        assert abs(np.linalg.norm(k.orientation) - 1.0) < 1e-12


def test_dump_round_trip():
    task = mtdf.parse(USECASE.read_text())
    again = mtdf.parse(mtdf.dump(task))
    for a, b in zip(task.keyframes, again.keyframes):
        assert (a.type, a.object) == (b.type, b.object)
        if a.type == "place":
            assert np.allclose(a.position, b.position) and np.allclose(a.orientation, b.orientation)


def test_appendix_c_as_printed_is_rejected_with_line(shared_dir):
    text = (shared_dir / "usecase/appendix_c_as_printed.mtdf.yaml").read_text()
    errs = errors_of(text)
    assert errs == ["not valid YAML: line 8, column 94: expected ',' or '}', but got '<scalar>'"]
    # with the commas restored, the first orientation is the next problem
    errs = errors_of(text.replace("] orientation", "], orientation"))
    assert len(errs) == 1
    assert errs[0].startswith("keyframe 1 (line 8): place_pose.orientation:") and "norm 6.29" in errs[0]


PICK = "- {type: pick, object_descriptor: a}\n"
PLACE = "- {type: place, object_descriptor: a, place_pose: {position: [0.1, 0.2, 0.3], orientation: [0, 0, 0, 1]}}\n"


def doc(keyframes, descriptors="[a, b]", extra=""):
    return f"object_descriptors: {descriptors}\n{extra}keyframes:\n{keyframes}"


@pytest.mark.parametrize("text,expected", [
    ("[1, 2", "not valid YAML: line 1"),
    ("just a string", "task: the document must be a mapping"),
    (doc(PICK + PLACE, descriptors="[]"), "object_descriptors: must be a non-empty list"),
    (doc(PICK + PLACE, descriptors="[a, a]"), "object_descriptors: 'a' is listed twice"),
    (doc(PICK + PLACE, extra="colour: red\n"), "task (line 2): unknown top-level key 'colour'"),
    (doc(PICK + PLACE, extra="frame: blender\n"), "frame: 'blender' is neither"),
    (doc(PICK + PLACE, extra="version: 7\n"), "version: 7 is not supported"),
    (doc(""), "keyframes: must be a non-empty list"),
    (doc("- {type: wave, object_descriptor: a}\n"), "keyframe 0 (line 3): type: unknown keyframe type 'wave'"),
    (doc("- {type: pick, object_descriptor: z}\n- {type: place, object_descriptor: z, place_pose: "
         "{position: [0, 0, 0], orientation: [0, 0, 0, 1]}}\n"),
     "keyframe 0 (line 3): object_descriptor: 'z' is not declared"),
    (doc(PLACE), "keyframe 0 (line 3): places 'a' without a preceding pick of it (holding nothing)"),
    (doc(PICK + "- {type: pick, object_descriptor: b}\n"), "keyframe 1 (line 4): picks 'b' while still holding 'a'"),
    (doc(PICK + PICK), "keyframe 1 (line 4): picks 'a' again"),
    (doc(PICK), "keyframe 0 (line 3): the task ends while 'a'"),
    (doc(PICK + "- {type: place, object_descriptor: a}\n"), "keyframe 1 (line 4): place_pose: missing"),
    (doc(PICK + PLACE.replace("[0.1, 0.2, 0.3]", "[0.1, 0.2]")), "keyframe 1 (line 4): place_pose.position: must be 3 numbers"),
    (doc(PICK + PLACE.replace("[0.1, 0.2, 0.3]", "[0.1, .nan, 0.3]")), "place_pose.position: NaN"),
    (doc(PICK + PLACE.replace("[0, 0, 0, 1]", "[0, 0, 1]")), "place_pose.orientation: must be 4 numbers"),
    (doc(PICK + PLACE.replace("[0, 0, 0, 1]", "[0, 0, 0, 0]")), "has norm 0.0000, not 1"),
    (doc(PICK + PLACE.replace("[0, 0, 0, 1]", "[0, 0, 0, 1.002]")), "has norm 1.0020, not 1"),
    (doc(PICK + PLACE.replace("[0, 0, 0, 1]", "[0, 0, .inf, 1]")), "place_pose.orientation: NaN or infinite"),
    (doc(PICK + PLACE.replace("orientation:", "speed: 3, orientation:")), "place_pose: unknown field 'speed'"),
])
def test_each_validation_error(text, expected):
    errs = errors_of(text)
    assert any(expected in e for e in errs), errs


def test_descriptor_not_in_scene():
    errs = errors_of(doc(PICK + PLACE), scene_objects={"a"})
    assert errs == ["task (line 1): object_descriptors: 'b' is not an object of the planning scene"]


def test_small_quaternion_error_is_normalised():
    task = mtdf.parse(doc(PICK + PLACE.replace("[0, 0, 0, 1]", "[0, 0, 0, 1.0009]")))
    assert np.allclose(task.keyframes[1].orientation, [0, 0, 0, 1])


def test_all_problems_reported_at_once():
    text = doc("- {type: wave, object_descriptor: a}\n" + PLACE.replace("[0, 0, 0, 1]", "[1, 1, 1, 1]"))
    errs = errors_of(text)
    assert len(errs) == 3, errs       # unknown type, place without pick, bad quaternion


def test_unity_conversion_is_a_proper_rotation():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation
    for _ in range(20):
        q = Rotation.random(random_state=rng.integers(1 << 30)).as_quat()
        v = rng.normal(size=3)
        # Unity applies a quaternion to its own coordinates with the usual formula; rotating
        # there and mapping to ROS must equal mapping to ROS and rotating with the image
        unity_rotated = Rotation.from_quat(q).apply(v)
        ros_rotated = Rotation.from_quat(unity_to_ros_quaternion(q)).apply(unity_to_ros_position(v))
        assert np.allclose(unity_to_ros_position(unity_rotated), ros_rotated)
        assert np.allclose(ros_to_unity_position(unity_to_ros_position(v)), v)
        assert np.allclose(ros_to_unity_quaternion(unity_to_ros_quaternion(q)), q)
    assert math.isclose(np.linalg.norm(unity_to_ros_position([1, 2, 3])), math.sqrt(14))

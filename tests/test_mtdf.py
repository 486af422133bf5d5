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


# -- hostile input: every refusal is an MtdfError, fast, short, naming field and line ---------
import time  # noqa: E402

import yaml  # noqa: E402

NAMED = doc(PICK + PLACE, extra="name: one box\n")


@pytest.fixture(params=["libyaml", "pure"])
def both_parsers(request, monkeypatch):
    """Runs a test with libyaml's parser (the default when PyYAML has it) and PyYAML's own."""
    if request.param == "libyaml" and not getattr(yaml, "__with_libyaml__", False):
        pytest.skip("PyYAML without libyaml")
    monkeypatch.setattr(mtdf, "_LOADER", yaml.CSafeLoader if request.param == "libyaml" else yaml.SafeLoader)
    return request.param


def refused_fast(text, limit_s=1.0, **kw):
    """The problems of a refused text, checked for speed (CPU time, so that other load on
    the machine does not count) and bounded messages."""
    t0 = time.process_time()
    with pytest.raises(mtdf.MtdfError) as info:
        mtdf.parse(text, **kw)
    assert time.process_time() - t0 < limit_s
    errors = info.value.errors
    assert errors and all(len(p.text) <= mtdf.MAX_PROBLEM_CHARS for p in errors)
    assert len(str(info.value)) <= (mtdf.MAX_PROBLEM_CHARS + 2) * (mtdf.ERROR_STR_PROBLEMS + 1)
    for p in errors:
        p.text.encode("utf-8")
    return errors


@pytest.mark.parametrize("kind", ["[pick]", "{pick: 1}", "[]", "{}", "1", "null", "true", "'pick '"])
def test_keyframe_type_of_any_yaml_type_is_refused(kind):
    errs = refused_fast(doc(PICK.replace("type: pick", f"type: {kind}") + PLACE))
    assert errs[0].keyframe == 0 and errs[0].line == 3
    assert errs[0].text.startswith("keyframe 0 (line 3): type: unknown keyframe type"), errs


@pytest.mark.parametrize("value,expected", [
    ("1" + "0" * 400, "100000000000…(401 digits) is too large for a number"),
    ("-" + "9" * 400, "-999999999999…(400 digits) is too large"),
    ("0x" + "f" * 4000, "is too large for a number"),
    ("1.0e+400", "NaN or infinite value in [inf, 0.2, 0.3]"),
    ("1e400", "must be 3 numbers, got ['1e400', 0.2, 0.3]"),       # YAML 1.1: text
    ("-.inf", "NaN or infinite value"),
    (".nan", "NaN or infinite value"),
    ("true", "must be 3 numbers, got [True, 0.2, 0.3]"),
    ("'0.1'", "must be 3 numbers"),
    ("2001-01-01", "must be 3 numbers"),
    ("[0.1]", "must be 3 numbers"),
])
def test_position_numbers_are_checked_before_use(value, expected):
    errs = refused_fast(doc(PICK + PLACE.replace("[0.1, 0.2, 0.3]", f"[{value}, 0.2, 0.3]")))
    assert len(errs) == 1 and errs[0].text.startswith("keyframe 1 (line 4): place_pose.position: "), errs
    assert expected in errs[0].text, errs


def test_orientation_overflow_and_huge_norm():
    errs = refused_fast(doc(PICK + PLACE.replace("[0, 0, 0, 1]", "[0, 0, 0, " + "9" * 400 + "]")))
    assert "place_pose.orientation: 999999999999…(400 digits) is too large" in errs[0].text
    errs = refused_fast(doc(PICK + PLACE.replace("[0, 0, 0, 1]", "[0, 0, 1.0e+200, 1.0e+200]")))
    assert "has norm inf, not 1" in errs[0].text


@pytest.mark.parametrize("where", ["description", "version", "position", "name"])
def test_500_deep_nesting_is_refused(both_parsers, where):
    deep = "[" * 500 + "]" * 500
    if where == "position":
        text = doc(PICK + PLACE.replace("[0.1, 0.2, 0.3]", deep))
    else:
        text = doc(PICK + PLACE, extra=f"{where}: {deep}\n")
    errs = refused_fast(text, limit_s=0.5)
    assert len(errs) == 1 and f"nested more than {mtdf.MAX_DEPTH} levels deep" in errs[0].text, errs
    assert errs[0].line == (4 if where == "position" else 2)


def test_500_deep_block_nesting_and_mappings_are_refused(both_parsers):
    block = "keyframes:\n" + "".join("  " * i + "-\n" for i in range(1, 500))
    errs = refused_fast("object_descriptors: [a]\n" + block)
    assert f"nested more than {mtdf.MAX_DEPTH} levels deep" in errs[0].text
    assert errs[0].keyframe == 0, errs          # inside keyframes[0]
    errs = refused_fast(doc(PICK + PLACE, extra="name: " + "{a: " * 500 + "1" + "}" * 500 + "\n"))
    assert errs[0].text.startswith("task (line 2, column ") and "name.a.a.a" in errs[0].text


def alias_bomb(levels=9, width=9):
    lines = ['b0: &b0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"b{i}: &b{i} [" + ", ".join([f"*b{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n", f"*b{levels - 1}"


@pytest.mark.parametrize("field", ["version", "frame", "position", "orientation", "name", "keyframes"])
def test_alias_bomb_is_refused_fast_with_a_short_message(both_parsers, field):
    head, bomb = alias_bomb()
    text = head + NAMED
    text = {"version": text + f"version: {bomb}\n", "frame": text + f"frame: {bomb}\n",
            "name": text.replace("name: one box", f"name: {bomb}"),
            "keyframes": text.replace(f"keyframes:\n{PICK}{PLACE}", f"keyframes: {bomb}\n"),
            "position": text.replace("[0.1, 0.2, 0.3]", bomb),
            "orientation": text.replace("[0, 0, 0, 1]", bomb)}[field]
    errs = refused_fast(text, limit_s=0.2)
    assert len(errs) == 1 and f"more than {mtdf.MAX_NODES:,} YAML nodes" in errs[0].text, errs
    assert errs[0].line == 5 and len(errs[0].text) < 120     # where the anchors multiply past the limit


def test_bounded_aliases_are_read_like_yaml(both_parsers):
    text = ("object_descriptors: [a, b]\nkeyframes:\n- &pa {type: pick, object_descriptor: a}\n"
            "- {type: place, object_descriptor: a, place_pose: &pose {position: &p [0.1, 0.2, 0.3], "
            "orientation: &up [0, 0, 0, 1]}}\n- {type: pick, object_descriptor: b}\n"
            "- {type: place, object_descriptor: b, place_pose: {position: *p, orientation: *up}}\n"
            "- *pa\n- {type: place, object_descriptor: a, place_pose: *pose}\n")
    task = mtdf.parse(text)
    assert [k.type for k in task.keyframes] == ["pick", "place"] * 3
    assert task.keyframes[4].object == "a" and task.keyframes[4].line == 7   # the alias's line
    assert np.allclose(task.keyframes[5].position, [0.1, 0.2, 0.3])
    assert task.places == {"a": 5, "b": 3}


@pytest.mark.parametrize("text,expected", [
    ("a: &a [*a]\n", "the alias 'a' refers to a collection that contains it"),
    ("a: *nowhere\n", "found undefined alias 'nowhere'"),
    ("a: &x 1\nb: &x 2\n", "found duplicate anchor 'x'"),
    (doc(PICK.replace("{type", "{<<: {object_descriptor: a}, type") + PLACE), "merge keys ('<<') are not supported"),
    (doc(PICK + PLACE, extra="description: !!python/object/apply:os.system [ls]\n"),
     "the tag !!python/object/apply:os.system is not supported here"),
    (doc(PICK + PLACE, extra="description: !!python/name:os.system x\n"),
     "could not determine a constructor for the tag !!python/name:os.system"),
    (doc(PICK + PLACE, extra="description: !!set {a, b}\n"), "the tag !!set is not supported here"),
    (doc(PICK + PLACE, extra="description: 2001-13-45\n"), "'2001-13-45' cannot be read as !!timestamp"),
    (doc(PICK + PLACE, extra="description: !!bool maybe\n"), "'maybe' cannot be read as !!bool"),
    (doc(PICK + PLACE, extra="? [a, b]\n: 1\n"), "a mapping key must be a plain value"),
    (doc(PICK + PLACE) + "---\nkeyframes: []\n", "expected a single document in the stream"),
    (doc(PICK + PLACE, extra="description: ok\x01\n"), "unacceptable character #x0001"),
])
def test_yaml_that_cannot_be_read_safely_is_refused(both_parsers, text, expected):
    errs = refused_fast(text)
    assert len(errs) == 1 and expected in errs[0].text, errs
    assert errs[0].line > 0


def test_10_mb_name_is_refused_fast_with_a_short_message():
    text = NAMED.replace("one box", "n" * 10_000_000)
    errs = refused_fast(text, limit_s=0.2)
    assert errs[0].text == (f"task: the document has {len(text):,} characters; MTDF documents are limited "
                            "to 1,048,576 (1 MiB)")


@pytest.mark.parametrize("n,expected", [
    (300, "task (line 2): name: 300 characters; a name is limited to 256"),
    (5000, "task (line 2, column 7): name: a value of 5,000 characters; values are limited to 4,096"),
])
def test_long_names_are_refused_by_name(both_parsers, n, expected):
    errs = refused_fast(NAMED.replace("one box", "n" * n))
    assert [e.text for e in errs] == [expected]
    assert mtdf.parse(NAMED.replace("one box", "n" * 256)).name == "n" * 256


def test_long_object_id_and_too_many_nodes():
    errs = refused_fast(doc(PICK + PLACE, descriptors=f"[a, {'b' * 257}]"))
    assert errs[0].text == "task (line 1): object_descriptors[1]: 257 characters; an object id is limited to 256"
    many = "object_descriptors: [a]\nkeyframes:\n" + PICK * 10000
    errs = refused_fast(many, limit_s=0.5)
    assert errs[0].text == "keyframe 3998 (line 4001, column 35): object_descriptor: more than 20,000 YAML nodes"


@pytest.mark.parametrize("text,expected", [
    (doc(PICK + PLACE) + "keyframes:\n" + PICK + PLACE,
     "task (line 5): duplicate key 'keyframes' at line 5 (first at line 2)"),
    (doc(PICK + PLACE, extra="frame: ros\n") + "frame: unity\n",
     "task (line 6): duplicate key 'frame' at line 6 (first at line 2)"),
    ("version: 1\nversion: 1\n" + doc(PICK + PLACE),
     "task (line 2): duplicate key 'version' at line 2 (first at line 1)"),
    (doc(PICK.replace("}", ", type: place}") + PLACE),
     "keyframe 0 (line 3): duplicate key 'type' at line 3, column 38 (first at line 3, column 4)"),
    (doc(PICK + PLACE.replace("orientation:", "position: [1, 2, 3], orientation:")),
     "keyframe 1 (line 4): place_pose: duplicate key 'position' at line 4, column 79 "
     "(first at line 4, column 52)"),
    ("object_descriptors: [a]\nkeyframes:\n- type: pick\n  object_descriptor: a\n  type: pick\n"
     "- type: place\n  object_descriptor: a\n  place_pose:\n    position: [0, 0, 0]\n"
     "    orientation: [0, 0, 0, 1]\n    orientation: [0, 0, 0, 1]\n",
     "keyframe 0 (line 5): duplicate key 'type' at line 5 (first at line 3)"),
    (doc(PICK + PLACE, extra="1: a\ntrue: b\n"), "task (line 3): duplicate key True at line 3 (first at line 2)"),
])
def test_duplicate_keys_are_refused_with_both_lines(both_parsers, text, expected):
    errs = refused_fast(text)
    assert errs[0].text == expected, errs
    assert yaml.safe_load(text) is not None          # YAML itself reads these, silently


def test_every_duplicate_is_listed():
    text = ("object_descriptors: [a]\nkeyframes:\n- type: place\n  object_descriptor: a\n  place_pose:\n"
            "    position: [0, 0, 0]\n    orientation: [0, 0, 0, 1]\n    orientation: [0, 0, 0, 1]\n"
            "  type: pick\n") + "object_descriptors: [a]\n"
    errs = refused_fast(text)
    assert [e.text for e in errs] == [
        "keyframe 0 (line 8): place_pose: duplicate key 'orientation' at line 8 (first at line 7)",
        "keyframe 0 (line 9): duplicate key 'type' at line 9 (first at line 3)",
        "task (line 10): duplicate key 'object_descriptors' at line 10 (first at line 1)"]


@pytest.mark.parametrize("version", ["true", "1.0", '"1"', "'1'", "3", "2.0", "null", "[1]", "{1: 1}",
                                     "1" + "0" * 400])
def test_version_must_be_the_integer_1(version):      # or 2 (tests/test_mtdf_v2.py)
    errs = refused_fast(doc(PICK + PLACE, extra=f"version: {version}\n"))
    assert len(errs) == 1 and errs[0].text.startswith("task (line 2): version: ") and \
        "is not supported (this planner reads version 1 or 2, the integer)" in errs[0].text, errs


@pytest.mark.parametrize("version", ["1", "0x1", "+1", "!!int '1'"])
def test_version_1_in_any_spelling_yaml_reads_as_1(version):
    assert mtdf.parse(doc(PICK + PLACE, extra=f"version: {version}\n")).version == 1


@pytest.mark.parametrize("value,field,line", [
    ('name: "\\ud800"', "name", 2),
    ('name: "x\\udfffy"', "name", 2),
    ('description: "\\ud83d\\ude00"', "description", 2),
])
def test_lone_surrogate_is_refused_by_field_and_line(both_parsers, value, field, line):
    errs = refused_fast(doc(PICK + PLACE, extra=value + "\n"))
    assert len(errs) == 1 and errs[0].line == line, errs
    assert f"line {line}" in errs[0].text and f"{field}: " in errs[0].text and "surrogate" in errs[0].text
    if both_parsers == "pure":       # PyYAML's scanner lets it through; the reader names it
        assert errs[0].text.startswith(f"task (line {line}): {field}: ")


def test_lone_surrogate_in_a_descriptor_and_in_the_raw_text():
    errs = refused_fast(doc(PICK + PLACE, descriptors='[a, "b\\ud800"]'))
    assert "object_descriptors[1]: " in errs[0].text and errs[0].line == 1
    errs = refused_fast(doc(PICK + PLACE, extra="name: x\ud800\n"))
    assert errs[0].text == ("not valid YAML: line 2, column 8: unacceptable character #xd800: a lone "
                            "surrogate, which UTF-8 cannot encode")


@pytest.mark.parametrize("value", ["42", "[a]", "{a: 1}", "null", "true"])
def test_name_and_description_must_be_text(value):
    errs = refused_fast(doc(PICK + PLACE, extra=f"name: {value}\ndescription: {value}\n"))
    assert [e.text.split(":")[1] for e in errs] == [" name", " description"], errs
    assert errs[0].text.startswith("task (line 2): name: must be text (quote it)")


def test_messages_are_bounded():
    long_key = "k" * 4000
    errs = refused_fast(doc(PICK + PLACE, extra=f"? '{long_key}'\n: 1\n"))
    assert errs[0].text == "task (line 3): unknown top-level key 'kkkkkkkkkkkkkkkkkkkkkkkkkkkkkkkkkkkkkkk…"
    many = "object_descriptors: [a]\nkeyframes:\n" + "- {type: wave, object_descriptor: a}\n" * 500
    with pytest.raises(mtdf.MtdfError) as info:
        mtdf.parse(many)
    errors = info.value.errors
    assert len(errors) == mtdf.MAX_PROBLEMS + 1 and errors[-1].text == "task: 400 more problems not listed"
    assert str(info.value).endswith("; and 96 more") and len(str(info.value)) < 600
    # a value in a message is cut, however it was built
    head, bomb = alias_bomb(levels=3, width=20)
    errs = refused_fast(head + doc(PICK + PLACE, extra=f"frame: {bomb}\n"))
    assert [e.text for e in errs[:3]] == [f"task (line {i + 1}): unknown top-level key 'b{i}'" for i in range(3)]
    assert errs[3].text == ("task (line 5): frame: [[['lol', 'lol', 'lol', 'lol', 'lol', 'l… is neither "
                            "'ros' nor 'unity'")


@pytest.mark.parametrize("text", [None, 42, ["a"], b"\xff\xfe"])
def test_only_text_is_read(text):
    errs = refused_fast(text)
    assert errs[0].text.startswith("task: ")


def test_utf8_bytes_are_read_like_text():
    a, b = mtdf.parse(USECASE.read_bytes()), mtdf.parse(USECASE.read_text())
    assert [(k.type, k.object) for k in a.keyframes] == [(k.type, k.object) for k in b.keyframes]
    assert np.allclose(a.keyframes[-1].orientation, b.keyframes[-1].orientation)


def test_largest_documents_stay_fast():
    """Within the limits, the slowest shapes (most nodes, most text) take well under a second
    of CPU (about 0.1 s here; the hangs this guards against took 7 to 47 s)."""
    pair = ("- {type: pick, object_descriptor: a}\n- {type: place, object_descriptor: a, place_pose: "
            "{position: [0.1, 0.2, 0.3], orientation: [0, 0, 0, 1]}}\n")
    big = "object_descriptors: [a]\nkeyframes:\n" + pair * 700          # ~19,600 nodes
    t0 = time.process_time()
    assert len(mtdf.parse(big).keyframes) == 1400
    assert time.process_time() - t0 < 0.5
    for text in ["# " + "x" * (mtdf.MAX_DOCUMENT_CHARS - 10) + "\n",
                 "a: [" + "1, " * 300_000 + "]",
                 "".join(f"k{i}: {'v' * 4000}\n" for i in range(250))]:
        t0 = time.process_time()
        with pytest.raises(mtdf.MtdfError):
            mtdf.parse(text)
        assert time.process_time() - t0 < 0.5


@pytest.mark.parametrize("text,accepted", [
    (doc(PICK + PLACE.replace("0.2, 0.3", "0.2,\t0.3")), False),        # libyaml reads it, PyYAML does not
    (doc(PICK + PLACE, extra="name: a\tb\n"), False),
    (doc(PICK + PLACE, extra="name: x\t# c\n"), False),
    (doc(PICK + PLACE) + "# a\tcomment\n", True),
    (doc(PICK + PLACE, extra="name: 'a\tb'\n"), True),
    (doc(PICK + PLACE, extra="description: |\n  x\ty\n"), True),
    (doc(PICK + PLACE, descriptors="[a, b?c]"), False),                 # PyYAML ends a plain value at '?'
    (doc(PICK + PLACE, descriptors="[a, 'b?c']"), True),
    (doc(PICK + PLACE, extra="name: b?c\n"), True),                      # outside [...] and {...} it is text
])
def test_only_what_both_yaml_readers_read_alike_is_accepted(both_parsers, text, accepted):
    try:
        yaml.safe_load(text)
        pure = True
    except yaml.YAMLError:
        pure = False
    assert pure == accepted
    if accepted:
        mtdf.parse(text)
    else:
        errs = refused_fast(text)
        assert len(errs) == 1 and errs[0].line > 0, errs

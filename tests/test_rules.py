"""MTDF v2 rule descriptors (issue 25, item 2): the resolver (lfd_task_planner.task.rules) by
type, colour, size, region, nearest_to / farthest_from with rank and declaration order, each
refusal's message; colour names from RGBA; scene objects' type and colour in scene files, the
synchronizer's requests and the planner's world objects (an old client sending neither still
works); and the use-case workcell's boxes through the real scene server node."""
import math
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from lfd_task_planner.task import WorldObject
from lfd_task_planner.task import rules
from lfd_task_planner.task.rules import (COLOR_NAMES, RuleError, color_name, color_rgba, matched_text,
                                         object_extents, resolve)
from lfd_task_planner.transforms import make_transform

REPO = Path(__file__).resolve().parents[1]
WORKCELL = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
WORKCELL_URI = "package://lfd_scene_sync/scenes/usecase_workcell.yaml"
BOXES = ("blue_box", "green_box", "red_box", "yellow_box")


try:                                        # the MTDF reader's Rule once it is there
    from lfd_task_planner.mtdf import Rule
except ImportError:
    @dataclass
    class Rule:                             # the contract's attributes
        name: str
        type: str = None
        color: str = None
        size_min: np.ndarray = None
        size_max: np.ndarray = None
        region: dict = None
        nearest_to: np.ndarray = None
        farthest_from: np.ndarray = None
        rank: int = 0
        line: int = 0


def rule(name, line=0, size_min=None, size_max=None, nearest_to=None, farthest_from=None, region=None, **kw):
    arr = (lambda v: None if v is None else np.asarray(v, dtype=float))
    desc = (lambda v: None if v is None else np.sort(arr(v))[::-1])
    if region is not None:
        kind, value = next(iter(region.items()))
        region = {kind: tuple(arr(v) if isinstance(v, (list, tuple)) else float(v) for v in value)}
    return Rule(name=name, size_min=desc(size_min), size_max=desc(size_max), region=region,
                nearest_to=arr(nearest_to), farthest_from=arr(farthest_from), line=line, **kw)


def task(*descriptors):
    """A task-like object: descriptors are ids (str) or Rules, in declaration order."""
    return SimpleNamespace(object_descriptors=[d if isinstance(d, str) else d.name for d in descriptors],
                           rules={d.name: d for d in descriptors if not isinstance(d, str)})


@pytest.fixture(scope="module")
def workcell():
    """(objects, origin) of the use-case scene file through the scene server's conversion."""
    from lfd_demo.usecase import workcell as load
    return load(WORKCELL)


def at_origin(origin, p):
    """The planning-frame point of a point given relative to the task origin."""
    return (origin @ np.append(np.asarray(p, dtype=float), 1.0))[:3]


def one(rule_, objects, origin):
    return resolve(task(rule_), objects, origin)[rule_.name]


def box(oid, xyz, dims=(0.04, 0.04, 0.04), type="box", color="red", shapes=None):
    return WorldObject(oid, make_transform(xyz), shapes or [("box", dims, np.eye(4))], type, color)


# ---- the use-case scene carries type and colour -----------------------------------------
def test_usecase_objects_have_type_and_colour(workcell):
    objects, _ = workcell
    assert {k: (o.type, o.color) for k, o in objects.items()} == {
        "table": ("table", "brown"), "blue_box": ("box", "blue"), "yellow_box": ("box", "yellow"),
        "red_box": ("box", "red"), "green_box": ("box", "green")}


# ---- resolution -------------------------------------------------------------------------
def test_by_type_and_colour(workcell):
    objects, origin = workcell
    assert one(rule("t", type="table"), objects, origin) == "table"
    for name in ("blue", "yellow", "red", "green"):
        assert one(rule("c", color=name), objects, origin) == f"{name}_box"
        assert one(rule("tc", type="box", color=name), objects, origin) == f"{name}_box"


def test_by_size(workcell):
    objects, origin = workcell
    # green lies on its side: its box (0.0518, 0.034, 0.06) sorted (0.06, 0.0518, 0.034)
    np.testing.assert_allclose(object_extents(objects["green_box"]), (0.06, 0.0518, 0.034))
    np.testing.assert_allclose(object_extents(objects["table"]), (1.4, 1.2, 0.75))
    # the only flat box: red (0.07 x 0.038 x 0.0164); min/max in any order
    assert one(rule("flat", size_max=[0.1, 0.02, 0.1]), objects, origin) == "red_box"
    assert one(rule("flat", size_min=[0.01, 0.06, 0.03], size_max=[0.02, 0.1, 0.05]), objects, origin) == "red_box"
    # at least 0.04 in every direction, at most 0.055: blue (0.05, 0.0474, 0.04)
    assert one(rule("cube", size_min=[0.04] * 3, size_max=[0.055] * 3), objects, origin) == "blue_box"
    # the bound is inclusive (to float noise)
    assert one(rule("exact", size_min=[0.05, 0.0474, 0.04], size_max=[0.05, 0.0474, 0.04]),
               objects, origin) == "blue_box"


def test_extents_of_each_shape_kind():
    rot_x = make_transform(rpy=(math.pi / 2, 0.0, 0.0))
    tilt = make_transform(rpy=(0.0, math.pi / 4, 0.0))
    ext = (lambda *shapes: object_extents(WorldObject("o", np.eye(4), list(shapes))))
    np.testing.assert_allclose(ext(("box", (0.1, 0.2, 0.3), rot_x)), (0.3, 0.2, 0.1))
    # a box turned 45 deg about y: x and z extents (0.1 + 0.3) / sqrt 2
    np.testing.assert_allclose(ext(("box", (0.1, 0.2, 0.3), tilt)), (0.4 / math.sqrt(2), 0.4 / math.sqrt(2), 0.2))
    np.testing.assert_allclose(ext(("sphere", (0.05,), np.eye(4))), (0.1, 0.1, 0.1))
    # cylinder and cone: (radius, length along z)
    np.testing.assert_allclose(ext(("cylinder", (0.02, 0.1), np.eye(4))), (0.1, 0.04, 0.04))
    np.testing.assert_allclose(ext(("cylinder", (0.02, 0.1), rot_x)), (0.1, 0.04, 0.04))
    c = math.cos(math.pi / 4)   # tilted 45 deg: each end disk spans 2 r cos 45 along x and z
    np.testing.assert_allclose(ext(("cylinder", (0.02, 0.1), tilt)),
                               (0.1 * c + 0.04 * c, 0.1 * c + 0.04 * c, 0.04))
    np.testing.assert_allclose(ext(("cone", (0.02, 0.1), np.eye(4))), (0.1, 0.04, 0.04))
    verts = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.2, 0], [0, 0, 0.05]], dtype=float)
    tris = np.array([[0, 1, 2], [0, 1, 3]])
    np.testing.assert_allclose(ext(("mesh", (verts, tris), np.eye(4))), (0.2, 0.1, 0.05))
    # several shapes at their poses: two 0.1 cubes 0.3 apart along x -> 0.4 long
    np.testing.assert_allclose(ext(("box", (0.1,) * 3, make_transform((-0.15, 0, 0))),
                                   ("box", (0.1,) * 3, make_transform((0.15, 0, 0)))), (0.4, 0.1, 0.1))
    # a plane is unbounded: ignored; only planes: no size
    np.testing.assert_allclose(ext(("plane", (0, 0, 1, 0), np.eye(4)), ("sphere", (0.05,), np.eye(4))), (0.1,) * 3)
    assert ext(("plane", (0, 0, 1, 0), np.eye(4))) is None


def test_by_region_box_and_cylinder(workcell):
    objects, origin = workcell
    # blue_box's centre is at (0.141, -0.234, 0.0237) from the task origin
    assert one(rule("b", region={"box": ([0.14, -0.23, 0.02], [0.05, 0.05, 0.05])}), objects, origin) == "blue_box"
    # red_box at (-0.009, -0.064, 0.0082): a cylinder of radius 0.03 about it
    assert one(rule("r", region={"cylinder": ([0.0, -0.07, 0.0], 0.03, 0.1)}), objects, origin) == "red_box"
    # the same cylinder too low (it spans z -0.1 .. -0.04): nothing
    with pytest.raises(RuleError, match="matches no object"):
        one(rule("r", region={"cylinder": ([0.0, -0.07, -0.07], 0.03, 0.06)}), objects, origin)
    # a region is in the task origin's frame: turn the origin 90 deg about z and blue_box's
    # planning-frame offset (0.141, -0.234) from it reads (-0.234, -0.141)
    turned = origin @ make_transform(rpy=(0.0, 0.0, math.pi / 2))
    assert one(rule("b", region={"box": ([-0.234, -0.141, 0.02], [0.05, 0.05, 0.05])}), objects, turned) == "blue_box"
    # a region box is the whole half-size either way along each axis: the table's centre,
    # 0.375 under the origin, is inside a 0.8 high box about the origin only
    assert one(rule("t", type="table", region={"box": ([0, 0, 0], [2, 2, 0.8])}), objects, origin) == "table"
    with pytest.raises(RuleError, match="outside the box"):
        one(rule("t", type="table", region={"box": ([0, 0, 0], [2, 2, 0.7])}), objects, origin)


def test_nearest_and_farthest_with_rank(workcell):
    objects, origin = workcell
    at_blue = [0.141, -0.234, 0.0]            # from the task origin
    order = ["blue_box", "red_box", "yellow_box", "green_box"]
    for rank, oid in enumerate(order):
        assert one(rule("n", type="box", nearest_to=at_blue, rank=rank), objects, origin) == oid
        assert one(rule("f", type="box", farthest_from=at_blue, rank=rank), objects, origin) == order[::-1][rank]
    # without a type the table is a candidate too (its centre is 0.48 m from there)
    assert one(rule("n", nearest_to=at_blue, rank=2), objects, origin) == "table"


def test_ties_are_broken_by_id():
    objects = {o.id: o for o in (box("b", (0.1, 0, 0)), box("a", (-0.1, 0, 0)), box("c", (0, 0.1, 0)))}
    assert one(rule("n", nearest_to=[0, 0, 0]), objects, np.eye(4)) == "a"
    assert one(rule("n", nearest_to=[0, 0, 0], rank=2), objects, np.eye(4)) == "c"
    assert one(rule("f", farthest_from=[0, 0, 0]), objects, np.eye(4)) == "a"


def test_declaration_order_excludes_matched_objects(workcell):
    objects, origin = workcell
    at_blue = [0.141, -0.234, 0.0]
    first, second = rule("first", type="box", nearest_to=at_blue), rule("second", type="box", nearest_to=at_blue)
    third = rule("third", type="box", farthest_from=at_blue)
    assert resolve(task(first, second, third), objects, origin) == {
        "first": "blue_box", "second": "red_box", "third": "green_box"}
    # an id declared earlier is not a candidate either; ids resolve to themselves
    assert resolve(task("blue_box", second, "table"), objects, origin) == {
        "blue_box": "blue_box", "second": "red_box", "table": "table"}
    # the use case by rules: each box by colour
    t = task(*(rule(f"{c}_part", type="box", color=c) for c in ("blue", "yellow", "red", "green")))
    got = resolve(t, objects, origin)
    assert got == {f"{c}_part": f"{c}_box" for c in ("blue", "yellow", "red", "green")}
    assert matched_text(t, got) == ("rules matched: blue_part -> blue_box, yellow_part -> yellow_box, "
                                    "red_part -> red_box, green_part -> green_box")
    assert matched_text(task("blue_box"), {"blue_box": "blue_box"}) == ""
    # the only red object once red_box is taken: none left
    with pytest.raises(RuleError) as e:
        resolve(task("red_box", rule("red_part", line=4, color="red")), objects, origin)
    assert str(e.value).startswith("rule 'red_part' (line 4) matches no object: red_box is matched by 'red_box' "
                                   "already; blue_box is blue, not red;")
    assert e.value.descriptor == "red_part" and e.value.keyframe == -1


# ---- refusals ---------------------------------------------------------------------------
def test_no_match_names_the_near_misses(workcell):
    objects, origin = workcell
    with pytest.raises(RuleError) as e:
        one(rule("purple_part", line=7, type="box", color="purple"), objects, origin)
    assert str(e.value) == ("rule 'purple_part' (line 7) matches no object: blue_box is blue, not purple; "
                            "green_box is green, not purple; red_box is red, not purple; yellow_box is yellow, "
                            "not purple; and 1 more")
    assert e.value.descriptor == "purple_part" and e.value.code == -19      # INVALID_OBJECT_NAME
    # type, size and region each say why
    with pytest.raises(RuleError) as e:
        one(rule("big", line=3, type="box", size_min=[0.1, 0.1, 0.1]), objects, origin)
    assert str(e.value) == ("rule 'big' (line 3) matches no object: blue_box is 0.05 x 0.0474 x 0.04 m, not at "
                            "least 0.1 x 0.1 x 0.1 m; green_box is 0.06 x 0.0518 x 0.034 m, not at least 0.1 x 0.1 "
                            "x 0.1 m; red_box is 0.07 x 0.038 x 0.0164 m, not at least 0.1 x 0.1 x 0.1 m; table is of "
                            "type 'table', not 'box'; and 1 more")
    with pytest.raises(RuleError) as e:
        one(rule("t", type="table", size_max=[0.5, 0.5, 0.5]), objects, origin)
    assert str(e.value) == ("rule 't' matches no object: blue_box is of type 'box', not 'table'; green_box is of "
                            "type 'box', not 'table'; red_box is of type 'box', not 'table'; table is 1.4 x 1.2 x "
                            "0.75 m, not at most 0.5 x 0.5 x 0.5 m; and 1 more")
    with pytest.raises(RuleError) as e:
        one(rule("near_red", color="blue", region={"cylinder": ([0.0, -0.07, 0.0], 0.03, 0.1)}), objects, origin)
    assert str(e.value).startswith(
        "rule 'near_red' matches no object: blue_box is at (0.141, -0.234, 0.0237) from the task origin, outside "
        "the cylinder at (0, -0.07, 0) of radius 0.03, height 0.1; red_box is red, not blue;")
    with pytest.raises(RuleError) as e:
        one(rule("w", color="white"), {}, origin)
    assert str(e.value) == "rule 'w' matches no object: the planning scene has no objects"
    # objects without type or colour (an old client's) say so
    old = {"o": WorldObject("o", np.eye(4), [("box", (0.1,) * 3, np.eye(4))])}
    with pytest.raises(RuleError) as e:
        one(rule("x", type="box", color="red"), old, np.eye(4))
    assert str(e.value) == ("rule 'x' matches no object: o has no type (the rule wants 'box') and has no colour "
                            "(the rule wants red)")


def test_several_matches_where_one_is_wanted(workcell):
    objects, origin = workcell
    with pytest.raises(RuleError) as e:
        one(rule("a_box", line=5, type="box"), objects, origin)
    assert str(e.value) == ("rule 'a_box' (line 5) matches 4 objects: blue_box, green_box, red_box, yellow_box; "
                            "add nearest_to or a region")
    assert e.value.descriptor == "a_box"
    two = {o.id: o for o in (box("red_box", (0.5, 0, 0)), box("red_box_2", (0.6, 0, 0)))}
    with pytest.raises(RuleError) as e:
        one(rule("red_part", line=7, color="red"), two, np.eye(4))
    assert str(e.value) == ("rule 'red_part' (line 7) matches 2 objects: red_box, red_box_2; "
                            "add nearest_to or a region")


def test_rank_beyond_the_candidates(workcell):
    objects, origin = workcell
    with pytest.raises(RuleError) as e:
        one(rule("fifth", line=2, type="box", nearest_to=[0.141, -0.234, 0.0], rank=4), objects, origin)
    assert str(e.value) == ("rule 'fifth' (line 2) asks for rank 4 nearest to (0.141, -0.234, 0), but only 4 "
                            "objects match: blue_box (0.0237 m), red_box (0.2269 m), yellow_box (0.6004 m), "
                            "green_box (0.7849 m) (rank counts from 0)")
    with pytest.raises(RuleError) as e:
        one(rule("second", color="red", farthest_from=[0, 0, 0], rank=1), objects, origin)
    assert str(e.value).startswith("rule 'second' asks for rank 1 farthest from (0, 0, 0), but only 1 object "
                                   "matches: red_box (")


def test_ids_must_exist_and_be_unclaimed(workcell):
    objects, origin = workcell
    with pytest.raises(RuleError) as e:
        resolve(task("purple_box"), objects, origin)
    assert str(e.value) == ("object descriptor 'purple_box' is not an object of the planning scene (objects: "
                            "blue_box, green_box, red_box, table, yellow_box)")
    with pytest.raises(RuleError) as e:
        resolve(task(rule("red_part", line=3, color="red"), "red_box"), objects, origin)
    assert str(e.value) == ("object descriptor 'red_box' is the object rule 'red_part' (line 3) matched; "
                            "declare 'red_box' before the rule, or narrow the rule")
    assert e.value.descriptor == "red_box"


# ---- colour names ---------------------------------------------------------------------
def test_colour_names_from_rgba():
    assert COLOR_NAMES == ("red", "green", "blue", "yellow", "orange", "purple", "cyan", "magenta",
                           "white", "black", "gray", "brown")
    from lfd_task_planner import mtdf
    if hasattr(mtdf, "COLOR_NAMES"):        # the reader's names are these (one vocabulary)
        assert tuple(mtdf.COLOR_NAMES) == COLOR_NAMES
    for n in COLOR_NAMES:
        rgba = color_rgba(n)
        assert len(rgba) == 4 and rgba[3] == 1.0 and all(0.0 <= v <= 1.0 for v in rgba)
        assert color_name(*rgba[:3]) == n
    samples = {
        "red": [(1, 0, 0), (0.7, 0, 0), (0.9, 0.2, 0.2), (0.6, 0.05, 0.05)],
        "green": [(0, 1, 0), (0, 0.5, 0), (0.2, 0.8, 0.2), (0.0, 0.4, 0.1)],
        "blue": [(0, 0, 1), (0, 0, 0.5), (0.2, 0.4, 1.0), (0.1, 0.1, 0.6)],
        "yellow": [(1, 1, 0), (0.9, 0.9, 0.2), (1, 0.9, 0.3)],
        "orange": [(1, 0.647, 0), (0.9, 0.4, 0.1)],
        "purple": [(0.5, 0, 0.5), (0.4, 0.1, 0.6), (0.6, 0.2, 0.8)],
        "cyan": [(0, 1, 1), (0.2, 0.8, 0.8), (0, 0.7, 0.8)],
        "magenta": [(1, 0, 1), (0.9, 0.2, 0.7), (0.8, 0, 0.8)],
        "white": [(1, 1, 1), (0.95, 0.95, 0.95), (0.9, 0.9, 0.85)],
        "black": [(0, 0, 0), (0.05, 0.05, 0.05), (0.1, 0.1, 0.12)],
        "gray": [(0.5, 0.5, 0.5), (0.3, 0.3, 0.3), (0.7, 0.7, 0.7)],
        "brown": [(0.55, 0.27, 0.07), (0.4, 0.25, 0.1), (0.8, 0.52, 0.25)],
    }
    for name, colours in samples.items():
        for c in colours:
            assert color_name(*c) == name, (c, color_name(*c))
    # values outside 0..1 are clamped
    assert color_name(1.5, -0.2, 0.0) == "red"
    with pytest.raises(ValueError, match=r"unknown colour 'teal' \(known: red, green"):
        color_rgba("teal")


def test_world_objects_take_colour_names_from_object_colors():
    from lfd_msgs.msg import CollisionObject, ObjectColor, ObjectType, PlanningScene
    from shape_msgs.msg import SolidPrimitive
    from std_msgs.msg import ColorRGBA
    from lfd_task_planner.task.scene_messages import world_objects
    m = PlanningScene()
    for oid, key in (("a", "box"), ("b", ""), ("c", "cylinder_part")):
        co = CollisionObject(id=oid, type=ObjectType(key=key))
        co.pose.orientation.w = 1.0
        co.primitives = [SolidPrimitive(type=SolidPrimitive.CYLINDER, dimensions=[0.1, 0.02])]
        co.primitive_poses = [co.pose]
        m.world.collision_objects.append(co)
    m.object_colors = [ObjectColor(id="a", color=ColorRGBA(0.1, 0.1, 0.8, 0.5)),
                       ObjectColor(id="c", color=ColorRGBA(0.9, 0.5, 0.1, 1.0)),
                       ObjectColor(id="gone", color=ColorRGBA(1, 1, 1, 1))]
    got = world_objects(m)
    assert {k: (o.type, o.color) for k, o in got.items()} == {
        "a": ("box", "blue"), "b": ("", ""), "c": ("cylinder_part", "orange")}
    np.testing.assert_allclose(object_extents(got["a"]), (0.1, 0.04, 0.04))    # (height, radius) on the wire


# ---- scene files ------------------------------------------------------------------------
SCENE = """\
name: t
objects:
- id: a
  type: box
  color: red
  shapes: [{box: [0.1, 0.1, 0.1]}]
- id: b
  type: {key: peg, db: parts}
  color: [0.2, 0.3, 0.4]
  shapes: [{sphere: [0.05]}]
- id: c
  color: [0.2, 0.3, 0.4, 0.5]
  shapes: [{sphere: [0.05]}]
colors: {ghost: white}
"""


def test_scene_file_type_and_colour_keys(tmp_path):
    from lfd_scene_sync import scene_file
    from lfd_scene_sync.geometry import SceneError
    loaded = scene_file.loads(SCENE, "s.yaml")
    assert [(o.id, o.type) for o in loaded.diff.objects] == [("a", ("box", "")), ("b", ("peg", "parts")),
                                                           ("c", ("", ""))]
    assert [(i, c) for i, c, _ in loaded.diff.colors] == [
        ("a", color_rgba("red")), ("b", (0.2, 0.3, 0.4, 1.0)), ("c", (0.2, 0.3, 0.4, 0.5)), ("ghost", (1.0, 1.0, 1.0, 1.0))]
    for text, want in (
            ("color: teal", "s.yaml:2: objects[0] 'a': color 'teal' is not a colour name (known: red, green, blue, "
                            "yellow, orange, purple, cyan, magenta, white, black, gray, brown; or give [r, g, b, a] in 0..1)"),
            ("color: [1, 0]", "s.yaml:2: objects[0] 'a': color needs 3 or 4 values (r, g, b and optionally a), "
                              "got 2"),
            ("color: 0.5", "s.yaml:2: objects[0] 'a': color must be a colour name or a list of numbers, got 0.5"),
            ("color: [1, 0, x]", "s.yaml:2: objects[0] 'a': color must be a list of numbers, got [1, 0, 'x']"),
            ("type: [box]", "s.yaml:2: objects[0] 'a': type must be a text (e.g. box) or a mapping with key and db, "
                            "got ['box']"),
            ("type: {key: box, kind: x}", "s.yaml:2: objects[0] 'a': type must be a text (e.g. box) or a mapping with "
                                          "key and db, got {'key': 'box', 'kind': 'x'}")):
        with pytest.raises(SceneError) as e:
            scene_file.loads(f"objects:\n- id: a\n  {text}\n  shapes: [{{box: [0.1, 0.1, 0.1]}}]\n", "s.yaml")
        assert str(e.value) == want
    # saved: a type without db as text, a name's exact colour as the name; load -> save -> load
    from lfd_scene_sync.scene import PlanningScene
    scene = PlanningScene(_frames())
    scene.apply(loaded.diff)
    text = scene_file.dumps(scene)
    assert "  type: box\n  color: red\n" in text and "  type:\n    key: peg\n    db: parts\n" in text
    assert "color: [0.2, 0.3, 0.4, 1.0]" in text and "ghost: white" in text
    again = PlanningScene(_frames())
    again.apply(scene_file.loads(text).diff)
    assert again.state() == scene.state()


def _frames():
    from lfd_scene_sync.scene import RobotFrames
    model = SimpleNamespace(name="r", root="base_link", links={"base_link": SimpleNamespace(collisions=[])},
                            joint_names=[],
                            link_transforms=lambda joints: {"base_link": np.eye(4)})
    return RobotFrames(model)


# ---- the synchronizer's requests ----------------------------------------------------------
def test_synchronizer_sends_type_and_colour_and_old_clients_still_work():
    from lfd_scene_sync.messages import scene_diff_from_msg, scene_to_msg
    from lfd_scene_sync.scene import PlanningScene
    from lfd_scene_sync.synchronizer import SceneSynchronizer
    from lfd_scene_sync.unity import BoxCollider, UnityObject, UnityTransform
    from lfd_task_planner.task.scene_messages import world_objects
    scene = PlanningScene(_frames())
    sent = []

    def send(request):
        sent.append(request)
        scene.apply(scene_diff_from_msg(request.scene))
        return True

    sync = SceneSynchronizer(send, frame_id="base_link")
    collider = BoxCollider(size=(0.04, 0.05, 0.06), transform=UnityTransform())
    new = UnityObject("red_part", (0.0, 0.1, 0.5), colliders=[collider], color="red", type="box")
    rgba = UnityObject("blue_part", (0.0, 0.1, 0.6), colliders=[collider], color=(0.1, 0.2, 0.9, 1.0), type="box")
    old = UnityObject("old_part", (0.0, 0.1, 0.7), colliders=[collider])       # no type, no colour
    for o in (new, rgba, old):
        sync.register(o)
    assert sync.sync().success
    co = {c.id: c for c in sent[0].scene.world.collision_objects}
    assert (co["red_part"].type.key, co["blue_part"].type.key, co["old_part"].type.key) == ("box", "box", "")
    assert {c.id: (c.color.r, c.color.g, c.color.b, c.color.a) for c in sent[0].scene.object_colors} == {
        "red_part": pytest.approx(color_rgba("red")), "blue_part": pytest.approx((0.1, 0.2, 0.9, 1.0))}
    got = world_objects(scene_to_msg(scene))
    assert {k: (o.type, o.color) for k, o in got.items()} == {
        "red_part": ("box", "red"), "blue_part": ("box", "blue"), "old_part": ("", "")}
    # nothing changed: nothing sent; a new type is new geometry (ADD), a colour change an ObjectColor
    assert not sync.sync().sent
    old.type, old.color = "peg", "green"
    r = sync.sync()
    assert r.added == ["old_part"] and r.colored == ["old_part"] and r.moved == []
    got = world_objects(scene_to_msg(scene))
    assert (got["old_part"].type, got["old_part"].color) == ("peg", "green")
    # resolving against what the server has
    t = task(rule("p", type="box", color="red"), rule("q", type="peg"))
    assert resolve(t, got, np.eye(4)) == {"p": "red_part", "q": "old_part"}


def test_the_demo_uploads_the_workcell_with_type_and_colour():
    """The demo syncs the use-case workcell over the TCP bridge as a recorder would: the
    requests carry each object's type and colour."""
    from lfd_demo.demo import workcell_sources
    from lfd_scene_sync.messages import scene_diff_from_msg, scene_to_msg
    from lfd_scene_sync.scene import PlanningScene
    from lfd_scene_sync.synchronizer import SceneSynchronizer
    from lfd_task_planner.task.scene_messages import world_objects
    scene = PlanningScene(_frames())
    sync = SceneSynchronizer(lambda req: scene.apply(scene_diff_from_msg(req.scene)) is not None)
    for source in workcell_sources(WORKCELL):
        sync.register(source)
    assert sync.sync().success
    got = world_objects(scene_to_msg(scene))
    assert {k: (o.type, o.color) for k, o in got.items()} == {
        "table": ("table", "brown"), "blue_box": ("box", "blue"), "yellow_box": ("box", "yellow"),
        "red_box": ("box", "red"), "green_box": ("box", "green")}


def test_wire_types_are_moveit_s():
    """Type and colour travel in MoveIt's own fields: the messages' md5sums are MoveIt's
    (as tests/test_wire_md5.py checks for every type)."""
    from lfd_msgs.msg import CollisionObject, ObjectColor, PlanningScene
    assert CollisionObject._md5sum == "dbba710596087da521c07564160dfccb"
    assert ObjectColor._md5sum == "ec3bd6f103430e64b2ae706a67d8488e"
    assert PlanningScene._md5sum == "acfc50bcfd6c7b978066bfa7c786002c"


# ---- through the scene server node -------------------------------------------------------
def test_usecase_boxes_through_the_scene_server(ros_master, rospy_client):
    from lfd_demo.processes import Node
    from lfd_msgs.msg import CollisionObject, ObjectColor, ObjectType
    from lfd_msgs.msg import PlanningSceneComponents as C
    from lfd_msgs.srv import ApplyPlanningScene, ApplyPlanningSceneRequest, GetPlanningScene
    from lfd_task_planner.description.model import expand_xacro
    from lfd_task_planner.task.scene_messages import world_objects
    from shape_msgs.msg import SolidPrimitive
    from std_msgs.msg import ColorRGBA
    ns = "/rulescell"
    rospy_client.set_param(f"{ns}/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    rospy_client.set_param(f"{ns}/robot_description_semantic", (REPO / "robots/gp8/config/gp8.srdf").read_text())
    rospy_client.set_param(f"{ns}/scene_server_node/scene_file", WORKCELL_URI)
    rospy_client.set_param(f"{ns}/scene_server_node/publish_markers", False)
    node = Node(ros_master, "lfd_scene_sync", "scene_server_node", [f"__ns:={ns}"], name="rules_scene").start()
    try:
        node.wait_for_service(f"{ns}/apply_planning_scene", timeout=60)
        get = rospy_client.ServiceProxy(f"{ns}/get_planning_scene", GetPlanningScene)
        apply = rospy_client.ServiceProxy(f"{ns}/apply_planning_scene", ApplyPlanningScene)
        # what the task planner asks for (task_planner_node SCENE_PARTS includes OBJECT_COLORS)
        parts = C.WORLD_OBJECT_GEOMETRY | C.ROBOT_STATE | C.ROBOT_STATE_ATTACHED_OBJECTS | C.OBJECT_COLORS
        scene = get(C(components=parts)).scene
        objects = world_objects(scene)
        assert {k: (o.type, o.color) for k, o in objects.items()} == {
            "table": ("table", "brown"), "blue_box": ("box", "blue"), "yellow_box": ("box", "yellow"),
            "red_box": ("box", "red"), "green_box": ("box", "green")}
        assert {c.id: c.color.r for c in scene.object_colors}["blue_box"] == pytest.approx(0.1)
        origin = np.eye(4)
        origin[:3, 3] = (0.309, 0.534, -0.001)
        t = task(*(rule(f"{c}_part", type="box", color=c) for c in ("blue", "yellow", "red", "green")))
        assert resolve(t, objects, origin) == {f"{c}_part": f"{c}_box" for c in ("blue", "yellow", "red", "green")}
        # an old client: an object without type or colour; a new one: a typed, coloured peg
        req = ApplyPlanningSceneRequest()
        req.scene.is_diff = req.scene.robot_state.is_diff = True
        for oid, key in (("legacy", ""), ("peg", "peg")):
            co = CollisionObject(id=oid, operation=CollisionObject.ADD, type=ObjectType(key=key))
            co.header.frame_id = "base_link"
            co.pose.position.x, co.pose.position.z, co.pose.orientation.w = 0.5, 0.3, 1.0
            co.primitives = [SolidPrimitive(type=SolidPrimitive.CYLINDER, dimensions=[0.08, 0.01])]
            co.primitive_poses = [co.pose.__class__()]
            co.primitive_poses[0].orientation.w = 1.0
            req.scene.world.collision_objects.append(co)
        req.scene.object_colors = [ObjectColor(id="peg", color=ColorRGBA(0.5, 0.1, 0.6, 1.0))]
        assert apply(req).success
        objects = world_objects(get(C(components=parts)).scene)
        assert (objects["legacy"].type, objects["legacy"].color) == ("", "")
        assert (objects["peg"].type, objects["peg"].color) == ("peg", "purple")
        np.testing.assert_allclose(object_extents(objects["peg"]), (0.08, 0.02, 0.02))
        # without OBJECT_COLORS in the request: types only (what an older planner asked for)
        plain = world_objects(get(C(components=C.WORLD_OBJECT_GEOMETRY)).scene)
        assert plain["red_box"].type == "box" and plain["red_box"].color == ""
        assert node.alive(), node.log_text()
    finally:
        node.stop()
        for k in ("robot_description", "robot_description_semantic", "scene_server_node/scene_file",
                  "scene_server_node/publish_markers"):
            if rospy_client.has_param(f"{ns}/{k}"):
                rospy_client.delete_param(f"{ns}/{k}")


def test_module_is_ros_free():
    import subprocess
    import sys
    code = ("import sys; import lfd_task_planner.task.rules; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rospy', 'genpy', 'lfd_msgs')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert rules.__doc__ and "CIE76" in rules.__doc__


def test_a_moved_workcell_keeps_type_and_colour(workcell):
    """The workcell placement search moves the objects: rules still find them."""
    from lfd_task_planner.task.workcell_placement import moved, offset_transform
    objects, origin = workcell
    shifted, new_origin = moved(objects, origin, offset_transform(0.1, -0.05, 30.0))
    assert {k: (o.type, o.color) for k, o in shifted.items()} == {k: (o.type, o.color) for k, o in objects.items()}
    t = task(rule("r", type="box", color="red"), rule("n", type="box", nearest_to=[0.141, -0.234, 0.0]))
    assert resolve(t, shifted, new_origin) == resolve(t, objects, origin) == {"r": "red_box", "n": "blue_box"}

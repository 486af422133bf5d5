"""Tests of lfd_task_planner.collision (FCL collision checking); no ROS master.

The GP8 and IRB 1600 cells (primitive geometry) check the robot-level behaviour; a
one-link 'probe' robot (a shape on a prismatic x joint) checks geometry conventions and
distances against hand-computed values.
"""
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from lfd_task_planner.collision import CollisionChecker, CollisionError, geometry_distance, make_geometry
from lfd_task_planner.description import srdf
from lfd_task_planner.description.model import RobotModel
from lfd_task_planner.transforms import make_transform

REPO = Path(__file__).resolve().parents[1]


def cell_model(name):
    return RobotModel.from_file(REPO / f"robots/{name}/urdf/{name}_cell.xacro")


def cell_disabled(name):
    return srdf.parse((REPO / f"robots/{name}/config/{name}.srdf").read_text()).disabled_pairs()


@pytest.fixture(scope="module")
def gp8():
    return cell_model("gp8")


@pytest.fixture(scope="module")
def irb1600():
    return cell_model("irb1600")


def probe(geometry='<sphere radius="0.05"/>', axis="1 0 0"):
    """A robot whose only geometry is `geometry` on link 'probe', moved along x by joint 'x'."""
    return RobotModel.from_xml(f"""<robot name="probe">
      <link name="base_link"/>
      <link name="probe"><collision><geometry>{geometry}</geometry></collision></link>
      <joint name="x" type="prismatic"><parent link="base_link"/><child link="probe"/>
        <axis xyz="{axis}"/><limit lower="-5" upper="5" effort="1" velocity="1"/></joint>
    </robot>""")


def q_at(model, **values):
    q = np.zeros(len(model.joint_names))
    for k, v in values.items():
        q[model.joint_names.index(k)] = v
    return q


HOME = np.zeros(8)
# GP8 leaning forward, tcp pointing down at about (0.74, 0, 0.30); free of self-collision
GP8_REACH = np.array([0, 0.9, 0.3, 0, 0, 0, 0, 0], float)


# ------------------------------------------------------------------------ world boxes
def test_box_in_front_collides_when_reached_not_at_home(gp8):
    c = CollisionChecker(gp8, cell_disabled("gp8"))
    assert not c.in_collision(HOME) and not c.in_collision(GP8_REACH)
    tcp = c.link_poses(GP8_REACH, ["tcp"])["tcp"][:3, 3]
    c.add_box("box", (0.2, 0.2, 0.2), make_transform(tcp))
    assert not c.in_collision(HOME)
    assert c.in_collision(GP8_REACH)
    touching = {a for a, b in c.contacts(GP8_REACH) if b == "box"}
    assert {"left_finger", "right_finger"} <= touching
    assert c.contacts(HOME) == []


def test_link_poses_match_the_model_fk(gp8):
    c = CollisionChecker(gp8)
    rng = np.random.default_rng(3)
    lo, hi = gp8.limits()
    for q in rng.uniform(lo, hi, (20, len(lo))):
        ref = gp8.link_transforms(dict(zip(gp8.joint_names, q)))
        mine = c.link_poses(q, list(gp8.links))
        for link in gp8.links:
            np.testing.assert_allclose(mine[link], ref[link], atol=1e-12)


def test_configuration_forms(gp8):
    c = CollisionChecker(gp8, cell_disabled("gp8"))
    c.add_box("box", (0.2, 0.2, 0.2), make_transform(c.link_poses(GP8_REACH, ["tcp"])["tcp"][:3, 3]))
    as_dict = dict(zip(gp8.joint_names, GP8_REACH))
    assert c.in_collision(as_dict) and c.in_collision(GP8_REACH)
    assert not c.in_collision({"joint_1_s": 0.0})          # missing joints are 0
    with pytest.raises(CollisionError):
        c.in_collision(GP8_REACH[:6])                      # the arm joints alone are ambiguous
    with pytest.raises(CollisionError):
        c.in_collision({"no_such_joint": 1.0})
    arm = gp8.joint_names[:6]
    np.testing.assert_array_equal(c.in_collision_batch(np.array([GP8_REACH[:6], HOME[:6]]), joint_names=arm),
                                  [True, False])


# ------------------------------------------------------------------------ shape kinds
def _cone_mesh():
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    return m.vertices, m.faces


KIND_CASES = {
    "box": [("box", (0.1, 0.1, 0.1))],
    "sphere": [("sphere", (0.05,))],
    "cylinder": [("cylinder", (0.05, 0.1))],
    "cone": [("cone", (0.05, 0.1))],
    "mesh": [("mesh", _cone_mesh())],
}


@pytest.mark.parametrize("kind", sorted(KIND_CASES))
def test_each_shape_kind_is_detected(gp8, kind):
    c = CollisionChecker(gp8, cell_disabled("gp8"))
    tcp = c.link_poses(GP8_REACH, ["tcp"])["tcp"][:3, 3]
    c.set_object("thing", KIND_CASES[kind], make_transform(tcp))
    assert c.in_collision(GP8_REACH)
    assert not c.in_collision(HOME)
    c.move_object("thing", make_transform((tcp[0], tcp[1] + 0.5, tcp[2])))
    assert not c.in_collision(GP8_REACH)
    c.move_object("thing", make_transform(tcp))
    assert c.in_collision(GP8_REACH)
    c.remove_object("thing")
    assert not c.in_collision(GP8_REACH) and c.objects == []


def test_plane_is_the_half_space_below_it(gp8):
    c = CollisionChecker(gp8, cell_disabled("gp8"))
    c.set_object("floor", [("plane", (0, 0, 1, 0.001))])     # solid z <= -0.001
    assert not c.in_collision(HOME)
    tcp_z = c.link_poses(GP8_REACH, ["tcp"])["tcp"][2, 3]
    c.move_object("floor", make_transform((0, 0, tcp_z)))    # the floor raised to the tcp
    assert c.in_collision(GP8_REACH)
    assert ("base_link", "floor") in c.contacts(HOME)        # the base stands in it now
    c.set_object("ceiling", [("plane", (0, 0, -1, 2.0))])    # solid z >= 2
    c.remove_object("floor")
    assert not c.in_collision(HOME)
    c.move_object("ceiling", make_transform((0, 0, -1.3)))   # ceiling down to z = 0.7
    assert c.in_collision(HOME)


def test_probe_distances_per_kind():
    """min_distance against each kind placed at a known gap from a 5 cm probe sphere."""
    model = probe()
    c = CollisionChecker(model)
    gap = 0.03
    q = np.zeros(1)
    cases = [
        ("box", (0.2, 0.2, 0.2), make_transform((0.05 + gap + 0.1, 0, 0))),
        ("sphere", (0.1,), make_transform((0.05 + gap + 0.1, 0, 0))),
        ("cylinder", (0.1, 0.4), make_transform((0.05 + gap + 0.1, 0, 0))),       # side of the cylinder
        ("cylinder", (0.1, 0.4), make_transform((0.05 + gap + 0.2, 0, 0), (0, math.pi / 2, 0))),  # end cap
        ("cone", (0.1, 0.2), make_transform((0.05 + gap + 0.1, 0, 0), (0, -math.pi / 2, 0))),  # base disc
        ("cone", (0.1, 0.2), make_transform((0.05 + gap + 0.1, 0, 0), (0, math.pi / 2, 0))),   # apex
        ("plane", (-1, 0, 0, 0.05 + gap), np.eye(4)),                          # solid x >= 0.08
    ]
    for kind, dims, pose in cases:
        c.clear_objects()
        c.set_object("o", [(kind, dims, pose)])
        d, pair = c.min_distance(q)
        assert pair == ("probe", "o")
        assert d == pytest.approx(gap, abs=1e-6), (kind, pose[:3, :3].tolist())
        assert not c.in_collision(q)
        assert c.in_collision(q_at(model, x=gap + 1e-4)), kind
        assert c.min_distance(q_at(model, x=gap + 1e-4))[0] <= 0.0


def test_cone_apex_points_along_plus_z():
    c = CollisionChecker(probe('<sphere radius="0.01"/>'))
    # cone r 0.1, length 0.2; the probe sits 5 cm off its axis, 9 cm from its centre
    c.set_object("cone", [("cone", (0.1, 0.2))], make_transform((0.05, 0, -0.09)))   # probe near the apex
    assert not c.in_collision(np.zeros(1))
    c.move_object("cone", make_transform((0.05, 0, 0.09)))                             # probe near the base
    assert c.in_collision(np.zeros(1))


def test_box_box_distance_with_parallel_faces():
    """FCL's GJK gets this case wrong (3.16 for 3.0); the checker must not."""
    c = CollisionChecker(probe('<box size="1 1 1"/>', axis="0 1 0"))
    c.add_box("b", (1, 1, 1), make_transform((0, 4, 0)))
    assert c.min_distance(np.zeros(1))[0] == pytest.approx(3.0, abs=1e-9)


def test_geometry_distance_between_object_shapes():
    """The helper for object-object distances (e.g. which objects support which)."""
    box = make_geometry("box", (1, 1, 1))
    assert geometry_distance(box, np.eye(4), box, make_transform((0, 3.5, 0))) == pytest.approx(2.5, abs=1e-9)
    assert geometry_distance(box, np.eye(4), box, make_transform((0, 0.5, 0))) == 0.0
    floor = make_geometry("plane", (0, 0, 1, 0))
    resting = make_transform((0, 0, 0.5 + 0.002))
    assert geometry_distance(box, resting, floor, np.eye(4)) == pytest.approx(0.002, abs=1e-12)
    assert geometry_distance(floor, np.eye(4), make_geometry("sphere", (0.1,)),
                             make_transform((0, 0, 0.3))) == pytest.approx(0.2)
    cyl = make_geometry("cylinder", (0.1, 0.4))
    assert geometry_distance(cyl, np.eye(4), make_geometry("sphere", (0.1,)),
                             make_transform((0.5, 0, 0))) == pytest.approx(0.3, abs=1e-9)
    with pytest.raises(CollisionError):
        geometry_distance(floor, np.eye(4), floor, np.eye(4))


# ---------------------------------------------------------------------- self collision
def test_self_collision_at_a_folded_configuration_unless_disabled(irb1600):
    folded = np.array([0, 0, 2.0, 0, 0, 0, 0, 0], float)      # the forearm down against the column
    c = CollisionChecker(irb1600, cell_disabled("irb1600"))
    assert not c.in_collision(HOME)
    assert c.in_collision(folded)
    assert c.contacts(folded) == [("link_1", "link_4")]
    c.allow("link_1", "link_4")
    assert not c.in_collision(folded)
    c.allow("link_1", "link_4", allowed=False)
    assert c.in_collision(folded)
    relaxed = CollisionChecker(irb1600, cell_disabled("irb1600") | {frozenset(("link_4", "link_1"))})
    assert not relaxed.in_collision(folded)


def test_without_srdf_adjacent_links_collide(gp8):
    """Adjacency is the SRDF's business: with no disabled pairs, touching neighbours count."""
    c = CollisionChecker(gp8)
    assert c.in_collision(HOME)
    assert ("base_link", "link_1_s") in c.contacts(HOME)
    assert set(c.collision_links) == {"base_link", "link_1_s", "link_2_l", "link_3_u", "link_4_r",
                                      "link_5_b", "link_6_t", "gripper_base", "left_finger", "right_finger"}


# --------------------------------------------------------------------- attached objects
def test_attached_object_moves_with_the_link_and_ignores_touch_links(gp8):
    c = CollisionChecker(gp8, cell_disabled("gp8"))
    tcp = c.link_poses(GP8_REACH, ["tcp"])["tcp"]
    # a slab facing the hand 3 cm beyond the fingertips (they end 6 mm past the tcp)
    c.add_box("table", (0.3, 0.3, 0.1), tcp @ make_transform((0, 0, 0.006 + 0.03 + 0.05)))
    assert not c.in_collision(GP8_REACH)
    # a bar held by the fingers (tcp frame, z along the approach): it presses on both pads
    # (gap 30 mm, bar 32 mm), reaches down to the palm and 9 cm out
    part = [("box", (0.02, 0.032, 0.14), make_transform((0, 0, 0.02)))]
    c.attach("part", "tcp", part, touch_links=("left_finger", "right_finger", "gripper_base"))
    assert c.attached_objects == ["part"]
    assert not c.in_collision(HOME)
    assert c.in_collision(GP8_REACH)
    assert ("part", "table") in c.contacts(GP8_REACH)
    assert c.contacts(HOME) == []
    # without touch links the part overlaps the fingers' pads and the palm
    c.attach("part", "tcp", part)
    assert {("gripper_base", "part"), ("left_finger", "part"), ("right_finger", "part")} == set(c.contacts(HOME))
    # an attached object still collides with links that are not its touch links
    c.attach("part", "tcp", [("box", (0.05, 0.05, 0.05), make_transform((0, 0, -0.15)))],
             touch_links=("left_finger", "right_finger", "gripper_base"))
    assert ("link_6_t", "part") in c.contacts(HOME) or ("link_5_b", "part") in c.contacts(HOME)


def test_attach_from_world_and_detach_back(gp8):
    c = CollisionChecker(gp8, cell_disabled("gp8"))
    tcp = c.link_poses(GP8_REACH, ["tcp"])["tcp"]
    c.add_box("part", (0.02, 0.032, 0.02), tcp)
    assert c.in_collision(GP8_REACH)                 # in the world, it presses on both fingers
    c.attach("part", "tcp", touch_links=("left_finger", "right_finger"), q=GP8_REACH)
    assert c.objects == [] and c.attached_objects == ["part"]
    assert not c.in_collision(GP8_REACH)
    assert not c.in_collision(HOME)                  # it travels with the hand
    home_tcp = c.link_poses(HOME, ["tcp"])["tcp"]
    pose = c.detach("part", HOME)
    np.testing.assert_allclose(pose, home_tcp, atol=1e-12)
    assert c.objects == ["part"] and c.attached_objects == []
    np.testing.assert_allclose(c.object_pose("part"), home_tcp, atol=1e-12)
    assert c.in_collision(HOME) and not c.in_collision(GP8_REACH)
    with pytest.raises(CollisionError):
        c.detach("part", HOME)


def test_object_errors(gp8):
    c = CollisionChecker(gp8)
    with pytest.raises(CollisionError):
        c.set_object("o", [("torus", (1, 2))])
    with pytest.raises(CollisionError):
        c.set_object("o", [("box", (1, -1, 1))])
    with pytest.raises(CollisionError):
        c.set_object("link_2_l", [("box", (1, 1, 1))])
    with pytest.raises(CollisionError):
        c.attach("o", "no_link", [("box", (1, 1, 1))])
    with pytest.raises(CollisionError):
        c.attach("o", "tcp", [("plane", (0, 0, 1, 0))])
    with pytest.raises(CollisionError):
        c.move_object("missing", np.eye(4))


# --------------------------------------------------------------------------- distances
def test_min_distance_decreases_on_approach(gp8):
    c = CollisionChecker(gp8, cell_disabled("gp8"))
    tcp = c.link_poses(GP8_REACH, ["tcp"])["tcp"]
    c.add_box("box", (0.1, 0.1, 0.1), tcp @ make_transform((0, 0, 0.1)))   # 10 cm ahead of the tcp
    ds = [c.min_distance(HOME + s * (GP8_REACH - HOME))[0] for s in np.linspace(0, 1, 11)]
    assert all(b < a for a, b in zip(ds, ds[1:])), ds
    assert ds[0] > 0.2 and ds[-1] > 0.0
    # the fingertips end 6 mm beyond the tcp and the box face is 5 cm ahead of it
    assert ds[-1] == pytest.approx(0.1 - 0.05 - 0.006, abs=1e-6)
    assert c.min_distance(GP8_REACH)[1][1] == "box"


def test_min_distance_sphere_box_is_the_analytic_gap():
    model = probe()                                   # sphere r = 0.05 moving along x
    c = CollisionChecker(model)
    c.add_box("box", (0.2, 0.4, 0.4), make_transform((1.0, 0.1, -0.05), (0, 0, 0)))
    for x in (-0.5, 0.0, 0.3, 0.77, 0.849):
        d, pair = c.min_distance(q_at(model, x=x))
        assert pair == ("probe", "box")
        assert d == pytest.approx((1.0 - 0.1) - (x + 0.05), abs=1e-6)
    # corner region: distance to the box edge
    c.move_object("box", make_transform((1.0, 0.3, 0.3)))
    d, _ = c.min_distance(q_at(model, x=0.5))
    edge = math.dist((0.5, 0, 0), (0.9, 0.1, 0.1)) - 0.05
    assert d == pytest.approx(edge, abs=1e-6)


def test_min_distance_self_collision_and_empty():
    model = probe()
    c = CollisionChecker(model)
    assert c.min_distance(np.zeros(1)) == (math.inf, None)


# ---------------------------------------------------------------------------- padding
def test_padding_turns_a_near_miss_into_a_collision():
    model = probe()
    q = q_at(model, x=0.0)
    free = CollisionChecker(model)
    padded = CollisionChecker(model, padding=0.02)
    for c in (free, padded):
        c.add_box("box", (0.2, 0.2, 0.2), make_transform((0.05 + 0.01 + 0.1, 0, 0)))   # 1 cm gap
    assert not free.in_collision(q)
    assert padded.in_collision(q)
    assert padded.contacts(q) == [("probe", "box")]
    assert padded.in_collision_batch(q[None]).tolist() == [True]
    assert free.min_distance(q)[0] == pytest.approx(0.01, abs=1e-6)
    assert padded.min_distance(q)[0] == pytest.approx(0.01 - 0.02, abs=1e-6)
    assert not padded.in_collision(q_at(model, x=-0.02))          # 3 cm gap > 2 cm padding
    padded.padding = 0.0
    assert not padded.in_collision(q)


def test_padding_applies_to_world_objects_not_self(gp8):
    c = CollisionChecker(gp8, cell_disabled("gp8"), padding=0.05)
    assert not c.in_collision(HOME)                  # links 5 mm apart stay free
    tcp = c.link_poses(GP8_REACH, ["tcp"])["tcp"]
    c.add_box("box", (0.1, 0.1, 0.1), tcp @ make_transform((0, 0, 0.1)))
    assert c.in_collision(GP8_REACH)                 # 4.4 cm from the fingertips
    c.padding = 0.04
    assert not c.in_collision(GP8_REACH)


# ---------------------------------------------------------------------------- batches
def ten_boxes(rng, scale=1.0):
    """Boxes on a ring 0.35-0.85 m (times scale) around the base, as the benchmark has them."""
    out = []
    for i in range(10):
        ang = 2 * math.pi * i / 10 + rng.uniform(-0.2, 0.2)
        rad, z = scale * rng.uniform(0.35, 0.85), rng.uniform(0.05, 1.0)
        t = make_transform((rad * math.cos(ang), rad * math.sin(ang), z), (0, 0, rng.uniform(0, math.pi)))
        out.append((f"box_{i}", tuple(rng.uniform(0.08, 0.30, 3)), t))
    return out


@pytest.mark.parametrize("cell", ["gp8", "irb1600"])
def test_batch_agrees_with_single_checks(cell, gp8, irb1600):
    model = gp8 if cell == "gp8" else irb1600
    c = CollisionChecker(model, cell_disabled(cell))
    rng = np.random.default_rng(11)
    # the IRB 1600's base is 0.675 m long: its ring is wider so it does not stand in a box
    for name, size, t in ten_boxes(rng, 1.0 if cell == "gp8" else 1.6)[:6]:
        c.add_box(name, size, t)
    c.set_object("ball", [("sphere", (0.1,), make_transform((0.0, 0.6, 0.5)))])
    c.set_object("post", [("cylinder", (0.05, 0.8), make_transform((-0.5, -0.4, 0.4)))])
    c.set_object("cone", [("cone", (0.1, 0.3), make_transform((0.4, -0.5, 0.8)))])
    c.set_object("blob", [("mesh", _cone_mesh(), make_transform((-0.3, 0.5, 0.9)))])
    c.set_object("floor", [("plane", (0, 0, 1, 0.001))])
    c.attach("part", "tcp", [("box", (0.03, 0.03, 0.08), make_transform((0, 0, 0.04)))],
             touch_links=("left_finger", "right_finger", "gripper_base"))
    lo, hi = model.limits()
    qs = rng.uniform(lo, hi, (200, len(lo)))
    batch = c.in_collision_batch(qs)
    single = np.array([c.in_collision(q) for q in qs])
    np.testing.assert_array_equal(batch, single)
    assert 0.05 < batch.mean() < 0.95                 # both outcomes are exercised
    contacts = np.array([bool(c.contacts(q)) for q in qs])
    np.testing.assert_array_equal(contacts, single)


def test_pair_collisions_batch_ignores_the_allowed_set(gp8):
    c = CollisionChecker(gp8, cell_disabled("gp8"))
    hit = c.pair_collisions_batch(np.array([HOME]), [("base_link", "link_1_s"), ("link_2_l", "link_4_r"),
                                                    ("left_finger", "right_finger")])
    assert hit.tolist() == [[True, True, False]]
    with pytest.raises(CollisionError):
        c.pair_collisions_batch(np.array([HOME]), [("base_link", "tool0")])   # tool0 has no geometry

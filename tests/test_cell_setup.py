"""Tests of the automated MoveIt Setup Assistant step: lfd_task_planner.description.srdf,
lfd_task_planner.description.cell_setup and the generate_cell command; no ROS master.

The support-package tests (real meshes) need ../shared/ros-industrial and are skipped
without it.
"""
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_task_planner.collision import CollisionChecker
from lfd_task_planner.description import cell_setup, srdf
from lfd_task_planner.description.model import RobotModel

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(__file__).resolve().parents[1].parent / "shared"
ROS_INDUSTRIAL = SHARED / "ros-industrial"
needs_shared = pytest.mark.skipif(not ROS_INDUSTRIAL.is_dir(), reason="../shared is absent")



@pytest.fixture(autouse=True, scope="module")
def support_packages_on_the_path():
    """xacro's $(find) and package:// meshes of the support packages go through rospkg; the
    path is restored after this module (other modules must not see ../shared by accident)."""
    saved = os.environ.get("ROS_PACKAGE_PATH")
    if ROS_INDUSTRIAL.is_dir() and str(ROS_INDUSTRIAL) not in (saved or "").split(os.pathsep):
        os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (saved or "", str(ROS_INDUSTRIAL)) if p)
    yield
    if saved is None:
        os.environ.pop("ROS_PACKAGE_PATH", None)
    else:
        os.environ["ROS_PACKAGE_PATH"] = saved

CELLS = {
    "gp8": dict(links=["base_link", "link_1_s", "link_2_l", "link_3_u", "link_4_r", "link_5_b", "link_6_t"]),
    "irb1600": dict(links=["base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6"]),
}
FINGERS = ["joint_left_finger", "joint_right_finger"]


@pytest.fixture(scope="module")
def generated():
    """(model, Srdf, kinematics, seconds) of both cells with the default settings."""
    out = {}
    for name in CELLS:
        model = RobotModel.from_file(REPO / f"robots/{name}/urdf/{name}_cell.xacro")
        s, kin, seconds = cell_setup.generate_timed(model)
        out[name] = (model, s, kin, seconds)
    return out


# -------------------------------------------------------------------------------- SRDF
def test_srdf_round_trip():
    original = srdf.Srdf(
        "cell",
        groups=[srdf.Group("manipulator", chains=[("base_link", "tool0")]),
                srdf.Group("gripper", joints=["j_a", "j_b"], links=["palm", "a", "b"])],
        end_effectors=[srdf.EndEffector("hand", "tool0", "gripper", "manipulator"),
                       srdf.EndEffector("probe", "tool0", "gripper")],
        disabled_collisions=[srdf.DisabledCollision("a", "b", reason)
                             for reason in srdf.REASONS],
        comment="made by hand")
    text = original.to_xml()
    again = srdf.parse(text)
    assert again == original
    assert again.to_xml() == text
    assert again.disabled_pairs() == {frozenset(("a", "b"))}
    assert again.group("gripper").joints == ["j_a", "j_b"]
    with pytest.raises(KeyError):
        again.group("arm")


def test_srdf_parse_skips_what_it_does_not_model():
    text = """<?xml version="1.0"?>
    <robot name="r">
      <virtual_joint name="fixed_base" type="fixed" parent_frame="world" child_link="base_link"/>
      <group name="arm"><chain base_link="base_link" tip_link="tool0"/></group>
      <group_state name="home" group="arm"><joint name="j1" value="0"/></group_state>
      <passive_joint name="p"/>
      <disable_collisions link1="a" link2="b" reason="Never"/>
      <disable_collisions link1="c" link2="d"/>
    </robot>"""
    s = srdf.parse(text)
    assert s.name == "r"
    assert s.groups == [srdf.Group("arm", chains=[("base_link", "tool0")])]
    assert [(d.link1, d.link2, d.reason) for d in s.disabled_collisions] == [("a", "b", "Never"),
                                                                           ("c", "d", "User")]
    with pytest.raises(srdf.SrdfError):
        srdf.parse("<robot><group/></robot>")
    with pytest.raises(srdf.SrdfError):
        srdf.parse("<robot")


# ------------------------------------------------------------------------------ groups
@pytest.mark.parametrize("name", sorted(CELLS))
def test_groups_and_end_effector(generated, name):
    model, s, kin, _ = generated[name]
    assert s.name == model.name
    assert [g.name for g in s.groups] == ["manipulator", "gripper"]
    assert s.group("manipulator").chains == [("base_link", "tool0")]
    gripper = s.group("gripper")
    assert gripper.joints == FINGERS
    assert set(gripper.links) == {"gripper_base", "left_finger", "right_finger", "tcp"}
    assert not set(gripper.links) & set(CELLS[name]["links"] + ["flange", "tool0"])
    assert [(e.name, e.parent_link, e.group, e.parent_group) for e in s.end_effectors] == [
        ("hand", "tool0", "gripper", "manipulator")]
    arm = kin["manipulator"]
    assert arm["solver"] == "analytic" and arm["tip_link"] == "tool0"
    assert set(arm["opw_parameters"]) >= {"a1", "a2", "b", "c1", "c2", "c3", "c4"}


def test_tip_errors_and_other_tips():
    model = RobotModel.from_file(REPO / "robots/gp8/urdf/gp8_cell.xacro")
    with pytest.raises(cell_setup.CellSetupError, match="'tool9'"):
        cell_setup.groups(model, tip="tool9")
    with pytest.raises(cell_setup.CellSetupError, match="'socle'"):
        cell_setup.groups(model, base="socle")
    groups, ends = cell_setup.groups(model, tip="tcp")
    assert groups[0].chains == [("base_link", "tcp")]
    assert [g.name for g in groups] == ["manipulator", "gripper"] and ends[0].parent_link == "tcp"


# ----------------------------------------------------------------------------- pairs
@pytest.mark.parametrize("name", sorted(CELLS))
def test_adjacent_pairs(generated, name):
    model, s, _, _ = generated[name]
    reasons = {frozenset((d.link1, d.link2)): d.reason for d in s.disabled_collisions}
    arm = CELLS[name]["links"]
    expected = {frozenset(p) for p in zip(arm, arm[1:])}
    expected |= {frozenset((arm[-1], "gripper_base")),           # through the bare flange
                 frozenset(("gripper_base", "left_finger")), frozenset(("gripper_base", "right_finger"))}
    assert {p for p, r in reasons.items() if r == "Adjacent"} == expected
    assert reasons[frozenset(("base_link", arm[1]))] == "Adjacent"
    # every pair named exists and has geometry; no pair appears twice
    geometry = {link for link, l in model.links.items() if l.collisions}
    assert all(p <= geometry for p in reasons) and len(reasons) == len(s.disabled_collisions)
    # the finger pads never meet (their joints only open the gap)
    assert reasons[frozenset(("left_finger", "right_finger"))] == "Never"


def test_adjacency_skips_links_without_geometry():
    model = RobotModel.from_xml("""<robot name="r">
      <link name="a"><collision><geometry><box size="1 1 1"/></geometry></collision></link>
      <link name="bare"/>
      <link name="b"><collision><geometry><box size="1 1 1"/></geometry></collision></link>
      <link name="c"><collision><geometry><box size="1 1 1"/></geometry></collision></link>
      <link name="d"><collision><geometry><box size="1 1 1"/></geometry></collision></link>
      <joint name="j1" type="fixed"><parent link="a"/><child link="bare"/></joint>
      <joint name="j2" type="fixed"><parent link="bare"/><child link="b"/></joint>
      <joint name="j3" type="fixed"><parent link="bare"/><child link="c"/></joint>
      <joint name="j4" type="fixed"><parent link="c"/><child link="d"/></joint>
    </robot>""")
    pairs = cell_setup.adjacent_pairs(model, ["a", "b", "c", "d"])
    assert pairs == {frozenset(p) for p in (("a", "b"), ("a", "c"), ("b", "c"), ("c", "d"))}


def _reason_model():
    """base_link and 'far' are never adjacent (link 'mid', with geometry, is between them).
    'slab' (prismatic, 0..2 m) overlaps base_link for q > 0.05: about 97 % of samples but
    not at the default q = 0; 'ball' (revolute about its own centre) always overlaps it,
    and the slab's end reaches the ball for q > 0.03."""
    box = '<collision><geometry><box size="0.2 0.2 0.2"/></geometry></collision>'
    return RobotModel.from_xml(f"""<robot name="r">
      <link name="base_link">{box}</link>
      <link name="mid"><collision><origin xyz="0 0 5"/><geometry><sphere radius="0.1"/></geometry></collision></link>
      <link name="slab"><collision><origin xyz="-1.15 0 0"/><geometry><box size="2 0.1 0.1"/></geometry></collision></link>
      <link name="ball"><collision><geometry><sphere radius="0.12"/></geometry></collision></link>
      <joint name="j_mid" type="revolute"><parent link="base_link"/><child link="mid"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="j_slab" type="prismatic"><parent link="mid"/><child link="slab"/>
        <axis xyz="1 0 0"/><limit lower="0" upper="2" effort="1" velocity="1"/></joint>
      <joint name="j_ball" type="revolute"><parent link="mid"/><child link="ball"/>
        <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    </robot>""")


def test_always_and_default_pairs():
    model = _reason_model()
    reasons = cell_setup.classify_pairs(CollisionChecker(model), model, samples=2000, seed=0)
    assert reasons[frozenset(("base_link", "ball"))] == "Default"
    assert reasons[frozenset(("base_link", "slab"))] == "Always"
    assert reasons[frozenset(("base_link", "mid"))] == "Adjacent"
    assert reasons[frozenset(("mid", "ball"))] == "Adjacent"
    assert reasons[frozenset(("slab", "ball"))] == "Always"
    assert len(reasons) == 6


@pytest.mark.parametrize("name", sorted(CELLS))
def test_collidable_pairs_are_not_disabled(generated, name):
    """Pairs seen colliding in an independent sample must stay checked; the gripper
    against the base and the first link is such a pair in both cells."""
    model, s, _, _ = generated[name]
    disabled = s.disabled_pairs()
    checker = CollisionChecker(model)
    links = checker.collision_links
    pairs = [(a, b) for i, a in enumerate(links) for b in links[i + 1:] if frozenset((a, b)) not in disabled]
    qs = cell_setup.random_configurations(model, 3000, np.random.default_rng(2024))
    freq = checker.pair_collisions_batch(qs, pairs).mean(axis=0)
    seen = {frozenset(p) for p, f in zip(pairs, freq) if f > 0}
    assert seen, "no pair collided at all"
    tool_vs_base = {frozenset((t, b)) for t in ("gripper_base", "left_finger", "right_finger")
                    for b in ("base_link", CELLS[name]["links"][1])}
    assert seen & tool_vs_base
    # and the other way round: every pair that collides in the sample is checked
    all_pairs = [(a, b) for i, a in enumerate(links) for b in links[i + 1:]]
    freq_all = checker.pair_collisions_batch(qs, all_pairs).mean(axis=0)
    reasons = {frozenset((d.link1, d.link2)): d.reason for d in s.disabled_collisions}
    for p, f in zip(all_pairs, freq_all):
        if f > 0:
            assert reasons.get(frozenset(p)) in (None, "Adjacent", "Default", "Always"), (p, f)


# ------------------------------------------------------------------- determinism, files
@pytest.mark.parametrize("name", sorted(CELLS))
def test_deterministic_and_fast(generated, name):
    model, s, kin, seconds = generated[name]
    again, kin_again = cell_setup.generate(model)
    assert again.to_xml() == s.to_xml() and kin_again == kin
    assert seconds < 30.0
    other, _ = cell_setup.generate(model, seed=1)
    assert other.disabled_pairs() == s.disabled_pairs()    # enough samples: the seed does not matter


@pytest.mark.parametrize("name", sorted(CELLS))
def test_committed_config_is_current(generated, name):
    _, s, kin, _ = generated[name]
    config = REPO / f"robots/{name}/config"
    assert (config / f"{name}.srdf").read_text() == s.to_xml()
    assert yaml.safe_load((config / "kinematics.yaml").read_text()) == kin


# ---------------------------------------------------------- support packages (meshes)
SUPPORT = {
    "motoman_gp8_support/urdf/gp8.xacro": CELLS["gp8"]["links"],
    "abb_irb1600_support/urdf/irb1600_6_12.xacro": CELLS["irb1600"]["links"],
}


@needs_shared
@pytest.mark.parametrize("xacro", sorted(SUPPORT))
def test_support_packages_with_real_meshes(xacro):
    t0 = time.perf_counter()
    model = RobotModel.from_file(ROS_INDUSTRIAL / xacro)
    assert all(s.kind == "mesh" for l in model.links.values() for s in l.collisions)
    s, kin = cell_setup.generate(model)
    seconds = time.perf_counter() - t0
    assert seconds < 30.0
    assert [g.name for g in s.groups] == ["manipulator"]            # no tool, no gripper group
    assert s.group("manipulator").chains == [("base_link", "tool0")] and s.end_effectors == []
    arm = SUPPORT[xacro]
    reasons = {frozenset((d.link1, d.link2)): d.reason for d in s.disabled_collisions}
    assert {p for p, r in reasons.items() if r == "Adjacent"} == {frozenset(p) for p in zip(arm, arm[1:])}
    # sensible: the wrist can reach the base, so those pairs stay checked
    for wrist in arm[4:]:
        assert frozenset(("base_link", wrist)) not in reasons
    assert set(reasons.values()) <= {"Adjacent", "Default", "Never"}
    assert 6 < len(reasons) < 21
    assert kin["manipulator"]["solver"] == "analytic"


def _brute_force_reasons(checker, model, samples, seed):
    """The rules of classify_pairs with FCL on every pair and every sample."""
    links = checker.collision_links
    pairs = [(a, b) for i, a in enumerate(links) for b in links[i + 1:]]
    reasons = {p: "Adjacent" for p in cell_setup.adjacent_pairs(model, links)}
    rest = [p for p in pairs if frozenset(p) not in reasons]
    default = checker.pair_collisions_batch(cell_setup.default_positions(model)[None], rest)[0]
    rest = [p for p, h in zip(rest, default) if not h] if len(rest) else []
    reasons.update({frozenset(p): "Default" for p, h in zip([p for p in pairs if frozenset(p) not in reasons],
                                                            default) if h})
    qs = cell_setup.random_configurations(model, samples, np.random.default_rng(seed))
    hit = checker.pair_collisions_batch(qs, rest)
    window = min(samples, cell_setup.ALWAYS_SAMPLES)
    for k, p in enumerate(rest):
        if not hit[:, k].any():
            reasons[frozenset(p)] = "Never"
        elif hit[:window, k].sum() >= cell_setup.ALWAYS_FRACTION * window:
            reasons[frozenset(p)] = "Always"
    return reasons


@pytest.mark.parametrize("memo_cost", [cell_setup.MEMO_COST, 0.0], ids=["default", "every_pair_certified"])
def test_classification_equals_testing_every_sample(memo_cost):
    """The certified regions (joint_space_cover.PairMemo) only skip FCL calls: the reasons are
    those of FCL on every pair and sample, also when every pair gets regions."""
    model = RobotModel.from_file(REPO / "robots/gp8/urdf/gp8_cell.xacro")
    stats = {}
    fast = cell_setup.classify_pairs(CollisionChecker(model), model, 30000, 5, stats=stats, memo_cost=memo_cost)
    assert fast == _brute_force_reasons(CollisionChecker(model), model, 30000, 5)
    if memo_cost == 0.0:
        assert stats["memos"] > 0 and stats["certified"] > 0


@needs_shared
def test_classification_with_meshes_equals_testing_every_sample():
    """KR 6 R900 with the gripper and real meshes: its forearm - flange pair is the one the
    regions were made for (it passes the broad phase in most samples, never collides)."""
    model = RobotModel.from_xml(_kr6_with_gripper())
    stats = {}
    fast = cell_setup.classify_pairs(CollisionChecker(model), model, 12000, 1, stats=stats)
    assert stats["memos"] > 0 and stats["certified"] > 0
    assert fast == _brute_force_reasons(CollisionChecker(model), model, 12000, 1)
    assert fast[frozenset(("link_4", "link_6"))] == "Never"


def _kr6_with_gripper():
    import tempfile
    from lfd_task_planner.description.model import expand_xacro
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "kr6.xacro"
        path.write_text('<robot name="kr6" xmlns:xacro="http://ros.org/wiki/xacro">'
                        '<xacro:include filename="$(find kuka_kr6_support)/urdf/kr6r900sixx_macro.xacro"/>'
                        '<xacro:include filename="$(find lfd_robots)/gripper/urdf/two_finger_gripper.xacro"/>'
                        '<xacro:kuka_kr6r900sixx prefix=""/>'
                        '<xacro:lfd_two_finger_gripper prefix="" parent="tool0" rpy="0 0 0"/></robot>')
        return expand_xacro(path)


# ------------------------------------------------------------------------------ CLI
def test_generate_cell_config_only(tmp_path):
    """--config-only: the Setup Assistant step for an existing cell xacro (SRDF, kinematics)."""
    out = tmp_path / "config"
    proc = subprocess.run(
        ["rosrun", "lfd_task_planner", "generate_cell", str(REPO / "robots/gp8/urdf/gp8_cell.xacro"),
         "--config-only", "--out", str(out), "--name", "gp8", "--samples", "20000", "--seed", "3",
         "--arg", "use_meshes:=false"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["gp8.srdf", "kinematics.yaml"]
    s = srdf.parse((out / "gp8.srdf").read_text())
    assert s.name == "gp8_cell" and [g.name for g in s.groups] == ["manipulator", "gripper"]
    assert "20000 samples, seed 3" in s.comment
    assert s.group_state("home", "manipulator") is not None
    kin = yaml.safe_load((out / "kinematics.yaml").read_text())
    assert kin["manipulator"]["solver"] == "analytic"
    assert "Adjacent 9" in proc.stdout and "analytic" in proc.stdout and "home [0, 0" in proc.stdout


def test_generate_cell_command_errors(tmp_path):
    proc = subprocess.run(
        ["rosrun", "lfd_task_planner", "generate_cell", str(REPO / "robots/gp8/urdf/gp8_cell.xacro"),
         "--config-only", "--out", str(tmp_path), "--tip", "tool9"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "'tool9'" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    proc = subprocess.run(
        ["rosrun", "lfd_task_planner", "generate_cell", "robot.urdf", "--out", str(tmp_path),
         "--arg", "no_separator"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "key:=value" in proc.stderr
    proc = subprocess.run(
        ["rosrun", "lfd_task_planner", "generate_cell", str(REPO / "robots/gp8/urdf/gp8_cell.xacro"),
         "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--name is required" in proc.stderr

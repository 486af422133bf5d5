"""Shortcuts (PlannerConfig.straight_keep, blending.py): a straight stage stays straight only
next to the object, one collision-checked joint-space line joins the kept parts; the
program is shorter, still verified, and a line that collides keeps more of the stage or
falls back to the planned path."""
from pathlib import Path

import numpy as np
import pytest

from lfd_task_planner import mtdf
from lfd_task_planner.task import PlannerConfig, blending

REPO = Path(__file__).resolve().parents[1]


def plan(cell, **kw):
    from lfd_demo import usecase
    planner = usecase.planner(cell, PlannerConfig(**kw))
    objects, origin = usecase.workcell()
    task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
    return planner, planner.plan(task, objects, origin, {}, budget=30.0)


@pytest.fixture(scope="module")
def gp8_plans():
    return plan("gp8", straight_keep=None), plan("gp8")


def figures(planner, result):
    return blending.cycle_figures(result.trajectory, planner.arm_cols, planner.vmax_arm, planner.amax_arm,
                                  planner.finger_cols, planner.vmax_fingers, planner.amax_fingers)


def test_auto_keeps_the_grasp_depth_and_the_program_is_shorter_and_verified(gp8_plans):
    (p0, r0), (p1, r1) = gp8_plans
    assert r0.code == 1 and r1.code == 1, (r0.message, r1.message)
    assert p0.straight_keep is None and PlannerConfig().straight_keep == "auto"
    assert p1.straight_keep == pytest.approx(p1.gd.grasp_max_depth + 0.002)
    f0, f1 = figures(p0, r0), figures(p1, r1)
    assert f1.duration < f0.duration - 0.3, (f0.duration, f1.duration)
    assert f1.lower_bound == pytest.approx(f0.lower_bound, rel=0.02)
    # the plan holds the same stages in the same order, and every verification rule
    assert [s.stage for s in r1.trajectory.segments] == [s.stage for s in r0.trajectory.segments]
    releases = [e for e in r1.events if e[1] == "detach"]
    assert len(releases) == len([e for e in r0.events if e[1] == "detach"]) >= 3


def test_each_straight_stage_is_straight_where_it_is_kept(gp8_plans):
    """Place and approach end at the object, lift and retreat start there: the TCP moves at
    most the keep (+ one Cartesian step) inside those stages, along the planned line."""
    (p0, r0), (p1, r1) = gp8_plans
    keep, step = p1.straight_keep, p1.cfg.cartesian_step
    tr = r1.trajectory
    shortened = 0
    for seg in tr.segments:
        kind = blending.stage_kind(seg.stage)
        if kind not in ("place", "lift", "retreat"):
            continue
        x = p1._tcp_positions(tr.positions[seg.first_point - 1:seg.last_point + 1, :len(p1.arm_joints)])
        travel = float(np.linalg.norm(x[-1] - x[0]))
        planned = {"place": p1.gd.approach_distance, "lift": p1.gd.lift_distance,
                   "retreat": p1.gd.retreat_distance}[kind]
        if travel < planned - 1e-3:
            shortened += 1
            assert travel <= 2 * keep + step + 1e-3, (seg.stage, travel)
        # straight: every sample within 2 mm of the stage's own chord
        u = (x[-1] - x[0]) / max(travel, 1e-12)
        rel = x - x[0]
        off = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)
        assert off.max() < 0.002, (seg.stage, off.max())
    assert shortened >= 4


def test_a_line_that_collides_keeps_more_then_gives_up(gp8_plans):
    from lfd_task_planner.task.planner import _translate
    (_, _), (planner, result) = gp8_plans
    tr = result.trajectory
    n = len(planner.arm_joints)
    lift = next(s for s in tr.segments if s.stage == "lift")
    place = next(s for s in tr.segments if s.stage == "place")
    q_grasp, q_place = tr.positions[lift.first_point - 1, :n], tr.positions[place.last_point, :n]
    # straight lines 3 cm up from the grasp and from the place (the planner's own IK lines)
    up = planner._line(q_grasp, _translate(planner.arm.fk(q_grasp, link=planner.tcp), (0, 0, 0.03)), lambda q: True)
    down = planner._line(q_place, _translate(planner.arm.fk(q_place, link=planner.tcp), (0, 0, 0.03)), lambda q: True)
    assert up is not None and down is not None
    z0 = planner._tcp_positions(q_grasp[None])[0, 2]
    keeps = []

    def free_from_2cm(qs):
        """A line is free only when it starts at least 2 cm above the grasp."""
        keeps.append(planner._tcp_positions(qs[:1])[0, 2] - z0)
        return np.full(len(qs), keeps[-1] > 0.019)

    h, line, t = planner._shortcut(up, down[::-1], free_from_2cm)
    assert line is not None and len(keeps) >= 2 and keeps[0] < 0.019     # refused first, then a longer keep
    assert planner._tcp_positions(h[-1:])[0, 2] - z0 > 0.019
    assert np.allclose(line[0], h[-1]) and np.allclose(line[-1], t[0])
    assert planner._shortcut(up, down[::-1], lambda qs: np.zeros(len(qs), bool)) == (None, None, None)


def test_a_bad_keep_is_refused_by_name():
    from lfd_demo import usecase
    with pytest.raises(ValueError, match="straight_keep"):
        usecase.planner("gp8", PlannerConfig(straight_keep=-0.01))


def test_irb1600_plans_with_shortcuts_too():
    p0, r0 = plan("irb1600", straight_keep=None)
    p1, r1 = plan("irb1600", straight_keep="auto")
    assert r1.code == 1, r1.message
    assert figures(p1, r1).duration < figures(p0, r0).duration - 0.5

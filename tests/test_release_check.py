"""The check of a demonstrated place in plain words (lfd_bridge.release_check), from the
planner's real messages, and the reach figure from the gp8 cell's robot model. No ROS."""
from pathlib import Path

import pytest

from lfd_bridge.release_check import PROBLEM, OK, UNCHECKED, ReachGauge, verdict
from lfd_task_planner.description.model import expand_xacro

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def gp8():
    return ReachGauge.from_description(expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"),
                                       (REPO / "robots/gp8/config/gp8.srdf").read_text())


def test_reach_figure_of_the_gp8(gp8):
    # the GP8 reaches about 0.70 m from its shoulder to the wrist centre (figures.arm_reach)
    assert 0.68 < gp8.reach < 0.70 and abs(gp8.tool - 0.154) < 1e-6
    assert gp8.beyond((0.45, 0.30, 0.02)) < -0.1                       # a box of the use case
    far = gp8.beyond((0.78, 0.55, 0.02))
    assert 0.12 < far < 0.14, far


def test_verdicts_in_plain_words(gp8):
    msg = ("keyframe 1 (place 'blue_box'): no collision-free IK solution for the place pose: out of reach "
           "(no IK solution) (all 8 grasp candidates failed)")
    v = verdict(1, "blue_box", -31, msg, 1, (0.78, 0.55, 0.02), gp8)
    cm = round(100 * gp8.beyond((0.78, 0.55, 0.02)))
    assert v == {"keyframe": 1, "state": PROBLEM, "detail": msg, "text": f"the robot cannot reach this spot: {cm} cm too far"}
    v = verdict(1, "blue_box", -31, msg, 1, (0.05, 0.02, 0.02), gp8)
    assert v["text"] == "the robot cannot reach this spot: too close to the robot's base"
    v = verdict(3, "red_box", -16, "keyframe 3 (place 'red_box'): the place leaves 'red_box' resting on nothing "
                                   "(no object or table within 2.0 mm below it)", 3)
    assert v["state"] == PROBLEM and v["text"] == "nothing under the box: set it down on the table or on another box"
    v = verdict(3, "red_box", -12, "keyframe 3 (place 'red_box'): the place puts 'red_box' 12.4 mm into 'table' "
                                   "(more than the 1.0 mm allowed)", 3)
    assert v["text"] == "the box would sink 12 mm into the table"
    assert verdict(3, "red_box", 1, "planned 4 keyframes", -1)["state"] == OK
    before = verdict(5, "red_box", -31, "keyframe 1 (place 'blue_box'): ... out of reach", 1)
    assert before["state"] == UNCHECKED and before["text"] == "not checked: keyframe 1 before it cannot be done"
    at_pick = verdict(3, "red_box", -1, "keyframe 2 (pick 'red_box'): no straight approach to the grasp: "
                                         "gripper_base - table 12 mm along (all 8 grasp candidates failed)", 2)
    assert at_pick["text"] == "the gripper cannot move straight up from where it was picked: something is in the way"
    gone = verdict(1, "blue_box", -25, "planner /gp8/compute_motion_plan_from_task: no provider", -1)
    assert gone["state"] == UNCHECKED and gone["text"] == "not checked: the planner is not reachable"

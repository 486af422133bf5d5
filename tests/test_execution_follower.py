"""The ROS-free core of the scene that follows execution (lfd_scene_sync.execution_follower):
matching the control server's executing trajectory to the last plan (times shifted by one
constant, extra joints of the server, a foreign trajectory named), the scene changes due at a
trajectory time, a completed execution, a stop that leaves the held object attached, a plan
executed twice, and bad input named by field."""
import numpy as np
import pytest

from lfd_scene_sync.execution_follower import ATTACH, DETACH, Event, ExecutionFollower, FollowerError, Plan

JOINTS = ["j1", "j2", "finger"]


def make_plan(stamp=10.0):
    """10 points 0.1 s apart; grasp closes at point 3, release at point 7."""
    times = np.arange(10) * 0.1
    pos = np.c_[np.linspace(0, 0.9, 10), np.linspace(0, -0.45, 10), np.r_[[0.04] * 3, [0.02] * 4, [0.04] * 3]]
    events = [Event(ATTACH, "box", "tool0", 3, ("tool0", "finger_link"), 0, "close"),
              Event(DETACH, "box", "tool0", 7, ("tool0", "finger_link"), 1, "release")]
    return Plan.make(JOINTS, times, pos, events, stamp, "base_link")


def started(f, plan, shift=0.5, stamp=20.0, extra=True):
    """The control server's view: every server joint (an extra one held), times shifted."""
    names = ["held"] + list(reversed(plan.joint_names)) if extra else list(plan.joint_names)
    pos = [[0.3] + list(reversed(row)) if extra else list(row) for row in plan.positions]
    return f.executing(stamp, names, plan.times + shift, pos)


def fb(f, plan, t, stamp, shift=0.5, offset=0.0):
    """Feedback at executing time t, the robot on the trajectory (plus offset on j1)."""
    q = [float(np.interp(t - shift, plan.times, plan.positions[:, k])) for k in range(3)] if t > 0 \
        else list(plan.positions[-1])
    actual = list(q)
    actual[0] += offset
    return f.feedback(stamp, t, JOINTS, actual, q)


def test_match_with_a_time_shift_and_the_events_due_at_t():
    f = ExecutionFollower(start_time=0.0)
    plan = make_plan()
    f.set_plan(plan)
    up = started(f, plan)
    assert "following the execution of the last plan" in up.message and "+0.500 s shift" in up.message
    assert fb(f, plan, 0.5 + 0.25, 21.0).changes == []             # before the grasp's point (0.3 + 0.5)
    up = fb(f, plan, 0.5 + 0.31, 21.1)
    assert [(c.event.kind, c.event.object_id) for c in up.changes] == [(ATTACH, "box")]
    c = up.changes[0]
    assert c.at_plan and c.time == pytest.approx(0.8)
    assert c.joints == dict(zip(JOINTS, plan.positions[3]))       # the plan's state at the event
    assert fb(f, plan, 0.5 + 0.35, 21.2).changes == []             # not twice
    assert fb(f, plan, 0.5 + 0.2, 21.3).changes == []              # time never runs back
    up = fb(f, plan, 0.5 + 0.75, 21.4)
    assert [(c.event.kind, c.event.object_id) for c in up.changes] == [(DETACH, "box")]
    up = fb(f, plan, 0.0, 22.0)                                      # finished at the last point
    assert up.ended == "completed" and up.changes == []
    assert fb(f, plan, 0.0, 22.1).final_joints == dict(zip(JOINTS, plan.positions[-1]))
    assert fb(f, plan, 0.0, 22.2).final_joints is None              # given once


def test_events_left_at_the_end_are_applied_and_a_robot_off_the_plan_gives_its_state():
    f = ExecutionFollower(start_time=0.0)
    plan = make_plan()
    f.set_plan(plan)
    started(f, plan, shift=0.0, extra=False)
    up = fb(f, plan, 0.32, 21.0, shift=0.0, offset=0.005)           # 5 mrad off: measured state
    (c,) = up.changes
    assert not c.at_plan and c.joints["j1"] == pytest.approx(np.interp(0.32, plan.times, plan.positions[:, 0]) + 0.005)
    up = fb(f, plan, 0.0, 22.0, shift=0.0)                           # the last feedback before the end was at 0.32
    assert up.ended == "completed" and [c.event.kind for c in up.changes] == [DETACH]
    assert up.changes[0].at_plan


def test_a_stop_leaves_the_held_object_attached_and_nothing_further_is_due():
    f = ExecutionFollower(start_time=0.0)
    plan = make_plan()
    f.set_plan(plan)
    started(f, plan)
    assert len(fb(f, plan, 0.5 + 0.45, 21.0).changes) == 1
    up = f.executing(21.5, [], [], [])                               # stop_motion: empty executing
    assert up.ended == "stopped" and "box stays attached" in up.message and "1 scene events not applied" in up.message
    halt = list(np.interp(0.45, plan.times, plan.positions[:, 0]) for _ in range(1)) + [-0.2, 0.02]
    assert f.feedback(21.6, 0.0, JOINTS, halt).changes == []
    assert f.feedback(21.7, 0.0, JOINTS, halt).final_joints == dict(zip(JOINTS, halt))
    # a controller that stops on its own (time back to 0 away from the end): stopped short
    f2 = ExecutionFollower(start_time=0.0)
    p2 = make_plan()
    f2.set_plan(p2)
    started(f2, p2)
    fb(f2, p2, 0.5 + 0.45, 21.0)
    up = f2.feedback(21.1, 0.0, JOINTS, halt)
    assert up.ended == "stopped" and up.changes == [] and "execution stopped at 0.95 s of 1.40 s (no trajectory runs and the robot stands" in up.message
    assert fb(f2, p2, 0.5 + 0.9, 21.2).changes == []                 # no execution followed any more


def test_a_foreign_trajectory_and_others_are_ignored_with_the_reason():
    plan = make_plan()
    f = ExecutionFollower(start_time=0.0)
    assert "no plan has been received" in started(f, plan).message
    f.set_plan(plan)
    moved = plan.positions.copy()
    moved[4, 1] += 0.01
    up = f.executing(20.0, JOINTS, plan.times, moved)
    assert "ignored: it is not the last plan (point 4: j2 at" in up.message
    assert fb(f, plan, 0.5, 20.5).changes == []                      # nothing followed
    up = f.executing(20.0, JOINTS, plan.times[:-1], plan.positions[:-1])
    assert "9 points, the plan has 10" in up.message
    up = f.executing(20.0, ["j1", "j2"], plan.times, plan.positions[:, :2])
    assert "no joint 'finger' of the plan" in up.message
    stretched = plan.times * 1.01
    assert "not the plan's times shifted by one constant" in f.executing(20.0, JOINTS, stretched,
                                                                         plan.positions).message
    late = ExecutionFollower(start_time=30.0)
    late.set_plan(plan)
    assert "started before this follower" in started(late, plan, stamp=20.0).message
    # executed once (events applied): a second execution of the same plan is not followed
    started(f, plan)
    fb(f, plan, 0.5 + 0.95, 21.0)
    fb(f, plan, 0.0, 22.0)
    assert "already executed (plan again)" in started(f, plan, stamp=30.0).message
    # a feedback from before the start does not count
    f.set_plan(make_plan())
    started(f, f.plan, stamp=40.0)
    assert fb(f, f.plan, 0.5 + 0.95, 39.0).changes == []
    assert len(fb(f, f.plan, 0.5 + 0.95, 40.1).changes) == 2


def test_bad_input_is_named():
    times = [0.0, 0.1, 0.2]
    pos = [[0.0] * 3] * 3
    with pytest.raises(FollowerError, match=r"planned_task: events\[0\] 'box': point 5 is not a point"):
        Plan.make(JOINTS, times, pos, [Event(ATTACH, "box", "tool0", 5)], where="planned_task")
    with pytest.raises(FollowerError, match=r"points\[1\].positions has 2 values for 3 joints"):
        Plan.make(JOINTS, times, [[0.0] * 3, [0.0] * 2, [0.0] * 3], [])
    with pytest.raises(FollowerError, match=r"points\[2\].time_from_start does not increase"):
        Plan.make(JOINTS, [0.0, 0.1, 0.1], pos, [])
    with pytest.raises(FollowerError, match="names 'j1' more than once"):
        Plan.make(["j1", "j1", "f"], times, pos, [])
    with pytest.raises(FollowerError, match=r"events\[1\] 'box': point 0 before the previous"):
        Plan.make(JOINTS, times, pos, [Event(ATTACH, "box", "t", 2), Event(DETACH, "box", "t", 0)])
    with pytest.raises(FollowerError, match=r"events\[0\]: object_id is empty"):
        Plan.make(JOINTS, times, pos, [Event(ATTACH, "", "t", 2)])
    f = ExecutionFollower()
    f.set_plan(make_plan())
    started(f, f.plan)
    with pytest.raises(FollowerError, match="2 joint_names but 1 actual.positions"):
        f.feedback(21.0, 0.5, ["j1", "j2"], [0.0])
    with pytest.raises(FollowerError, match="no actual position of joint 'finger'"):
        f.feedback(21.0, 0.5, ["j1", "j2"], [0.0, 0.0])
    with pytest.raises(FollowerError, match="time_from_start nan"):
        f.feedback(21.0, float("nan"), JOINTS, [0.0] * 3)
    with pytest.raises(FollowerError, match="tolerance must be a positive number"):
        ExecutionFollower(tolerance=0.0)


def test_a_plan_that_arrives_after_its_execution_started_is_followed():
    """planned_task and executing are two topics: the start may come first."""
    f = ExecutionFollower(start_time=0.0)
    plan = make_plan(stamp=10.0)
    assert "no plan has been received" in started(f, plan, stamp=20.0).message
    assert "following its execution, which started before the plan arrived" in f.set_plan(plan)
    assert [c.event.kind for c in fb(f, plan, 0.5 + 0.95, 21.0).changes] == [ATTACH, DETACH]
    # a plan made after a trajectory started is not that trajectory's plan
    g = ExecutionFollower(start_time=0.0)
    later = make_plan(stamp=25.0)
    started(g, later, stamp=20.0)
    assert "following" not in g.set_plan(later) and fb(g, later, 0.5 + 0.95, 21.0).changes == []

"""Where a real controller differs from the normal case (issue 20), each back-end against its
strict simulated controller over loopback (ROS-free): an e-stop or a RAPID motion error inside
a split download, a first point a little away from the robot, a trajectory that replaces a
moving one (ABB and MotoROS), MotoROS's whole-millisecond times, and robot_status carrying
the controller's own meaning."""
import threading
import time

import numpy as np
import pytest
from polling import wait_for

from lfd_robot_control.abb_rapid.client import RAPID_SKIP_TOLERANCE, AbbBackend
from lfd_robot_control.motoros.client import whole_milliseconds
from lfd_robot_control.ros_industrial import message as sm
from lfd_robot_control.ros_industrial.streaming import ERROR_NOT_AT_END, SimpleMessageBackend
from lfd_robot_control.waypoints import chunks
from test_controller_protocols import (abb, closing, connect, fault_code, generic, joints,  # noqa: F401
                                       moto_backend, motoros, points, ramp, run, wave)

APPROACH = 0.1          # the server's default approach speed (fraction of the velocity limit)


def split_download(closing, joints, **ctl_kw):
    """An ABB controller and back-end running a wave that needs 3 downloads; returns them once
    the first download runs."""
    ctl = abb(closing, **ctl_kw)
    b, server = connect(closing, AbbBackend, joints, ctl)
    t, pos = wave(b.state().positions, 0.1, 3.0, 1500, periods=10)
    t_start = time.monotonic()
    res = run(server, joints, t, pos)
    assert res.ok and "the robot stops 2 times at download boundaries" in res.message, res.message
    assert wait_for(lambda: len(ctl.activations) == 1 and ctl.snapshot()[2], 1.0)
    return ctl, b, server, pos, t_start + t[-1]


def moving_activations(ctl):
    return [a for a in ctl.activations if a]            # STOP activates an empty trajectory


@pytest.mark.parametrize("how", ["estop", "motion_error"])
def test_abb_split_download_stops_after_an_estop_or_a_motion_error(closing, joints, how):
    """RAPID clears the path on an e-stop or a motion error; the next download would run from
    wherever the robot stands. The client sends nothing more, and says why."""
    ctl, b, server, pos, t_end = split_download(closing, joints)
    if how == "estop":
        ctl.set_estop(True)
    else:
        ctl.motion_error(50050)
    assert wait_for(lambda: fault_code(b) is not None, 2.0)
    assert "the controller reports" in b.fault()[1] and not b.busy()
    if how == "estop":
        ctl.set_estop(False)
        assert wait_for(lambda: b.state().status.e_stopped == 0, 1.0)
    else:
        # robot_status: the controller's ExecutionError and ERRNO, nothing of the client's
        assert wait_for(lambda: b.state().status.as_tuple()[2:4] == (1, 50050), 1.0)
    held = ctl.snapshot()[0]
    assert not np.allclose(held, pos[-1, :6], atol=1e-3)
    # no second download is sent, not even after the whole trajectory's time
    n = len(ctl.received)
    assert not wait_for(lambda: len(moving_activations(ctl)) > 1, t_end + 0.5 - time.monotonic())
    assert b.state().status.in_motion == 0 and b.fault() is not None
    assert all(r["sequence"] == sm.STOP_TRAJECTORY for r in ctl.received[n:])
    assert np.allclose(ctl.snapshot()[0], held)


def test_abb_split_download_checks_the_part_reached_its_end(closing, joints):
    """A controller whose STATUS hides the stop (an operator stop, a status this client does
    not read): the next download goes out only when the robot stands at the previous one's
    last point."""
    ctl, b, server, pos, _ = split_download(closing, joints)
    ctl.status_override = {"e_stopped": 0, "motion_possible": 1, "drives_powered": 1}
    ctl.set_estop(True)
    ctl.set_estop(False)                                 # stopped mid-part, path cleared, STATUS clean
    assert wait_for(lambda: fault_code(b) == ERROR_NOT_AT_END, 6.0), b.fault()
    assert "download 1 of 3 did not reach its end" in b.fault()[1]
    assert len(moving_activations(ctl)) == 1


def test_abb_first_point_is_approached_never_at_full_speed(closing, joints):
    """RAPID skips the first point only within 0.1 degree, else moves to it in its duration:
    0.3 degree off with time 0 gets the approach time, not the 1 ms of full axis speed."""
    ctl = abb(closing)
    b, server = connect(closing, AbbBackend, joints, ctl)
    here = b.state().positions
    off = np.radians(0.3)
    t, pos = ramp(here, 0.05, 0.5, 6)
    pos[:, 0] += off
    res = run(server, joints, t, pos)
    assert res.ok and "approached" in res.message, res.message
    assert wait_for(lambda: len(ctl.activations) == 1, 1.0)
    first = ctl.received[0]
    assert first["sequence"] == sm.START_TRAJECTORY_DOWNLOAD
    assert first["duration"] == pytest.approx(off / (APPROACH * joints.vmax[0]), rel=1e-3)
    assert wait_for(lambda: not b.busy(), 3.0)
    assert np.allclose(ctl.snapshot()[0], pos[-1, :6], atol=1e-5)
    # within RAPID's own tolerance the point is "already there" and keeps its time 0
    n = len(ctl.received)
    t, pos = ramp(b.state().positions, 0.05, 0.5, 6)
    pos[:, 0] += 0.5 * RAPID_SKIP_TOLERANCE
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: len(ctl.activations) == 2, 1.0)
    assert ctl.received[n]["duration"] < 1e-3


@pytest.mark.parametrize("protocol", ["abb_rapid", "motoros"])
def test_a_replacing_trajectory_starts_where_the_robot_stopped(closing, joints, protocol):
    """A trajectory sent while another runs, from where the robot is as the caller saw it:
    the running one is stopped, the server waits for standstill, and the new one starts at the
    controller's position after the stop (MotoROS's 30-pulse start check holds; RAPID gets
    no full-speed jump)."""
    if protocol == "abb_rapid":
        ctl = abb(closing)
        b, server = connect(closing, AbbBackend, joints, ctl)
    else:
        ctl = motoros(closing)
        b, server = moto_backend(closing, joints, ctl)
    # the caller's view is stale by however long this machine takes between reading and
    # sending: a start tolerance of 0.1 rad (500 ms at this speed) keeps the test on the
    # replacement, not on the load; the gap at the stop is what RAPID and MotoROS check
    server.start_tolerance = 0.1
    t, pos = ramp(b.state().positions, 0.6, 3.0, 61)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: b.state().positions[0] > pos[0, 0] + 0.1, 3.0)
    seen = b.state().positions                          # what the caller saw ...
    assert wait_for(lambda: b.state().positions[0] > seen[0] + 0.005, 1.0)    # ... 0.005 rad ago
    t2, pos2 = ramp(seen, -0.2, 1.0, 21)
    res = run(server, joints, t2, pos2)
    assert res.ok and res.preempted, res.message
    assert "starts where the robot stopped" in res.message
    if protocol == "abb_rapid":
        recs = ctl.received
        k = max(i for i, r in enumerate(recs) if r["sequence"] == sm.STOP_TRAJECTORY)
        assert wait_for(lambda: len(ctl.activations) == 3, 1.0)     # run, STOP, the new one
        first = recs[k + 1]
        assert first["sequence"] == sm.START_TRAJECTORY_DOWNLOAD
        stopped = ctl.activation_starts[-1]             # where the robot stood when it took the download
        gap = np.abs(np.asarray(first["joints"]) - stopped)
        assert gap.max() > RAPID_SKIP_TOLERANCE         # RAPID moves to this first point ...
        # ... in the approach time from where it stopped, not at full axis speed
        need = np.max(gap / (APPROACH * joints.vmax[:6]))
        assert first["duration"] == pytest.approx(need, rel=1e-3)
    else:
        starts = [r for r in points(ctl) if r["sequence"] == 0]
        assert starts[-1]["reply"] == (0, 0)            # the start check passed
    assert wait_for(lambda: not b.busy(), 5.0)
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos2[-1, :6], atol=1e-4), 2.0)   # its next STATE
    assert b.fault() is None


def test_motoros_times_go_out_in_whole_milliseconds(closing, joints):
    assert np.array_equal(whole_milliseconds([0.0, 0.0104, 0.0106, 0.0107]) * 1000, [0, 10, 11, 12])
    ctl = motoros(closing)
    b, server = moto_backend(closing, joints, ctl)
    t, pos = ramp(b.state().positions, 0.05, 0.3, 7)
    t = t + np.array([0, 0.00037, -0.00041, 0.00049, 0.0002, -0.0003, 0.0])
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: not b.busy(), 3.0)
    sent = [r["time"] for r in points(ctl) if r["reply"] == (0, 0)]
    assert len(sent) == 7
    assert all(abs(x * 1000 - round(x * 1000)) < 1e-3 for x in sent)   # float32 on the wire
    assert np.allclose(sent, np.round(t, 3), atol=1e-6)


def test_robot_status_is_the_controllers_not_the_clients(closing, joints):
    """While the client waits for the controller to take a first point, the controller says
    the robot stands: robot_status says so too (it used to claim in_motion)."""
    ctl = generic(closing)
    ctl.hold_replies = True
    b, server = connect(closing, SimpleMessageBackend, joints, ctl, reply_timeout=1.5)
    t, pos = ramp(b.state().positions, 0.1, 0.5, 6)
    done = threading.Event()
    threading.Thread(target=lambda: (run(server, joints, t, pos), done.set()), daemon=True).start()
    assert wait_for(lambda: len(ctl.received) >= 1, 1.0)
    assert not done.is_set() and b.busy()
    st = b.state().status
    assert (st.in_motion, st.in_error, st.error_code) == (0, 0, 0)
    assert done.wait(3.0) and b.state().status.in_error == 0 and fault_code(b) is not None


def test_splits_make_the_fewest_stops_at_the_slowest_points():
    speed = np.ones(20)
    speed[[6, 7, 13]] = [0.2, 0.1, 0.3]
    parts = chunks(20, 8, speed=speed)
    assert len(parts) == 3 and all(b - a + 1 <= 8 for a, b in parts)
    assert [b for _, b in parts[:-1]] == [7, 13]
    # a standstill is free: it is taken even when it adds a boundary
    assert (5, 5) not in parts and chunks(20, 8, preferred=[5], speed=speed)[0] == (0, 5)


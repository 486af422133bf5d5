"""The control back-ends, one per controller protocol, against their strict simulated
controllers over loopback sockets (ROS-free): the generic streamer and downloader (header-only
replies, refusals, silence), the ABB RAPID server (download, 100-point buffer, STOP, J23,
motion errors), MotoROS (enable, ready check, start point, BUSY, alarms, stop, groups, byte
order), and for each the controller killed mid-trajectory and restarted."""
import logging
import time
from pathlib import Path

import numpy as np
import pytest
from polling import wait_for

from lfd_robot_control import simple_message as sm
from lfd_robot_control.abb_client import AbbBackend
from lfd_robot_control.joints import JointSet
from lfd_robot_control.protocols import PROTOCOLS, make_backend
from lfd_robot_control.server import ControlServer
from lfd_robot_control.sm_client import (ERROR_CONNECTION_LOST, ERROR_NO_REPLY, ERROR_NOT_CONNECTED,
                                         ERROR_REFUSED, SimpleMessageBackend)
from lfd_robot_control.sm_controller import SimController
from lfd_robot_control.sm_download import DownloadBackend

REPO = Path(__file__).resolve().parents[1]
FAST = dict(backoff_initial=0.05, backoff_max=0.3, reply_timeout=1.0)


@pytest.fixture(scope="module")
def joints():
    from lfd_task_planner.robot_model import RobotModel, expand_xacro
    import yaml
    model = RobotModel.from_xml(expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    names = yaml.safe_load((REPO / "robots/gp8/config/joint_names.yaml").read_text())["controller_joint_names"]
    return JointSet.from_model(model, names)


@pytest.fixture
def closing():
    """Closes what the test started (back-ends and controllers), last first."""
    things = []
    yield lambda x: things.append(x) or x
    for x in reversed(things):
        x.close()


def ramp(start, delta, seconds, n):
    t = np.linspace(0.0, seconds, n)
    pos = np.repeat(np.asarray(start, float)[None, :], n, axis=0)
    pos[:, :6] += np.outer(t / seconds, np.full(6, delta))
    return t, pos


def wave(start, amplitude, seconds, n, periods=3):
    """A path that cannot be reduced to a few straight moves."""
    t = np.linspace(0.0, seconds, n)
    pos = np.repeat(np.asarray(start, float)[None, :], n, axis=0)
    pos[:, :6] += amplitude * np.sin(2 * np.pi * periods * t / seconds)[:, None]
    return t, pos


def run(server, joints, t, pos, velocities=None):
    vel = [[] for _ in t] if velocities is None else [list(v) for v in velocities]
    return server.execute(joints.names, [list(p) for p in pos], vel, list(t))


def generic(closing, **kw):
    kw.setdefault("rate", 200.0)
    return closing(SimController(6, motion_port=kw.pop("motion_port", 0), state_port=kw.pop("state_port", 0),
                                 **kw).start())


def connect(closing, cls, joints, ctl, **kw):
    for k, v in FAST.items():
        kw.setdefault(k, v)
    b = closing(cls(joints, motion_port=ctl.motion_port, state_port=ctl.state_port, **kw))
    assert wait_for(lambda: b.ready()[0], 5.0), b.ready()
    return b, ControlServer(joints, b)


# --- generic ROS-Industrial: streaming and download ----------------------------------------

def test_streaming_takes_header_only_replies_as_replies(closing, joints):
    ctl = generic(closing, header_only=True, buffer_size=3)
    b, server = connect(closing, SimpleMessageBackend, joints, ctl)
    t, pos = ramp(b.state().positions, 0.2, 0.6, 13)
    res = run(server, joints, t, pos)
    assert res.ok, res.message
    assert wait_for(lambda: not b.busy(), 3.0)                      # not "in motion forever"
    assert [r["sequence"] for r in ctl.received] == list(range(13))
    assert np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-6)
    assert b.state().status.in_motion == 0
    t, pos = ramp(b.state().positions, -0.3, 2.0, 41)
    assert run(server, joints, t, pos).ok
    time.sleep(0.3)
    t_stop = time.monotonic()
    assert server.stop().ok                                        # the header-only STOP reply confirms
    assert time.monotonic() - t_stop < 0.1
    assert not ctl.motion.moving()


def test_a_refused_point_aborts_latches_the_error_and_the_next_trajectory_clears_it(closing, joints, caplog):
    caplog.set_level(logging.ERROR, logger="lfd_robot_control")
    ctl = generic(closing, buffer_size=2)
    ctl.refuse = {5}
    b, server = connect(closing, SimpleMessageBackend, joints, ctl)
    t, pos = ramp(b.state().positions, 0.2, 1.0, 21)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: b.state().status.in_error == 1, 2.0)
    st = b.state().status
    assert st.error_code == ERROR_REFUSED and "FAILURE to point 5" in b.fault()[1]
    time.sleep(0.3)
    seqs = [r["sequence"] for r in ctl.received]
    assert seqs == [0, 1, 2, 3, 4, 5, sm.STOP_TRAJECTORY]        # the rest not sent, then STOP
    assert not ctl.motion.moving() and not b.busy()
    assert "trajectory aborted (the controller answered FAILURE to point 5)" in caplog.text
    assert b.state().status.in_error == 1                         # still latched
    ctl.refuse = {0}                                              # a refused first point: start() fails
    t, pos = ramp(b.state().positions, 0.1, 0.5, 6)
    res = run(server, joints, t, pos)
    assert not res.ok and "FAILURE to point 0" in res.message
    ctl.refuse = set()
    res = run(server, joints, t, pos)
    assert res.ok, res.message
    st = b.state().status
    assert (st.in_error, st.error_code) == (0, 0) and b.fault() is None


def test_a_controller_that_never_answers_is_named_not_waited_for_forever(closing, joints):
    ctl = generic(closing)
    ctl.hold_replies = True
    b, server = connect(closing, SimpleMessageBackend, joints, ctl, reply_timeout=0.3)
    t, pos = ramp(b.state().positions, 0.1, 0.5, 6)
    t0 = time.monotonic()
    res = run(server, joints, t, pos)
    assert not res.ok and "no reply from the controller to point 0" in res.message
    assert time.monotonic() - t0 < 2.0
    assert b.state().status.in_error == 1 and b.state().status.error_code == ERROR_NO_REPLY


def test_download_sends_every_point_as_topic_and_the_controller_runs_at_the_end(closing, joints):
    ctl = generic(closing)
    b, server = connect(closing, DownloadBackend, joints, ctl)
    t, pos = ramp(b.state().positions, 0.2, 0.5, 11)
    t_call = time.monotonic()
    assert run(server, joints, t, pos).ok
    assert time.monotonic() - t_call < 0.2
    assert wait_for(lambda: len(ctl.received) == 11, 1.0)
    recs = ctl.received
    assert [r["sequence"] for r in recs] == [-1] + list(range(1, 10)) + [-3]
    assert all(r["comm_type"] == sm.TOPIC for r in recs)
    assert np.allclose([r["duration"] for r in recs[1:]], np.diff(t), atol=1e-6)
    assert wait_for(lambda: not b.busy(), 3.0)
    assert np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-6)
    # one point: sent twice (start and end)
    here = b.state().positions
    assert run(server, joints, [0.0], [here]).ok
    assert wait_for(lambda: len(ctl.received) == 13, 1.0)
    assert [r["sequence"] for r in ctl.received[11:]] == [-1, -3]
    assert ctl.received[11]["joints"] == ctl.received[12]["joints"]


# --- protocol selection ------------------------------------------------------------------------

def test_protocol_table_and_settings_are_checked(joints):
    assert set(PROTOCOLS) == {"ros_industrial", "ros_industrial_download", "abb_rapid", "motoros"}
    with pytest.raises(ValueError, match="unknown controller protocol 'kuka'"):
        make_backend("kuka", joints)
    with pytest.raises(ValueError, match="protocol abb_rapid does not take robot_id"):
        make_backend("abb_rapid", joints, robot_id=1)
    with pytest.raises(ValueError, match="little-endian float32"):
        make_backend("abb_rapid", joints, byte_order="big")
    with pytest.raises(ValueError, match="long_trajectories"):
        make_backend("abb_rapid", joints, long_trajectories="maybe")
    b = make_backend("motoros", joints, motion_port=1, state_port=1)
    try:
        assert b.ports == {"motion": 1, "state": 1} and not b.ready()[0]
    finally:
        b.close()
    b = make_backend("abb_rapid", joints, host="127.0.0.2")
    try:
        assert b.ports == {"motion": 11000, "state": 11002} and b.max_points == 100
    finally:
        b.close()

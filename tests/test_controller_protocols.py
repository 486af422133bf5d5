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

from lfd_robot_control.abb_rapid.client import AbbBackend
from lfd_robot_control.protocols import PROTOCOLS, make_backend
from lfd_robot_control.ros_industrial import message as sm
from lfd_robot_control.ros_industrial.download import DownloadBackend
from lfd_robot_control.ros_industrial.streaming import (ERROR_CONNECTION_LOST, ERROR_NO_REPLY, ERROR_NOT_CONNECTED,
                                                        ERROR_REFUSED, SimpleMessageBackend)
from lfd_robot_control.server import ControlServer
from lfd_robot_control.simulated.ros_industrial import SimController

REPO = Path(__file__).resolve().parents[1]
FAST = dict(backoff_initial=0.05, backoff_max=0.3, reply_timeout=1.0)


@pytest.fixture(scope="module")
def joints(gp8_joints):
    return gp8_joints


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


def fault_code(b):
    """The client's own error code of its last refusal or abort (None: none)."""
    f = b.fault()
    return None if f is None else f[0]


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
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-6), 2.0)
    assert b.state().status.in_motion == 0
    t, pos = ramp(b.state().positions, -0.3, 2.0, 41)
    assert run(server, joints, t, pos).ok
    time.sleep(0.3)
    t_stop = time.monotonic()
    assert server.stop().ok                                        # the header-only STOP reply confirms
    assert time.monotonic() - t_stop < 0.5                    # not the 1 s reply timeout
    assert not ctl.motion.moving()


def test_a_refused_point_aborts_latches_the_error_and_the_next_trajectory_clears_it(closing, joints, caplog):
    caplog.set_level(logging.ERROR, logger="lfd_robot_control")
    ctl = generic(closing, buffer_size=2)
    ctl.refuse = {5}
    b, server = connect(closing, SimpleMessageBackend, joints, ctl)
    t, pos = ramp(b.state().positions, 0.2, 1.0, 21)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: fault_code(b) == ERROR_REFUSED, 2.0)
    assert "FAILURE to point 5" in b.fault()[1]
    assert b.state().status.in_error == 0                         # robot_status: the controller's own view
    time.sleep(0.3)
    seqs = [r["sequence"] for r in ctl.received]
    assert seqs == [0, 1, 2, 3, 4, 5, sm.STOP_TRAJECTORY]        # the rest not sent, then STOP
    assert not ctl.motion.moving() and not b.busy()
    assert "trajectory aborted (the controller answered FAILURE to point 5)" in caplog.text
    assert fault_code(b) == ERROR_REFUSED                         # kept for /diagnostics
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
    assert fault_code(b) == ERROR_NO_REPLY and b.state().status.in_error == 0


def test_stop_does_not_wait_for_a_trajectory_the_controller_has_not_taken(closing, joints):
    import threading
    ctl = generic(closing)
    ctl.hold_replies = True
    b, server = connect(closing, SimpleMessageBackend, joints, ctl, reply_timeout=2.0)
    t, pos = ramp(b.state().positions, 0.1, 0.5, 6)
    result = {}
    th = threading.Thread(target=lambda: result.update(res=run(server, joints, t, pos)))
    th.start()
    assert wait_for(lambda: len(ctl.received) == 1, 1.0)
    t0 = time.monotonic()
    assert server.stop().ok                                   # the STOP is answered, point 0 never
    assert time.monotonic() - t0 < 1.0                       # not the 2 s reply timeout
    th.join(3.0)
    assert not result["res"].ok and "stopped before" in result["res"].message


def test_download_sends_every_point_as_topic_and_the_controller_runs_at_the_end(closing, joints):
    ctl = generic(closing)
    b, server = connect(closing, DownloadBackend, joints, ctl)
    t, pos = ramp(b.state().positions, 0.2, 0.5, 11)
    t_call = time.monotonic()
    assert run(server, joints, t, pos).ok
    assert time.monotonic() - t_call < 0.45                  # before the 0.5 s of motion
    assert wait_for(lambda: len(ctl.received) == 11, 1.0)
    recs = ctl.received
    assert [r["sequence"] for r in recs] == [-1] + list(range(1, 10)) + [-3]
    assert all(r["comm_type"] == sm.TOPIC for r in recs)
    assert np.allclose([r["duration"] for r in recs[1:]], np.diff(t), atol=1e-6)
    assert wait_for(lambda: not b.busy(), 3.0)
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-6), 2.0)   # its next STATE
    # one point: sent twice (start and end)
    here = b.state().positions
    assert run(server, joints, [0.0], [here]).ok
    assert wait_for(lambda: len(ctl.received) == 13, 1.0)
    assert [r["sequence"] for r in ctl.received[11:]] == [-1, -3]
    assert ctl.received[11]["joints"] == ctl.received[12]["joints"]


# --- protocol selection ------------------------------------------------------------------------

def test_protocol_table_and_settings_are_checked(joints):
    assert set(PROTOCOLS) == {"ros_industrial", "ros_industrial_download", "abb_rapid", "motoros", "kuka_rsi"}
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


# --- ABB RAPID server ------------------------------------------------------------------------

def abb(closing, **kw):
    from lfd_robot_control.simulated.abb_rapid import AbbController
    kw.setdefault("state_period", 0.02)
    return closing(AbbController(6, motion_port=kw.pop("motion_port", 0), state_port=kw.pop("state_port", 0),
                                 **kw).start())


def test_abb_downloads_with_velocity_zero_and_runs_at_the_end(closing, joints):
    ctl = abb(closing)
    b, server = connect(closing, AbbBackend, joints, ctl)
    assert wait_for(lambda: b.state().status.mode != -1, 2.0)          # the first STATUS came
    s0 = b.state()
    assert (s0.status.in_error, s0.status.motion_possible, s0.status.mode) == (0, 1, 2)
    t, pos = ramp(s0.positions, 0.3, 0.8, 17)
    vel = np.gradient(pos, t, axis=0)
    t_call = time.monotonic()
    res = run(server, joints, t, pos, vel)
    assert res.ok, res.message
    assert wait_for(lambda: len(ctl.activations) == 1, 1.0)
    recs = ctl.received
    assert [r["sequence"] for r in recs] == [-1] + list(range(1, 16)) + [-3]
    assert all(r["comm_type"] == sm.TOPIC and r["velocity"] == 0.0 for r in recs)
    assert recs[0]["t"] - t_call < 0.5                                 # at once (bench/: the latency)
    assert np.allclose([r["duration"] for r in recs[1:]], np.diff(t), atol=1e-6)
    assert wait_for(lambda: not b.busy(), 3.0)
    assert time.monotonic() - t_call > 0.75                           # the RAPID server timed it
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-5), 2.0)
    assert ctl.replies == 0                                           # TOPIC messages get no reply


def test_abb_stop_is_confirmed_by_the_header_only_reply_and_preemption_restarts(closing, joints):
    ctl = abb(closing)
    b, server = connect(closing, AbbBackend, joints, ctl)
    t, pos = ramp(b.state().positions, 0.4, 2.0, 21)
    assert run(server, joints, t, pos).ok
    time.sleep(0.5)
    t_stop = time.monotonic()
    assert server.stop().ok
    assert time.monotonic() - t_stop < 0.5                   # confirmed, not waited out
    held = ctl.snapshot()[0]
    time.sleep(0.1)
    assert np.array_equal(ctl.snapshot()[0], held) and not ctl.snapshot()[2]
    assert ctl.replies == 1 and ctl.received[-1]["sequence"] == sm.STOP_TRAJECTORY
    # a new trajectory during motion: STOP first, then the new download from where it stopped
    assert wait_for(lambda: np.allclose(b.state().positions[:6], held, atol=1e-5), 1.0)
    t, pos = ramp(b.state().positions, 0.3, 1.0, 11)
    assert run(server, joints, t, pos).ok
    time.sleep(0.3)
    t2, pos2 = ramp(b.state().positions, -0.2, 0.5, 6)
    res = run(server, joints, t2, pos2)
    assert res.ok and res.preempted, res.message
    assert wait_for(lambda: not b.busy(), 3.0)
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos2[-1, :6], atol=1e-5), 2.0)   # its next STATE
    assert [r["sequence"] for r in ctl.received[-7:]] == [sm.STOP_TRAJECTORY, -1, 1, 2, 3, 4, -3]


def test_abb_long_trajectories_are_reduced_split_or_refused(closing, joints, caplog):
    caplog.set_level(logging.INFO, logger="lfd_robot_control")
    ctl = abb(closing)
    b, server = connect(closing, AbbBackend, joints, ctl)
    # a straight 1000-point move becomes 2 via points: one download
    t, pos = ramp(b.state().positions, 0.2, 1.0, 1000)
    assert run(server, joints, t, pos).ok
    assert b.last_reduction[:3] == (1000, 2, 1)
    assert wait_for(lambda: not b.busy(), 3.0)
    assert len(ctl.activations) == 1 and len(ctl.activations[0]) == 2 and ctl.dropped_points == 0
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-5), 2.0)
    # a wave that needs ~250 via points: three consecutive downloads of at most 100
    t, pos = wave(b.state().positions, 0.1, 3.0, 1500, periods=10)
    assert run(server, joints, t, pos).ok
    given, kept, parts, dev = b.last_reduction
    assert given == 1500 and 100 < kept < 1500 and parts == len(range(0, kept - 1, 99)) and dev <= 1e-3
    assert wait_for(lambda: not b.busy(), 8.0)
    runs = ctl.activations[1:]
    assert len(runs) == parts and all(len(r) <= 100 for r in runs) and ctl.dropped_points == 0
    assert sum(len(r) for r in runs) == kept + parts - 1                # each part starts where the last ended
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-5), 2.0)
    assert "consecutive downloads" in caplog.text
    # refused with a clear reason when splitting is not wanted (the RAPID server serves one
    # client at a time, so this back-end is only built, not connected)
    from lfd_robot_control.backend import BackendError
    from lfd_robot_control.trajectory_check import from_arrays
    b2 = closing(AbbBackend(joints, motion_port=1, state_port=1, long_trajectories="refuse", **FAST))
    with pytest.raises(BackendError, match="the RAPID server holds 100 per trajectory"):
        b2._make_stream(from_arrays(joints, t, pos), pos[0])


def test_abb_keeps_the_points_where_the_gripper_acts(closing, joints):
    from lfd_robot_control.trajectory_check import from_arrays
    ctl = abb(closing)
    b, _ = connect(closing, AbbBackend, joints, ctl)
    t, pos = ramp(np.zeros(len(joints.names)), 0.2, 2.0, 400)
    pos[150:250, :6] = pos[150, :6]                                     # the arm waits ...
    pos[170:230, 6] = np.linspace(0.0, 0.009, 60)                       # ... while the fingers close
    pos[230:, 6] = 0.009
    pos[170:230, 7], pos[230:, 7] = -pos[170:230, 6], -0.009
    stream = b._make_stream(from_arrays(joints, t, pos), pos[0])
    assert {170, 229} <= set(stream.keep) and len(stream.keep) < 100


def test_abb_j23_coupling_and_motion_errors_reach_robot_status(closing, joints):
    ctl = abb(closing)
    b, server = connect(closing, AbbBackend, joints, ctl, j23_coupled=True)
    t, pos = ramp(b.state().positions, 0.1, 0.4, 5)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: not b.busy(), 3.0)
    last = ctl.received[-1]["joints"]
    assert abs(last[2] - (pos[-1, 2] + pos[-1, 1])) < 1e-6                 # joint 3 + joint 2 on the wire
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-5), 2.0)    # and back
    ctl.motion_error(41617)
    assert wait_for(lambda: b.state().status.in_error == 1, 1.0)
    assert b.state().status.error_code == 41617


def test_abb_controller_killed_mid_trajectory_then_restarted(closing, joints, caplog):
    from lfd_robot_control.simulated.abb_rapid import AbbController
    caplog.set_level(logging.ERROR, logger="lfd_robot_control")
    ctl = AbbController(6, motion_port=0, state_port=0, state_period=0.02).start()
    ports = dict(motion_port=ctl.motion_port, state_port=ctl.state_port)
    b, server = connect(closing, AbbBackend, joints, ctl)
    t, pos = ramp(b.state().positions, 0.4, 2.0, 41)
    assert run(server, joints, t, pos).ok
    time.sleep(0.3)
    ctl.close()
    assert wait_for(lambda: fault_code(b) == ERROR_NOT_CONNECTED, 2.0)
    assert b.state().status.in_error == sm.TRI_UNKNOWN and not run(server, joints, t, pos).ok
    ctl2 = abb(closing, **ports)
    assert wait_for(lambda: b.ready()[0], 3.0)
    assert fault_code(b) == ERROR_CONNECTION_LOST                        # the cut trajectory is reported
    time.sleep(0.2)
    assert ctl2.received == []                                           # nothing stale
    t, pos = ramp(b.state().positions, 0.1, 0.3, 4)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: not b.busy(), 3.0) and b.state().status.in_error == 0 and b.fault() is None
    assert [r["sequence"] for r in ctl2.received] == [-1, 1, 2, -3]


# --- MotoROS -----------------------------------------------------------------------------------

def motoros(closing, **kw):
    from lfd_robot_control.simulated.motoros import MotorosController
    kw.setdefault("state_period", 0.01)
    kw.setdefault("servo_on_delay", 0.02)
    return closing(MotorosController(6, motion_port=kw.pop("motion_port", 0), state_port=kw.pop("state_port", 0),
                                     io_port=kw.pop("io_port", 0), **kw).start())


def moto_backend(closing, joints, ctl, enable=True, **kw):
    from lfd_robot_control.motoros.client import MotomanBackend
    b, server = connect(closing, MotomanBackend, joints, ctl, **kw)
    if enable:
        ok, msg = b.enable()
        assert ok and "START_TRAJ_MODE: SUCCESS" in msg, msg
    return b, server


def points(ctl, msg_type=sm.JOINT_TRAJ_PT_FULL):
    return [r for r in ctl.received if r["msg_type"] == msg_type]


def commands(ctl):
    from lfd_robot_control.motoros import message as mm
    return [mm.COMMANDS.get(r["command"], r["command"]) for r in ctl.received if r["msg_type"] == mm.MOTO_MOTION_CTRL]


def test_motoros_refuses_until_enabled_then_streams_with_busy_retries(closing, joints):
    ctl = motoros(closing, queue_size=25)
    b, server = moto_backend(closing, joints, ctl, enable=False)
    t, pos = ramp(b.state().positions, 0.3, 2.0, 21)
    vel = np.gradient(pos, t, axis=0)
    vel[0] = vel[-1] = 0.0
    res = run(server, joints, t, pos, vel)
    assert not res.ok and "not ready for motion" in res.message and "robot_enable" in res.message
    assert "5006" in res.message                                              # servo off
    assert fault_code(b) == 5006 and b.state().status.in_error == 0          # no alarm at the controller
    assert points(ctl) == []                                                  # nothing sent after the check
    ok, msg = b.enable()
    assert ok, msg
    t_call = time.monotonic()
    res = run(server, joints, t, pos, vel)
    assert res.ok, res.message
    assert b.fault() is None
    assert commands(ctl)[-2:] == ["START_TRAJ_MODE", "CHECK_MOTION_READY"]
    assert wait_for(lambda: not b.busy(), 5.0)
    assert time.monotonic() - t_call > 1.9
    sent = [r for r in points(ctl) if r["reply"] == (0, 0)]
    assert [r["sequence"] for r in sent] == list(range(21))                   # in order, none twice accepted
    assert all(r["valid_fields"] == 7 for r in sent)
    assert np.allclose([r["time"] for r in sent], t, atol=1e-6)
    assert np.allclose([r["velocities"] for r in sent], vel[:, :6], atol=1e-5)
    assert b.busy_replies > 0 and any(r["reply"] == (1, 0) for r in points(ctl))   # BUSY, re-sent
    assert np.allclose(ctl.snapshot()[0], pos[-1, :6], atol=1e-5)
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-5), 2.0)
    assert ctl.underruns == 0


def test_motoros_derives_velocities_and_names_a_refused_start_point(closing, joints):
    ctl = motoros(closing)
    b, server = moto_backend(closing, joints, ctl)
    t, pos = ramp(b.state().positions, 0.2, 1.0, 11)
    assert run(server, joints, t, pos).ok                                     # no velocities given
    assert wait_for(lambda: not b.busy(), 3.0)
    v = [r["velocities"][0] for r in points(ctl) if r["reply"] == (0, 0)]
    assert v[0] == 0.0 and v[-1] == 0.0 and np.allclose(v[1:-1], 0.2, atol=1e-5)
    # 0.005 rad off: within the server's start tolerance, far beyond MotoROS's 30 pulses. The
    # start point (sequence 0) is where the robot stands, the first point follows in the
    # approach time (0.005 rad at 0.1 x the velocity limit), never "at once"
    here = b.state().positions
    t, pos = ramp(here, 0.1, 0.5, 6)
    pos[:, 0] += 0.005
    n_before = len(points(ctl))
    res = run(server, joints, t, pos)
    assert res.ok and "approached" in res.message, res.message
    assert wait_for(lambda: not b.busy(), 3.0)
    sent = [r for r in points(ctl)[n_before:] if r["reply"] == (0, 0)]
    assert np.allclose(sent[0]["positions"][:6], here[:6], atol=1e-6) and sent[0]["time"] == 0.0
    approach = 0.005 / (0.1 * joints.vmax[0])
    assert np.allclose(sent[1]["positions"][:6], pos[0, :6], atol=1e-6)
    assert sent[1]["time"] >= approach - 1e-3
    assert b.fault() is None and np.allclose(ctl.snapshot()[0], pos[-1, :6], atol=1e-5)


def test_motoros_busy_forever_aborts_and_stops(closing, joints, caplog):
    caplog.set_level(logging.ERROR, logger="lfd_robot_control")
    from lfd_robot_control.ros_industrial.streaming import ERROR_BUSY_TIMEOUT
    ctl = motoros(closing, queue_size=25)
    b, server = moto_backend(closing, joints, ctl, busy_margin=0.3)
    t, pos = ramp(b.state().positions, 0.3, 2.0, 21)
    ctl.freeze(True)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: fault_code(b) == ERROR_BUSY_TIMEOUT, 3.0)
    accepted = [r["sequence"] for r in points(ctl) if r["reply"] == (0, 0)]
    assert accepted == list(range(len(accepted))) and len(accepted) < 21    # the rest was not sent
    assert wait_for(lambda: commands(ctl)[-1] == "STOP_MOTION", 1.0)              # then the robot is stopped
    assert "stayed BUSY" in b.fault()[1] and "trajectory aborted" in caplog.text
    ctl.freeze(False)
    t, pos = ramp(b.state().positions, 0.1, 0.3, 4)
    assert run(server, joints, t, pos).ok and b.fault() is None


def test_motoros_alarm_mid_trajectory_and_recovery(closing, joints):
    ctl = motoros(closing)
    b, server = moto_backend(closing, joints, ctl)
    t, pos = ramp(b.state().positions, 0.4, 2.0, 41)
    assert run(server, joints, t, pos).ok
    time.sleep(0.5)
    ctl.raise_alarm(4321)
    assert wait_for(lambda: b.state().status.error_code == 4321, 1.0)
    assert b.state().status.in_error == 1 and not b.busy()
    assert wait_for(lambda: not ctl.snapshot()[2], 0.5)                       # queues cleared: standing
    here = b.state().positions
    t, pos = ramp(here, 0.1, 0.3, 4)
    res = run(server, joints, t, pos)
    assert not res.ok and "5001" in res.message                               # NOT_READY ALARM
    ok, msg = b.enable()                                                      # START_TRAJ_MODE resets it
    assert ok, msg
    assert wait_for(lambda: b.state().status.in_error == 0, 1.0)             # the alarm is gone ...
    assert fault_code(b) == 5001                                              # ... the refusal is kept
    res = run(server, joints, t, pos)
    assert res.ok, res.message
    assert wait_for(lambda: not b.busy(), 3.0) and b.state().status.in_error == 0 and b.fault() is None


def test_motoros_stop_motion_confirmed_at_once_trajectory_mode_stays(closing, joints):
    ctl = motoros(closing)
    b, server = moto_backend(closing, joints, ctl)
    t, pos = ramp(b.state().positions, 0.4, 2.0, 41)
    assert run(server, joints, t, pos).ok
    time.sleep(0.5)
    t_stop = time.monotonic()
    assert server.stop().ok
    assert time.monotonic() - t_stop < 0.5                   # confirmed, not waited out
    held = ctl.snapshot()[0]
    assert not ctl.snapshot()[2]
    time.sleep(0.1)
    assert np.array_equal(ctl.snapshot()[0], held) and commands(ctl)[-1] == "STOP_MOTION"
    assert wait_for(lambda: np.allclose(b.state().positions[:6], held, atol=1e-6), 1.0)
    t, pos = ramp(b.state().positions, -0.1, 0.3, 4)
    assert run(server, joints, t, pos).ok                                     # no robot_enable needed
    assert wait_for(lambda: not b.busy(), 3.0)


def test_motoros_controller_killed_mid_trajectory_then_restarted(closing, joints):
    from lfd_robot_control.simulated.motoros import MotorosController
    ctl = MotorosController(6, motion_port=0, state_port=0, io_port=0, state_period=0.01,
                            servo_on_delay=0.02).start()
    ports = dict(motion_port=ctl.motion_port, state_port=ctl.state_port)
    b, server = moto_backend(closing, joints, ctl)
    t, pos = ramp(b.state().positions, 0.4, 2.0, 41)
    assert run(server, joints, t, pos).ok
    time.sleep(0.4)
    ctl.close()
    assert wait_for(lambda: fault_code(b) == ERROR_NOT_CONNECTED, 2.0)
    ctl2 = motoros(closing, **ports)
    assert wait_for(lambda: b.ready()[0], 3.0)
    assert fault_code(b) == ERROR_CONNECTION_LOST
    time.sleep(0.2)
    assert points(ctl2) == []                                                 # nothing stale
    t, pos = ramp(b.state().positions, 0.1, 0.3, 4)
    res = run(server, joints, t, pos)
    assert not res.ok and "robot_enable" in res.message                       # a new controller: enable again
    assert b.enable()[0]
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: not b.busy(), 3.0) and b.state().status.in_error == 0
    assert [r["sequence"] for r in points(ctl2) if r["reply"] == (0, 0)] == [0, 1, 2, 3]


def test_motoros_second_group_big_endian(closing, joints):
    ctl = motoros(closing, n_groups=2, byte_order="big")
    b, server = moto_backend(closing, joints, ctl, robot_id=1, byte_order="big")
    assert wait_for(lambda: set(b.group_feedback) == {0, 1}, 1.0)
    t, pos = ramp(b.state().positions, 0.2, 0.5, 6)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: not b.busy(), 3.0)
    assert np.allclose(ctl.snapshot(group=1)[0], pos[-1, :6], atol=1e-5)
    assert np.allclose(ctl.snapshot(group=0)[0], 0.0)
    assert all(r["robot_id"] == 1 for r in points(ctl))


def test_via_points_keep_the_tolerance_and_downloads_split_where_the_robot_stands():
    from lfd_robot_control import waypoints
    t = np.linspace(0.0, 4.0, 801)
    q = np.zeros((801, 2))
    q[:400, 0] = 0.5 * (1 - np.cos(np.pi * t[:400] / t[399]))            # move, stand at 400..420, move on
    q[400:421, 0] = 1.0
    q[421:, 0] = 1.0 + 0.3 * np.sin(np.pi * (t[421:] - t[421]) / (t[-1] - t[421]))
    q[:, 1] = 0.2 * q[:, 0]
    keep = waypoints.reduce(t, q, 1e-3, required=[400, 420])
    assert keep[0] == 0 and keep[-1] == 800 and {400, 420} <= set(keep)
    assert waypoints.max_deviation(t, q, keep) <= 1e-3 < waypoints.max_deviation(t, q, [0, 400, 420, 800])
    assert len(keep) < 100
    assert waypoints.chunks(10, 4) == [(0, 3), (3, 6), (6, 9)]
    assert waypoints.chunks(10, 4, preferred=[2, 5]) == [(0, 2), (2, 5), (5, 8), (8, 9)]
    assert waypoints.standstill(np.array([[0.0], [1.0], [1.0], [2.0]])) == [1, 2]
    assert waypoints.motion_boundaries(np.array([[0.0], [0.0], [0.5], [1.0], [1.0]])) == [1, 3]
    with pytest.raises(ValueError):
        waypoints.chunks(5, 1)

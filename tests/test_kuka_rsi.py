"""KUKA RSI: the XML datagrams (fuzzed), and the back-end against the strict simulated KRC4
over loopback UDP: a trajectory to its end, stop, a late-answering ROS side (the controller
counts and stops RSI), lost datagrams (no jump), and RSI stopped at the controller."""
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from polling import wait_for

from lfd_robot_control.kuka_rsi import message as rsi
from lfd_robot_control.kuka_rsi.client import ERROR_CONNECTION_LOST, ERROR_LATE, RsiBackend
from lfd_robot_control.protocols import PROTOCOLS
from lfd_robot_control.server import ControlServer
from lfd_robot_control.simulated.kuka_rsi import KukaRsiController

CYCLE = 0.008           # a little slower than a KRC4's 4 ms: the tests share 2 cores


@pytest.fixture(scope="module")
def joints(gp8_joints):
    return gp8_joints


@pytest.fixture
def cell(joints):
    """A back-end listening on a free port and a simulated KRC4 sending to it."""
    made = []

    def make(initial=None, **kw):
        b = RsiBackend(joints, "127.0.0.1", 0, state_timeout=0.3)
        ctl = KukaRsiController("127.0.0.1", b.port, initial, cycle=CYCLE, **kw).start()
        made.extend([ctl, b])
        assert wait_for(lambda: b.ready()[0], 3.0), b.ready()
        return ctl, b, ControlServer(joints, b)
    yield make
    for x in made:
        x.close()


def ramp(start, delta, seconds, n):
    t = np.linspace(0.0, seconds, n)
    pos = np.repeat(np.asarray(start, float)[None, :], n, axis=0)
    pos[:, :6] += np.outer(t / seconds, np.full(6, delta))
    return t, pos


def run(server, joints, t, pos):
    return server.execute(joints.names, [list(p) for p in pos], [[] for _ in t], list(t))


def test_datagrams_round_trip_and_refuse_what_is_not_rsi():
    s = rsi.RobState(1234, (1.0, -90.0, 90.0, 0.0, 90.0, 0.5), (0.0, -90.0, 90.0, 0.0, 90.0, 0.0), 3)
    got = rsi.parse_rob(rsi.pack_rob(s))
    assert got.ipoc == 1234 and np.allclose(got.actual, s.actual) and got.delay == 3
    corr, ipoc = rsi.parse_sen(rsi.pack_sen([0.1, 0, 0, 0, 0, -0.2], 1234))
    assert ipoc == 1234 and np.allclose(corr, [0.1, 0, 0, 0, 0, -0.2])
    for bad, why in ((b"<Rob><IPOC>1</IPOC></Rob>", "no <AIPos>"), (b"<Sen/>", "root element"),
                     (b"<Rob" + b" " * 2000 + b"/>", "at most 1024"), (b"\xff<Rob", "not well-formed"),
                     (b'<!DOCTYPE x [<!ENTITY a "b">]><Rob/>', "DOCTYPE")):
        with pytest.raises(rsi.RsiMessageError, match=why):
            rsi.parse_rob(bad)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=1100))
def test_any_datagram_is_parsed_or_refused_by_name(data):
    for parse in (rsi.parse_rob, rsi.parse_sen):
        try:
            parse(data)
        except rsi.RsiMessageError:
            pass


def test_registry_names_the_protocol_and_its_simulated_controller():
    assert PROTOCOLS["kuka_rsi"].backend is RsiBackend
    assert PROTOCOLS["kuka_rsi"].simulated_controller() is KukaRsiController


def test_a_trajectory_runs_to_its_end_and_stop_holds(cell, joints):
    ctl, b, server = cell(initial=[0.0, -1.0, 1.0, 0.0, 1.0, 0.0])
    here = b.state().positions
    assert np.allclose(here[:6], [0.0, -1.0, 1.0, 0.0, 1.0, 0.0], atol=1e-6)
    t, pos = ramp(here, 0.2, 1.0, 21)
    res = run(server, joints, t, pos)
    assert res.ok, res.message
    assert wait_for(lambda: not b.busy(), 3.0)
    assert wait_for(lambda: np.allclose(ctl.positions(), pos[-1, :6], atol=1e-6), 1.0)
    assert wait_for(lambda: np.allclose(b.state().positions[:6], pos[-1, :6], atol=1e-6), 1.0)   # its next datagram
    # the corrections are relative to the setpoint at RSI start, in degrees
    last = np.asarray(ctl.received[-1][1])
    assert np.allclose(last, np.degrees(pos[-1, :6]) - np.degrees([0.0, -1.0, 1.0, 0.0, 1.0, 0.0]), atol=1e-5)
    # stop mid-way: the robot holds where it was
    t, pos = ramp(b.state().positions, -0.3, 2.0, 41)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: ctl.positions()[0] < pos[0, 0] - 0.05, 2.0)
    assert server.stop().ok
    assert b.wait_standstill(1.0)
    held = ctl.positions()
    assert not wait_for(lambda: not np.allclose(ctl.positions(), held, atol=1e-9), 0.2)
    assert not np.allclose(held, pos[-1, :6], atol=1e-2) and not b.busy()


def test_lost_datagrams_never_make_a_jump(cell, joints):
    ctl, b, server = cell()
    t, pos = ramp(b.state().positions, 0.3, 1.0, 21)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: ctl.positions()[0] > 0.05, 2.0)
    ctl.lose(10)                                         # 10 cycles of the controller's datagrams lost
    assert wait_for(lambda: b.cycles_lost >= 10, 2.0)
    assert wait_for(lambda: not b.busy(), 3.0)
    corr = np.array([c for _, c in ctl.received])
    steps = np.abs(np.diff(corr, axis=0)).max(axis=1)
    # the gap is bridged within the velocity limit (never more than the limit x the gap)
    assert steps.max() <= np.degrees(joints.vmax[0]) * 12 * CYCLE * 1.5
    assert wait_for(lambda: np.allclose(ctl.positions(), pos[-1, :6], atol=1e-6), 1.0)


def test_late_answers_are_counted_and_the_controller_stops_rsi(cell, joints, caplog):
    ctl, b, server = cell(timeout=20)
    t, pos = ramp(b.state().positions, 0.3, 3.0, 31)
    assert run(server, joints, t, pos).ok
    ctl.reply_delay = 1.0                                 # every answer now arrives too late
    assert wait_for(lambda: not ctl.running, 3.0) and "late answers" in ctl.stopped_reason
    assert wait_for(lambda: b.fault() is not None and b.fault()[0] in (ERROR_CONNECTION_LOST, ERROR_LATE), 2.0)
    assert wait_for(lambda: not b.busy(), 2.0)
    assert not b.ready()[0] and "no RSI datagram" in b.ready()[1]
    assert not run(server, joints, t, pos).ok


def test_rsi_stopped_at_the_controller_aborts_then_a_new_session_works(cell, joints):
    ctl, b, server = cell()
    t, pos = ramp(b.state().positions, 0.4, 2.0, 21)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: ctl.positions()[0] > 0.05, 2.0)
    ctl.rsi_off("an e-stop")
    assert wait_for(lambda: b.fault() is not None and b.fault()[0] == -1001, 2.0)
    assert not b.busy() and b.state().status.motion_possible == -1
    stood = ctl.positions()
    ctl.rsi_on()                                          # RSI_ON again: a new start setpoint
    assert wait_for(lambda: b.ready()[0], 2.0) and b.sessions == 2
    assert wait_for(lambda: np.allclose(b.state().positions[:6], stood, atol=1e-6), 2.0)
    t, pos = ramp(b.state().positions, -0.1, 0.5, 6)
    res = run(server, joints, t, pos)
    assert res.ok, res.message
    assert wait_for(lambda: not b.busy(), 3.0)
    assert wait_for(lambda: np.allclose(ctl.positions(), pos[-1, :6], atol=1e-6), 1.0)


def test_the_record_holds_every_correction_taken_and_close_ends_it(cell, joints, tmp_path):
    """~record (the simulated controllers' common base): one JSON line per answer taken in
    time, the same IPOC and AK values the controller moved by."""
    import json
    path = tmp_path / "rsi.jsonl"
    ctl, b, server = cell(record=str(path))
    t, pos = ramp(b.state().positions, 0.1, 0.5, 11)
    assert run(server, joints, t, pos).ok
    assert wait_for(lambda: not b.busy(), 3.0)
    ctl.close()
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert len(lines) == len(ctl.received) > 10
    assert [(r["ipoc"], r["corrections"]) for r in lines] == [(i, list(c)) for i, c in ctl.received]
    # AK in degrees from the RSI start, growing along the ramp up to its end (an answer late
    # under load is not taken, so the last one taken may fall short of the end)
    first = np.array([r["corrections"][0] for r in lines])
    assert np.all(np.diff(first) >= -1e-9) and 0 < first[-1] <= np.degrees(0.1) + 1e-6
    assert not ctl._threads[0].is_alive()

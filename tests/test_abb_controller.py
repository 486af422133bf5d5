"""The simulated ABB RAPID server (lfd_robot_control.simulated.abb_rapid), ROS-free, over loopback
sockets. Every frame is packed and parsed here with `struct` at the byte offsets of
vendor_drivers.md section 1 / protocols.md 2.5 (never through ros_industrial.message.Codec), so the
layouts are checked independently of our codec. Timing tests use a hand-driven clock where they
can (exact), the real clock where the point is real time."""
import logging
import math
import signal
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from polling import wait_for

from lfd_robot_control.simulated.abb_rapid import AbbController

# wire constants, written out here on purpose (not imported from simple_message)
TOPIC, REQUEST, REPLY_COMM = 1, 2, 3
PING, JOINT_POSITION, JOINT_TRAJ_PT, STATUS = 1, 10, 11, 13
START, END, STOP = -1, -3, -4
HEADER = struct.Struct("<4i")                 # length, msg_type, comm_type, reply_code
POINT = struct.Struct("<i10fff")              # sequence @0, joints @4..40, velocity @44, duration @48
assert POINT.size == 52
STOP_REPLY = bytes.fromhex("0c000000" "0b000000" "03000000" "01000000")
STATUS_FIELDS = ("drives_powered", "e_stopped", "error_code", "in_error", "in_motion", "mode",
                 "motion_possible")


def frame(msg_type, comm, payload=b"", reply_code=0):
    return HEADER.pack(12 + len(payload), msg_type, comm, reply_code) + payload


def point_payload(seq, joints=(), velocity=0.0, duration=0.0):
    j = list(joints) + [0.0] * (10 - len(joints))
    return POINT.pack(seq, *j, velocity, duration)


def point(seq, joints=(), velocity=0.0, duration=0.0, comm=TOPIC):
    return frame(JOINT_TRAJ_PT, comm, point_payload(seq, joints, velocity, duration))


STOP_REQUEST = point(STOP, comm=REQUEST)


def download(points, velocity=0.0):
    """What abb_driver's downloader sends: -1, 1..N-2, -3 as TOPIC ((joints, duration) pairs)."""
    if len(points) == 1:
        points = points * 2
    out = b""
    for i, (joints, duration) in enumerate(points):
        seq = START if i == 0 else END if i == len(points) - 1 else i
        out += point(seq, joints, velocity, duration)
    return out


class Raw:
    """A raw TCP peer: bytes in, bytes out, frames parsed by hand."""

    def __init__(self, port):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.buf = b""

    def send(self, data):
        self.sock.sendall(data)

    def _fill(self, deadline):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        self.sock.settimeout(remaining)
        try:
            data = self.sock.recv(65536)
        except socket.timeout:
            return False
        if not data:
            raise ConnectionError("closed by the controller")
        self.buf += data
        return True

    def recv_bytes(self, n, timeout=2.0):
        deadline = time.monotonic() + timeout
        while len(self.buf) < n and self._fill(deadline):
            pass
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def silent(self, timeout=0.15):
        """Nothing (more) arrives within `timeout`."""
        return not self.buf and not self._fill(time.monotonic() + timeout)

    def frame(self, timeout=2.0):
        """The next frame as (msg_type, comm_type, reply_code, payload), None on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            if len(self.buf) >= 4:
                (length,) = struct.unpack_from("<i", self.buf, 0)
                if len(self.buf) >= 4 + length:
                    f, self.buf = self.buf[:4 + length], self.buf[4 + length:]
                    _, msg_type, comm, reply_code = HEADER.unpack_from(f, 0)
                    return msg_type, comm, reply_code, f[16:]
            if not self._fill(deadline):
                return None

    def status(self, pred=lambda s: True, timeout=2.0):
        """The next STATUS (as a dict) that satisfies pred, None if none within timeout."""
        deadline = time.monotonic() + timeout
        while True:
            f = self.frame(max(0.0, deadline - time.monotonic()))
            if f is None:
                return None
            if f[0] == STATUS:
                s = dict(zip(STATUS_FIELDS, struct.unpack("<7i", f[3])))
                if pred(s):
                    return s

    def drain(self):
        """Discard everything already received (kernel buffer included)."""
        self.sock.setblocking(False)
        try:
            while self.sock.recv(1 << 20):
                pass
        except BlockingIOError:
            pass
        finally:
            self.sock.setblocking(True)
        self.buf = b""

    def close(self):
        self.sock.close()


class Clock:
    """A clock the test moves by hand."""

    def __init__(self, t=1000.0):
        self.t = t

    def __call__(self):
        return self.t


@pytest.fixture
def make():
    made = []

    def factory(**kw):
        kw.setdefault("motion_port", 0)
        kw.setdefault("state_port", 0)
        made.append(AbbController(**kw).start())
        return made[-1]

    yield factory
    for c in made:
        c.close()


@pytest.fixture
def connect():
    clients = []

    def factory(port):
        clients.append(Raw(port))
        return clients[-1]

    yield factory
    for c in clients:
        c.close()


def received(ctl, n, timeout=2.0):
    """The controller processed n points."""
    assert wait_for(lambda: len(ctl.received) >= n, timeout), ctl.received
    assert len(ctl.received) == n


def pos(ctl):
    return ctl.snapshot()[0]


def close(a, b, tol=1e-6):
    return np.allclose(a, b, atol=tol, rtol=0)


def stopped_reply(raw):
    """A STOP request gets exactly the 16-byte header-only reply and nothing else."""
    raw.send(STOP_REQUEST)
    assert raw.recv_bytes(16) == STOP_REPLY
    assert raw.silent()


# --- 1. the wire --------------------------------------------------------------------------

def test_stop_request_gets_exactly_16_header_only_bytes(make, connect):
    ctl = make()
    raw = connect(ctl.motion_port)
    raw.send(STOP_REQUEST)
    data = raw.recv_bytes(16)
    assert data == STOP_REPLY
    assert HEADER.unpack(data) == (12, JOINT_TRAJ_PT, REPLY_COMM, 1)
    assert raw.silent(0.3)                                   # no payload, no second frame
    assert ctl.replies == 1
    assert [r["sequence"] for r in ctl.received] == [STOP] and ctl.activations == [[]]
    # any point sent as a SERVICE_REQUEST is answered the same way, whatever its sequence
    raw.send(point(7, [0.25], comm=REQUEST))
    assert raw.recv_bytes(16) == STOP_REPLY and raw.silent()
    assert ctl.replies == 2


def test_topic_messages_are_never_answered(make, connect):
    ctl = make(clock=Clock())
    raw = connect(ctl.motion_port)
    for seq in (START, 0, 5, -2, END, STOP):
        raw.send(point(seq, [0.5], 0.1, 1.0))
    # a type-11 SERVICE_REPLY is processed as a point, never answered
    raw.send(frame(JOINT_TRAJ_PT, REPLY_COMM, point_payload(3, [0.5]), reply_code=1))
    received(ctl, 7)
    raw.send(STOP_REQUEST)                     # replies go out in order: only this one comes back
    assert raw.recv_bytes(16) == STOP_REPLY and raw.silent(0.3)
    assert ctl.replies == 1
    assert [r["comm_type"] for r in ctl.received] == [TOPIC] * 6 + [REPLY_COMM, REQUEST]


def test_ping_and_other_types_get_no_reply_and_the_connection_stays_usable(make, connect, caplog):
    ctl = make()
    raw = connect(ctl.motion_port)
    with caplog.at_level(logging.WARNING, "lfd_robot_control.simulated.abb_rapid"):
        raw.send(frame(PING, REQUEST))
        raw.send(frame(JOINT_POSITION, REQUEST, struct.pack("<i10f", 0, *[0.0] * 10)))
        raw.send(frame(STATUS, REQUEST, struct.pack("<7i", 1, 0, 0, 0, 0, 2, 1)))
        raw.send(frame(JOINT_POSITION, TOPIC, struct.pack("<i10f", 0, *[0.0] * 10)))
        assert raw.silent(0.3)
        stopped_reply(raw)                                  # still served
    assert ctl.replies == 1 and [r["sequence"] for r in ctl.received] == [STOP]
    assert sum("takes JOINT_TRAJ_PT (11) only" in r.getMessage() for r in caplog.records) == 4


def test_payload_of_51_bytes_is_ignored_and_60_bytes_accepted(make, connect):
    ctl = make(clock=Clock())
    raw = connect(ctl.motion_port)
    short = point_payload(END, [0.5, 0.25], 0.0, 1.0)[:51]
    raw.send(frame(JOINT_TRAJ_PT, REQUEST, short))
    assert raw.silent(0.3)                                  # no reply
    long_start = point_payload(START, [0.5, 0.25], 0.75, 2.0) + b"\x7f" * 8
    long_end = point_payload(END, [-0.5, 0.125], 0.0, 1.5) + b"\x01" * 8
    raw.send(frame(JOINT_TRAJ_PT, REQUEST, long_start))
    assert raw.recv_bytes(16) == STOP_REPLY
    raw.send(frame(JOINT_TRAJ_PT, TOPIC, long_end))
    received(ctl, 2)
    first, last = ctl.received
    assert first["sequence"] == START and first["joints"] == [0.5, 0.25, 0, 0, 0, 0]
    assert (first["velocity"], first["duration"]) == (0.75, 2.0)
    assert last["sequence"] == END and last["joints"] == [-0.5, 0.125, 0, 0, 0, 0]
    assert len(ctl.activations) == 1 and len(ctl.activations[0]) == 2   # the 51-byte END did nothing
    assert raw.silent()


# --- 2./3. download then run --------------------------------------------------------------

def expected_at(start, moves, t):
    """Joint-linear moves (target, duration) from `start`, evaluated t s after activation."""
    p = np.asarray(start, dtype=float)
    for target, dur in moves:
        target = np.asarray(target, dtype=float)
        if t < dur:
            return p + (target - p) * (t / dur)
        t -= dur
        p = target
    return p


def test_download_runs_only_after_end_and_follows_the_durations_in_real_time(make, connect):
    ctl = make(n_joints=3)
    raw = connect(ctl.motion_port)
    pts = [([0.2, 0.0, 0.0], 0.3), ([0.6, 0.3, -0.1], 0.4), ([0.6, -0.1, 0.1], 0.3)]
    moves = [(np.float32(j + [0.0] * 0)[:3].astype(float), d) for j, d in pts]
    data = download(pts)
    split = len(point(0)) * 2
    raw.send(data[:split])                                   # -1 and 1 only
    received(ctl, 2)
    time.sleep(0.3)
    p, v, moving = ctl.snapshot()
    assert not moving and np.all(p == 0) and np.all(v == 0) and ctl.activations == []
    t_sent = time.monotonic()
    raw.send(data[split:])                                   # END
    received(ctl, 3)
    t_act = ctl.received[-1]["t"]
    assert 0 <= t_act - t_sent < 0.05
    # mid-time of the second move: the position is bracketed by the model at the sample times
    while time.monotonic() < t_act + 0.3 + 0.2:
        time.sleep(0.002)
    ta = time.monotonic()
    p, v, moving = ctl.snapshot()
    tb = time.monotonic()
    ea, eb = expected_at([0, 0, 0], moves, ta - t_act), expected_at([0, 0, 0], moves, tb - t_act)
    assert moving
    assert np.all(p >= np.minimum(ea, eb) - 1e-6) and np.all(p <= np.maximum(ea, eb) + 1e-6), (p, ea, eb)
    assert close(v, (moves[1][0] - moves[0][0]) / 0.4)
    assert wait_for(lambda: not ctl.snapshot()[2], 2.0)
    total = time.monotonic() - t_act
    assert 1.0 <= total < 1.05
    assert close(pos(ctl), moves[-1][0])


def test_velocity_field_is_ignored(make, connect):
    clocks = [Clock(), Clock()]
    ctls = [make(clock=c) for c in clocks]
    pts = [([0.5, -0.25], 0.5), ([1.0, 0.25], 1.0)]
    for ctl, velocity in zip(ctls, (0.05, 1.0)):
        connect(ctl.motion_port).send(download(pts, velocity))
        received(ctl, 2)
        assert ctl.received[0]["velocity"] == pytest.approx(velocity)
    for dt in (0.1, 0.25, 0.5, 0.9, 1.49, 1.5, 3.0):
        for c in clocks:
            c.t = 1000.0 + dt
        a, b = pos(ctls[0]), pos(ctls[1])
        assert np.array_equal(a, b), dt
        assert close(a[:2], expected_at([0, 0], pts, dt)), dt


def test_one_point_trajectory_sent_twice_runs(make, connect):
    clock = Clock()
    ctl = make(clock=clock)
    connect(ctl.motion_port).send(download([([0.5, 0, 0.25], 1.0)]))   # -1 then -3, same point
    received(ctl, 2)
    assert [r["sequence"] for r in ctl.received] == [START, END] and len(ctl.activations[0]) == 2
    clock.t += 0.5
    assert close(pos(ctl)[:3], [0.25, 0, 0.125]) and ctl.snapshot()[2]
    clock.t += 0.5
    assert close(pos(ctl)[:3], [0.5, 0, 0.25])
    clock.t += 0.5                        # the repeated point: a zero-distance move, standing still
    assert close(pos(ctl)[:3], [0.5, 0, 0.25]) and not ctl.snapshot()[2]


def test_trajectory_without_end_never_moves_and_start_clears_the_buffer(make, connect):
    clock = Clock()
    ctl = make(clock=clock)
    raw = connect(ctl.motion_port)
    raw.send(point(START, [0.5], 0, 1.0) + point(1, [1.0], 0, 1.0) + point(2, [1.5], 0, 1.0))
    received(ctl, 3)
    clock.t += 100.0
    p, _, moving = ctl.snapshot()
    assert np.all(p == 0) and not moving and ctl.activations == []
    raw.send(point(START, [-0.5], 0, 1.0) + point(END, [-1.0], 0, 1.0))   # a new download
    received(ctl, 5)
    assert [r["sequence"] for r in ctl.activations[0]] == [START, END]
    clock.t += 10.0
    assert close(pos(ctl)[0], -1.0)


def test_end_does_not_clear_the_buffer(make, connect):
    """RAPID keeps its buffer after END: a later END without START re-runs the old points too."""
    clock = Clock()
    ctl = make(clock=clock)
    raw = connect(ctl.motion_port)
    raw.send(point(START, [0.5], 0, 1.0) + point(END, [1.0], 0, 1.0))
    raw.send(point(END, [0.0], 0, 1.0))
    received(ctl, 3)
    assert [len(a) for a in ctl.activations] == [2, 3]


def test_150_points_run_100_and_drop_50(make, connect, caplog):
    clock = Clock()
    ctl = make(clock=clock)
    pts = [([0.01 * (k + 1)], 0.05) for k in range(150)]
    with caplog.at_level(logging.WARNING, "lfd_robot_control.simulated.abb_rapid"):
        connect(ctl.motion_port).send(download(pts))
        received(ctl, 150)
    assert ctl.dropped_points == 50
    assert sum("buffer full" in r.getMessage() for r in caplog.records) == 50
    assert len(ctl.activations) == 1
    run = ctl.activations[0]
    assert [r["sequence"] for r in run] == [START] + list(range(1, 100))
    clock.t += 4.99
    assert ctl.snapshot()[2]                                 # 100 moves of 0.05 s
    clock.t += 0.02
    p, _, moving = ctl.snapshot()
    assert close(p[0], np.float32(0.01 * 100)) and not moving
    clock.t += 100.0
    assert close(pos(ctl)[0], np.float32(1.0))              # never gets to point 150 (1.5)


def test_new_download_during_motion_starts_from_where_the_robot_is(make, connect):
    clock = Clock()
    ctl = make(clock=clock)
    raw = connect(ctl.motion_port)
    raw.send(download([([1.0], 1.0), ([2.0], 1.0)]))
    received(ctl, 2)
    clock.t += 0.5
    assert close(pos(ctl)[0], 0.5)
    raw.send(download([([0.25], 1.0), ([0.0], 1.0)]))       # END arrives at t = 0.5
    received(ctl, 4)
    p, v, moving = ctl.snapshot()
    assert close(p[0], 0.5) and moving and v[0] == pytest.approx(-0.25)    # no jump, new direction
    clock.t += 0.5
    assert close(pos(ctl)[0], 0.375)
    clock.t += 0.5
    assert close(pos(ctl)[0], 0.25)
    clock.t += 1.0
    assert close(pos(ctl)[0], 0.0) and not ctl.snapshot()[2]
    clock.t += 10.0
    assert close(pos(ctl)[0], 0.0)                           # the aborted trajectory never resumes


# --- 6. first point and speed limit ---------------------------------------------------------

def test_first_point_within_a_tenth_of_a_degree_is_skipped(make, connect):
    clock = Clock()
    ctl = make(clock=clock)
    raw = connect(ctl.motion_port)
    near = [math.radians(0.09), 0.0, math.radians(-0.09), math.radians(0.05), 0.0, 0.0]
    raw.send(download([(near, 1.0), ([0.5, 0, 0, 0, 0, 0], 1.0)]))
    received(ctl, 2)
    clock.t += 0.5
    assert close(pos(ctl)[0], 0.25)                          # straight from 0 to the 2nd point
    clock.t += 0.5
    assert close(pos(ctl), [0.5, 0, 0, 0, 0, 0]) and not ctl.snapshot()[2]


@pytest.mark.parametrize("first", [[math.radians(1.0)] + [0.0] * 5,
                                   [0.0, 0.0, 0.0, 0.0, math.radians(0.11), 0.0]],
                         ids=["1deg", "one-axis-0.11deg"])
def test_first_point_further_away_is_moved_to_in_its_duration(make, connect, first):
    clock = Clock()
    ctl = make(clock=clock)
    connect(ctl.motion_port).send(download([(first, 1.0), ([0.5, 0, 0, 0, 0, 0], 1.0)]))
    received(ctl, 2)
    f = np.float32(first).astype(float)
    clock.t += 0.5
    assert close(pos(ctl), f / 2)
    clock.t += 0.5
    assert close(pos(ctl), f)
    clock.t += 1.0
    assert close(pos(ctl), [0.5, 0, 0, 0, 0, 0])


@pytest.mark.parametrize("duration", [0.1, 0.0, -1.0])
def test_too_short_duration_is_slowed_to_the_speed_limit(make, connect, duration):
    clock = Clock()
    ctl = make(clock=clock, max_speed=[1.0, 0.5, 1.0, 1.0, 1.0, 1.0])
    raw = connect(ctl.motion_port)
    raw.send(download([([1.0, 0.0], duration)]))             # axis 1 at 1 rad/s: 1 s
    received(ctl, 2)
    clock.t += 0.5
    assert close(pos(ctl)[:2], [0.5, 0.0])
    clock.t += 0.5
    assert close(pos(ctl)[:2], [1.0, 0.0])
    raw.send(download([([0.0, 1.0], duration), ([0.0, 1.0], 3.0)]))   # axis 2 at 0.5 rad/s: 2 s
    received(ctl, 4)
    clock.t += 1.0
    assert close(pos(ctl)[:2], [0.5, 0.5])
    clock.t += 1.0
    assert close(pos(ctl)[:2], [0.0, 1.0])
    raw.send(download([([1.0, 1.0], 2.0)]))                  # slower than the limit: kept
    received(ctl, 6)
    clock.t += 1.0
    assert close(pos(ctl)[:2], [0.5, 1.0])


# --- 7. stop ------------------------------------------------------------------------------------

def test_stop_during_motion_replies_and_leaves_the_robot_still(make, connect):
    clock = Clock()
    ctl = make(clock=clock)
    raw = connect(ctl.motion_port)
    raw.send(download([([1.0, -1.0], 2.0), ([2.0, 0.0], 2.0)]))
    received(ctl, 2)
    clock.t += 1.0
    assert ctl.snapshot()[2]
    stopped_reply(raw)
    assert ctl.activations[-1] == []
    p, v, moving = ctl.snapshot()
    assert close(p[:2], [0.5, -0.5]) and not moving and np.all(v == 0)
    clock.t += 10.0
    assert close(pos(ctl)[:2], [0.5, -0.5])
    raw.send(point(END, [0.75], 0, 1.0))                     # STOP emptied the server buffer too
    received(ctl, 4)
    assert len(ctl.activations[-1]) == 1


def test_a_non_finite_point_is_a_motion_error_where_the_robot_got_to(make, connect):
    clock = Clock()
    ctl = make(clock=clock)
    state = connect(ctl.state_port)
    connect(ctl.motion_port).send(download([([0.5], 1.0), ([float("nan")], 1.0), ([1.0], 1.0)]))
    received(ctl, 3)
    assert state.status(lambda s: s["in_motion"] == 1, 1.0) is not None
    clock.t += 5.0
    s = state.status(lambda s: s["in_error"] == 1, 1.0)
    assert s is not None and s["error_code"] == 41617 and s["in_motion"] == 0
    assert close(pos(ctl)[0], 0.5)                           # aborted at the point before


# --- 8. state server --------------------------------------------------------------------------

def joint_position(f):
    msg_type, comm, reply_code, payload = f
    assert (msg_type, comm, reply_code, len(payload)) == (JOINT_POSITION, TOPIC, 0, 44)
    seq, *joints = struct.unpack("<i10f", payload)
    return seq, joints


def test_state_server_sends_position_and_status_pairs_at_10_hz(make, connect):
    initial = [0.125, -0.25, 0.5, 0.0, 1.5, -3.0]
    ctl = make(initial=initial)
    raw = connect(ctl.state_port)
    first = raw.frame()
    assert first[0] == JOINT_POSITION
    pairs, t_end = 0, time.monotonic() + 1.0
    while time.monotonic() < t_end:
        f = raw.frame(max(0.0, t_end - time.monotonic()))
        if f is None:
            break
        if f[0] == JOINT_POSITION:
            seq, joints = joint_position(f)
            assert seq == 0 and joints == initial + [0.0] * 4
            pairs += 1
            s = raw.frame()                                   # STATUS right after each position
            assert (s[0], s[1], s[2], len(s[3])) == (STATUS, TOPIC, 0, 28)
            assert dict(zip(STATUS_FIELDS, struct.unpack("<7i", s[3]))) == dict(
                drives_powered=1, e_stopped=0, error_code=0, in_error=0, in_motion=0, mode=2,
                motion_possible=1)
        else:
            assert f[0] == STATUS
    assert 8 <= pairs <= 11


def test_state_server_never_reads(make, connect):
    ctl = make(n_joints=4, initial=[0.5, 0.25, -0.5, 1.0])
    raw = connect(ctl.state_port)
    assert raw.frame() is not None
    raw.sock.setblocking(False)
    sent, blocked = 0, False
    chunk = b"\x00\x00\x00\x0c garbage, never read " * 2000
    while sent < 256 << 20:
        try:
            sent += raw.sock.send(chunk)
        except BlockingIOError:
            blocked = True
            break
    raw.sock.setblocking(True)
    assert blocked, f"{sent} bytes went in: something reads the state socket"
    raw.drain()
    t0 = time.monotonic()
    positions = []
    while time.monotonic() - t0 < 0.6:
        f = raw.frame(1.0)
        assert f is not None
        if f[0] == JOINT_POSITION:
            positions.append(joint_position(f)[1])
    assert len(positions) >= 4                                # it keeps sending
    assert positions[-1] == [0.5, 0.25, -0.5, 1.0] + [0.0] * 6   # 4 axes, the other slots 0


def test_status_reflects_motion_error_estop_mode_and_motion(make, connect):
    ctl = make()
    state = connect(ctl.state_port)
    motion = connect(ctl.motion_port)
    assert state.status()["in_error"] == 0
    ctl.motion_error(12345)
    s = state.status(lambda s: s["in_error"] == 1, 1.0)
    assert s is not None and s["error_code"] == 12345 and s["motion_possible"] == 1
    stopped_reply(motion)                                      # the next activation clears it
    assert state.status(lambda s: s["in_error"] == 0 and s["error_code"] == 0, 1.0) is not None
    motion.send(download([([0.5], 1.0)]))
    s = state.status(lambda s: s["in_motion"] == 1, 1.0)
    assert s is not None and s["drives_powered"] == 1 and s["e_stopped"] == 0
    ctl.set_estop(True)
    s = state.status(lambda s: s["e_stopped"] == 1, 1.0)
    assert s == dict(drives_powered=0, e_stopped=1, error_code=0, in_error=0, in_motion=0, mode=2,
                     motion_possible=0)
    stopped_at = pos(ctl)
    assert 0.0 < stopped_at[0] < 0.5
    motion.send(download([([-0.5], 0.5)]))                     # not executed while e-stopped
    received(ctl, 5)
    time.sleep(0.7)
    assert close(pos(ctl), stopped_at)
    ctl.set_estop(False)
    ctl.set_mode(1)
    s = state.status(lambda s: s["e_stopped"] == 0, 1.0)
    assert s == dict(drives_powered=1, e_stopped=0, error_code=0, in_error=0, in_motion=0, mode=1,
                     motion_possible=1)
    ctl.status_override = {"mode": -1}
    assert state.status(lambda s: s["mode"] == -1, 1.0) is not None
    # a motion error during motion aborts the trajectory where the robot is
    motion.send(download([([0.0], 0.5), ([0.5], 0.5)]))
    assert wait_for(lambda: ctl.snapshot()[2], 1.0)
    ctl.motion_error()
    stopped_at = pos(ctl)
    s = state.status(lambda s: s["in_error"] == 1, 1.0)
    assert s["error_code"] == 41617 and s["in_motion"] == 0
    time.sleep(0.3)
    assert close(pos(ctl), stopped_at)


# --- 9. connections -------------------------------------------------------------------------------

def test_disconnect_mid_trajectory_keeps_it_running_and_a_new_client_is_served(make, connect):
    clock = Clock()
    ctl = make(clock=clock)
    a = connect(ctl.motion_port)
    a.send(download([([1.0], 1.0), ([0.5], 1.0)]))
    received(ctl, 2)
    clock.t += 0.5
    a.send(point(START, [3.0], 0, 1.0) + point(1, [3.0], 0, 1.0))   # a download that never ends
    received(ctl, 4)
    a.close()
    time.sleep(0.2)
    clock.t += 0.25
    assert close(pos(ctl)[0], 0.75) and ctl.snapshot()[2]
    b = connect(ctl.motion_port)
    b.send(point(END, [-1.0], 0, 1.0))                       # the old buffer is gone with client a
    received(ctl, 5)
    assert len(ctl.activations[-1]) == 1
    stopped_reply(b)


def test_one_motion_client_at_a_time(make, connect):
    ctl = make(clock=Clock())
    a = connect(ctl.motion_port)
    stopped_reply(a)
    b = connect(ctl.motion_port)                             # the TCP connect succeeds (backlog) ...
    b.send(STOP_REQUEST)
    assert b.silent(0.4)                                     # ... but it is not served
    assert len(ctl.received) == 1
    stopped_reply(a)                                         # a still is
    a.close()
    assert b.recv_bytes(16) == STOP_REPLY                    # served once a has left
    assert len(ctl.received) == 3


def test_one_state_client_at_a_time(make, connect):
    ctl = make(state_period=0.05)
    a = connect(ctl.state_port)
    assert a.frame() is not None
    b = connect(ctl.state_port)
    assert b.silent(0.3)
    a.close()
    assert b.frame(2.0) is not None                         # the send failure ended a; b is next


# --- constructor and main -------------------------------------------------------------------

def test_constructor_checks(make):
    with pytest.raises(ValueError):
        AbbController(n_joints=7)
    with pytest.raises(ValueError):
        AbbController(n_joints=2, initial=[0.0])
    with pytest.raises(ValueError):
        AbbController(max_speed=0.0)
    ctl = make()
    assert ctl.motion_port > 0 and ctl.state_port > 0 and ctl.motion_port != ctl.state_port


def test_main_listens_and_stops_on_sigterm(connect):
    proc = subprocess.Popen([sys.executable, "-m", "lfd_robot_control.simulated.abb_rapid",
                             "--motion-port", "0", "--state-port", "0", "--joints", "3",
                             "--initial", "0.5,0,0", "--max-points", "2", "--max-speed", "1.0"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("listening motion="), line
        fields = dict(kv.split("=") for kv in line.split()[1:])
        state = connect(int(fields["state"]))
        assert joint_position(state.frame())[1][:3] == [0.5, 0.0, 0.0]
        stopped_reply(connect(int(fields["motion"])))
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --- 10. fuzz ------------------------------------------------------------------------------------

class _Records(logging.Handler):
    def __init__(self):
        super().__init__()
        self.records = []

    def emit(self, record):
        self.records.append(record)


@pytest.fixture(scope="module")
def fuzz_controller():
    logger = logging.getLogger("test_abb_controller.fuzz")
    logger.propagate = False
    handler = _Records()
    logger.addHandler(handler)
    ctl = AbbController(motion_port=0, state_port=0, logger=logger).start()
    yield ctl, handler
    ctl.close()
    logger.removeHandler(handler)


int32 = st.integers(-2 ** 31, 2 ** 31 - 1)
f32 = st.floats(width=32)                                     # NaN and infinities included
payloads = st.one_of(
    st.builds(lambda s, j, v, d, extra: POINT.pack(s, *j, v, d) + extra,
              st.sampled_from([START, -2, END, STOP, 0, 1, 99]) | int32,
              st.lists(f32 | st.floats(-7.0, 7.0, width=32), min_size=10, max_size=10), f32, f32,
              st.binary(max_size=12)),
    st.binary(max_size=80))
frames = st.builds(lambda t, c, r, p: frame(t, c, p, r),
                   st.sampled_from([0, PING, 2, JOINT_POSITION, JOINT_TRAJ_PT, JOINT_TRAJ_PT,
                                    STATUS, 14, 65535]) | int32,
                   st.sampled_from([0, TOPIC, REQUEST, REPLY_COMM]) | int32,
                   st.sampled_from([0, 1, 2]) | int32, payloads)
good_points = st.builds(lambda s, j, v, d, c: point(s, j, v, d, c),
                        st.sampled_from([START, END, END, STOP, 1]),
                        st.lists(st.sampled_from([math.nan, math.inf, -math.inf]) | f32
                                 | st.floats(-7.0, 7.0, width=32), min_size=6, max_size=10),
                        f32, f32 | st.floats(-1.0, 0.5, width=32), st.sampled_from([TOPIC, REQUEST]))
tails = st.one_of(st.just(b""),                               # what ends the stream, if anything
                  st.builds(lambda n, rest: struct.pack("<i", n) + rest, int32, st.binary(max_size=40)),
                  st.binary(max_size=64),
                  frames.map(lambda f: f[:len(f) // 2]))
streams = st.builds(lambda body, tail: b"".join(body) + tail,
                    st.lists(st.one_of(good_points, good_points, frames), max_size=8), tails)


@settings(max_examples=100, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=streams)
def test_fuzz_motion_port_never_breaks_the_server(fuzz_controller, data):
    ctl, log = fuzz_controller
    junk = Raw(ctl.motion_port)
    try:
        junk.send(data)
    except OSError:                       # reset by the controller (corrupt stream): fine
        pass
    junk.close()
    fresh = Raw(ctl.motion_port)
    try:
        fresh.send(STOP_REQUEST)
        assert fresh.recv_bytes(16) == STOP_REPLY
        p, v, moving = ctl.snapshot()
        assert not moving and np.all(np.isfinite(p)) and np.all(v == 0)
    finally:
        fresh.close()
    crashes = [r for r in log.records if r.exc_info or r.levelno >= logging.CRITICAL]
    assert not crashes, crashes[0].getMessage()
    assert all(t.is_alive() for t in ctl._threads)

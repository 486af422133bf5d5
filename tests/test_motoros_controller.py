"""The simulated MotoROS 1.9.12 controller, checked over loopback sockets with raw bytes packed
and unpacked here with `struct` at the offsets of the reference (vendor_drivers.md section 2),
not through our codec, so that the layouts are checked independently: frame sizes, byte order,
the trajectory-mode state machine, the point checks, streaming with BUSY and the cubic
interpolation, STOP_MOTION, alarms, connection rules, multi-group, the I/O server, and a fuzz
test of the motion port. A fake clock (whole interpolation clocks) makes the motion exact."""
import logging
import socket
import struct
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from polling import wait_for

from lfd_robot_control.simulated.motoros import MotorosController

E = {"little": "<", "big": ">"}
PING, STATUS, POINT, FEEDBACK, JOINT_TRAJ_PT = 1, 13, 14, 15, 11
CTRL, REPLY, POINT_EX, FEEDBACK_EX, TOOL, DH = 2001, 2002, 2016, 2017, 2018, 2020
TOPIC, REQUEST, SERVICE_REPLY = 1, 2, 3
CHECK_READY, CHECK_QUEUE, STOP_MOTION, START_SERVOS, STOP_SERVOS = 200101, 200102, 200111, 200112, 200113
RESET_ALARM, START_TRAJ, STOP_TRAJ, DISCONNECT = 200114, 200121, 200122, 200130
ALL_FIELDS = 1 | 2 | 4
PERIOD = 0.004


# --- raw wire helpers (independent of lfd_robot_control's codec) ---------------------------

def frame(e, msg_type, payload=b"", comm=REQUEST, reply_code=0):
    return struct.pack(e + "4i", 12 + len(payload), msg_type, comm, reply_code) + payload


def ctrl(e, command, robot_id=0, seq=0):
    """MOTO_MOTION_CTRL payload: 0 robot_id, 4 sequence, 8 command, 12 data[10]."""
    return struct.pack(e + "3i", robot_id, seq, command) + bytes(40)


def slots(values):
    values = list(values)
    return values + [0.0] * (10 - len(values))


def point(e, seq, t, pos, vel, robot_id=0, valid=ALL_FIELDS):
    """JOINT_TRAJ_PT_FULL payload: 0 robot_id, 4 sequence, 8 valid_fields, 12 time, 16 pos[10],
    56 vel[10], 96 acc[10]."""
    return (struct.pack(e + "3if", robot_id, seq, valid, t) + struct.pack(e + "10f", *slots(pos))
            + struct.pack(e + "10f", *slots(vel)) + bytes(40))


def block(e, robot_id, t, pos, vel, valid=ALL_FIELDS):
    """One 132-byte group block: +0 robot_id, +4 valid_fields, +8 time, +12 pos, +52 vel, +92 acc."""
    return (struct.pack(e + "2if", robot_id, valid, t) + struct.pack(e + "10f", *slots(pos))
            + struct.pack(e + "10f", *slots(vel)) + bytes(40))


def point_ex(e, seq, blocks):
    return struct.pack(e + "2i", len(blocks), seq) + b"".join(blocks)


def header(e, data):
    return struct.unpack_from(e + "4i", data, 0)


def i32(e, data, offset):
    return struct.unpack_from(e + "i", data, offset)[0]


def f32s(e, data, offset, n):
    return np.array(struct.unpack_from(e + f"{n}f", data, offset))


class Reply:
    """A MOTO_MOTION_REPLY frame: header, then payload 0 robot_id, 4 sequence, 8 command,
    12 result, 16 subcode, 20 data[10]."""

    def __init__(self, e, data):
        self.raw = data
        self.length, self.msg_type, self.comm, self.code = header(e, data)
        p = data[16:]
        self.robot_id, self.sequence, self.command, self.result, self.subcode = (
            i32(e, p, off) for off in (0, 4, 8, 12, 16))
        self.rs = (self.result, self.subcode)


class Raw:
    """A raw client: whole frames by their length prefix."""

    def __init__(self, port, order="little", timeout=3.0):
        self.e = E[order]
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
        self.buf = b""

    def send(self, data):
        self.sock.sendall(data)

    def frame(self, timeout=3.0):
        deadline = time.monotonic() + timeout
        while len(self.buf) < 4 or len(self.buf) < 4 + i32(self.e, self.buf, 0):
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no complete frame")
            self.sock.settimeout(left)
            data = self.sock.recv(65536)
            if not data:
                raise ConnectionError("closed")
            self.buf += data
        n = 4 + i32(self.e, self.buf, 0)
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def request(self, msg_type, payload=b"", comm=REQUEST):
        self.send(frame(self.e, msg_type, payload, comm))
        return self.frame()

    def ctrl(self, command, robot_id=0, seq=0):
        return Reply(self.e, self.request(CTRL, ctrl(self.e, command, robot_id, seq)))

    def point(self, seq, t, pos, vel, **kw):
        return Reply(self.e, self.request(POINT, point(self.e, seq, t, pos, vel, **kw)))

    def closed_without_data(self, timeout=2.0):
        """True when the peer closes before sending anything."""
        self.sock.settimeout(timeout)
        try:
            return self.sock.recv(65536) == b""
        except (ConnectionResetError, BrokenPipeError):
            return True
        except socket.timeout:
            return False

    def close(self):
        self.sock.close()


class StateReader:
    """The state port's stream, frame by frame."""

    def __init__(self, port, order="little"):
        self.raw = Raw(port, order)
        self.e = self.raw.e

    def frames(self, count):
        return [self.raw.frame() for _ in range(count)]

    def drain(self):
        """Drop what has arrived so far (keeping the framing)."""
        self.raw.sock.setblocking(False)
        try:
            while data := self.raw.sock.recv(65536):
                self.raw.buf += data
        except BlockingIOError:
            pass
        finally:
            self.raw.sock.setblocking(True)
        while len(self.raw.buf) >= 4 and len(self.raw.buf) >= 4 + i32(self.e, self.raw.buf, 0):
            self.raw.frame()

    def status(self, fresh=2):
        """ROBOT_STATUS fields (drives_powered, e_stopped, error_code, in_error, in_motion, mode,
        motion_possible) of the `fresh`-th status frame from now (one may be under way)."""
        self.drain()
        seen = 0
        while True:
            f = self.raw.frame()
            if header(self.e, f)[1] == STATUS:
                seen += 1
                if seen >= fresh:
                    return struct.unpack_from(self.e + "7i", f, 16)

    def close(self):
        self.raw.close()


class FakeClock:
    """Whole interpolation clocks: `ticks` of them have passed (read mid-clock, so float
    rounding never loses one)."""

    def __init__(self, period=PERIOD):
        self.period = period
        self.ticks = 0

    def __call__(self):
        return 0.0 if self.ticks == 0 else (self.ticks + 0.5) * self.period

    def advance(self, n=1):
        self.ticks += n


@pytest.fixture
def make():
    made = []

    def start(**kw):
        for port in ("motion_port", "state_port", "io_port"):
            kw.setdefault(port, 0)
        kw.setdefault("servo_on_delay", 0.01)
        ctl = MotorosController(**kw).start()
        made.append(ctl)
        return ctl

    yield start
    for ctl in made:
        ctl.close()


def enable(raw):
    r = raw.ctrl(START_TRAJ)
    assert r.rs == (0, 0)
    assert raw.ctrl(CHECK_READY).rs == (0, 0)


# a smooth 2 s move: p = a (3 s^2 - 2 s^3), s = t / T; points every 0.125 s (exact in float32
# and in ms, 125 ms is not a multiple of the 4 ms clock: the leftover time is exercised)
AMP = np.array([0.5, -0.3, 0.2, 0.1, -0.4, 0.25])
T_END = 2.0
TIMES = [0.125 * k for k in range(17)]


def traj_pos(t, amp=AMP, T=T_END, base=0.0):
    s = t / T
    return base + amp * (3 * s * s - 2 * s ** 3)


def traj_vel(t, amp=AMP, T=T_END):
    return amp * (6 * t / T ** 2 - 6 * t * t / T ** 3)


def f32(x):
    return np.asarray(x, dtype=np.float32).astype(float)


def hermite(t, t0, t1, p0, p1, v0, v1):
    """The cubic through (t0, p0, v0) and (t1, p1, v1), Hermite form."""
    h = t1 - t0
    s = (t - t0) / h
    return ((2 * s ** 3 - 3 * s ** 2 + 1) * p0 + (s ** 3 - 2 * s ** 2 + s) * h * v0
            + (-2 * s ** 3 + 3 * s ** 2) * p1 + (s ** 3 - s ** 2) * h * v1)


def expected_at(t, times=TIMES, pos=traj_pos, vel=traj_vel):
    """Where the robot should be at trajectory time t (s): the cubic of the segment, from the
    float32 values that went over the wire."""
    if t >= times[-1]:
        return f32(pos(times[-1]))
    k = max(i for i in range(len(times) - 1) if times[i] <= t)
    return hermite(t, times[k], times[k + 1], f32(pos(times[k])), f32(pos(times[k + 1])),
                   f32(vel(times[k])), f32(vel(times[k + 1])))


# --- 1. layouts ---------------------------------------------------------------------------

@pytest.mark.parametrize("order", ["little", "big"])
def test_layout_bytes_on_the_wire(make, order):
    e = E[order]
    initial = [0.125 * (i + 1) for i in range(6)]
    ctl = make(byte_order=order, initial=initial, state_period=0.01)
    raw = Raw(ctl.motion_port, order)
    raw.send(frame(e, CTRL, ctrl(e, CHECK_READY, robot_id=0, seq=77)))
    data = raw.frame()
    assert len(data) == 76
    assert data[:4] == struct.pack(">i" if order == "big" else "<i", 72)
    r = Reply(e, data)
    assert (r.length, r.msg_type, r.comm, r.code) == (72, REPLY, SERVICE_REPLY, 1)
    assert (r.robot_id, r.sequence, r.command) == (0, 77, CHECK_READY)
    assert r.rs == (2, 5006)                                   # FALSE / SERVO_OFF: reply_code still 1
    assert data[16 + 20:] == bytes(40)                         # data[10] zeros
    # PING: header only, 16 bytes
    raw.send(frame(e, PING))
    assert raw.frame() == struct.pack(e + "4i", 12, PING, SERVICE_REPLY, 1)
    # state port: JOINT_FEEDBACK 148 bytes, ROBOT_STATUS 44 bytes
    state = StateReader(ctl.state_port, order)
    fb, status = state.frames(2)
    assert len(fb) == 148 and header(e, fb) == (144, FEEDBACK, TOPIC, 0)
    p = fb[16:]
    assert (i32(e, p, 0), i32(e, p, 4)) == (0, 2 | 4)          # robot_id, valid_fields POS|VEL
    assert struct.unpack_from(e + "f", p, 8)[0] == 0.0         # time
    assert np.allclose(f32s(e, p, 12, 6), initial) and np.all(f32s(e, p, 52, 10) == 0)
    assert len(status) == 44 and header(e, status) == (40, STATUS, TOPIC, 0)
    assert struct.unpack_from(e + "7i", status, 16) == (0, 0, 0, 0, 0, 2, 0)
    state.close()
    raw.close()


def test_feedback_ex_with_two_groups_and_select_tool(make):
    e = "<"
    ctl = make(n_groups=2, initial=[[0.0] * 6, [0.5] * 6], state_period=0.01)
    state = StateReader(ctl.state_port)
    frames = state.frames(4)
    assert [len(f) for f in frames] == [148, 148, 548, 44]
    assert [header(e, f)[1] for f in frames] == [FEEDBACK, FEEDBACK, FEEDBACK_EX, STATUS]
    assert i32(e, frames[1], 16) == 1 and np.allclose(f32s(e, frames[1], 16 + 12, 6), 0.5)
    ex = frames[2][16:]
    assert header(e, frames[2])[0] == 544 and i32(e, ex, 0) == 2      # num_groups
    assert ex[4:4 + 132] == frames[0][16:] and ex[4 + 132:4 + 264] == frames[1][16:]
    assert ex[4 + 264:] == bytes(2 * 132)                              # always 4 blocks
    state.close()
    raw = Raw(ctl.motion_port)
    tool = lambda g, t, s: Reply(e, raw.request(TOOL, struct.pack(e + "3i", g, t, s)))  # noqa: E731
    r = tool(1, 5, 9)                                                  # group, tool, sequence
    assert (r.robot_id, r.sequence, r.command, r.rs) == (1, 9, TOOL, (0, 0))
    assert tool(1, 64, 10).rs == (3, 3017) and tool(2, 0, 11).rs == (3, 3004)
    assert tool(-1, 0, 12).rs == (3, 3004) and ctl.groups[1].tool == 5


# --- 2. enable sequence ---------------------------------------------------------------------

def test_enable_sequence_and_motion_ctrl_commands(make):
    ctl = make()
    raw = Raw(ctl.motion_port)
    r = raw.ctrl(CHECK_READY, seq=5)
    assert r.rs == (2, 5006) and r.sequence == 5 and r.command == CHECK_READY
    assert ctl.status().drives_powered == 0
    assert raw.ctrl(START_TRAJ, seq=6).rs == (0, 0)
    assert ctl.status().drives_powered == 1 and ctl.status().motion_possible == 1
    assert raw.ctrl(CHECK_READY).rs == (0, 0)
    assert raw.ctrl(START_TRAJ).rs == (0, 0)                          # already ready: at once
    assert raw.ctrl(CHECK_QUEUE, robot_id=0).rs == (0, 0)
    assert raw.ctrl(CHECK_QUEUE, robot_id=1).rs == (2, -1)            # invalid group
    assert raw.ctrl(STOP_TRAJ).rs == (0, 0)
    assert raw.ctrl(CHECK_READY).rs == (2, 5008)                      # job not running, servo still on
    # unknown command: the previous reply again
    r = raw.ctrl(123456, seq=99)
    assert (r.sequence, r.command, r.rs) == (0, CHECK_READY, (2, 5008))
    assert raw.ctrl(STOP_SERVOS).rs == (0, 0) and raw.ctrl(CHECK_READY).rs == (2, 5006)
    assert raw.ctrl(START_SERVOS).rs == (0, 0) and raw.ctrl(CHECK_READY).rs == (2, 5008)
    # short MOTION_CTRL: INVALID / MSGSIZE echoing what arrived
    r = Reply(raw.e, raw.request(CTRL, struct.pack("<3i", 0, 41, CHECK_READY)))
    assert (r.robot_id, r.sequence, r.command, r.rs) == (0, 41, CHECK_READY, (3, 3001))
    # a TOPIC is answered too; DISCONNECT closes without a reply
    raw.send(frame(raw.e, CTRL, ctrl(raw.e, CHECK_READY), comm=TOPIC))
    assert Reply(raw.e, raw.frame()).rs == (2, 5008)
    raw.send(frame(raw.e, CTRL, ctrl(raw.e, DISCONNECT)))
    assert raw.closed_without_data()
    assert [rec["command"] for rec in ctl.received[:3]] == [CHECK_READY, START_TRAJ, CHECK_READY]


def test_not_ready_subcodes_follow_the_documented_order(make):
    ctl = make()
    raw = Raw(ctl.motion_port)
    enable(raw)
    ctl.set_hold(True)
    assert raw.ctrl(CHECK_READY).rs == (2, 5007)
    assert raw.ctrl(START_TRAJ).rs == (5, 5007)                        # refused while HOLD
    ctl.set_hold(False)
    assert raw.ctrl(CHECK_READY).rs == (2, 5008)
    ctl.set_remote(False)
    assert raw.ctrl(START_TRAJ).rs == (5, 5005)
    ctl.set_estop(True)
    assert raw.ctrl(CHECK_READY).rs == (2, 5003)                       # E-stop before not REMOTE
    assert raw.ctrl(START_TRAJ).rs == (5, 5003)
    ctl.raise_alarm(77)
    assert raw.ctrl(CHECK_READY).rs == (2, 5001)                       # alarm first
    ctl.set_estop(False)
    ctl.set_remote(True)
    assert raw.ctrl(START_TRAJ).rs == (0, 0)                           # resets the alarm itself
    assert ctl.status().error_code == 0


# --- 3. start point -------------------------------------------------------------------------

def test_start_point_checks(make):
    initial = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    ctl = make(initial=initial, pulses_per_rad=1e5, max_speed=3.0)
    raw = Raw(ctl.motion_port)
    zero = [0.0] * 6
    assert raw.point(0, 0.0, initial, zero).rs == (5, 5006)            # not ready
    enable(raw)
    off = list(initial)
    off[2] += 31e-5                                                    # 31 pulses
    r = raw.point(0, 0.0, off, zero)
    assert (r.robot_id, r.sequence, r.command, r.rs) == (0, 0, POINT, (3, 3011))
    off[2] = initial[2] + 29e-5                                        # 29 pulses: within
    assert raw.point(0, 0.0, off, zero).rs == (0, 0)
    assert raw.point(0, 0.0, initial, zero).rs == (0, 0)
    assert raw.point(0, 0.0, initial, zero, valid=1 | 2).rs == (3, 3015)     # no VELOCITY bit
    assert raw.point(0, 0.0, initial, zero, valid=2 | 4 | 8).rs == (3, 3015)  # no TIME bit
    assert raw.point(0, 14400.0, initial, zero).rs == (3, 3016)
    r = raw.point(-1, 0.0, initial, zero)
    assert (r.sequence, r.rs) == (-1, (3, 3005))
    r = raw.point(0, 0.0, initial, zero, robot_id=3)
    assert (r.robot_id, r.rs) == (3, (3, 3004))
    fast = [0.0, 0.0, 3.5, 0.0, 0.0, 0.0]
    assert raw.point(0, 0.0, initial, fast).rs == (3, 3013)
    assert raw.point(0, 0.0, initial, [3.0] + zero[1:]).rs == (0, 0)   # at the limit is fine
    assert raw.point(1, 0.5, initial, fast).rs == (3, 3013)            # later points too
    assert ctl.snapshot()[2] is False                                  # nothing moves
    assert np.allclose(ctl.snapshot()[0], initial)


# --- 4. streaming ---------------------------------------------------------------------------

def stream(raw, clock, ctl, times, pos, vel, check=None, first=1, on_tick=None):
    """Send points first.. of a trajectory, re-sending on BUSY after one clock; returns the
    BUSY count. `check(k)` runs after each accepted point, `on_tick()` after each clock."""
    busy = 0
    for k in range(first, len(times)):
        while True:
            before = ctl.queue_count()
            r = raw.point(k, times[k], pos(times[k]), vel(times[k]))
            if r.rs == (1, 0):
                busy += 1
                assert ctl.queue_count() == before         # a BUSY point is not consumed
                clock.advance(1)
                if on_tick:
                    on_tick()
                continue
            assert (r.sequence, r.rs) == (k, (0, 0))
            break
        if check:
            check(k)
    return busy


def test_streaming_busy_cubic_in_motion_and_underruns(make):
    clock = FakeClock()
    ctl = make(queue_size=20, clock=clock, state_period=0.005)
    raw = Raw(ctl.motion_port)
    state = StateReader(ctl.state_port)
    enable(raw)
    assert raw.point(0, 0.0, traj_pos(0.0), traj_vel(0.0)).rs == (0, 0)
    ticks0, at_mid = {}, []

    def robot_on_the_cubic(k):
        ticks0.setdefault("start", clock.ticks)             # the motion starts with point 1
        t = PERIOD * (clock.ticks - ticks0["start"])         # trajectory time reached: one clock each
        assert np.allclose(ctl.snapshot()[0], expected_at(t), atol=1e-6), (k, t)

    def mid_time():
        if clock.ticks - ticks0["start"] == 109:             # t = 0.436 s, between points 3 and 4
            at_mid.append(ctl.snapshot()[0])

    busy = stream(raw, clock, ctl, TIMES, traj_pos, traj_vel, check=robot_on_the_cubic, on_tick=mid_time)
    assert busy > 100                                         # 20 increments of look-ahead only
    seqs = [rec["sequence"] for rec in ctl.received if rec["msg_type"] == POINT]
    assert seqs.count(5) > 1 and ctl.received[-1]["reply"] == (0, 0)
    assert state.status()[4] == 1                             # in_motion
    ends = [f32(f(x)) for f, x in ((traj_pos, 0.375), (traj_pos, 0.5), (traj_vel, 0.375), (traj_vel, 0.5))]
    assert len(at_mid) == 1 and np.allclose(at_mid[0], hermite(0.436, 0.375, 0.5, *ends), atol=1e-6)
    chord = ends[0] + (ends[1] - ends[0]) * (0.436 - 0.375) / 0.125
    assert not np.allclose(at_mid[0], chord, atol=1e-4)       # a cubic, not a straight line
    while ctl.snapshot()[2]:
        clock.advance(1)
    # the last increment lands exactly on the last point, on time
    assert clock.ticks - ticks0["start"] == 500
    final = ctl.snapshot()[0]
    assert np.allclose(final, f32(traj_pos(T_END)), rtol=0, atol=1e-7)
    assert np.all(ctl.snapshot()[1] == 0)
    assert state.status()[4] == 0
    fb = [f for f in state.frames(2) if header("<", f)[1] == FEEDBACK][0]
    assert np.allclose(f32s("<", fb, 16 + 12, 6), final, atol=1e-7)
    assert ctl.underruns == 0
    # back again, but stall in the middle longer than the queue lasts: one underrun
    back = lambda t: traj_pos(t, -AMP, base=f32(traj_pos(T_END)))  # noqa: E731
    back_vel = lambda t: traj_vel(t, -AMP)                          # noqa: E731
    assert raw.point(0, 0.0, back(0.0), back_vel(0.0)).rs == (0, 0)
    clock.advance(100)                                              # idle before point 1: no underrun
    stream(raw, clock, ctl, TIMES[:9], back, back_vel)
    assert ctl.underruns == 0
    clock.advance(200)                                              # > 20 increments + one point
    assert not ctl.snapshot()[2]                                    # stalled
    stream(raw, clock, ctl, TIMES, back, back_vel, first=9)
    assert ctl.underruns == 1
    while ctl.snapshot()[2]:
        clock.advance(1)
    assert np.allclose(ctl.snapshot()[0], f32(back(T_END)), atol=1e-6)
    state.close()


def test_streaming_in_real_time(make):
    ctl = make(queue_size=50, state_period=0.01)
    raw = Raw(ctl.motion_port)
    state = StateReader(ctl.state_port)
    enable(raw)
    times = [0.05 * k for k in range(11)]                          # a 0.5 s move
    pos = lambda t: traj_pos(t, T=0.5)                             # noqa: E731
    vel = lambda t: traj_vel(t, T=0.5)                             # noqa: E731
    assert raw.point(0, 0.0, pos(0.0), vel(0.0)).rs == (0, 0)
    t0 = time.monotonic()
    busy = 0
    for k in range(1, len(times)):
        while (r := raw.point(k, times[k], pos(times[k]), vel(times[k]))).rs == (1, 0):
            busy += 1
            time.sleep(0.002)
        assert r.rs == (0, 0)
    assert busy > 0
    assert state.status()[4] == 1
    assert wait_for(lambda: not ctl.snapshot()[2], 3.0)
    elapsed = time.monotonic() - t0
    assert 0.4 < elapsed < 2.0
    assert np.allclose(ctl.snapshot()[0], f32(pos(0.5)), atol=1e-7)
    assert state.status()[4] == 0
    assert ctl.underruns == 0
    state.close()


# --- 5. STOP_MOTION ---------------------------------------------------------------------------

def start_moving(make, **kw):
    clock = FakeClock()
    ctl = make(queue_size=200, clock=clock, **kw)
    raw = Raw(ctl.motion_port)
    enable(raw)
    assert raw.point(0, 0.0, traj_pos(0.0), traj_vel(0.0)).rs == (0, 0)
    stream(raw, clock, ctl, TIMES[:7], traj_pos, traj_vel)
    clock.advance(60)
    pos, vel, moving = ctl.snapshot()
    assert moving and np.any(vel != 0)
    return ctl, raw, clock, pos


def test_stop_motion_holds_the_commanded_position(make):
    ctl, raw, clock, pos = start_moving(make)
    assert raw.ctrl(CHECK_QUEUE, robot_id=0).result == 0 and raw.ctrl(CHECK_QUEUE).subcode > 0
    assert raw.ctrl(STOP_TRAJ).rs == (2, 0)                           # refused while the queue has data
    clock.advance(1)
    pos = ctl.snapshot()[0]
    r = raw.ctrl(STOP_MOTION, seq=3)
    assert (r.sequence, r.command, r.rs) == (3, STOP_MOTION, (0, 0))
    clock.advance(300)
    held, vel, moving = ctl.snapshot()
    assert np.array_equal(held, pos) and not moving and np.all(vel == 0)
    assert raw.ctrl(CHECK_QUEUE).rs == (0, 0)
    assert raw.ctrl(CHECK_READY).rs == (0, 0)                         # trajectory mode stays on
    assert ctl.status().in_motion == 0
    assert raw.point(0, 0.0, held, [0.0] * 6).rs == (0, 0)            # a new start from there


# --- 6. alarm ---------------------------------------------------------------------------------

def test_alarm_mid_motion(make):
    ctl, raw, clock, pos = start_moving(make, state_period=0.005)
    state = StateReader(ctl.state_port)
    ctl.raise_alarm(4321)
    clock.advance(100)
    held, _, moving = ctl.snapshot()
    assert np.array_equal(held, pos) and not moving
    assert raw.ctrl(CHECK_QUEUE).rs == (0, 0)
    r = raw.point(7, TIMES[7], traj_pos(TIMES[7]), traj_vel(TIMES[7]))
    assert (r.sequence, r.rs) == (7, (5, 5001))
    drives, estop, code, in_error, in_motion, mode, possible = state.status()
    assert (in_error, code, in_motion, possible, drives) == (1, 4321, 0, 0, 0)
    assert raw.ctrl(START_TRAJ).rs == (0, 0)
    assert raw.ctrl(CHECK_READY).rs == (0, 0)
    assert state.status()[2:4] == (0, 0)
    state.close()


# --- 7. message types and connections ----------------------------------------------------------

def test_unknown_and_closing_types_and_one_motion_client(make):
    clock = FakeClock()
    ctl = make(clock=clock)
    raw = Raw(ctl.motion_port)
    e = raw.e
    r = Reply(e, raw.request(JOINT_TRAJ_PT, struct.pack("<i12f", -4, *([0.0] * 12))))
    assert (r.msg_type, r.robot_id, r.sequence, r.command, r.rs) == (REPLY, -1, -1, JOINT_TRAJ_PT, (3, 3003))
    assert len(r.raw) == 76 and r.code == 1
    raw.send(frame(e, FEEDBACK, bytes(132)))
    assert raw.closed_without_data()
    # a second client while idle evicts the first
    first, second = Raw(ctl.motion_port), None
    assert first.request(PING) == frame(e, PING, comm=SERVICE_REPLY, reply_code=1)
    second = Raw(ctl.motion_port)
    assert first.closed_without_data()
    assert second.request(PING) == frame(e, PING, comm=SERVICE_REPLY, reply_code=1)
    # with increments queued (the clock stands still) a newcomer is refused
    enable(second)
    assert second.point(0, 0.0, [0.0] * 6, [0.0] * 6).rs == (0, 0)
    assert second.point(1, 0.5, [0.1] * 6, [0.0] * 6).rs == (0, 0)
    third = Raw(ctl.motion_port)
    assert third.closed_without_data()
    assert second.request(PING)[:16] == frame(e, PING, comm=SERVICE_REPLY, reply_code=1)
    # the state port takes 4 clients; a fifth evicts the oldest when no queue has data
    second.send(frame(e, CTRL, ctrl(e, STOP_MOTION)))
    assert Reply(e, second.frame()).rs == (0, 0)
    readers = [StateReader(ctl.state_port) for _ in range(5)]

    def evicted(reader, within=0.3):
        deadline = time.monotonic() + within
        try:
            while time.monotonic() < deadline:
                reader.raw.frame(timeout=within)
        except ConnectionError:
            return True
        except TimeoutError:
            pass
        return False

    assert evicted(readers[0]) and not any(evicted(r) for r in readers[1:])
    for r in readers:
        r.close()
    # GET_DH_PARAMETERS: the simulator cannot read them: closed without reply
    second.send(frame(e, DH))
    assert second.closed_without_data()
    assert wait_for(lambda: not ctl.snapshot()[2], 2.0)


# --- 8. multi-group ---------------------------------------------------------------------------

def test_full_ex_with_two_groups(make):
    clock = FakeClock()
    e = "<"
    ctl = make(n_groups=2, initial=[[0.0] * 6, [0.5] * 6], clock=clock, state_period=0.005)
    raw = Raw(ctl.motion_port)
    ex = lambda seq, *blocks: Reply(e, raw.request(POINT_EX, point_ex(e, seq, list(blocks))))  # noqa: E731
    zero = [0.0] * 6
    r = ex(0, block(e, 0, 0.0, zero, zero), block(e, 1, 0.0, [0.5] * 6, zero))
    assert r.rs == (5, 5006) and r.robot_id == 1                      # not ready, last group
    enable(raw)
    r = ex(0, block(e, 0, 0.0, zero, zero), block(e, 1, 0.0, [0.5] * 6, zero))
    assert (r.robot_id, r.sequence, r.command, r.rs) == (1, 0, POINT_EX, (0, 0))
    r = ex(1, block(e, 0, 0.5, [0.2] * 6, zero), block(e, 1, 0.5, [0.4] * 6, zero))
    assert (r.robot_id, r.sequence, r.rs) == (1, 1, (0, 0))
    clock.advance(125)                                                # 500 ms: on the grid
    assert np.allclose(ctl.snapshot(0)[0], 0.2, atol=1e-7) and np.allclose(ctl.snapshot(1)[0], 0.4, atol=1e-7)
    assert not ctl.snapshot(0)[2] and not ctl.snapshot(1)[2]
    # per-block pre-checks: nothing applied
    r = ex(2, block(e, 0, 1.0, [0.2] * 6, zero), block(e, 2, 1.0, zero, zero))
    assert (r.robot_id, r.rs) == (2, (3, 3004))
    r = ex(2, block(e, 0, 1.0, [0.2] * 6, zero), block(e, 1, 1.0, [0.4] * 6, zero, valid=1 | 2))
    assert (r.robot_id, r.rs) == (1, (3, 3015))
    assert raw.ctrl(CHECK_QUEUE, robot_id=0).rs == (0, 0)
    # group 1 gets a long segment (250 increments > 200): busy, so the whole next message is BUSY
    r = ex(2, block(e, 0, 0.6, [0.2] * 6, zero), block(e, 1, 1.5, [0.3] * 6, zero))
    assert r.rs == (0, 0)
    q0 = raw.ctrl(CHECK_QUEUE, robot_id=0).subcode
    assert q0 == 25 and raw.ctrl(CHECK_QUEUE, robot_id=1).subcode == 200
    r = ex(3, block(e, 0, 0.7, [0.1] * 6, zero), block(e, 1, 1.6, [0.3] * 6, zero))
    assert (r.robot_id, r.rs) == (1, (1, 0))
    assert raw.ctrl(CHECK_QUEUE, robot_id=0).subcode == q0            # group 0 untouched
    # a failing later block leaves the earlier ones applied; one reply, the failing group
    clock.advance(300)
    r = ex(0, block(e, 0, 0.0, [0.2] * 6, zero), block(e, 1, 0.0, [0.9] * 6, zero))
    assert (r.robot_id, r.rs) == (1, (3, 3011))
    r = ex(-1, block(e, 0, 0.0, [0.2] * 6, zero))
    assert (r.robot_id, r.sequence, r.rs) == (0, -1, (3, 3005))
    state = StateReader(ctl.state_port)
    frames = [state.raw.frame() for _ in range(8)]
    exf = next(f for f in frames if header(e, f)[1] == FEEDBACK_EX)
    assert len(exf) == 548 and i32(e, exf, 16) == 2
    assert np.allclose(f32s(e, exf, 16 + 4 + 12, 6), 0.2, atol=1e-7)
    assert i32(e, exf, 16 + 4 + 132) == 1 and np.allclose(f32s(e, exf, 16 + 4 + 132 + 12, 6), 0.3, atol=1e-7)
    state.close()


# --- 9. I/O -----------------------------------------------------------------------------------

def test_io_port(make):
    ctl = make()
    raw = Raw(ctl.io_port)
    e = raw.e

    def io(msg_type, *words):
        f = raw.request(msg_type, struct.pack(e + f"{len(words)}I", *words))
        length, t, comm, code = header(e, f)
        assert comm == SERVICE_REPLY and length == len(f) - 4
        return t, code, f[16:]

    t, code, p = io(2005, 10010, 1)                                    # general output #1
    assert (t, code, struct.unpack(e + "i", p)) == (2006, 1, (0,))
    t, code, p = io(2003, 10010)
    assert (t, code, struct.unpack(e + "Ii", p)) == (2004, 1, (1, 0))
    t, code, p = io(2007, 1001)                                        # group: bits 10010..10017
    assert (t, code, struct.unpack(e + "Ii", p)) == (2008, 1, (1, 0))
    assert io(2009, 1001, 0xA5)[:2] == (2010, 1)
    assert struct.unpack(e + "Ii", io(2003, 10010 + 2)[2]) == (1, 0)   # bit 2 of 0xA5
    t, code, p = io(2013, 5, 1234)                                     # M5 (1000005)
    assert (t, code, struct.unpack(e + "i", p)) == (2013, 1, (0,))
    assert struct.unpack(e + "Ii", io(2012, 1000005)[2]) == (1234, 0)
    assert struct.unpack(e + "Ii", io(2012, 5)[2]) == (1234, 0)
    # refusals: reply_code 2 with the result code
    assert io(2003, 10018)[1:] == (2, struct.pack(e + "Ii", 0, 1001))  # last digit 8
    assert io(2012, 1001000)[1:] == (2, struct.pack(e + "Ii", 0, 1001))
    assert io(2005, 10, 1)[1:] == (2, struct.pack(e + "i", 1002))      # general input: read only
    assert io(2005, 10011, 2)[1:] == (2, struct.pack(e + "i", 1003))
    assert io(2013, 1000560, 1)[1:] == (2, struct.pack(e + "i", 1002))
    assert io(2013, 6, 65536)[1:] == (2, struct.pack(e + "i", 1003))
    assert io(2009, 1001, 256)[1:] == (2, struct.pack(e + "i", 1003))
    # anything else, or short: type 2002, 60 bytes starting with result 3 and the subcode
    for msg_type, payload, subcode in ((CTRL, ctrl(e, CHECK_READY), 3003), (2003, b"", 3001)):
        f = raw.request(msg_type, payload)
        assert len(f) == 76 and header(e, f)[1] == REPLY
        assert struct.unpack_from(e + "2i", f, 16) == (3, subcode) and f[24:] == bytes(52)
    # the legacy bit requests on the motion port
    motion = Raw(ctl.motion_port)
    f = motion.request(2003, struct.pack(e + "I", 10010))
    assert header(e, f)[1:] == (2004, SERVICE_REPLY, 1) and struct.unpack(e + "Ii", f[16:]) == (1, 0)
    r = Reply(e, motion.request(2012, struct.pack(e + "I", 5)))       # not on the motion port
    assert (r.command, r.rs) == (2012, (3, 3003))


# --- 10. fuzz ---------------------------------------------------------------------------------

KNOWN_TYPES = [PING, 10, JOINT_TRAJ_PT, STATUS, POINT, FEEDBACK, CTRL, REPLY, 2003, 2005, 2007,
               2009, 2012, POINT_EX, FEEDBACK_EX, TOOL, DH]
COMMANDS = [CHECK_READY, CHECK_QUEUE, STOP_MOTION, START_SERVOS, STOP_SERVOS, RESET_ALARM,
            START_TRAJ, STOP_TRAJ, DISCONNECT, 0, 7]
MAX_FRAME = 4096                     # our Connection resets the stream beyond this length

small = st.one_of(st.just(0.0), st.floats(-2.0 ** -12, 2.0 ** -12, width=32))
anyfloat = st.floats(width=32, allow_nan=True, allow_infinity=True)
joints = st.lists(st.one_of(small, small, st.floats(-1, 1, width=32), anyfloat), min_size=10, max_size=10)
int32 = st.integers(-2 ** 31, 2 ** 31 - 1)
valid_fields = st.one_of(st.just(ALL_FIELDS), st.just(15), st.integers(0, 15))


@st.composite
def traj_block(draw):
    return (struct.pack("<2if", draw(st.one_of(st.just(0), st.integers(-1, 4))), draw(valid_fields),
                        draw(st.one_of(st.floats(0, 3, width=32), anyfloat)))
            + struct.pack("<30f", *(draw(joints) + draw(joints) + draw(joints))))


@st.composite
def ctrl_payload(draw):
    command = draw(st.one_of(st.sampled_from(COMMANDS), st.just(START_TRAJ), int32))
    return struct.pack("<3i", draw(st.integers(-1, 4)), draw(st.integers(-5, 5)), command) + bytes(40)


@st.composite
def point_payload(draw):
    b = draw(traj_block())
    return b[:4] + struct.pack("<i", draw(st.integers(-3, 5))) + b[4:]      # robot_id, seq, valid, ...


@st.composite
def ex_payload(draw):
    n = draw(st.integers(-1, 5))
    return struct.pack("<2i", n, draw(st.integers(-2, 3))) + b"".join(
        draw(traj_block()) for _ in range(max(0, min(n, 4))))


PAYLOADS = {CTRL: ctrl_payload(), POINT: point_payload(), POINT_EX: ex_payload(),
            TOOL: st.builds(lambda g, t, q: struct.pack("<3i", g, t, q), st.integers(-1, 4),
                            st.integers(-1, 65), int32),
            2003: st.binary(min_size=4, max_size=8), 2005: st.binary(min_size=8, max_size=8),
            2007: st.binary(min_size=4, max_size=4), 2009: st.binary(min_size=8, max_size=8)}


@st.composite
def payloads(draw, msg_type):
    if msg_type in PAYLOADS and draw(st.integers(0, 4)):
        body = draw(PAYLOADS[msg_type])
    else:
        body = draw(st.one_of(st.binary(max_size=200), *PAYLOADS.values()))
    return body[:draw(st.integers(0, len(body)))] if draw(st.integers(0, 3)) == 0 else body


@st.composite
def fuzz_items(draw):
    if draw(st.integers(0, 14)) == 0:
        return draw(st.binary(min_size=1, max_size=40))               # raw bytes, any framing
    if draw(st.integers(0, 9)) == 0:
        msg_type = draw(int32)
    else:
        msg_type = draw(st.sampled_from(KNOWN_TYPES + [CTRL] * 4 + [POINT] * 6 + [POINT_EX] * 3))
    if draw(st.integers(0, 9)) == 0:
        comm = draw(st.integers(-3, 6))
    else:
        comm = draw(st.sampled_from([TOPIC, REQUEST, REQUEST, REQUEST, SERVICE_REPLY]))
    code = 0 if comm != SERVICE_REPLY else draw(st.sampled_from([1, 2]))
    if draw(st.integers(0, 9)) == 0:
        code = draw(st.integers(-1, 3))
    return frame("<", msg_type, draw(payloads(msg_type)), comm, code)


def framing_after(data):
    """What length-prefix framing makes of the stream `data`: 'reset' (an impossible length),
    or how many bytes are missing to complete the length field or frame it ends in (0: none)."""
    pos = 0
    while len(data) - pos >= 4:
        length = i32("<", data, pos)
        if length < 12 or length > MAX_FRAME:
            return "reset"
        if len(data) - pos < 4 + length:
            return 4 + length - (len(data) - pos)
        pos += 4 + length
    return (4 - (len(data) - pos)) % 4


def answered(data):
    """How many frames of a complete stream must be answered: those with a valid header
    (msg_type != 0, comm_type 1..3, reply_code 0 unless a SERVICE_REPLY, then 1 or 2) that
    are not SERVICE_REPLYs."""
    count, pos = 0, 0
    while pos < len(data):
        length, msg_type, comm, code = struct.unpack_from("<4i", data, pos)
        valid = msg_type != 0 and comm in (TOPIC, REQUEST, SERVICE_REPLY) and (
            code in (1, 2) if comm == SERVICE_REPLY else code == 0)
        count += valid and comm != SERVICE_REPLY
        pos += 4 + length
    return count


class CrashWatch(logging.Handler):
    def __init__(self):
        super().__init__(logging.ERROR)
        self.crashes = []

    def emit(self, record):
        if record.exc_info:
            self.crashes.append(self.format(record))


def test_fuzzed_motion_port_never_crashes_the_server(make):
    ctl = make(servo_on_delay=0.0, queue_size=50)
    watch = CrashWatch()
    logging.getLogger("lfd_robot_control").addHandler(watch)
    client = {"raw": Raw(ctl.motion_port)}
    enable(client["raw"])                               # deeper states: trajectory mode on
    marker = [0x5A000000]

    def probe(raw):
        """PING, then a uniquely numbered CHECK_QUEUE_CNT: the PING reply must come right
        before the marker's reply. The frames received before the marker's reply, or None
        when the connection closed."""
        marker[0] += 1
        got = []
        try:
            raw.send(frame("<", PING) + frame("<", CTRL, ctrl("<", CHECK_QUEUE, seq=marker[0])))
            while True:
                f = raw.frame(timeout=3.0)
                if header("<", f)[1] == REPLY and Reply("<", f).sequence == marker[0]:
                    assert got and got[-1] == struct.pack("<4i", 12, PING, SERVICE_REPLY, 1)
                    return got
                got.append(f)
        except (ConnectionError, OSError) as exc:
            if isinstance(exc, TimeoutError):
                raise
            return None

    def reconnect():
        client["raw"].close()
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            raw = Raw(ctl.motion_port)
            if probe(raw) is not None:
                client["raw"] = raw
                return
            raw.close()
            time.sleep(0.01)
        raise AssertionError("the motion port no longer accepts a client")

    @settings(max_examples=100, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(st.booleans(), st.lists(fuzz_items(), min_size=4, max_size=16))
    def throw(prelude, items):
        raw = client["raw"]
        data = b"".join(items)
        if prelude:                                      # a trajectory started where the robot is
            here = ctl.snapshot()[0]
            data = (frame("<", CTRL, ctrl("<", START_TRAJ))
                    + frame("<", POINT, point("<", 0, 0.0, here, [0.0] * 6)) + data)
        try:
            raw.send(data)
            while (missing := framing_after(data)) not in (0, "reset"):
                raw.send(bytes(missing))             # complete a partial frame with zeros
                data += bytes(missing)
        except OSError:
            missing = "reset"
        got = None if missing == "reset" else probe(raw)
        if got is None:                                  # the server closed it (legitimately or not)
            reconnect()
        else:                                            # still open: every message was answered
            assert len(got) == answered(data) + 1

    throw()
    logging.getLogger("lfd_robot_control").removeHandler(watch)
    assert watch.crashes == []
    assert all(t.is_alive() for t in ctl._threads[:1])                # the accept loop
    assert probe(client["raw"]) == [struct.pack("<4i", 12, PING, SERVICE_REPLY, 1)]


# --- the command line -------------------------------------------------------------------------

def test_main_prints_the_ports_and_stops_on_sigterm():
    import signal
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, "-m", "lfd_robot_control.simulated.motoros", "--motion-port", "0",
                             "--state-port", "0", "--io-port", "0", "--groups", "2", "--joints", "7",
                             "--byte-order", "big", "--initial", "0.5,0,0,0,0,0,0", "--state-period", "0.01"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = proc.stdout.readline().split()
        assert line[0] == "listening" and [w.split("=")[0] for w in line[1:]] == ["motion", "state", "io"]
        ports = {k: int(v) for k, v in (w.split("=") for w in line[1:])}
        raw = Raw(ports["motion"], "big")
        assert raw.request(PING) == frame(">", PING, comm=SERVICE_REPLY, reply_code=1)
        state = StateReader(ports["state"], "big")
        fb = state.raw.frame()
        assert header(">", fb)[1] == FEEDBACK and np.allclose(f32s(">", fb, 16 + 12, 7), [0.5] + [0] * 6)
        assert [header(">", state.raw.frame())[1] for _ in range(3)] == [FEEDBACK, FEEDBACK_EX, STATUS]
        state.close()
        raw.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()

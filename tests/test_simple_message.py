"""simple_message wire format, the simulated controller and the streaming client back-end,
ROS-free, over loopback sockets: frame layouts and sizes, byte order and float width,
malformed and truncated frames on both sides, streaming, stop, pre-emption, reconnects."""
import logging
import socket
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from polling import wait_for

from lfd_robot_control.ros_industrial import message as sm
from lfd_robot_control.ros_industrial.connection import listen
from lfd_robot_control.ros_industrial.streaming import ERROR_CONNECTION_LOST, ERROR_NOT_CONNECTED, SimpleMessageBackend
from lfd_robot_control.server import ControlServer
from lfd_robot_control.simulated.ros_industrial import SimController

REPO = Path(__file__).resolve().parents[1]




# --- wire format --------------------------------------------------------------------------

def test_ping_bytes_as_documented():
    c = sm.Codec()
    req = c.pack_frame(sm.PING, sm.SERVICE_REQUEST)
    assert req.hex() == "0c000000" "01000000" "02000000" "00000000"
    frame = sm.FrameReader(c).feed(req)[0]
    assert c.reply(frame).hex() == "0c000000" "01000000" "03000000" "01000000"


SAMPLES = [
    sm.JointTrajPt(7, [0.125 * i for i in range(10)], 0.5, 0.25),
    sm.JointPosition(3, [-0.375 * i for i in range(10)]),
    sm.Status(1, 0, 42, 0, 1, 2, 1),
    sm.JointFeedback(0, sm.VALID_TIME | sm.VALID_POSITION | sm.VALID_VELOCITY, 1.5,
                     [0.25] * 10, [0.5] * 10, [0.0] * 10),
    sm.JointTrajPtFull(1, 9, sm.VALID_POSITION, 2.0, [1.0] * 10, [0.5] * 10, [0.25] * 10),
]
# float32 frame sizes of the reference table (header 16 bytes incl. the length field)
FRAME_BYTES = {sm.JOINT_TRAJ_PT: 68, sm.JOINT_POSITION: 60, sm.STATUS: 44, sm.JOINT_FEEDBACK: 148,
               sm.JOINT_TRAJ_PT_FULL: 152}
REALS = {sm.JOINT_TRAJ_PT: 12, sm.JOINT_POSITION: 10, sm.STATUS: 0, sm.JOINT_FEEDBACK: 31,
         sm.JOINT_TRAJ_PT_FULL: 31}


@pytest.mark.parametrize("order", ["little", "big"])
@pytest.mark.parametrize("width", [4, 8])
@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_payload_round_trip_sizes_and_byte_order(order, width, msg):
    c = sm.Codec(order, width)
    data = c.pack(msg, sm.TOPIC)
    assert len(data) == FRAME_BYTES[msg.MSG_TYPE] + REALS[msg.MSG_TYPE] * (width - 4)
    e = "<" if order == "little" else ">"
    assert struct.unpack(e + "4i", data[:16]) == (len(data) - 4, msg.MSG_TYPE, sm.TOPIC, 0)
    frames = sm.FrameReader(c).feed(data)
    assert len(frames) == 1 and frames[0].problem() is None
    assert c.decode(frames[0]) == msg                  # the sample values are exact in float32
    # the other byte order reads garbage: the length field is already wrong
    other = sm.Codec("big" if order == "little" else "little", width)
    with pytest.raises(sm.FrameError):
        sm.FrameReader(other).feed(data)


def test_big_endian_is_every_word_swapped():
    msg = sm.JointTrajPt(5, [0.5] * 10, 0.25, 1.0)
    le, be = sm.Codec("little").pack(msg), sm.Codec("big").pack(msg)
    assert all(le[i:i + 4] == be[i:i + 4][::-1] for i in range(0, len(le), 4))
    le8, be8 = sm.Codec("little", 8).encode(msg), sm.Codec("big", 8).encode(msg)
    assert le8[:4] == be8[:4][::-1]
    assert all(le8[i:i + 8] == be8[i:i + 8][::-1] for i in range(4, len(le8), 8))


def test_reader_reassembles_byte_by_byte_and_rejects_impossible_lengths():
    c = sm.Codec()
    stream = b"".join(c.pack(m) for m in SAMPLES)
    r = sm.FrameReader(c)
    frames = []
    for i in range(len(stream)):
        frames += r.feed(stream[i:i + 1])
    assert [c.decode(f) for f in frames] == SAMPLES and r.pending == 0
    r.feed(stream[:30])
    assert r.pending == 30                              # a truncated frame stays pending
    for bad in (struct.pack("<i", 4), struct.pack("<i", -1), struct.pack("<i", 10 ** 6)):
        with pytest.raises(sm.FrameError, match="impossible frame length"):
            sm.FrameReader(c).feed(bad + b"\0" * 12)


def test_header_rules_and_payload_sizes():
    assert sm.Frame(0, sm.TOPIC).problem() == "msg_type 0 (INVALID)"
    assert "comm_type 7" in sm.Frame(sm.PING, 7).problem()
    assert "SERVICE_REPLY with reply_code 0" in sm.Frame(sm.PING, sm.SERVICE_REPLY, 0).problem()
    assert "reply_code 1 on a non-reply" in sm.Frame(sm.PING, sm.TOPIC, 1).problem()
    assert sm.Frame(sm.PING, sm.SERVICE_REPLY, sm.FAILURE).problem() is None
    c = sm.Codec()
    with pytest.raises(sm.SimpleMessageError, match="JOINT_TRAJ_PT payload of 20 bytes; 52 expected"):
        c.decode(sm.Frame(sm.JOINT_TRAJ_PT, sm.TOPIC, 0, b"\0" * 20))
    with pytest.raises(sm.SimpleMessageError, match="unsupported msg_type 999"):
        c.decode(sm.Frame(999, sm.TOPIC, 0, b""))
    with pytest.raises(sm.SimpleMessageError, match="at most 10"):
        c.encode(sm.JointPosition(0, [0.0] * 11))
    assert c.payload_size(sm.JOINT_TRAJ_PT) == 52 and sm.Codec(float_width=8).payload_size(sm.JOINT_TRAJ_PT) == 100
    with pytest.raises(ValueError):
        sm.Codec("middle")
    with pytest.raises(ValueError):
        sm.Codec(float_width=2)


# --- the simulated controller, talked to with raw sockets -----------------------------------

@pytest.fixture
def controller():
    started = []

    def start(**kw):
        kw.setdefault("rate", 200.0)
        ctl = SimController(kw.pop("n_joints", 6), motion_port=kw.pop("motion_port", 0),
                            state_port=kw.pop("state_port", 0), **kw).start()
        started.append(ctl)
        return ctl

    yield start
    for ctl in started:
        ctl.close()


class Raw:
    """A raw simple_message peer for fault injection."""

    def __init__(self, port, codec=None):
        self.codec = codec or sm.Codec()
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.reader = sm.FrameReader(self.codec)

    def send(self, data):
        self.sock.sendall(data)

    def frames(self, want=1, timeout=2.0, msg_type=None):
        got = []
        deadline = time.monotonic() + timeout
        while len(got) < want and time.monotonic() < deadline:
            self.sock.settimeout(max(0.01, deadline - time.monotonic()))
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                break
            if not data:
                raise ConnectionError("closed")
            got += [f for f in self.reader.feed(data) if msg_type is None or f.msg_type == msg_type]
        return got

    def closed(self, timeout=2.0):
        self.sock.settimeout(timeout)
        try:
            while True:
                if not self.sock.recv(65536):
                    return True
        except (ConnectionResetError, BrokenPipeError):
            return True
        except socket.timeout:
            return False

    def close(self):
        self.sock.close()


def test_controller_survives_malformed_frames_and_resets_on_a_corrupt_length(controller, caplog):
    caplog.set_level(logging.WARNING, logger="lfd_robot_control")
    ctl = controller()
    c = sm.Codec()
    raw = Raw(ctl.motion_port)
    ping = c.pack_frame(sm.PING, sm.SERVICE_REQUEST)
    raw.send(c.pack_frame(0, sm.TOPIC))                                   # msg_type INVALID
    raw.send(c.pack_frame(sm.PING, 9))                                    # bad comm_type
    raw.send(c.pack_frame(sm.JOINT_TRAJ_PT, sm.SERVICE_REQUEST, 0, b"\x01" * 20))   # short payload
    raw.send(c.pack_frame(4242, sm.SERVICE_REQUEST))                      # no handler
    raw.send(ping)
    replies = raw.frames(3)
    assert [(f.msg_type, f.comm_type, f.reply_code) for f in replies] == [
        (sm.JOINT_TRAJ_PT, sm.SERVICE_REPLY, sm.FAILURE), (4242, sm.SERVICE_REPLY, sm.FAILURE),
        (sm.PING, sm.SERVICE_REPLY, sm.SUCCESS)]
    text = caplog.text
    assert "msg_type 0 (INVALID)" in text and "comm_type 9" in text
    assert "payload of 20 bytes; 52 expected" in text and "no handler for 4242" in text
    assert not ctl.received                                               # nothing was executed
    # a corrupt length: the controller resets that connection, a new one works
    raw.send(struct.pack("<i", 100000) + b"\0" * 12)
    assert raw.closed()
    assert "impossible frame length 100000" in caplog.text
    raw2 = Raw(ctl.motion_port)
    raw2.send(ping)
    assert raw2.frames(1)[0].reply_code == sm.SUCCESS
    # a frame cut off by the peer closing: logged as truncated
    raw2.send(c.pack(sm.JointTrajPt(0, [0.0] * 6, 0.1, 0.1), sm.SERVICE_REQUEST)[:30])
    raw2.close()
    assert wait_for(lambda: "truncated frame dropped" in caplog.text, 2.0)
    raw.close()


def test_controller_streaming_flow_control_and_stop(controller):
    ctl = controller(buffer_size=2)
    c = sm.Codec()
    raw = Raw(ctl.motion_port)
    for i in range(2):      # two points fit the buffer: answered at once
        raw.send(c.pack(sm.JointTrajPt(i, [0.1 * (i + 1)] * 6, 0.5, 0.5), sm.SERVICE_REQUEST))
    assert [c.decode(f).sequence for f in raw.frames(2, timeout=0.3)] == [0, 1]
    raw.send(c.pack(sm.JointTrajPt(2, [0.3] * 6, 0.5, 0.5), sm.SERVICE_REQUEST))
    assert raw.frames(1, timeout=0.2) == []          # held back: the buffer is full
    f = raw.frames(1, timeout=1.0)[0]               # ... until point 0 is done (0.5 s)
    assert c.decode(f).sequence == 2 and f.reply_code == sm.SUCCESS
    raw.send(c.pack(sm.JointTrajPt(3, [0.4] * 6, 0.5, 0.5), sm.SERVICE_REQUEST))
    raw.send(c.pack(sm.JointTrajPt(sm.STOP_TRAJECTORY), sm.SERVICE_REQUEST))
    replies = raw.frames(2)
    assert [(c.decode(f).sequence, f.reply_code) for f in replies] == [(3, sm.FAILURE), (-4, sm.SUCCESS)]
    pos, _, moving = ctl.motion.snapshot()
    assert not moving
    time.sleep(0.1)
    assert np.array_equal(ctl.motion.snapshot()[0], pos)
    assert [r["sequence"] for r in ctl.received] == [0, 1, 2, 3, -4]
    # the state port: JOINT_POSITION and STATUS as TOPIC at the rate; PING answered
    st = Raw(ctl.state_port)
    frames = st.frames(6, timeout=1.0)
    assert {f.msg_type for f in frames} == {sm.JOINT_POSITION, sm.STATUS}
    assert all(f.comm_type == sm.TOPIC for f in frames)
    jp = c.decode([f for f in frames if f.msg_type == sm.JOINT_POSITION][-1])
    assert np.allclose(jp.joints[:6], pos, atol=1e-6) and jp.joints[6:] == [0.0] * 4
    status = c.decode([f for f in frames if f.msg_type == sm.STATUS][-1])
    assert (status.in_motion, status.motion_possible, status.mode) == (0, 1, sm.MODE_AUTO)
    st.send(c.pack_frame(sm.PING, sm.SERVICE_REQUEST))
    assert st.frames(1, msg_type=sm.PING)[0].reply_code == sm.SUCCESS
    raw.close()
    st.close()


# --- the client back-end against the simulated controller ----------------------------------

@pytest.fixture(scope="module")
def joints(gp8_joints):
    return gp8_joints


@pytest.fixture
def client():
    started = []

    def start(joints, ctl_or_ports, **kw):
        ports = (ctl_or_ports.motion_port, ctl_or_ports.state_port) if hasattr(ctl_or_ports, "motion_port") \
            else ctl_or_ports
        kw.setdefault("backoff_initial", 0.05)
        kw.setdefault("backoff_max", 0.4)
        b = SimpleMessageBackend(joints, motion_port=ports[0], state_port=ports[1], **kw)
        started.append(b)
        return b

    yield start
    for b in started:
        b.close()


def ramp(joints, start, delta, seconds, n, fingers=None):
    """n points from `start` (JointSet order) moving every arm joint by delta over seconds."""
    t = np.linspace(0.0, seconds, n)
    pos = np.repeat(np.asarray(start, float)[None, :], n, axis=0)
    pos[:, :6] += np.outer(t / seconds, np.full(6, delta))
    if fingers is not None:
        pos[:, 6] = np.linspace(start[6], fingers, n)
        pos[:, 7] = -pos[:, 6]
    return t, pos


def run(server, joints, t, pos, names=None):
    names = names or joints.names
    idx = joints.index(names)
    return server.execute(names, [list(p[idx]) for p in pos], [[] for _ in t], list(t))


@pytest.mark.parametrize("order,width", [("little", 4), ("big", 8)])
def test_streams_a_trajectory_to_its_last_point(controller, client, joints, order, width):
    ctl = controller(byte_order=order, float_width=width, buffer_size=4, feedback=True)
    b = client(joints, ctl, byte_order=order, float_width=width)
    server = ControlServer(joints, b)
    assert wait_for(lambda: b.ready()[0])
    s0 = b.state()
    assert s0.known and s0.status.in_error == 0 and s0.status.motion_possible == 1
    t, pos = ramp(joints, s0.positions, 0.2, 0.6, 13, fingers=0.009)
    names = list(reversed(joints.names))                      # any order is fine
    res = run(server, joints, t, pos, names)
    assert res.ok, res.message
    assert b.busy()
    assert wait_for(lambda: b.state().status.in_motion == 1, 1.0)   # as the controller reports it
    assert wait_for(lambda: not b.busy(), 3.0)
    end = b.state()
    tol = 1e-6 if width == 4 else 1e-12
    assert np.allclose(end.positions, pos[-1], atol=tol)      # fingers: at their commanded value
    assert end.velocities is not None and np.allclose(end.velocities, 0.0)   # from JOINT_FEEDBACK
    recs = [r for r in ctl.received]
    assert [r["sequence"] for r in recs] == list(range(13))
    assert all(r["comm_type"] == sm.SERVICE_REQUEST for r in recs)
    assert np.allclose([r["duration"] for r in recs[1:]], np.diff(t), atol=1e-6)
    assert recs[0]["duration"] == 0.0                          # already there
    assert np.allclose([r["joints"] for r in recs], pos[:, :6], atol=tol)
    assert b.points_sent == 13


def test_stop_and_preemption_never_resend_or_reorder(controller, client, joints):
    ctl = controller(buffer_size=3)
    b = client(joints, ctl)
    server = ControlServer(joints, b)
    assert wait_for(lambda: b.ready()[0])
    s0 = b.state().positions
    t, pos = ramp(joints, s0, 0.5, 2.0, 41)
    assert run(server, joints, t, pos).ok
    time.sleep(0.4)
    res = server.stop()
    assert res.ok
    time.sleep(0.1)                                         # a state sampled before the STOP may trail it
    held = b.state().positions
    time.sleep(0.15)
    assert np.array_equal(b.state().positions, held) and not b.busy()
    assert 0.05 < held[0] - s0[0] < 0.2
    seqs = [r["sequence"] for r in ctl.received]
    assert seqs[-1] == sm.STOP_TRAJECTORY and seqs[:-1] == list(range(len(seqs) - 1))
    # a new trajectory while one runs: STOP, then the new one from sequence 0
    t, pos = ramp(joints, held, 0.3, 1.0, 21)
    assert run(server, joints, t, pos).ok
    time.sleep(0.3)
    now = b.state().positions
    t2, pos2 = ramp(joints, now, -0.2, 0.5, 11)
    res = run(server, joints, t2, pos2)
    assert res.ok and res.preempted, res.message
    assert wait_for(lambda: not b.busy(), 3.0)
    assert np.allclose(b.state().positions[:6], pos2[-1][:6], atol=1e-5)
    seqs = [r["sequence"] for r in ctl.received]
    runs, cur = [], []
    for s in seqs:
        if s == sm.STOP_TRAJECTORY:
            runs.append(cur)
            cur = []
        else:
            cur.append(s)
    runs.append(cur)
    assert len(runs) == 3 and runs[2] == list(range(11))
    for r in runs:
        assert r == list(range(len(r)))                    # in order, none twice
    assert np.allclose([x["joints"] for x in ctl.received[-11:]], pos2[:, :6], atol=1e-5)


def test_reconnects_with_backoff_and_sends_no_stale_points(controller, client, joints, caplog):
    caplog.set_level(logging.INFO, logger="lfd_robot_control")
    ctl = controller(buffer_size=2)
    ports = (ctl.motion_port, ctl.state_port)
    b = client(joints, ctl)
    server = ControlServer(joints, b)
    assert wait_for(lambda: b.ready()[0])
    t, pos = ramp(joints, b.state().positions, 0.4, 2.0, 41)
    assert run(server, joints, t, pos).ok
    # under way: the controller has points of it (a fixed wait was not enough at load 6 with
    # 4 test workers: the stream had not started, so the drop cut no trajectory)
    assert wait_for(lambda: b.busy() and len(ctl.received) >= 3, 5.0)
    ctl.close()                                               # the controller goes away
    assert wait_for(lambda: b.fault() is not None and b.fault()[0] == ERROR_NOT_CONNECTED, 1.0)
    st = b.state().status
    assert (st.in_error, st.motion_possible) == (-1, -1) and not b.ready()[0]     # the controller's: unknown
    res = run(server, joints, t, pos)
    assert not res.ok and "not connected" in res.message
    assert not server.stop().ok
    sent_before = b.points_sent
    assert sent_before < 41
    time.sleep(0.5)                                            # back-off keeps trying meanwhile
    ctl2 = controller(motion_port=ports[0], state_port=ports[1], buffer_size=2)
    assert wait_for(lambda: b.ready()[0], 3.0)
    time.sleep(0.3)
    assert ctl2.received == [] and b.points_sent == sent_before      # nothing stale
    # the cut trajectory stays visible until the next accepted one
    assert b.fault()[0] == ERROR_CONNECTION_LOST and b.state().status.in_error == 0
    assert "motion connection dropped" in b.fault()[1]
    assert "trajectory aborted" in caplog.text and "rest is discarded" in caplog.text
    t, pos = ramp(joints, b.state().positions, 0.1, 0.3, 7)
    assert run(server, joints, t, pos).ok
    assert b.state().status.in_error == 0 and b.fault() is None
    assert wait_for(lambda: not b.busy(), 3.0)
    assert [r["sequence"] for r in ctl2.received] == list(range(7))
    assert b.connects["motion"] == 2 and b.connects["state"] == 2


class FakeStatePort:
    """A state port that sends what the test wants (fault injection on the client side)."""

    def __init__(self):
        self.lsock = listen("127.0.0.1", 0)
        self.port = self.lsock.getsockname()[1]
        self.conns = []
        self.accepted = threading.Event()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                s, _ = self.lsock.accept()
            except OSError:
                return
            self.conns.append(s)
            self.accepted.set()

    def send(self, data):
        self.conns[-1].sendall(data)

    def close(self):
        self.lsock.close()
        for s in self.conns:
            s.close()


def test_client_drops_malformed_state_frames_and_resets_on_corrupt_stream(controller, client, joints, caplog):
    caplog.set_level(logging.WARNING, logger="lfd_robot_control")
    ctl = controller()
    fake = FakeStatePort()
    try:
        b = client(joints, (ctl.motion_port, fake.port))
        assert fake.accepted.wait(2.0)
        c = sm.Codec()
        good = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
        fake.send(c.pack_frame(sm.JOINT_POSITION, sm.TOPIC, 0, b"\0" * 20))       # short payload
        fake.send(c.pack_frame(sm.STATUS, sm.SERVICE_REPLY, 0, b""))             # bad reply code
        fake.send(c.pack(sm.JointPosition(0, [float("nan")] * 6)))
        fake.send(c.pack(sm.JointPosition(0, good)) + c.pack(sm.Status(1, 0, 0, 0, 0, 2, 1)))
        assert wait_for(lambda: b.ready()[0], 2.0)
        assert np.allclose(b.state().positions[:6], good, atol=1e-6)
        assert "payload of 20 bytes; 44 expected" in caplog.text
        assert "SERVICE_REPLY with reply_code 0" in caplog.text and "non-finite" in caplog.text
        fake.send(c.pack_frame(sm.PING, sm.SERVICE_REQUEST))                     # answered
        fake.conns[-1].settimeout(1.0)
        reply = sm.FrameReader(c).feed(fake.conns[-1].recv(100))[0]
        assert (reply.msg_type, reply.comm_type, reply.reply_code) == (sm.PING, sm.SERVICE_REPLY, sm.SUCCESS)
        fake.accepted.clear()
        fake.send(struct.pack("<i", -7) + b"garbage!!!!!")                      # corrupt length
        assert wait_for(lambda: b.fault() is not None and b.fault()[0] == ERROR_NOT_CONNECTED, 1.0)
        assert fake.accepted.wait(2.0) and len(fake.conns) == 2                  # reconnected
        assert "impossible frame length -7" in caplog.text
        fake.send(c.pack(sm.JointPosition(0, good)) + c.pack(sm.Status(1, 0, 0, 0, 0, 2, 1)))
        assert wait_for(lambda: b.ready()[0], 2.0)
        fake.accepted.clear()
        fake.send(c.pack(sm.JointPosition(0, good))[:30])                        # truncated, then EOF
        fake.conns[-1].close()
        assert wait_for(lambda: "truncated frame dropped" in caplog.text, 2.0)
        assert fake.accepted.wait(2.0)
    finally:
        fake.close()

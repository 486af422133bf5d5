"""A hostile controller (Hypothesis): the MotoROS back-end against a fake motion port that
answers every request from a generated script (any result and subcode, header-only and
foreign frames, silence), and the back-ends' state connections fed generated frames. The
client must never crash, never send a point after a refusal, latch every refusal, and keep
reporting finite positions."""
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from polling import wait_for

from lfd_robot_control.motoros import message as mm
from lfd_robot_control.motoros.client import MotomanBackend
from lfd_robot_control.ros_industrial import message as sm
from lfd_robot_control.ros_industrial.connection import Connection, ConnectionClosed, listen
from lfd_robot_control.server import ControlServer

REPO = Path(__file__).resolve().parents[1]


class FakeMotoROS:
    """Motion and state ports; each motion request is answered by the next script entry."""

    def __init__(self):
        self.codec = mm.MotoCodec()
        self.script = []
        self.requests = []                  # (msg_type, command or sequence, entry used)
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.listeners = [listen("127.0.0.1", 0), listen("127.0.0.1", 0)]
        self.ports = [s.getsockname()[1] for s in self.listeners]
        for target, sock in zip((self._motion, self._state), self.listeners):
            threading.Thread(target=self._accept, args=(sock, target), daemon=True).start()

    def _accept(self, lsock, target):
        while not self.stop.is_set():
            try:
                s, _ = lsock.accept()
            except OSError:
                return
            threading.Thread(target=target, args=(Connection(s, self.codec, "fake"),), daemon=True).start()

    def _state(self, conn):
        c = self.codec
        try:
            while not self.stop.is_set():
                conn.send(c.pack(sm.JointFeedback(0, sm.VALID_POSITION, 0.0, [0.0] * 10))
                          + c.pack(sm.Status(1, 0, 0, 0, 0, 2, 1)))
                time.sleep(0.01)
        except ConnectionClosed:
            pass

    def _motion(self, conn):
        c = self.codec
        try:
            while not self.stop.is_set():
                for f in conn.poll(0.05):
                    msg = c.decode(f) if f.msg_type in (mm.MOTO_MOTION_CTRL, sm.JOINT_TRAJ_PT_FULL) else None
                    with self.lock:
                        entry = self.script.pop(0) if self.script else ("reply", 0, 0)
                        key = getattr(msg, "command", None) if f.msg_type == mm.MOTO_MOTION_CTRL else \
                            getattr(msg, "sequence", None)
                        self.requests.append((f.msg_type, key, entry))
                    self._answer(conn, f, msg, entry)
        except ConnectionClosed:
            pass

    def _answer(self, conn, frame, msg, entry):
        c = self.codec
        kind = entry[0]
        if kind == "reply":
            seq = getattr(msg, "sequence", 0) or 0
            cmd = getattr(msg, "command", frame.msg_type) if frame.msg_type == mm.MOTO_MOTION_CTRL else frame.msg_type
            conn.send(c.pack(mm.MotionReply(0, seq, cmd, entry[1], entry[2]), sm.SERVICE_REPLY, sm.SUCCESS))
        elif kind == "header_only":
            conn.send(c.pack_frame(mm.MOTO_MOTION_REPLY, sm.SERVICE_REPLY, sm.SUCCESS))
        elif kind == "foreign":
            conn.send(c.pack_frame(entry[1], sm.SERVICE_REPLY, sm.SUCCESS, entry[2]))
        # "silence": nothing

    def set_script(self, script):
        with self.lock:
            self.script = list(script)
            self.requests = []

    def close(self):
        self.stop.set()
        for s in self.listeners:
            s.close()


@pytest.fixture(scope="module")
def joints(gp8_joints):
    return gp8_joints


@pytest.fixture(scope="module")
def fake_cell(joints):
    fake = FakeMotoROS()
    b = MotomanBackend(joints, motion_port=fake.ports[0], state_port=fake.ports[1], reply_timeout=0.15,
                       busy_margin=0.1, busy_retry=0.001, backoff_initial=0.02, backoff_max=0.1)
    assert wait_for(lambda: b.ready()[0], 5.0)
    yield fake, b, ControlServer(joints, b)
    b.close()
    fake.close()


OK, BUSY = st.just(("reply", 0, 0)), st.just(("reply", 1, 0))
ENTRY = st.one_of(                      # mostly SUCCESS, so that refusals come mid-stream too
    OK, OK, OK, OK, OK, BUSY,
    st.tuples(st.just("reply"), st.sampled_from([2, 3, 4, 5, 6, 7, -1]),
              st.sampled_from([0, 3001, 3003, 3011, 3013, 5001, 5006, 99999])),
    st.just(("header_only",)),
    st.tuples(st.just("foreign"), st.sampled_from([1, 10, 13, 15, 2001, 2017, 4242]),
              st.binary(max_size=80)),
    st.just(("silence",)))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(script=st.lists(ENTRY, max_size=12))
def test_motoros_client_against_any_replies(fake_cell, joints, script):
    fake, b, server = fake_cell
    assert wait_for(lambda: b.ready()[0], 3.0), b.ready()
    server.stop()
    wait_for(lambda: not b.busy(), 1.0)
    fake.set_script(script)
    n = 6
    t = np.linspace(0.0, 0.05, n)
    pos = np.zeros((n, len(joints.names)))
    pos[:, 0] = np.linspace(0.0, 0.001, n)
    res = server.execute(joints.names, [list(p) for p in pos], [[] for _ in t], list(t))
    assert wait_for(lambda: not b.busy() or b.fault() is not None, 3.0)
    assert all(th.is_alive() for th in b._threads)
    with fake.lock:
        reqs = list(fake.requests)
    points = [(k, e) for typ, k, e in reqs if typ == sm.JOINT_TRAJ_PT_FULL]
    # after an answer that is neither SUCCESS nor BUSY, no further point goes out
    for i, (seq, entry) in enumerate(points):
        ok = entry[0] == "reply" and entry[1] in (0, 1)
        if not ok:
            assert not points[i + 1:], (script, reqs)
            assert b.fault() is not None or not res.ok
            break
    else:
        if res.ok and points:
            # every point accepted in order, BUSY ones re-sent
            accepted = [seq for seq, e in points if e[1] == 0]
            assert accepted == list(range(len(accepted)))
    assert np.all(np.isfinite(b.state().positions))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames=st.lists(st.tuples(st.sampled_from([sm.STATUS, sm.JOINT_FEEDBACK, mm.JOINT_FEEDBACK_EX, 10, 4242]),
                                 st.sampled_from([sm.TOPIC, sm.SERVICE_REQUEST]),
                                 st.binary(max_size=560)), max_size=6),
       values=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=10, max_size=10))
def test_state_connection_survives_any_frames(joints, frames, values):
    """Generated frames, and well-formed feedback full of NaN/inf, on a MotoROS state port."""
    lsock = listen("127.0.0.1", 0)
    c = mm.MotoCodec()
    b = MotomanBackend(joints, motion_port=1, state_port=lsock.getsockname()[1], backoff_initial=0.02,
                       backoff_max=0.05)
    try:
        lsock.settimeout(3.0)
        s, _ = lsock.accept()
        data = b"".join(c.pack_frame(t, comm, 0, payload) for t, comm, payload in frames)
        data += c.pack(sm.JointFeedback(0, sm.VALID_POSITION | sm.VALID_VELOCITY, 0.0, values, values))
        data += c.pack(sm.JointFeedback(0, sm.VALID_POSITION, 0.0, [0.25] * 10))
        s.sendall(data)
        assert wait_for(lambda: b.state().known, 2.0)
        assert np.all(np.isfinite(b.state().positions))
        assert all(th.is_alive() for th in b._threads)
        s.close()
    finally:
        b.close()
        lsock.close()


def test_hostile_state_frame_sizes_are_refused_not_trusted():
    c = mm.MotoCodec("big")
    with pytest.raises(sm.SimpleMessageError, match="num_groups 9"):
        c.decode(sm.Frame(mm.JOINT_FEEDBACK_EX, sm.TOPIC, 0, struct.pack(">i", 9) + b"\0" * 528))
    with pytest.raises(sm.SimpleMessageError, match="payload of 20 bytes"):
        c.decode(sm.Frame(mm.MOTO_MOTION_REPLY, sm.SERVICE_REPLY, 1, b"\0" * 20))

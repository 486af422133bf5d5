"""A simulated robot controller that speaks simple_message, as a ROS-Industrial robot
does: the motion port (default 11000) takes JOINT_TRAJ_PT points (streamed as
SERVICE_REQUEST, or downloaded as TOPIC), the state port (default 11002) sends
JOINT_POSITION and STATUS (and JOINT_FEEDBACK with --feedback) as TOPIC at a fixed rate.

Behaviour (what a real controller does, simplified):
- every point is a move from the previous point (or from the current position when idle)
  to its joints in its `duration` s, linear in joint space; when duration <= 0 the time
  follows from `velocity` (fraction of --max-speed rad/s), instantly when that is 0 too;
- at most --buffer points are queued (executing one included); the reply to a streamed
  point is held back until it fits, which is the flow control of streaming;
- STOP_TRAJECTORY (-4) halts at once and clears the queue (a held point is answered
  FAILURE first); the motion client going away stops the robot too;
- downloads: TOPIC points from START_TRAJECTORY_DOWNLOAD (-1) to END_TRAJECTORY (-3) are
  buffered and run once the END arrives (TOPIC points outside such a download run at once);
- --header-only: replies carry no payload (as the ABB RAPID server's), which clients must
  take as the reply all the same;
- PING requests are answered on both ports, other requests of unknown types get FAILURE;
  malformed frames are logged and dropped, a corrupt length resets that connection.
- every JOINT_TRAJ_PT received is recorded (`received`, and as JSON lines in --record).

Run: python -m lfd_robot_control.simulated.ros_industrial [--motion-port 11000] [--state-port 11002] ...
(binds 127.0.0.1 unless --host says otherwise).
"""
import argparse
import collections
import logging
import math
import select
import sys
import threading
import time

import numpy as np

from ..ros_industrial import message as sm
from ..ros_industrial.connection import Connection, ConnectionClosed
from .base import SimServer, float_list

log = logging.getLogger("lfd_robot_control.simulated.ros_industrial")


class MotionQueue:
    """The controller's joint motion as a function of time (evaluated lazily)."""

    def __init__(self, initial, max_speed=1.0, clock=time.monotonic):
        self.clock = clock
        self.max_speed = max_speed
        self.pos = np.array(initial, dtype=float)
        self.vel = np.zeros_like(self.pos)
        self.queue = collections.deque()        # (target, duration)
        self.seg = None                          # (start_pos, target, t0, duration)
        self.lock = threading.RLock()

    def _duration(self, start, target, pt):
        if pt.duration > 0:
            return float(pt.duration)
        if pt.velocity > 0 and self.max_speed > 0:
            return float(np.max(np.abs(target - start))) / (min(pt.velocity, 1.0) * self.max_speed)
        return 0.0

    def _begin(self, t0):
        target, pt = self.queue.popleft()
        self.seg = (self.pos.copy(), target, t0, self._duration(self.pos, target, pt))

    def advance(self, now=None):
        now = self.clock() if now is None else now
        with self.lock:
            while self.seg is not None:
                start, target, t0, dur = self.seg
                if now < t0 + dur:
                    s = (now - t0) / dur
                    self.pos = start + s * (target - start)
                    self.vel = (target - start) / dur
                    return
                self.pos, self.vel = target.copy(), np.zeros_like(target)
                self.seg = None
                if self.queue:
                    self._begin(t0 + dur)       # continuous timing, no drift
            self.vel = np.zeros_like(self.pos)

    def push(self, pt, n):
        with self.lock:
            now = self.clock()
            self.advance(now)
            self.queue.append((np.array(pt.joints[:n], dtype=float), pt))
            if self.seg is None:
                self._begin(now)
            self.advance(now)

    def stop(self):
        with self.lock:
            self.advance()
            self.queue.clear()
            self.seg = None
            self.vel = np.zeros_like(self.pos)

    def count(self):
        with self.lock:
            self.advance()
            return len(self.queue) + (self.seg is not None)

    def moving(self):
        return self.count() > 0

    def snapshot(self):
        with self.lock:
            self.advance()
            return self.pos.copy(), self.vel.copy(), self.seg is not None


class SimController(SimServer):
    def __init__(self, n_joints=6, host="127.0.0.1", motion_port=11000,
                 state_port=11002, byte_order="little", float_width=4, rate=100.0, feedback=False,
                 buffer_size=16, initial=None, max_speed=1.0, record=None, logger=None,
                 header_only=False):
        if not 1 <= n_joints <= sm.MAX_JOINTS:
            raise ValueError(f"n_joints must be 1..{sm.MAX_JOINTS}")
        super().__init__(host, {"motion": motion_port, "state": state_port})
        self.n = n_joints
        self.codec = sm.Codec(byte_order, float_width)
        self.rate = float(rate)
        self.feedback = feedback
        self.buffer_size = max(1, int(buffer_size))
        self.log = logger or log
        init = np.zeros(n_joints) if initial is None else np.asarray(initial, dtype=float)
        if len(init) != n_joints:
            raise ValueError(f"{len(init)} initial positions for {n_joints} joints")
        self.motion = MotionQueue(init, max_speed)
        self.received = []                      # dicts, one per JOINT_TRAJ_PT
        self.record_to(record)
        self._motion_conn = None
        self._motion_lock = threading.Lock()
        self._conn_count = 0
        self.status_override = {}               # tests: e.g. {"e_stopped": 1}
        self.header_only = bool(header_only)
        self.refuse = set()                     # tests: streamed sequences answered FAILURE
        self.hold_replies = False               # tests: streamed points never answered
        self.download = None                    # points of a download in progress

    # life cycle ---------------------------------------------------------------------------
    def start(self):
        self._listen()
        for kind in ("motion", "state"):
            self._spawn(self._accept_loop, kind)
        self.log.info("simulated simple_message controller on %s: motion %d, state %d (%s)",
                      self.host, self.ports["motion"], self.ports["state"], self.codec)
        return self

    def _open_connections(self):
        with self._motion_lock:
            return [] if self._motion_conn is None else [self._motion_conn]

    # accepting ----------------------------------------------------------------------------
    def _accept_loop(self, kind):
        lsock = self._listeners[kind]
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select([lsock], [], [], 0.2)
                if not readable:
                    continue
                sock, addr = lsock.accept()
            except OSError:
                if self._stop.is_set():
                    return
                continue
            self._conn_count += 1
            conn = Connection(sock, self.codec, f"controller {kind} port, client {addr[0]}:{addr[1]}",
                              self.log)
            self.log.info("%s: connected", conn.name)
            if kind == "motion":
                with self._motion_lock:
                    old, self._motion_conn = self._motion_conn, conn
                if old is not None:
                    self.log.warning("%s: a new motion client replaces the old one", conn.name)
                    old.close()
                self._spawn(self._motion_loop, conn, self._conn_count)
            else:
                self._spawn(self._state_loop, conn)

    # motion port ----------------------------------------------------------------------------
    def _record(self, pt, comm_type, conn_id):
        rec = {"t": time.time(), "conn": conn_id, "comm_type": comm_type, "sequence": pt.sequence,
               "joints": [float(v) for v in pt.joints[:self.n]], "velocity": pt.velocity,
               "duration": pt.duration}
        self.received.append(rec)
        self.write_record(rec)

    def _ok(self, frame, code=sm.SUCCESS):
        return self.codec.reply(frame, code, b"" if self.header_only else None)

    def _topic_point(self, pt):
        """A TOPIC point: part of a download (run at its END), or run at once."""
        if pt.sequence == sm.START_TRAJECTORY_DOWNLOAD:
            self.download = [pt]
        elif self.download is not None:
            self.download.append(pt)
            if pt.sequence == sm.END_TRAJECTORY:
                points, self.download = self.download, None
                for q in points:
                    self.motion.push(q, self.n)
        else:
            self.motion.push(pt, self.n)

    def _motion_loop(self, conn, conn_id):
        held = collections.deque()              # streamed points waiting for buffer room
        try:
            while not self._stop.is_set():
                while held and self.motion.count() < self.buffer_size:
                    frame, pt = held.popleft()
                    self.motion.push(pt, self.n)
                    conn.send(self._ok(frame))
                for frame in conn.poll(0.002 if held else 0.05):
                    self._motion_frame(conn, conn_id, frame, held)
        except ConnectionClosed as exc:
            if not self._stop.is_set():
                self.log.info("%s", exc)
        finally:
            conn.close()
            with self._motion_lock:
                current = self._motion_conn is conn
                if current:
                    self._motion_conn = None
            if current:
                self.motion.stop()              # no streaming client: the robot stops

    def _motion_frame(self, conn, conn_id, frame, held):
        request = frame.comm_type == sm.SERVICE_REQUEST
        if frame.msg_type == sm.PING:
            if request:
                conn.send(self.codec.reply(frame, sm.SUCCESS, b""))
            return
        if frame.msg_type != sm.JOINT_TRAJ_PT:
            if request:
                self.log.warning("%s: no handler for %s requests; replying FAILURE", conn.name, frame.name)
                conn.send(self.codec.reply(frame, sm.FAILURE, b""))
            return
        if frame.comm_type == sm.SERVICE_REPLY:
            return
        try:
            pt = self.codec.decode(frame)
        except sm.SimpleMessageError as exc:
            self.log.warning("%s: %s; point dropped", conn.name, exc)
            if request:
                conn.send(self.codec.reply(frame, sm.FAILURE, b""))
            return
        self._record(pt, frame.comm_type, conn_id)
        if pt.sequence == sm.STOP_TRAJECTORY:
            while held:
                conn.send(self._ok(held.popleft()[0], sm.FAILURE))
            self.download = None
            self.motion.stop()
            if request:
                conn.send(self._ok(frame))
            return
        values = list(pt.joints[:self.n]) + [pt.velocity, pt.duration]
        if not all(math.isfinite(v) for v in values):
            self.log.warning("%s: point %d has non-finite values; refused", conn.name, pt.sequence)
            if request:
                conn.send(self._ok(frame, sm.FAILURE))
            return
        if not request:
            self._topic_point(pt)                 # download: no flow control
        elif pt.sequence in self.refuse:
            self.log.warning("%s: point %d refused (fault injection)", conn.name, pt.sequence)
            conn.send(self._ok(frame, sm.FAILURE))
        elif self.hold_replies:
            pass
        elif not held and self.motion.count() < self.buffer_size:
            self.motion.push(pt, self.n)
            conn.send(self._ok(frame))
        else:
            held.append((frame, pt))

    # state port -----------------------------------------------------------------------------
    def status(self, moving):
        st = sm.Status(drives_powered=sm.TRI_TRUE, e_stopped=sm.TRI_FALSE, error_code=0,
                       in_error=sm.TRI_FALSE, in_motion=sm.TRI_TRUE if moving else sm.TRI_FALSE,
                       mode=sm.MODE_AUTO, motion_possible=sm.TRI_TRUE)
        for k, v in self.status_override.items():
            setattr(st, k, v)
        return st

    def state_frames(self):
        pos, vel, moving = self.motion.snapshot()
        out = self.codec.pack(sm.JointPosition(0, list(pos)))
        if self.feedback:
            out += self.codec.pack(sm.JointFeedback(0, sm.VALID_TIME | sm.VALID_POSITION | sm.VALID_VELOCITY,
                                                    time.monotonic(), list(pos), list(vel)))
        return out + self.codec.pack(self.status(moving))

    def _state_loop(self, conn):
        period = 1.0 / self.rate
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= next_t:
                    conn.send(self.state_frames())
                    next_t += period
                    if next_t < now:
                        next_t = now + period
                for frame in conn.poll(next_t - time.monotonic()):
                    if frame.comm_type == sm.SERVICE_REQUEST:
                        code = sm.SUCCESS if frame.msg_type == sm.PING else sm.FAILURE
                        conn.send(self.codec.reply(frame, code, b"" if code == sm.FAILURE else None))
        except ConnectionClosed as exc:
            if not self._stop.is_set():
                self.log.info("%s", exc)
        finally:
            conn.close()


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m lfd_robot_control.simulated.ros_industrial",
                                 description="Simulated robot controller speaking simple_message.")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    ap.add_argument("--motion-port", type=int, default=11000)
    ap.add_argument("--state-port", type=int, default=11002)
    ap.add_argument("--joints", type=int, default=6, help="number of controller joints (<= 10)")
    ap.add_argument("--initial", default="", help="comma-separated initial joint positions")
    ap.add_argument("--byte-order", choices=("little", "big"), default="little")
    ap.add_argument("--float-width", type=int, choices=(4, 8), default=4)
    ap.add_argument("--rate", type=float, default=100.0, help="state messages per second")
    ap.add_argument("--feedback", action="store_true", help="also send JOINT_FEEDBACK")
    ap.add_argument("--buffer", type=int, default=16, help="motion points queued at most")
    ap.add_argument("--max-speed", type=float, default=1.0,
                    help="rad/s at velocity 1.0 (used for points without a duration)")
    ap.add_argument("--record", default=None, help="append every JOINT_TRAJ_PT received as JSON lines")
    ap.add_argument("--header-only", action="store_true", help="replies without payload (as ABB's RAPID server)")
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    initial = float_list(args.initial)
    ctl = SimController(args.joints, args.host, args.motion_port, args.state_port, args.byte_order,
                        args.float_width, args.rate, args.feedback, args.buffer, initial,
                        args.max_speed, args.record, header_only=args.header_only)
    return ctl.serve_until_signalled()


if __name__ == "__main__":
    sys.exit(main())

"""A strict simulated ABB IRC5 controller running abb_driver's RAPID server: the test oracle
for the ROS-side ABB client (abb_driver's `motion_download_interface` and `robot_state`).

It plays the three RAPID tasks (facts: shared/reference/vendor_drivers.md section 1):

- ROS_motionServer on the motion port (default 11000): takes JOINT_TRAJ_PT (11) only,
  downloaded as -1 START, points, -3 END; -4 STOP; keeps at most `max_points`
  (MAX_TRAJ_LENGTH, 100) points and drops the rest with a warning; hands the buffer to the
  motion task only at END (or STOP). It replies only to SERVICE_REQUESTs, with a header-only
  16-byte frame (length 12, type 11, comm 3, reply 1), always SUCCESS. TOPIC messages are never
  answered; PING and every other type get a warning and no reply.
- ROS_stateServer on the state port (default 11002): per client, loop JOINT_POSITION (seq 0,
  rad) + STATUS, then wait `state_period` (0.1 s). It never reads from its socket.
- ROS_motion: executes an activated trajectory as one absolute joint move per point with
  time = the point's duration (the velocity field is ignored); a new activation aborts the
  current motion and starts from wherever the robot is (no splicing, no blending); an empty
  activation (STOP) leaves the robot standing where it is. A trajectory keeps executing when the
  ROS side disconnects.

Each server serves ONE client at a time until it disconnects (no timeouts, no keepalive), then
accepts the next. Wire units are rad; like RAPID, the simulator keeps the robot in degrees
(converted on receive, converted back for the state server), so the 0.1 deg first-point check is
done in degrees. The robot has `n_joints` (<= 6) robot axes and no external axes: wire slots
beyond n_joints are ignored, and reported as 0.

Choices where the facts are unconfirmed or the simulator simplifies (each deliberate):

1. Framing is `connection.Connection`'s: frames with an invalid header (msg_type 0, bad
   comm_type, reply_code inconsistent with comm_type) are dropped and logged; a length outside
   [12, 4096] resets the connection (what RAPID does with such lengths is unconfirmed). A
   SERVICE_REPLY of type 11 is processed like any point (RAPID does not look at comm_type except to
   decide whether to reply).
2. Wrong msg_type or payload < 52 bytes: warning, nothing processed, nothing replied. RAPID's
   quirk of processing the previously received point again is NOT copied (a repeated END would
   re-activate the last trajectory there). A payload longer than 52 bytes is unpacked from its
   first 52 bytes.
3. `received` lists every JOINT_TRAJ_PT that passed those checks, including points then dropped
   because the buffer was full (`dropped_points` counts those); its "t" is the controller clock
   when the point was processed, which for an END or STOP is the activation time.
4. The server buffer is not cleared by END (as in RAPID: points after an END without a new START
   append to it); it is cleared when the motion client disconnects (whether RAPID's task restart
   resets it is unconfirmed; the ROS side always starts with -1 anyway).
5. The listening sockets are kept across clients, so a client waiting in the backlog is served
   as soon as the current one leaves (RAPID re-creates its listening socket on restart; whether
   a queued connection survives that is unconfirmed).
6. Activation takes effect at once (RAPID: an interrupt on the new-trajectory flag plus a 50 ms
   poll), and stopping is instantaneous (no deceleration ramp).
7. Moves are joint-linear interpolations; the z10 corner zones are not modelled: the robot passes
   exactly through every point and stops (fine) at the last one.
8. Speed limit ("if the time would exceed axis limits the move is slower than requested",
   unconfirmed RAPID semantics): a move never takes less than max_i |delta_i| / max_speed_i;
   a shorter duration (including duration <= 0) is replaced by that minimum time.
9. A point with a non-finite joint or duration is a motion error (errno MOTION_ERRNO) raised when
   the robot reaches the preceding point: the trajectory is aborted there (RAPID would fail at its
   argument check, somewhat earlier because of its look-ahead; the errno is unconfirmed).
10. First point skipped when |target - current| < 0.1 deg on every robot axis (strict <; no
    external axes exist here); otherwise it is moved to in its duration.
11. in_motion (NOT "RobotNotMoving") = some axis is actually moving now; a zero-distance timed
    move (the repeated point of a 1-point download) counts as standing still. `snapshot()`'s
    `moving` is the same flag.
12. E-stop: e_stopped 1, drives_powered 0, motion_possible 0; the motion stops at once and the
    path is cleared. Trajectories activated while e-stopped are recorded in `activations` but not
    executed; releasing the e-stop leaves the robot idle (no path regain or program restart).
13. Manual mode (set_mode(1)) is only reported; motion stays possible (no enabling device).
14. motion_error(): in_error 1 and error_code = errno until the motion task takes the next
    activation (a STOP included). STATUS's RAPID sequence field is not sent (28-byte payload).
"""
import argparse
import logging
import math
import select
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..ros_industrial import message as sm
from ..ros_industrial.connection import Connection, ConnectionClosed
from .base import SimServer, float_list

log = logging.getLogger("lfd_robot_control.simulated.abb_rapid")

ROBOT_AXES = 6                     # J[0..5] = robot axes 1-6 (J[6..9] external axes a-d)
MIN_PAYLOAD = 52                   # JOINT_TRAJ_PT payload; RAPID accepts >= 52
MAX_TRAJ_LENGTH = 100
FIRST_POINT_TOLERANCE_DEG = 0.1
MOTION_ERRNO = 41617               # default errno of a simulated motion error (value unconfirmed)


@dataclass
class _Move:
    """One absolute joint move (degrees) from t0 for dur seconds; or, with `error` set, the
    motion error raised when the robot gets to this plan entry."""
    t0: float
    dur: float
    start: np.ndarray
    target: np.ndarray
    error: int = 0
    reason: str = ""


class _MotionTask:
    """ROS_motion: the robot's axes (degrees) as a function of the clock, evaluated lazily.
    Not thread-safe on its own: the controller calls it under its lock."""

    def __init__(self, initial_deg, max_speed_deg, logger):
        self.log = logger
        self.max_speed = max_speed_deg
        self.pos = np.array(initial_deg, dtype=float)
        self.vel = np.zeros_like(self.pos)
        self.plan = deque()
        self.estop = False
        self.in_error = False
        self.error_code = 0

    # evaluation ---------------------------------------------------------------------------
    def advance(self, now):
        self.vel = np.zeros_like(self.pos)
        while self.plan:
            m = self.plan[0]
            if m.error:
                self._fail(m.error, m.reason)
                return
            if now < m.t0 + m.dur:
                s = min(1.0, max(0.0, (now - m.t0) / m.dur))
                self.pos = m.start + s * (m.target - m.start)
                self.vel = (m.target - m.start) / m.dur
                return
            self.pos = m.target.copy()
            self.plan.popleft()

    @property
    def moving(self):
        return bool(np.any(self.vel != 0.0))

    # commands -----------------------------------------------------------------------------
    def _fail(self, errno, reason):
        self.log.warning("ROS_motion: motion error %d (%s): trajectory aborted, path cleared",
                         errno, reason)
        self.plan.clear()
        self.vel = np.zeros_like(self.pos)
        self.in_error, self.error_code = True, int(errno)

    def fail(self, now, errno, reason):
        self.advance(now)
        self._fail(errno, reason)

    def stop(self, now):
        self.advance(now)
        self.plan.clear()
        self.vel = np.zeros_like(self.pos)

    def move_time(self, start, target, duration):
        """The point's duration, or the axis-speed minimum when that is longer (choice 8)."""
        minimum = float(np.max(np.abs(target - start) / self.max_speed)) if len(start) else 0.0
        return max(float(duration), minimum)

    def activate(self, points, now):
        """Abort whatever runs and execute `points` (joints rad, duration s) from here."""
        self.stop(now)
        if self.estop:
            self.log.warning("ROS_motion: trajectory of %d points activated while e-stopped: "
                             "the motion task is stopped, not executed", len(points))
            return
        self.in_error, self.error_code = False, 0
        start, t = self.pos.copy(), now
        for i, (joints, duration) in enumerate(points):
            if not (all(math.isfinite(v) for v in joints) and math.isfinite(duration)):
                self.plan.append(_Move(t, 0.0, start, start, MOTION_ERRNO,
                                       f"point {i} has a non-finite joint or duration"))
                break
            target = np.degrees(np.asarray(joints, dtype=float))
            if i == 0 and np.all(np.abs(target - start) < FIRST_POINT_TOLERANCE_DEG):
                continue                    # already there: the first move is skipped
            dur = self.move_time(start, target, duration)
            self.plan.append(_Move(t, dur, start, target))
            start, t = target, t + dur
        self.advance(now)


class AbbController(SimServer):
    """Simulated IRC5 with abb_driver's RAPID server (see the module docstring)."""

    def __init__(self, n_joints=6, host="127.0.0.1", motion_port=11000, state_port=11002,
                 initial=None, max_points=MAX_TRAJ_LENGTH, max_speed=3.0, state_period=0.1,
                 logger=None, clock=time.monotonic, record=None):
        if not 1 <= int(n_joints) <= ROBOT_AXES:
            raise ValueError(f"n_joints must be 1..{ROBOT_AXES} (robot axes; no external axes)")
        super().__init__(host, {"motion": motion_port, "state": state_port})
        self.n = int(n_joints)
        self.max_points = int(max_points)
        if self.max_points < 1:
            raise ValueError("max_points must be >= 1")
        self.state_period = float(state_period)
        self.log = logger or log
        self.clock = clock
        init = np.zeros(self.n) if initial is None else np.asarray(initial, dtype=float)
        if init.shape != (self.n,):
            raise ValueError(f"{init.size} initial positions for {self.n} joints")
        speed = np.broadcast_to(np.asarray(max_speed, dtype=float), (self.n,)).copy()
        if not np.all(speed > 0):
            raise ValueError("max_speed must be > 0 rad/s on every axis")
        self.codec = sm.Codec("little", 4)
        self._reply = self.codec.pack_frame(sm.JOINT_TRAJ_PT, sm.SERVICE_REPLY, sm.SUCCESS)
        self._lock = threading.RLock()
        self._task = _MotionTask(np.degrees(init), np.degrees(speed), self.log)
        self._buffer = []                    # the motion server's trajectory buffer (dicts)
        self._mode = sm.MODE_AUTO
        self.received = []
        self.activations = []
        self.activation_starts = []          # robot axes (rad) when each activation was taken
        self.dropped_points = 0
        self.replies = 0
        self.status_override = {}
        self._conns = {}
        self.record_to(record)

    # life cycle ---------------------------------------------------------------------------
    def start(self):
        self._listen()
        for kind, serve in (("motion", self._serve_motion), ("state", self._serve_state)):
            self._spawn(self._server_loop, kind, serve, name=f"abb-{kind}-server")
        self.log.info("simulated ABB RAPID server on %s: motion %d, state %d, %d axes",
                      self.host, self.motion_port, self.state_port, self.n)
        return self

    def _open_connections(self):
        with self._lock:
            return list(self._conns.values())

    # robot state ------------------------------------------------------------------------------
    def snapshot(self):
        """(positions rad, velocities rad/s, moving) at the clock's now."""
        with self._lock:
            self._task.advance(self.clock())
            return (np.radians(self._task.pos), np.radians(self._task.vel), self._task.moving)

    def motion_error(self, errno=MOTION_ERRNO):
        with self._lock:
            self._task.fail(self.clock(), errno, "injected")

    def stop_unreported(self):
        """The robot stops and the path is cleared while STATUS stays clean: a stop this state
        server does not report (an operator's program stop, say); only the position shows it."""
        with self._lock:
            self._task.stop(self.clock())
        self.log.warning("motion stopped, path cleared; STATUS does not say so")

    def set_estop(self, on):
        with self._lock:
            if on:
                self._task.stop(self.clock())
            self._task.estop = bool(on)
        self.log.warning("emergency stop %s", "pressed: motion stopped" if on else "released")

    def set_mode(self, mode):
        if mode not in (sm.MODE_AUTO, sm.MODE_MANUAL, sm.MODE_UNKNOWN):
            raise ValueError(f"mode must be 2 (AUTO), 1 (manual) or -1 (undefined), not {mode!r}")
        with self._lock:
            self._mode = int(mode)

    def status(self):
        """The STATUS the state server sends now (status_override applied)."""
        with self._lock:
            task = self._task
            task.advance(self.clock())
            powered = not task.estop
            st = sm.Status(drives_powered=int(powered), e_stopped=int(task.estop),
                           error_code=task.error_code if task.in_error else 0,
                           in_error=int(task.in_error), in_motion=int(task.moving),
                           mode=self._mode, motion_possible=int(powered))
            for k, v in self.status_override.items():
                setattr(st, k, v)
        return st

    # accepting --------------------------------------------------------------------------------
    def _accept(self, lsock):
        try:
            readable, _, _ = select.select([lsock], [], [], 0.2)
            if not readable:
                return None
            return lsock.accept()
        except OSError:
            return None

    def _server_loop(self, kind, serve):
        """One client at a time: serve it until it leaves, then accept the next."""
        while not self._stop.is_set():
            got = self._accept(self._listeners[kind])
            if got is None:
                continue
            sock, addr = got
            conn = Connection(sock, self.codec, f"ABB {kind} server, client {addr[0]}:{addr[1]}",
                              self.log)
            with self._lock:
                self._conns[kind] = conn
            if self._stop.is_set():
                conn.close()
                return
            self.log.info("%s: connected", conn.name)
            try:
                serve(conn)
            except ConnectionClosed as exc:
                if not self._stop.is_set():
                    self.log.warning("%s: connection lost (%s); waiting for a new client",
                                     conn.name, exc)
            except Exception:                 # a bug must not kill the server: drop the client
                self.log.exception("%s: unexpected error; client dropped", conn.name)
            finally:
                conn.close()
                with self._lock:
                    self._conns.pop(kind, None)
                    if kind == "motion":
                        self._buffer = []     # choice 4

    # motion server ----------------------------------------------------------------------------
    def _serve_motion(self, conn):
        while not self._stop.is_set():
            for frame in conn.poll(0.2):
                self._motion_frame(conn, frame)

    def _motion_frame(self, conn, frame):
        if frame.msg_type != sm.JOINT_TRAJ_PT:
            self.log.warning("%s: ignored a %s message: the motion server takes JOINT_TRAJ_PT (11) "
                             "only; nothing replied", conn.name, frame.name)
            return
        if len(frame.payload) < MIN_PAYLOAD:
            self.log.warning("%s: ignored a JOINT_TRAJ_PT with a %d-byte payload (>= %d needed); "
                             "nothing replied", conn.name, len(frame.payload), MIN_PAYLOAD)
            return
        pt = self.codec.decode(sm.Frame(frame.msg_type, frame.comm_type, frame.reply_code,
                                        frame.payload[:MIN_PAYLOAD]))
        with self._lock:
            now = self.clock()              # the time the point is processed (= activation time)
            rec = {"t": now, "comm_type": frame.comm_type, "sequence": pt.sequence,
                   "joints": [float(v) for v in pt.joints[:self.n]], "velocity": pt.velocity,
                   "duration": pt.duration}
            self.received.append(rec)
            self.write_record(rec)
            self._sequence(conn, rec, now)
        if frame.comm_type == sm.SERVICE_REQUEST:
            conn.send(self._reply)
            with self._lock:
                self.replies += 1

    def _sequence(self, conn, rec, now):
        """The RAPID sequence table (vendor_drivers.md 1.3); called under the lock."""
        seq = rec["sequence"]
        if seq == sm.START_TRAJECTORY_DOWNLOAD:
            self._buffer = []
            self._append(conn, rec)
        elif seq == sm.END_TRAJECTORY:
            self._append(conn, rec)
            self._activate(list(self._buffer), now)
        elif seq == sm.STOP_TRAJECTORY:
            self._buffer = []
            self._activate([], now)
        else:
            self._append(conn, rec)

    def _append(self, conn, rec):
        if len(self._buffer) >= self.max_points:
            self.dropped_points += 1
            self.log.warning("%s: trajectory buffer full (MAX_TRAJ_LENGTH %d): point with sequence "
                             "%d dropped", conn.name, self.max_points, rec["sequence"])
            return
        self._buffer.append(rec)

    def _activate(self, points, now):
        self._task.advance(now)
        self.activation_starts.append(np.radians(self._task.pos))
        self.activations.append([dict(p) for p in points])
        self._task.activate([(p["joints"], p["duration"]) for p in points], now)

    # state server -----------------------------------------------------------------------------
    def _state_messages(self):
        pos, _, _ = self.snapshot()
        joints = [float(v) for v in pos] + [0.0] * (sm.MAX_JOINTS - self.n)
        return (self.codec.pack(sm.JointPosition(0, joints), sm.TOPIC),
                self.codec.pack(self.status(), sm.TOPIC))

    def _serve_state(self, conn):
        """Push JOINT_POSITION + STATUS, wait state_period; never read (send failure ends it)."""
        while not self._stop.is_set():
            joint_position, status = self._state_messages()
            conn.send(joint_position)
            conn.send(status)
            self._stop.wait(self.state_period)


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m lfd_robot_control.simulated.abb_rapid",
                                 description="Simulated ABB IRC5 running abb_driver's RAPID server.")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    ap.add_argument("--motion-port", type=int, default=11000)
    ap.add_argument("--state-port", type=int, default=11002)
    ap.add_argument("--joints", type=int, default=6, help="robot axes (1..6)")
    ap.add_argument("--initial", default="", help="comma-separated initial axes in rad")
    ap.add_argument("--max-points", type=int, default=MAX_TRAJ_LENGTH,
                    help="MAX_TRAJ_LENGTH of the RAPID server (default 100)")
    ap.add_argument("--max-speed", default="3.0",
                    help="axis speed limit in rad/s, one value or comma-separated per axis")
    ap.add_argument("--state-period", type=float, default=0.1,
                    help="wait after each JOINT_POSITION + STATUS pair (s)")
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    speed = float_list(args.max_speed) or [3.0]
    try:
        ctl = AbbController(args.joints, args.host, args.motion_port, args.state_port,
                            float_list(args.initial), args.max_points,
                            speed[0] if len(speed) == 1 else speed, args.state_period)
    except ValueError as exc:
        print(f"abb_rapid: {exc}", file=sys.stderr)
        return 2
    return ctl.serve_until_signalled()


if __name__ == "__main__":
    sys.exit(main())

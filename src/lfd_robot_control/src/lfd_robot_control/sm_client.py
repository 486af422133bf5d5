"""The simple_message client back-end, as industrial_robot_client's motion streaming
interface and robot_state node do it, over two TCP connections to the controller:

- motion port (11000): the points of a trajectory as JOINT_TRAJ_PT SERVICE_REQUESTs, one
  at a time, the next only after the controller replied to the previous one; sequence =
  point index; velocity = max |v_i| / vmax_i clipped to [0, 1] (0.1 without velocities);
  duration = time from the previous point (for the first point: from the robot's current
  position, its time_from_start, or the time the move needs at full speed when that is 0).
  Stopping sends the STOP_TRAJECTORY point (-4) as a request and waits for the reply.
- state port (11002): JOINT_POSITION, STATUS and JOINT_FEEDBACK (positions/velocities as
  its valid_fields say) from the controller; PING requests are answered.

Differences from industrial_robot_client, on purpose:
- both connections are re-established with exponential back-off whenever they drop (the
  upstream client gives up after 5 tries); meanwhile the status reports in_error TRUE,
  motion_possible FALSE, error_code ERROR_NOT_CONNECTED, and commands are refused;
- a point is sent at most once and in order: when the motion connection drops during a
  trajectory, the rest of it is discarded (never resumed after the reconnect, which would
  make the robot jump), and a controller reply of FAILURE aborts the trajectory (with a
  STOP) instead of being ignored;
- joints of robot_description that are not controller joints (the gripper fingers) have no
  controller behind them here: they are reported at their commanded value, i.e. the
  trajectory's position at the current trajectory time, held after a stop or the end.
"""
import logging
import math
import socket
import threading
import time

import numpy as np

from . import simple_message as sm
from .backend import Backend, BackendError, RobotState, RobotStatus
from .connection import Connection, ConnectionClosed
from .interpolation import Sampler

log = logging.getLogger("lfd_robot_control.sm_client")

ERROR_NOT_CONNECTED = -1001     # robot_status.error_code while a controller connection is down
DEFAULT_VELOCITY = 0.1          # JOINT_TRAJ_PT velocity when a point has no velocities


class _Stream:
    """One trajectory being streamed."""

    def __init__(self, backend, trajectory, current):
        self.traj = trajectory
        self.n = len(trajectory)
        self.next = 0                   # index of the next point to send
        self.outstanding = None         # index of the point whose reply we wait for
        self.t0 = None                  # clock time the first point was sent
        times, pos, vel = trajectory.times, trajectory.positions, trajectory.velocities
        if times[0] > 0:
            times = np.concatenate([[0.0], times])
            pos = np.vstack([current, pos])
            if vel is not None:
                vel = np.vstack([np.zeros(len(current)), vel])
        self.sampler = Sampler(times, pos, vel)
        slots = backend.slot_index
        ctrl = [i for i in slots if i is not None]
        vmax = backend.joints.vmax
        d0 = float(trajectory.times[0])
        if d0 <= 0:
            gaps = np.abs(trajectory.positions[0, ctrl] - current[ctrl]) / vmax[ctrl]
            gaps = gaps[np.isfinite(gaps)]
            d0 = float(gaps.max()) if len(gaps) else 0.0
        self.durations = np.concatenate([[d0], np.diff(trajectory.times)])
        self.slots = slots
        self.ctrl = ctrl
        self.vmax = vmax

    def point(self, i):
        p = self.traj.positions[i]
        joints = [float(p[k]) if k is not None else 0.0 for k in self.slots]
        v = DEFAULT_VELOCITY
        if self.traj.velocities is not None:
            lim = self.vmax[self.ctrl]
            known = np.isfinite(lim)
            if known.any():
                v = float(np.max(np.abs(self.traj.velocities[i, self.ctrl][known]) / lim[known]))
                v = min(max(v, 0.0), 1.0)
        return sm.JointTrajPt(i, joints, v, float(self.durations[i]))

    def time(self, now):
        return 0.0 if self.t0 is None else now - self.t0

    @property
    def all_acknowledged(self):
        return self.next >= self.n and self.outstanding is None


class SimpleMessageBackend(Backend):
    name = "simple_message"

    def __init__(self, joints, host="127.0.0.1", motion_port=11000, state_port=11002,
                 byte_order="little", float_width=4, connect_timeout=1.0, backoff_initial=0.1,
                 backoff_max=2.0, reply_timeout=2.0, state_timeout=2.0, initial=None, logger=None,
                 clock=time.monotonic):
        if len(joints.controller_slots) > sm.MAX_JOINTS:
            raise ValueError(f"{len(joints.controller_slots)} controller joints; simple_message "
                             f"carries at most {sm.MAX_JOINTS}")
        self.joints = joints
        self.host = host
        self.ports = {"motion": int(motion_port), "state": int(state_port)}
        self.codecs = {"motion": sm.Codec(byte_order, float_width), "state": sm.Codec(byte_order, float_width)}
        self.connect_timeout = connect_timeout
        self.backoff = (backoff_initial, backoff_max)
        self.reply_timeout = reply_timeout
        self.state_timeout = state_timeout
        self.log = logger or log
        self.clock = clock
        self.slot_index = [joints.names.index(n) if n else None for n in joints.controller_slots]
        ctrl = set(joints.controller)
        self.aux_index = np.array([i for i, n in enumerate(joints.names) if n not in ctrl], dtype=int)
        start = joints.default_positions() if initial is None else joints.clip(np.asarray(initial, float))
        self._lock = threading.RLock()
        self._pos = start.copy()
        self._vel = None
        self._known = False             # a JOINT_POSITION/JOINT_FEEDBACK arrived on this connection
        self._ctrl_status = None        # last sm.Status
        self._up = {"motion": False, "state": False}
        self._stream = None
        self._pending = []              # commands for the motion thread
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._closed = threading.Event()
        self.points_sent = 0
        self.connects = {"motion": 0, "state": 0}
        self._threads = [threading.Thread(target=self._motion_thread, daemon=True, name="sm-motion"),
                         threading.Thread(target=self._state_thread, daemon=True, name="sm-state")]
        for t in self._threads:
            t.start()

    # the Backend interface ---------------------------------------------------------------
    def ready(self):
        with self._lock:
            for kind in ("motion", "state"):
                if not self._up[kind]:
                    return False, (f"not connected to the controller's {kind} port "
                                   f"{self.host}:{self.ports[kind]}")
            if not self._known:
                return False, "no joint position from the controller yet"
            return True, ""

    def start(self, trajectory):
        ok, why = self.ready()
        if not ok:
            raise BackendError(why)
        with self._lock:
            stream = _Stream(self, trajectory, self._current_positions(self.clock()))
            self._pending.append(("run", stream))
        self._wake()

    def stop(self):
        done, result = threading.Event(), {}
        with self._lock:
            self._freeze(self.clock())
            self._stream = None
            self._pending = [c for c in self._pending if c[0] != "run"]
            if not self._up["motion"]:
                return False
            self._pending.append(("stop", done, result))
        self._wake()
        done.wait(self.reply_timeout + 1.0)
        return bool(result.get("ok", False))

    def busy(self):
        with self._lock:
            self._finish_if_done(self.clock())
            if self._stream is not None or any(c[0] == "run" for c in self._pending):
                return True
            return self._ctrl_status is not None and self._ctrl_status.in_motion == sm.TRI_TRUE

    def state(self):
        with self._lock:
            now = self.clock()
            self._finish_if_done(now)
            pos = self._current_positions(now)
            st = self._ctrl_status
            connected = self._up["motion"] and self._up["state"]
            if connected and st is not None:
                status = RobotStatus(_tri(st.in_motion), _tri(st.motion_possible), _tri(st.in_error),
                                     int(st.error_code), _tri(st.e_stopped), _tri(st.drives_powered),
                                     st.mode if st.mode in (sm.MODE_MANUAL, sm.MODE_AUTO) else sm.MODE_UNKNOWN)
            elif connected:
                status = RobotStatus(in_error=sm.TRI_FALSE)
            else:
                status = RobotStatus(in_motion=sm.TRI_UNKNOWN, motion_possible=sm.TRI_FALSE,
                                     in_error=sm.TRI_TRUE, error_code=ERROR_NOT_CONNECTED)
            desired_p = desired_v = None
            t = 0.0
            stream = self._stream or next((c[1] for c in self._pending if c[0] == "run"), None)
            if stream is not None:
                status.in_motion = sm.TRI_TRUE
                t = stream.time(now)
                desired_p, desired_v = stream.sampler.sample(t)
            vel = None if self._vel is None else self._vel.copy()
            return RobotState(pos, vel, status, desired_p, desired_v, t, self._known)

    def info(self):
        return ("simple_message controller",
                f"{self.host}:{self.ports['motion']} (motion), {self.ports['state']} (state)")

    def connected(self):
        with self._lock:
            return dict(self._up)

    def close(self):
        self._closed.set()
        self._wake()
        for t in self._threads:
            t.join(timeout=3.0)
        self._wake_r.close()
        self._wake_w.close()

    # state helpers (hold self._lock) ------------------------------------------------------
    def _current_positions(self, now):
        pos = self._pos.copy()
        if self._stream is not None and len(self.aux_index):
            pos[self.aux_index] = self._stream.sampler.sample(self._stream.time(now))[0][self.aux_index]
        return pos

    def _freeze(self, now):
        """Hold the auxiliary joints where the running trajectory has them now."""
        if self._stream is not None and len(self.aux_index):
            self._pos[self.aux_index] = self._current_positions(now)[self.aux_index]

    def _finish_if_done(self, now):
        s = self._stream
        if s is None or not s.all_acknowledged or s.time(now) < s.sampler.end_time:
            return
        if self._ctrl_status is not None and self._ctrl_status.in_motion == sm.TRI_TRUE:
            return
        if len(self.aux_index):
            self._pos[self.aux_index] = s.traj.positions[-1][self.aux_index]
        self._stream = None

    def _abort_stream(self, why):
        with self._lock:
            s = self._stream
            if s is None:
                return
            self._freeze(self.clock())
            self._stream = None
        self.log.error("trajectory aborted (%s): %d of %d points sent; the rest is discarded",
                       why, s.next, s.n)

    # plumbing ---------------------------------------------------------------------------
    def _wake(self):
        try:
            self._wake_w.send(b"x")
        except (BlockingIOError, OSError):
            pass

    def _drain_wake(self):
        try:
            while self._wake_r.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def _take_commands(self):
        with self._lock:
            cmds, self._pending = self._pending, []
        return cmds

    def _connect(self, kind, delay):
        """A Connection, or None after waiting `delay` s (woken early by close())."""
        try:
            sock = socket.create_connection((self.host, self.ports[kind]), timeout=self.connect_timeout)
            sock.settimeout(None)
        except OSError as exc:
            if delay == self.backoff[0]:
                self.log.warning("cannot connect to the controller's %s port %s:%d (%s); retrying with "
                                 "back-off up to %.1f s", kind, self.host, self.ports[kind], exc,
                                 self.backoff[1])
            self._closed.wait(delay)
            return None
        self.connects[kind] += 1
        self.log.info("connected to the controller's %s port %s:%d", kind, self.host, self.ports[kind])
        return Connection(sock, self.codecs[kind], f"{kind} connection {self.host}:{self.ports[kind]}", self.log)

    def _reconnecting(self, kind):
        """Generator of live connections, with exponential back-off between attempts."""
        delay = self.backoff[0]
        while not self._closed.is_set():
            conn = self._connect(kind, delay)
            if conn is None:
                if kind == "motion":
                    self._refuse_commands()
                delay = min(2 * delay, self.backoff[1])
                continue
            delay = self.backoff[0]
            yield conn
            if not self._closed.is_set():
                self._closed.wait(self.backoff[0])

    def _refuse_commands(self):
        self._drain_wake()
        for cmd in self._take_commands():
            if cmd[0] == "stop":
                cmd[2]["ok"] = False
                cmd[1].set()
            else:
                self.log.error("trajectory dropped: no connection to the controller's motion port")

    # motion connection ----------------------------------------------------------------------
    def _motion_thread(self):
        for conn in self._reconnecting("motion"):
            with self._lock:
                self._up["motion"] = True
            try:
                self._motion_session(conn)
            except ConnectionClosed as exc:
                if not self._closed.is_set():
                    self.log.error("lost the controller's motion port: %s", exc)
            finally:
                conn.close()
                with self._lock:
                    self._up["motion"] = False
                self._abort_stream("the motion connection dropped")
                self._refuse_commands()

    def _motion_session(self, conn):
        codec = conn.codec
        while not self._closed.is_set():
            self._drain_wake()
            for cmd in self._take_commands():
                if cmd[0] == "stop":
                    with self._lock:
                        self._freeze(self.clock())
                        self._stream = None
                    cmd[2]["ok"] = self._send_stop(conn)
                    cmd[1].set()
                else:
                    with self._lock:
                        self._stream = cmd[1]
            with self._lock:
                s = self._stream
                send = s is not None and s.outstanding is None and s.next < s.n
                if send:
                    i = s.next
                    s.outstanding, s.next = i, i + 1
                    if s.t0 is None:
                        s.t0 = self.clock()
            if send:
                conn.send(codec.pack(s.point(i), sm.SERVICE_REQUEST))
                self.points_sent += 1
            for frame in conn.poll(0.05, wake=self._wake_r):
                self._motion_frame(conn, frame)

    def _motion_frame(self, conn, frame):
        if frame.comm_type == sm.SERVICE_REQUEST:
            code = sm.SUCCESS if frame.msg_type == sm.PING else sm.FAILURE
            conn.send(conn.codec.reply(frame, code, b"" if code == sm.FAILURE else None))
            return
        if frame.msg_type != sm.JOINT_TRAJ_PT or frame.comm_type != sm.SERVICE_REPLY:
            return
        try:
            pt = conn.codec.decode(frame)
        except sm.SimpleMessageError as exc:
            self.log.warning("%s: bad reply dropped: %s", conn.name, exc)
            return
        with self._lock:
            s = self._stream
            if s is None or s.outstanding is None or pt.sequence != s.outstanding:
                return                      # a reply to a point of an aborted trajectory
            s.outstanding = None
        if frame.reply_code != sm.SUCCESS:
            self._abort_stream(f"the controller refused point {pt.sequence}")
            self._send_stop(conn)

    def _send_stop(self, conn):
        """STOP_TRAJECTORY as a request; True once the controller confirmed it."""
        codec = conn.codec
        conn.send(codec.pack(sm.JointTrajPt(sm.STOP_TRAJECTORY), sm.SERVICE_REQUEST))
        deadline = time.monotonic() + self.reply_timeout
        while time.monotonic() < deadline:
            for frame in conn.poll(deadline - time.monotonic()):
                if frame.comm_type == sm.SERVICE_REQUEST:
                    self._motion_frame(conn, frame)
                    continue
                if frame.msg_type != sm.JOINT_TRAJ_PT or frame.comm_type != sm.SERVICE_REPLY:
                    continue
                try:
                    pt = codec.decode(frame)
                except sm.SimpleMessageError:
                    continue
                if pt.sequence == sm.STOP_TRAJECTORY:
                    return frame.reply_code == sm.SUCCESS
        self.log.error("%s: no reply to STOP_TRAJECTORY within %.1f s", conn.name, self.reply_timeout)
        return False

    # state connection -----------------------------------------------------------------------
    def _state_thread(self):
        for conn in self._reconnecting("state"):
            with self._lock:
                self._up["state"] = True
            try:
                last = time.monotonic()
                while not self._closed.is_set():
                    frames = conn.poll(0.2)
                    if frames:
                        last = time.monotonic()
                    elif self.state_timeout and time.monotonic() - last > self.state_timeout:
                        self.log.error("%s: no state from the controller for %.1f s; reconnecting",
                                       conn.name, self.state_timeout)
                        break
                    for frame in frames:
                        self._state_frame(conn, frame)
            except ConnectionClosed as exc:
                if not self._closed.is_set():
                    self.log.error("lost the controller's state port: %s", exc)
            finally:
                conn.close()
                with self._lock:
                    self._up["state"] = False
                    self._ctrl_status = None
                    self._known = False

    def _state_frame(self, conn, frame):
        codec = conn.codec
        if frame.comm_type == sm.SERVICE_REPLY:
            return
        if frame.msg_type not in (sm.JOINT_POSITION, sm.STATUS, sm.JOINT_FEEDBACK):
            if frame.comm_type == sm.SERVICE_REQUEST:
                code = sm.SUCCESS if frame.msg_type == sm.PING else sm.FAILURE
                conn.send(codec.reply(frame, code, b"" if code == sm.FAILURE else None))
            return
        try:
            msg = codec.decode(frame)
        except sm.SimpleMessageError as exc:
            self.log.warning("%s: %s; frame dropped", conn.name, exc)
            if frame.comm_type == sm.SERVICE_REQUEST:
                conn.send(codec.reply(frame, sm.FAILURE, b""))
            return
        with self._lock:
            if frame.msg_type == sm.STATUS:
                self._ctrl_status = msg
            elif frame.msg_type == sm.JOINT_POSITION:
                self._set_positions(msg.joints, conn)
            else:
                if msg.valid_fields & sm.VALID_POSITION:
                    self._set_positions(msg.positions, conn)
                if msg.valid_fields & sm.VALID_VELOCITY:
                    vel = np.zeros(len(self.joints.names)) if self._vel is None else self._vel
                    for slot, k in enumerate(self.slot_index):
                        if k is not None:
                            vel[k] = msg.velocities[slot]
                    self._vel = vel
        if frame.comm_type == sm.SERVICE_REQUEST:
            conn.send(codec.reply(frame, sm.SUCCESS))

    def _set_positions(self, values, conn):
        vals = [values[slot] for slot, k in enumerate(self.slot_index) if k is not None]
        if not all(math.isfinite(v) for v in vals):
            self.log.warning("%s: non-finite joint position from the controller ignored", conn.name)
            return
        for slot, k in enumerate(self.slot_index):
            if k is not None:
                self._pos[k] = values[slot]
        self._known = True


def _tri(v):
    return v if v in (sm.TRI_FALSE, sm.TRI_TRUE) else sm.TRI_UNKNOWN

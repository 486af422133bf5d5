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
  trajectory's position at the current trajectory time, held after a stop or the end;
- start() returns once the controller acknowledged the first point (a refusal of it is the
  service's FAILURE), and a later refusal or a lost connection is kept with an error code and
  the reason (`fault()`, for /diagnostics and the log) until the next accepted trajectory;
- robot_status carries the controller's own meaning: in_error, in_motion and the other flags
  are the controller's STATUS as it reports them (nothing of the client's is mixed in); while
  a connection is down they are UNKNOWN;
- a trajectory runs only while the controller says it can: a STATUS that turns to e-stop,
  error (or a new error code) or motion not possible while points are still to be sent aborts
  it (the rest is not sent, STOP is sent), and start() refuses while the controller reports
  an e-stop or motion not possible;
- joint values go through the cell's joint convention (`convention`, e.g. a J2/J3 linkage
  coupling) on the way to the controller and back.
Like the reference client, any well-formed reply frame counts as the reply to the point
in flight (a header-only reply included); a reply that carries a JOINT_TRAJ_PT payload of
another sequence number is a late reply to an aborted trajectory and is ignored.

Subclasses (one per controller protocol, each in its own module) override the hooks:
`_make_stream`, `_send_stream`, `_motion_frame`, `_send_stop`, `_state_message`, `info`.
"""
import logging
import math
import socket
import threading
import time

import numpy as np

from . import message as sm
from ..backend import Backend, BackendError, RobotState, RobotStatus
from .connection import Connection, ConnectionClosed
from ..interpolation import Sampler, from_current

log = logging.getLogger("lfd_robot_control.ros_industrial.streaming")

# robot_status.error_code values of the client's own (vendor codes are positive)
ERROR_NOT_CONNECTED = -1001     # a controller connection is down
ERROR_CONNECTION_LOST = -1002   # a trajectory was cut short by a lost motion connection
ERROR_REFUSED = -1003           # the controller refused a point (FAILURE reply)
ERROR_BUSY_TIMEOUT = -1004      # the controller stayed busy far beyond the trajectory's timing
ERROR_NO_REPLY = -1005          # no reply from the controller within ~reply_timeout
ERROR_STOPPED = -1006           # the controller stopped (e-stop, error, motion not possible) mid-trajectory
ERROR_NOT_AT_END = -1007        # a download part did not reach its end: the next part is not sent
DEFAULT_VELOCITY = 0.1          # JOINT_TRAJ_PT velocity when a point has no velocities


class _Stream:
    """One trajectory on its way to the controller: the points in controller slots, which
    of them were sent and acknowledged, and the desired state over time."""

    def __init__(self, backend, trajectory, current):
        self.traj = trajectory
        self.n = len(trajectory)
        self.next = 0                   # index of the next point to send
        self.outstanding = None         # index of the point whose reply we wait for
        self.sent_at = 0.0              # clock time the outstanding point went out
        self.t0 = None                  # clock time of trajectory time 0
        self.started = threading.Event()    # set when the first point was accepted, or on failure
        self.error = None               # why the trajectory never started
        times, pos, vel = trajectory.times, trajectory.positions, trajectory.velocities
        self.sampler = Sampler(*from_current(times, pos, vel, current))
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
        self.to_controller = backend._to_controller

    def joints(self, i):
        """Point i's positions in controller slots (placeholders 0.0), in controller units."""
        p = self.traj.positions[i]
        return self.to_controller([float(p[k]) if k is not None else 0.0 for k in self.slots])

    def velocity_fraction(self, i):
        """industrial_robot_client's velocity: max |v_i| / vmax_i, clipped to [0, 1]."""
        if self.traj.velocities is None:
            return DEFAULT_VELOCITY
        lim = self.vmax[self.ctrl]
        known = np.isfinite(lim)
        if not known.any():
            return DEFAULT_VELOCITY
        v = float(np.max(np.abs(self.traj.velocities[i, self.ctrl][known]) / lim[known]))
        return min(max(v, 0.0), 1.0)

    def point(self, i):
        return sm.JointTrajPt(i, self.joints(i), self.velocity_fraction(i), float(self.durations[i]))

    def time(self, now):
        return 0.0 if self.t0 is None else now - self.t0

    def reply_deadline(self, i, reply_timeout):
        """Latest clock time for the reply to point i: a controller may hold it back while
        its buffer is full, but not beyond the previous point's time plus reply_timeout."""
        due = 0.0 if self.t0 is None or i == 0 else self.t0 + float(self.traj.times[i - 1])
        return max(self.sent_at, due) + reply_timeout

    def fail(self, why):
        if not self.started.is_set():
            self.error = why
            self.started.set()

    @property
    def all_acknowledged(self):
        return self.next >= self.n and self.outstanding is None


class SimpleMessageBackend(Backend):
    """Generic ROS-Industrial controller, points streamed one request at a time."""
    name = "ros_industrial"
    title = "ROS-Industrial simple_message controller (streaming)"
    default_ports = {"motion": 11000, "state": 11002}
    state_types = (sm.JOINT_POSITION, sm.STATUS, sm.JOINT_FEEDBACK)
    stream_class = _Stream

    def __init__(self, joints, host="127.0.0.1", motion_port=None, state_port=None,
                 byte_order="little", float_width=4, connect_timeout=1.0, backoff_initial=0.1,
                 backoff_max=2.0, reply_timeout=2.0, state_timeout=2.0, initial=None, logger=None,
                 clock=time.monotonic, convention=None):
        if len(joints.controller_slots) > sm.MAX_JOINTS:
            raise ValueError(f"{len(joints.controller_slots)} controller joints; simple_message "
                             f"carries at most {sm.MAX_JOINTS}")
        self.joints = joints
        self.host = host
        self.ports = {"motion": int(motion_port or self.default_ports["motion"]),
                      "state": int(state_port or self.default_ports["state"])}
        self.codecs = {k: self._make_codec(byte_order, float_width) for k in ("motion", "state")}
        self.connect_timeout = connect_timeout
        self.backoff = (backoff_initial, backoff_max)
        self.reply_timeout = reply_timeout
        self.state_timeout = state_timeout
        self.log = logger or log
        self.clock = clock
        self.convention = None if convention is None or convention.is_identity else convention
        self.slot_index = [joints.names.index(n) if n else None for n in joints.controller_slots]
        ctrl = set(joints.controller)
        self.aux_index = np.array([i for i, n in enumerate(joints.names) if n not in ctrl], dtype=int)
        start = joints.default_positions() if initial is None else joints.clip(np.asarray(initial, float))
        self._lock = threading.RLock()
        self._pos = start.copy()
        self._vel = None
        self._known = False             # a JOINT_POSITION/JOINT_FEEDBACK arrived on this connection
        self._ctrl_status = None        # last sm.Status
        self._status_time = -math.inf   # clock time it arrived
        self._pos_time = -math.inf      # clock time the last joint position arrived
        self._pos_still_since = -math.inf   # clock time of a position equal to the one before
        self._stop_time = -math.inf     # clock time of the last stop (standstill is judged after it)
        self._fault = None              # (error_code, reason), latched until the next accepted trajectory
        self._up = {"motion": False, "state": False}
        self._stream = None
        self._stopping = None           # the trajectory a STOP was asked for, until the controller confirms it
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

    # protocol hooks -----------------------------------------------------------------------
    def _make_codec(self, byte_order, float_width):
        return sm.Codec(byte_order, float_width)

    def _named_slots(self):
        return [slot for slot, k in enumerate(self.slot_index) if k is not None]

    def _convert(self, values, forward, linear=False):
        if self.convention is None:
            return values
        slots = self._named_slots()
        q = np.array([values[i] for i in slots], dtype=float)
        f = self.convention.to_controller if forward else self.convention.from_controller
        c = f(q) - f(np.zeros_like(q)) if linear else f(q)
        out = list(values)
        for j, i in enumerate(slots):
            out[i] = float(c[j])
        return out

    def _to_controller(self, values):
        """ROS joint values (controller slots) -> the values the controller expects."""
        return self._convert(values, True)

    def _from_controller(self, values):
        """The controller's joint values -> ROS joint values (controller slots)."""
        return self._convert(values, False)

    def _from_controller_velocity(self, values):
        return self._convert(values, False, linear=True)

    def _status_refusal(self, st):
        """Why a trajectory cannot start under the controller's STATUS `st` (None: it can)."""
        if st is None:
            return None
        if st.e_stopped == sm.TRI_TRUE:
            return "the controller reports an emergency stop (e_stopped); release it first"
        if st.motion_possible == sm.TRI_FALSE:
            return "the controller reports motion not possible (motion_possible FALSE)"
        return None

    def _status_abort(self, old, new):
        """Why a running trajectory must end when the STATUS turns from `old` to `new`, or None."""
        if new.e_stopped == sm.TRI_TRUE and (old is None or old.e_stopped != sm.TRI_TRUE):
            return "the controller reports an emergency stop", new.error_code or ERROR_STOPPED
        if new.in_error == sm.TRI_TRUE and (old is None or old.in_error != sm.TRI_TRUE
                                            or old.error_code != new.error_code):
            return f"the controller reports an error (error_code {new.error_code})", new.error_code or ERROR_STOPPED
        if new.motion_possible == sm.TRI_FALSE and (old is None or old.motion_possible != sm.TRI_FALSE):
            return "the controller reports motion not possible", ERROR_STOPPED
        return None

    def _make_stream(self, trajectory, current):
        return self.stream_class(self, trajectory, current)

    @property
    def start_timeout(self):
        """How long start() waits for the controller to take the first point."""
        return self.reply_timeout + 1.0

    # the Backend interface ---------------------------------------------------------------
    def ready(self):
        with self._lock:
            for kind in ("motion", "state"):
                if not self._up[kind]:
                    return False, (f"not connected to the controller's {kind} port "
                                   f"{self.host}:{self.ports[kind]}")
            if not self._known:
                return False, "no joint position from the controller yet"
            why = self._status_refusal(self._ctrl_status)
            if why:
                return False, why
            return True, ""

    def start(self, trajectory):
        """Queue the trajectory for the motion thread; return once the controller took its
        first point. BackendError (nothing keeps running) when it refused or never answered."""
        ok, why = self.ready()
        if not ok:
            raise BackendError(why)
        with self._lock:
            stream = self._make_stream(trajectory, self._current_positions(self.clock()))
            self._pending.append(("run", stream))
        note = getattr(stream, "note", None)
        self._wake()
        if not stream.started.wait(self.start_timeout):
            with self._lock:
                self._pending = [c for c in self._pending if not (c[0] == "run" and c[1] is stream)]
            why = f"no reply from the controller to the first point within {self.start_timeout:.1f} s"
            self._abort_stream(why, ERROR_NO_REPLY, only=stream)
            stream.fail(why)
        if stream.error is not None:
            raise BackendError(stream.error)
        return note

    def stop(self):
        done, result = threading.Event(), {}
        with self._lock:
            self._stop_time = self.clock()
            self._freeze(self._stop_time)
            stream, self._stream = self._stream, None
            for c in self._pending:
                if c[0] == "run":
                    c[1].fail("stopped before it started")
            self._pending = [c for c in self._pending if c[0] != "run"]
            if not self._up["motion"]:
                return False
            # until the controller confirms the STOP, a connection lost meanwhile still cut
            # this trajectory (robot_status shows that, as without the stop)
            self._stopping = stream
            self._pending.append(("stop", done, result))
        if stream is not None:
            stream.fail("stopped before the controller took the first point")
        self._wake()
        done.wait(self.reply_timeout + 1.0)
        ok = bool(result.get("ok", False))
        if ok:
            with self._lock:
                if self._stopping is stream:
                    self._stopping = None
        return ok

    def busy(self):
        with self._lock:
            self._finish_if_done(self.clock())
            if self._stream is not None or any(c[0] == "run" for c in self._pending):
                return True
            return self._ctrl_status is not None and self._ctrl_status.in_motion == sm.TRI_TRUE

    def _standing(self):
        """Held under the lock: a position and a STATUS newer than the last stop arrived and
        the controller says the robot is not in motion (no STATUS: two equal positions)."""
        st = self._ctrl_status
        if self._pos_time <= self._stop_time:
            return False
        if st is not None and self._status_time > self._stop_time:
            return st.in_motion != sm.TRI_TRUE
        # a controller without STATUS: two equal positions after the stop
        return st is None and self._pos_still_since > self._stop_time

    def wait_standstill(self, timeout):
        deadline = self.clock() + timeout
        while True:
            with self._lock:
                if self._standing():
                    return True
            if self.clock() >= deadline or self._closed.is_set():
                return False
            time.sleep(0.002)

    def state(self):
        with self._lock:
            now = self.clock()
            self._finish_if_done(now)
            pos = self._current_positions(now)
            st = self._ctrl_status
            connected = self._up["motion"] and self._up["state"]
            if connected and st is not None:
                # the controller's STATUS as it reports it (industrial_msgs meaning)
                status = RobotStatus(_tri(st.in_motion), _tri(st.motion_possible), _tri(st.in_error),
                                     int(st.error_code), _tri(st.e_stopped), _tri(st.drives_powered),
                                     st.mode if st.mode in (sm.MODE_MANUAL, sm.MODE_AUTO) else sm.MODE_UNKNOWN)
            else:
                status = RobotStatus()      # no STATUS from the controller (or no connection): unknown
            desired_p = desired_v = None
            t = 0.0
            stream = self._stream or next((c[1] for c in self._pending if c[0] == "run"), None)
            if stream is not None:
                t = stream.time(now)
                desired_p, desired_v = stream.sampler.sample(t)
            vel = None if self._vel is None else self._vel.copy()
            return RobotState(pos, vel, status, desired_p, desired_v, t, self._known)

    def fault(self):
        """(error_code, reason) of the last refusal or abort (None once a trajectory was
        accepted since); while a connection is down, that (ERROR_NOT_CONNECTED)."""
        with self._lock:
            for kind in ("motion", "state"):
                if not self._up[kind]:
                    return (ERROR_NOT_CONNECTED, f"not connected to the controller's {kind} port "
                                                 f"{self.host}:{self.ports[kind]}")
            return self._fault

    def info(self):
        return (self.title, f"{self.host}:{self.ports['motion']} (motion), {self.ports['state']} (state)")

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
        """The trajectory is done once all of it was taken, its time is over, and a position
        (and STATUS, when the controller sends one) sampled after its end says it stands."""
        s = self._stream
        if s is None or not s.all_acknowledged or s.time(now) < s.sampler.end_time:
            return
        end = s.t0 + s.sampler.end_time
        if self._pos_time <= end:
            return
        if self._ctrl_status is not None and (self._status_time <= end or
                                              self._ctrl_status.in_motion == sm.TRI_TRUE):
            return
        if len(self.aux_index):
            self._pos[self.aux_index] = s.traj.positions[-1][self.aux_index]
        self._stream = None

    def _accepted(self, stream):
        """The controller took the first point: the trajectory is accepted."""
        with self._lock:
            self._fault = None
            self._stopping = None
        stream.started.set()

    def _abort_stream(self, why, code=None, only=None):
        """End the running trajectory here (the rest is not sent); with a code, latch the
        fault for robot_status until the next accepted trajectory."""
        with self._lock:
            s = self._stream
            if s is None and only is None and self._stopping is not None:
                s, self._stopping = self._stopping, None      # a STOP the controller never confirmed
                self._stream = s
            if s is None or (only is not None and s is not only):
                return
            self._freeze(self.clock())
            self._stream = None
            if code is not None:
                self._fault = (int(code), why)
        s.fail(why)
        self.log.error("trajectory aborted (%s): %d of %d points sent; the rest is discarded",
                       why, s.next, s.n)

    def _refused(self, conn, stream, why, code):
        """A controller refusal: abort the trajectory, latch the fault, stop the robot."""
        self._abort_stream(why, code, only=stream)
        self._send_stop(conn)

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
            if cmd[0] == "run":
                cmd[1].fail("no connection to the controller's motion port")
                self.log.error("trajectory dropped: no connection to the controller's motion port")
            else:
                cmd[-1]["ok"] = False
                cmd[-2].set()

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
                self._abort_stream("the motion connection dropped", ERROR_CONNECTION_LOST)
                self._refuse_commands()

    def _motion_session(self, conn):
        self._owed = 0                  # point requests sent on this connection and not yet answered
        while not self._closed.is_set():
            self._drain_wake()
            for cmd in self._take_commands():
                self._command(conn, cmd)
            self._send_stream(conn)
            for frame in conn.poll(self._poll_timeout(), wake=self._wake_r):
                self._motion_frame(conn, frame)
            self._check_reply_deadline(conn)

    def _command(self, conn, cmd):
        if cmd[0] == "abort":
            _, stream, why, code = cmd
            with self._lock:
                current = self._stream is stream
            if current:
                self._refused(conn, stream, why, code)
        elif cmd[0] == "stop":
            with self._lock:
                self._freeze(self.clock())
                self._stream = None
            cmd[2]["ok"] = self._send_stop(conn)
            cmd[1].set()
        elif cmd[0] == "run":
            with self._lock:
                self._stream = cmd[1]

    def _poll_timeout(self):
        """How long the motion loop waits for frames (or a command) before it goes round."""
        return 0.05

    def _send_stream(self, conn):
        """Streaming: the next point once the previous one was answered."""
        with self._lock:
            s = self._stream
            if s is None or s.outstanding is not None or s.next >= s.n:
                return
            i = s.next
            s.outstanding, s.next = i, i + 1
            s.sent_at = self.clock()
            if s.t0 is None:
                s.t0 = s.sent_at
        conn.send(conn.codec.pack(s.point(i), sm.SERVICE_REQUEST))
        self._owed += 1
        self.points_sent += 1

    def _check_reply_deadline(self, conn):
        with self._lock:
            s = self._stream
            late = s is not None and s.outstanding is not None and \
                self.clock() > s.reply_deadline(s.outstanding, self.reply_timeout)
        if late:
            self._refused(conn, s, f"no reply from the controller to point {s.outstanding}", ERROR_NO_REPLY)

    def _reply_sequence(self, codec, frame):
        """The sequence a JOINT_TRAJ_PT reply carries, None when it carries none (header-only
        or another type), which the reference client accepts as the reply too."""
        if frame.msg_type != sm.JOINT_TRAJ_PT or len(frame.payload) != codec.payload_size(sm.JOINT_TRAJ_PT):
            return None
        return codec.decode(frame).sequence

    def _answer_request(self, conn, frame):
        """A request from the controller: PING is answered SUCCESS, anything else FAILURE."""
        code = sm.SUCCESS if frame.msg_type == sm.PING else sm.FAILURE
        conn.send(conn.codec.reply(frame, code, b"" if code == sm.FAILURE else None))

    def _motion_frame(self, conn, frame):
        if frame.comm_type == sm.SERVICE_REQUEST:
            self._answer_request(conn, frame)
            return
        if frame.comm_type != sm.SERVICE_REPLY:
            return
        self._owed = max(0, self._owed - 1)
        seq = self._reply_sequence(conn.codec, frame)
        with self._lock:
            s = self._stream
            if s is None or s.outstanding is None or (seq is not None and seq != s.outstanding):
                return                      # unsolicited, or a reply to a point of an aborted trajectory
            i, s.outstanding = s.outstanding, None
        if frame.reply_code != sm.SUCCESS:
            self._refused(conn, s, f"the controller answered FAILURE to point {i}", ERROR_REFUSED)
        elif i == 0:
            self._accepted(s)

    def _await_reply(self, conn, accept, timeout):
        """The first SERVICE_REPLY frame `accept` takes within timeout s (requests from the
        controller are answered meanwhile), or None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for frame in conn.poll(deadline - time.monotonic()):
                if frame.comm_type == sm.SERVICE_REQUEST:
                    self._answer_request(conn, frame)
                elif frame.comm_type == sm.SERVICE_REPLY and accept(frame):
                    return frame
        return None

    def _send_stop(self, conn):
        """STOP_TRAJECTORY as a request; True once the controller confirmed it. Replies come
        in request order: while point requests are still unanswered (`_owed`), that many
        replies without a sequence (header-only) are theirs; a reply naming another sequence
        is a late one to a streamed point; any other reply is the STOP's."""
        codec = conn.codec
        conn.send(codec.pack(sm.JointTrajPt(sm.STOP_TRAJECTORY), sm.SERVICE_REQUEST))

        def is_stop_reply(frame):
            seq = self._reply_sequence(codec, frame)
            if seq == sm.STOP_TRAJECTORY:
                return True
            if seq is not None or self._owed > 0:
                self._owed = max(0, self._owed - 1)
                return False
            return True

        frame = self._await_reply(conn, is_stop_reply, self.reply_timeout)
        if frame is None:
            self.log.error("%s: no reply to STOP_TRAJECTORY within %.1f s", conn.name, self.reply_timeout)
            return False
        return frame.reply_code == sm.SUCCESS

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
        if frame.msg_type not in self.state_types:
            if frame.comm_type == sm.SERVICE_REQUEST:
                self._answer_request(conn, frame)
            return
        try:
            msg = codec.decode(frame)
        except sm.SimpleMessageError as exc:
            self.log.warning("%s: %s; frame dropped", conn.name, exc)
            if frame.comm_type == sm.SERVICE_REQUEST:
                conn.send(codec.reply(frame, sm.FAILURE, b""))
            return
        self._state_message(conn, frame.msg_type, msg)
        if frame.comm_type == sm.SERVICE_REQUEST:
            conn.send(codec.reply(frame, sm.SUCCESS))

    def _state_message(self, conn, msg_type, msg):
        with self._lock:
            if msg_type == sm.STATUS:
                self._set_status(conn, msg)
            elif msg_type == sm.JOINT_POSITION:
                self._set_positions(msg.joints, conn)
            elif msg_type == sm.JOINT_FEEDBACK:
                self._set_feedback(msg, conn)

    def _set_status(self, conn, msg):
        old = self._ctrl_status
        if msg.in_error == sm.TRI_TRUE and (old is None or old.in_error != sm.TRI_TRUE
                                             or old.error_code != msg.error_code):
            self.log.error("%s: the controller reports an error (error_code %d)", conn.name, msg.error_code)
        self._ctrl_status = msg
        self._status_time = self.clock()
        s = self._stream
        if s is not None:
            why = self._status_abort(old, msg)
            if why is not None:
                # the controller stopped (or will not move): nothing more of this trajectory goes out
                self._pending.append(("abort", s, why[0], why[1]))
                self._wake()

    def _set_feedback(self, msg, conn):
        if msg.valid_fields & sm.VALID_POSITION:
            self._set_positions(msg.positions, conn)
        if msg.valid_fields & sm.VALID_VELOCITY:
            vel = np.zeros(len(self.joints.names)) if self._vel is None else self._vel
            values = self._from_controller_velocity(list(msg.velocities[:len(self.slot_index)]))
            for slot, k in enumerate(self.slot_index):
                if k is not None:
                    vel[k] = values[slot]
            self._vel = vel

    def _set_positions(self, values, conn):
        values = self._from_controller(list(values[:len(self.slot_index)]))
        vals = [values[slot] for slot, k in enumerate(self.slot_index) if k is not None]
        if not all(math.isfinite(v) for v in vals):
            self.log.warning("%s: non-finite joint position from the controller ignored", conn.name)
            return
        same = True
        for slot, k in enumerate(self.slot_index):
            if k is not None:
                same = same and self._pos[k] == values[slot]
                self._pos[k] = values[slot]
        now = self.clock()
        if same and self._known:
            self._pos_still_since = now
        self._known = True
        self._pos_time = now


def _tri(v):
    return v if v in (sm.TRI_FALSE, sm.TRI_TRUE) else sm.TRI_UNKNOWN

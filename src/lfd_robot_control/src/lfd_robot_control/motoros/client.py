"""The Yaskawa Motoman back-end: motoman_driver's ROS side in front of MotoROS (YRC1000,
DX200, DX100, FS100): motion port 50240, state port 50241, the controller's byte order
(the FS100 is big-endian), float32.

The command sequence, as motoman_driver uses it:
- `enable()` (the robot_enable service): MOTO_MOTION_CTRL START_TRAJ_MODE (servos on, the
  INIT_ROS job started; the reply can take seconds); `disable()`: STOP_MOTION, then
  STOP_TRAJ_MODE. Nothing is enabled implicitly.
- per trajectory: CHECK_MOTION_READY (not ready: refused with MotoROS's reason); the start
  point as JOINT_TRAJ_PT_FULL sequence 0 (no motion; MotoROS checks it is the commanded
  position within START_MAX_PULSE_DEVIATION = 30 pulses: MotoPlus MotionServer.c/.h, else 3011);
  then the points 1..N, one request at a time. Each carries time_from_start, positions and
  velocities (MotoROS interpolates a cubic through both); a trajectory without velocities
  gets finite-difference ones. Times are rounded to whole milliseconds before sending
  (MotoROS truncates them to ms; rounding here keeps every segment's time what was asked,
  at least 1 ms). When the first point is farther than `start_point_tolerance` from where
  the robot stands, the server gives it a time > 0 (approach.py) and the start point is the
  robot's position at time 0, so the start check holds; motoman_driver itself refuses a
  first point more than 1e-4 rad (halved) from joint_states.
- a trajectory that replaces a running one: the server sends STOP_MOTION, waits for
  ROBOT_STATUS to report the robot standing (in_motion FALSE after the stop), and starts the
  new one from where the robot stopped (its start point is that position), as above.
- BUSY (the controller's single pending-point slot is taken) is retried every
  `busy_retry` s; a controller still BUSY `busy_margin` s after the previous point's time
  is stuck: the trajectory is aborted (ERROR_BUSY_TIMEOUT).
- any other result aborts the trajectory: the rest is not sent, STOP_MOTION is sent (the
  robot would otherwise run what was queued), and robot_status shows in_error with the
  MotoROS subcode (e.g. 3011, 5001) until the next accepted trajectory. A refusal of the
  ready check or the start point makes start() fail, so joint_path_command answers FAILURE.
- stop: STOP_MOTION (clears the queues of all groups; trajectory mode stays on).
- state: JOINT_FEEDBACK per group, JOINT_FEEDBACK_EX with two or more groups (every group
  is parsed and kept in `group_feedback`; `robot_id` selects the one this server drives),
  ROBOT_STATUS; alarms arrive there as in_error with the alarm code and abort a running
  trajectory.
"""
import threading

import numpy as np

from ..ros_industrial import message as sm
from . import message as mm
from ..interpolation import from_current
from ..ros_industrial.streaming import ERROR_BUSY_TIMEOUT, ERROR_NO_REPLY, SimpleMessageBackend, _Stream

VALID = sm.VALID_TIME | sm.VALID_POSITION | sm.VALID_VELOCITY


def finite_difference_velocities(times, positions):
    """Velocities for points that have none: central differences, zero at both ends."""
    vel = np.zeros_like(positions)
    if len(times) > 2:
        vel[1:-1] = (positions[2:] - positions[:-2]) / (times[2:] - times[:-2])[:, None]
    return vel


def whole_milliseconds(times):
    """Times rounded to whole ms, each at least 1 ms after the one before (MotoROS works in
    integer ms and drops a point whose time does not increase)."""
    ms = np.round(np.asarray(times, dtype=float) * 1000.0)
    for i in range(1, len(ms)):
        if ms[i] <= ms[i - 1]:
            ms[i] = ms[i - 1] + 1.0
    return ms / 1000.0


class MotomanStream(_Stream):
    """The JOINT_TRAJ_PT_FULL points of one trajectory: index 0 is the start point."""

    def __init__(self, backend, trajectory, current):
        super().__init__(backend, trajectory, current)
        times, pos = trajectory.times, trajectory.positions
        vel = trajectory.velocities
        if vel is None:
            vel = finite_difference_velocities(times, pos)
        times, pos, vel = from_current(times, pos, vel, current)
        times = whole_milliseconds(times)
        self.times, self.pos, self.vel = times, pos, vel
        self.n = len(times)
        self.robot_id = backend.robot_id
        self.busy_since = None

    def full_point(self, i):
        slots = self.slots
        p = [float(self.pos[i, k]) if k is not None else 0.0 for k in slots]
        v = [float(self.vel[i, k]) if k is not None else 0.0 for k in slots]
        return sm.JointTrajPtFull(self.robot_id, i, VALID, float(self.times[i]), p, v)


class MotomanBackend(SimpleMessageBackend):
    name = "motoros"
    title = "Yaskawa Motoman controller with MotoROS"
    default_ports = {"motion": mm.MOTION_PORT, "state": mm.STATE_PORT}
    state_types = (sm.STATUS, sm.JOINT_FEEDBACK, mm.JOINT_FEEDBACK_EX)
    stream_class = MotomanStream
    START_PULSES = 30                   # MotoROS: the start point within 30 pulses of the command

    def __init__(self, joints, robot_id=0, busy_retry=0.005, busy_margin=2.0, enable_timeout=10.0,
                 pulses_per_rad=None, **kw):
        if not 0 <= int(robot_id) < mm.MAX_GROUPS:
            raise ValueError(f"robot_id {robot_id}: MotoROS groups are 0..{mm.MAX_GROUPS - 1}")
        if pulses_per_rad is not None:
            ppr = np.atleast_1d(np.asarray(pulses_per_rad, dtype=float))
            if not np.all(np.isfinite(ppr) & (ppr > 0)):
                raise ValueError(f"pulses_per_rad must be positive, not {pulses_per_rad!r}")
            # 90 % of the 30 pulses of the smallest axis resolution
            self.start_point_tolerance = 0.9 * self.START_PULSES / float(np.max(ppr))
        else:
            self.start_point_tolerance = 1e-4   # motoman_driver's own start check (rad)
        self.robot_id = int(robot_id)
        self.busy_retry = float(busy_retry)
        self.busy_margin = float(busy_margin)
        self.enable_timeout = float(enable_timeout)
        self.group_feedback = {}            # robot_id -> latest GroupBlock / JointFeedback
        self.busy_replies = 0
        if kw.get("float_width", 4) != 4:
            raise ValueError("MotoROS speaks float32 simple_message only")
        kw["float_width"] = 4
        super().__init__(joints, **kw)

    def _make_codec(self, byte_order, float_width):
        return mm.MotoCodec(byte_order)

    def _status_refusal(self, st):
        """CHECK_MOTION_READY is MotoROS's own answer (with its subcode), asked per trajectory."""
        return None

    @property
    def start_timeout(self):
        return 2 * self.reply_timeout + 1.0

    # enable / disable (robot_enable, robot_disable) -----------------------------------------
    def _control(self, commands, timeout):
        """Run MOTION_CTRL commands in order on the motion thread; (ok, message)."""
        if not self._up["motion"]:
            return False, f"not connected to the controller's motion port {self.host}:{self.ports['motion']}"
        done, result = self._post(("ctrl", commands))
        if not done.wait(timeout + self.reply_timeout * len(commands) + 1.0):
            return False, "the motion thread did not answer"
        return result.get("ok", False), result.get("message", "")

    def _post(self, head):
        done, result = threading.Event(), {}
        with self._lock:
            self._pending.append(head + (done, result))
        self._wake()
        return done, result

    def enable(self):
        return self._control([mm.START_TRAJ_MODE], self.enable_timeout)

    def disable(self):
        self.stop()
        return self._control([mm.STOP_MOTION, mm.STOP_TRAJ_MODE], self.reply_timeout)

    # motion connection ----------------------------------------------------------------------
    def _command(self, conn, cmd):
        if cmd[0] == "ctrl":
            ok, texts = True, []
            for command in cmd[1]:
                timeout = self.enable_timeout if command == mm.START_TRAJ_MODE else self.reply_timeout
                reply = self._ctrl(conn, command, timeout)
                name = mm.COMMANDS[command]
                if reply is None:
                    ok = False
                    texts.append(f"{name}: no reply within {timeout:.1f} s")
                    break
                texts.append(f"{name}: {reply.text}")
                if reply.result != mm.RESULT_SUCCESS:
                    ok = False
                    break
            cmd[-1].update(ok=ok, message="; ".join(texts))
            cmd[-2].set()
        elif cmd[0] == "run":
            self._begin(conn, cmd[1])
        else:
            super()._command(conn, cmd)

    def _request(self, conn, message, timeout=None):
        """Send a request; its MOTO_MOTION_REPLY, or None without one in time."""
        conn.send(conn.codec.pack(message, sm.SERVICE_REQUEST))
        frame = self._await_reply(conn, lambda f: f.msg_type == mm.MOTO_MOTION_REPLY,
                                  self.reply_timeout if timeout is None else timeout)
        if frame is None:
            return None
        try:
            return conn.codec.decode(frame)
        except sm.SimpleMessageError as exc:
            self.log.warning("%s: bad MOTO_MOTION_REPLY dropped: %s", conn.name, exc)
            return None

    def _ctrl(self, conn, command, timeout=None):
        return self._request(conn, mm.MotionCtrl(self.robot_id, 0, command), timeout)

    def _begin(self, conn, s):
        """The ready check and the start point; the stream runs once both succeeded."""
        reply = self._ctrl(conn, mm.CHECK_MOTION_READY)
        if reply is None or reply.result != mm.RESULT_SUCCESS:
            why = ("no reply to CHECK_MOTION_READY" if reply is None else
                   f"the controller is not ready for motion: {reply.text}; call robot_enable "
                   f"(START_TRAJ_MODE) and check that the pendant is in REMOTE and PLAY without alarms")
            self._fault_now(why, ERROR_NO_REPLY if reply is None else reply.subcode)
            s.fail(why)
            return
        with self._lock:
            self._stream = s
        reply = self._request(conn, s.full_point(0))
        self.points_sent += 1
        if reply is None or reply.result != mm.RESULT_SUCCESS:
            why = "no reply to the start point" if reply is None else \
                f"the controller refused the start point: {reply.text}"
            if reply is not None and reply.subcode == mm.SUBCODE_START_POS:
                why += " (it must be the controller's commanded position within its tolerance)"
            self._abort_stream(why, ERROR_NO_REPLY if reply is None else reply.subcode, only=s)
            return
        with self._lock:
            s.next = 1
            s.t0 = self.clock()
        self._accepted(s)

    def _fault_now(self, why, code):
        with self._lock:
            self._fault = (int(code), why)
        self.log.error("trajectory refused: %s", why)

    def _send_stream(self, conn):
        """One point per call (so a stop between points is seen at once)."""
        with self._lock:
            s = self._stream
            if s is None or s.next >= s.n or not isinstance(s, MotomanStream):
                return
            i = s.next
        reply = self._request(conn, s.full_point(i))
        self.points_sent += 1
        with self._lock:
            if self._stream is not s:
                return                      # stopped meanwhile
        if reply is None:
            self._refused(conn, s, f"no reply to point {i}", ERROR_NO_REPLY)
        elif reply.result == mm.RESULT_SUCCESS:
            with self._lock:
                s.next, s.busy_since = i + 1, None
        elif reply.result == mm.RESULT_BUSY:
            self.busy_replies += 1
            now = self.clock()
            s.busy_since = s.busy_since or now
            due = s.t0 + float(s.times[i - 1]) + self.busy_margin
            if now > due:
                self._refused(conn, s, f"the controller stayed BUSY for point {i} for "
                                       f"{now - s.busy_since:.1f} s", ERROR_BUSY_TIMEOUT)
            else:
                conn.poll(self.busy_retry, wake=self._wake_r)
        else:
            self._refused(conn, s, f"the controller refused point {i}: {reply.text}", reply.subcode or reply.result)

    def _poll_timeout(self):
        """No waiting between points: each request already waited for its reply."""
        with self._lock:
            s = self._stream
            return 0.0 if s is not None and isinstance(s, MotomanStream) and s.next < s.n else 0.05

    def _motion_frame(self, conn, frame):
        if frame.comm_type == sm.SERVICE_REQUEST:
            self._answer_request(conn, frame)

    def _check_reply_deadline(self, conn):
        """Requests wait for their reply in place (_request)."""

    def _send_stop(self, conn):
        reply = self._ctrl(conn, mm.STOP_MOTION)
        if reply is None:
            self.log.error("%s: no reply to STOP_MOTION within %.1f s", conn.name, self.reply_timeout)
            return False
        if reply.result != mm.RESULT_SUCCESS:
            self.log.error("%s: STOP_MOTION answered %s", conn.name, reply.text)
        return reply.result == mm.RESULT_SUCCESS

    # state connection -----------------------------------------------------------------------
    def _state_message(self, conn, msg_type, msg):
        with self._lock:
            if msg_type == sm.STATUS:
                self._set_status(conn, msg)     # an alarm, e-stop or not-ready aborts the stream
            elif msg_type == sm.JOINT_FEEDBACK:
                self._group(conn, msg)
            else:
                for block in msg.groups:
                    self._group(conn, block)

    def _status_abort(self, old, new):
        why = super()._status_abort(old, new)
        if why is not None and new.in_error == sm.TRI_TRUE:
            return f"controller alarm {new.error_code}", new.error_code or why[1]
        return why

    def _group(self, conn, fb):
        self.group_feedback[int(fb.robot_id)] = fb
        if fb.robot_id == self.robot_id:
            self._set_feedback(fb, conn)

    def info(self):
        return (self.title, f"{self.host}:{self.ports['motion']} (motion), {self.ports['state']} (state); "
                            f"group {self.robot_id}, {self.codecs['motion'].byte_order}-endian")


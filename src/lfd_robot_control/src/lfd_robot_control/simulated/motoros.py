"""A strict simulated Yaskawa Motoman controller running MotoROS 1.9.12: the test oracle for
the ROS-side MotoROS client. It refuses what MotoROS refuses, with the same result codes and
subcodes, and moves like MotoROS's interpolation does.

Ports (all on --host): motion 50240 (1 client), state 50241 (4 clients), I/O 50242 (1 client).
A client beyond the limit: when any increment queue has data the NEW socket is closed, else the
OLD connection (state port: the oldest, slot 0) is closed and the new one accepted. Byte order is
the controller's (`byte_order`, the FS100 is big-endian), ints and float32.

Motion port (`received` records every message, `replies` every MOTO_MOTION_REPLY sent):
- PING -> header-only reply; JOINT_TRAJ_PT_FULL (14), MOTO_MOTION_CTRL (2001),
  JOINT_TRAJ_PT_FULL_EX (2016), MOTO_SELECT_TOOL (2018) -> MOTO_MOTION_REPLY (76 bytes,
  reply_code always 1, the result in the payload); the I/O requests 2003/2005/2007/2009 are
  answered as on the I/O port; 13, 15, 2002, 2017 -> connection closed without reply;
  2020 GET_DH_PARAMETERS -> the simulator has no DH parameters, which MotoROS treats as a failed
  read: connection closed without reply; any other type -> INVALID 3 / 3003 with robot_id -1,
  sequence -1, command = the type.
- Every message whose comm_type is not SERVICE_REPLY is answered (TOPIC too); a SERVICE_REPLY
  is processed but not answered.
- A payload shorter than the type needs -> INVALID 3 / 3001 MSGSIZE. The reply echoes what
  MotoROS's zero-filled receive buffer holds: for 2001/14/2016/2018 robot_id 0 and the
  sequence (and, for 2001, command) fields as far as they arrived, 0 for missing bytes;
  other types robot_id -1, sequence -1, command = the type.
- MOTION_CTRL: CHECK_MOTION_READY (0, or 2 FALSE / NOT_READY subcode), CHECK_QUEUE_CNT
  (0 / increments queued; 2 / -1 for an invalid group), STOP_MOTION (clears every group's
  queue and pending point, the robot holds its commanded position, trajectory mode stays on),
  START_SERVOS, STOP_SERVOS, RESET_ALARM, START_TRAJ_MODE, STOP_TRAJ_MODE (2 while a queue has
  data), DISCONNECT (as STOP_TRAJ_MODE, on success closed without reply); an unknown command
  re-sends the previous reply of this connection (MotoROS builds no reply; the last reply it
  built - sent or not - goes out again), 3 / 3000 when there is none.

Controller state: servo off, PLAY, REMOTE, INIT_ROS job not running, so CHECK_MOTION_READY
answers 2 / 5006. "Motion ready" = job running and waiting at its WAIT and REMOTE and no
INC_MOVE_ERROR latch. NOT_READY subcodes, first match wins: 5001 alarm, 5002 error, 5003
E-stop, 5004 not PLAY, 5005 not REMOTE, 5006 servo off, 5007 HOLD, 5012 increment rejected,
5008 job not running, 5009 job not waiting, else 5000 (PFL 5011 and SKILLSEND 5010 are not
simulated). START_TRAJ_MODE: already ready -> 0; job running -> 5; E-stop, HOLD or not REMOTE
-> 5 / subcode; else cancel the error, reset the alarm, servo on (`servo_on_delay` s), clear
the queues, record the commanded position, start the job: 0, or 5 / 5004 in TEACH (MotoROS
polls 5 s for the job, the simulator does not wait). STOP_TRAJ_MODE ends the job (5008 after).
START_SERVOS: 2 under E-stop or an alarm, else servo on -> 0; STOP_SERVOS: STOP_MOTION, servo
off, job ended -> 0; RESET_ALARM: alarm and error reset -> 0 (the job stays ended).

Points (JOINT_TRAJ_PT_FULL), checked in this order: not ready -> 5 / subcode; invalid group ->
3 / 3004; valid_fields without TIME|POSITION|VELOCITY -> 3 / 3015; time >= 14400 s -> 3 / 3016;
sequence < 0 -> 3 / 3005. Sequence 0 = trajectory start, never moves: it first sets the
group's interpolation state (time, positions, velocities; leftover time 0) and takes the
current commanded position as the increment base - as MotoROS does, also when the start is
then refused - then per axis: more than 30 pulses (`pulses_per_rad`) from the commanded
position -> 3 / 3011, |velocity| > `max_speed` -> 3 / 3013 (position, then speed, axis by
axis), else 0. Sequence > 0: pending-point slot occupied -> 1 BUSY (nothing consumed; send it
again); |velocity| > max_speed -> 3 / 3013; else 0. Sequence numbers are not checked for order
or gaps. A point with sequence > 0 always continues from the group's last interpolation state
(MotoROS does not check for a preceding start): the previous point, the refused or accepted
start, initially time 0 at the initial position at rest, or - after a STOP_MOTION or any other queue
clear - the last increment MotoROS had generated before the clear (its time, position and
velocity), with the increments taken relative to it (so the robot moves by the difference from
where it stopped, exactly as MotoROS's pulse increments do).

Interpolation, as MotoROS: times in int milliseconds, (int)(time*1000) computed in float32;
per axis a cubic through the previous and the new positions and velocities over
dt = t_new - t_prev (acceleration fields ignored); dt <= 0 -> warning, point dropped (still 0).
Samples every `interpolation_period` (whole ms) on a continuous grid: every sample strictly
before t_new is one increment, then one increment reaching t_new exactly, the remainder of the
clock period carried into the next segment (MotoROS's timeLeftover). Increments go into a FIFO
of `queue_size` per group; the pending-point slot stays occupied until all increments of its
segment have entered the FIFO. One interpolation clock (`interpolation_period` s of `clock`)
moves the robot by one increment while motion is ready and not `freeze()`d, and merges an
increment that completes a partial period with the next one (MotoROS's IncMoveTask rule), so
the robot stays on the time grid and reaches the last point exactly. All of this is evaluated
lazily from `clock` on every event and query (no 4 ms thread); an empty FIFO pauses the motion
and it resumes when increments arrive. A segment with non-finite values, or needing more than
twice `max_speed` between the points, is an increment the controller rejects: when it is
reached, INC_MOVE_ERROR is latched (not ready 5012 until START_TRAJ_MODE), the queues are
cleared and the robot stops (a segment merely above max_speed only logs a warning: what the
real controller does with such increments is unconfirmed).
`underruns` counts the accepted points (sequence > 0, not the first after a start or a queue
clear) that arrived after that group's FIFO had run empty since the previous accepted point,
i.e. streaming stalls mid-trajectory.

JOINT_TRAJ_PT_FULL_EX (payload 8 + 132 n, or the full 536): not ready -> NOT_READY (reply for
the last block's group); then per block invalid group -> 3 / 3004, group busy -> BUSY for the
whole message, missing fields -> 3 / 3015 (nothing applied yet); then each block is applied
(sequence 0 start, > 0 add, < 0 -> 3 / 3005; no time limit); processing stops at the first
failing block, earlier blocks stay applied; one reply for the last group processed.
num_groups > 4 -> 3 / 3001 (more data than MotoROS's buffer holds); num_groups <= 0 -> nothing
processed, the previous reply is re-sent (3 / 3000 when none). SELECT_TOOL: group 0..n-1 else
3 / 3004, tool 0..63 else 3 / 3017 -> 0.

State port: per client every `state_period` s: JOINT_FEEDBACK per group (valid_fields
POSITION|VELOCITY, time 0, the commanded position = feedback, commanded velocity), then
JOINT_FEEDBACK_EX (always 4 blocks) when n_groups >= 2, then ROBOT_STATUS (drives_powered =
servo on, e_stopped, error_code = the alarm code or 0, in_error = alarm, in_motion = a FIFO has
increments, mode 2 PLAY / 1 TEACH, motion_possible = motion ready; `status_override` forces
fields). All TOPIC, reply_code 0. It never reads; a failed send closes that connection.

Faults (`raise_alarm`, `set_estop`, `set_hold`, `set_remote`, `set_play`, `set_error`): each
clears all queues (the robot stops where it is). Alarm, E-stop, HOLD, TEACH, error and servo off
also stop the INIT_ROS job (recovery needs START_TRAJ_MODE); an alarm and an E-stop switch the
servos off. Leaving REMOTE leaves the job running (motion ready needs REMOTE; back in REMOTE it
is ready again) - unconfirmed. The motion connection closing stops the robot where it is; the
simulator also clears the queues (MotoROS leaves them; what a later reconnect then does is
unconfirmed).

I/O port and I/O memory: MotoPlus addresses with the YRC1000 ranges of MotoROS's IoServer.h
(bit addresses end in 0..7, a group address is a bit address / 10, writes only to general
outputs, network inputs, interface panel and M registers 1000000..1000559, a register number
< 1000000 gets 1000000 added, registers readable to 1000999); result codes 0 / 1001 / 1002 /
1003, header reply_code 1 or 2. Unknown or short requests -> type 2002, 60-byte payload
starting with result 3 and subcode 3003 / 3001, reply_code 1 (MotoROS's IoReply). Inputs read
0 unless set in `io_memory`.

Other deviations: frames are split by the length prefix (MotoROS reads by type size; the same
for well-formed traffic); frames the shared `Connection` finds malformed (bad comm_type or
reply_code, msg_type 0) are dropped unanswered and not recorded, an impossible length resets
the connection; surplus payload bytes beyond the type's size are ignored with a warning
(MotoROS would read them as the next message). Positions are not quantised to pulses.

API: MotorosController(...).start(); motion_port / state_port / io_port (0 = ephemeral, read
back); snapshot(group) -> (commanded positions, commanded velocities, moving = FIFO not empty);
queue_count(group); status() (the ROBOT_STATUS now); motion_ready(), not_ready_subcode();
received: one dict per motion-port message (t, msg_type, comm_type, robot_id, sequence, command,
time, positions, velocities, valid_fields, reply = (result, subcode), (result_code, 0) for I/O
replies, None without reply; FULL_EX adds num_groups and groups, SELECT_TOOL tool); replies:
(msg_type replied to, sequence, result, subcode) per MOTO_MOTION_REPLY sent; underruns; faults
raise_alarm(code), set_estop, set_remote, set_hold, set_play, set_error, freeze(on);
status_override; io_memory; close(). n_joints 1..8 (MotoPlus axes per group), n_groups 1..4.

Run: python -m lfd_robot_control.simulated.motoros [--motion-port 50240] [--state-port 50241]
[--io-port 50242] [--joints 6] [--groups 1] [--byte-order little|big] [--initial 0,0,...]
[--pulses-per-rad 1e5] [--max-speed 3] [--interpolation-period 0.004] [--queue-size 200] ...
"""
import argparse
import logging
import select
import socket
import struct
import sys
import threading
import time

import numpy as np

from ..motoros import message as mm
from ..ros_industrial import message as sm
from ..ros_industrial.connection import Connection, ConnectionClosed
from .base import SimServer, float_list
from .motoros_io import (BIT, GROUP, IO_OK, IO_READ_ADDRESS_INVALID, IO_WRITE_ADDRESS_INVALID,  # noqa: F401
                         IO_WRITE_VALUE_INVALID, PAYLOAD_MOTION_REPLY, READABLE_RANGES, REGISTER,
                         REGISTER_MAX_READ, REGISTER_MAX_WRITE, REGISTER_MIN, WRITABLE_RANGES,
                         WRITE_VALUE_MAX, MotorosIo, _Out, io_address_valid)
from .motoros_motion import INT_MIN, REJECT_SPEED_FACTOR, GroupMotion, time_ms  # noqa: F401

log = logging.getLogger("lfd_robot_control.simulated.motoros")

REQUIRED_FIELDS = sm.VALID_TIME | sm.VALID_POSITION | sm.VALID_VELOCITY
MAX_TRAJECTORY_TIME = 14400.0       # s; JOINT_TRAJ_PT_FULL only
START_MAX_PULSE_DEVIATION = 30
MAX_TOOL = 63
MAX_AXES = 8                        # MotoPlus axes per control group

# payload bytes the motion server needs per type (FULL_EX: variable, checked by its handler)
PAYLOAD_CTRL, PAYLOAD_POINT, PAYLOAD_TOOL = 52, 136, 12
PAYLOAD_BLOCK = mm.GROUP_BLOCK_BYTES
ECHOING_TYPES = (mm.MOTO_MOTION_CTRL, sm.JOINT_TRAJ_PT_FULL, mm.JOINT_TRAJ_PT_FULL_EX, mm.MOTO_SELECT_TOOL)

# --- wire helpers ---------------------------------------------------------------------------

class _Session:
    """One motion or I/O connection and the last reply built on it."""

    def __init__(self, conn):
        self.conn = conn
        self.last = None


class MotorosController(MotorosIo, SimServer):
    def __init__(self, n_joints=6, n_groups=1, host="127.0.0.1", motion_port=mm.MOTION_PORT,
                 state_port=mm.STATE_PORT, io_port=mm.IO_PORT, byte_order="little", initial=None,
                 pulses_per_rad=1e5, max_speed=3.0, interpolation_period=0.004, queue_size=200,
                 state_period=0.025, servo_on_delay=0.05, logger=None, clock=time.monotonic, record=None):
        if not 1 <= int(n_joints) <= MAX_AXES:
            raise ValueError(f"n_joints must be 1..{MAX_AXES} (MotoPlus axes per group)")
        if not 1 <= int(n_groups) <= mm.MAX_GROUPS:
            raise ValueError(f"n_groups must be 1..{mm.MAX_GROUPS}")
        super().__init__(host, {"motion": motion_port, "state": state_port, "io": io_port})
        self.n, self.n_groups = int(n_joints), int(n_groups)
        self.codec = mm.MotoCodec(byte_order)
        e = "<" if byte_order == "little" else ">"
        self._i32 = struct.Struct(e + "i")
        self.log = logger or log
        self.clock = clock
        self.pulses_per_rad = np.broadcast_to(np.asarray(pulses_per_rad, dtype=float), (self.n,)).copy()
        self.max_speed = np.broadcast_to(np.asarray(max_speed, dtype=float), (self.n,)).copy()
        self.period_ms = max(1, int(round(float(interpolation_period) * 1000)))   # MotoROS: whole ms
        self.period = self.period_ms / 1000.0
        self.queue_size = max(1, int(queue_size))
        self.state_period = float(state_period)
        self.servo_on_delay = float(servo_on_delay)
        init = self._initial(initial)
        self.groups = [GroupMotion(init[g], self.period_ms, self.queue_size) for g in range(self.n_groups)]
        self._lock = threading.RLock()
        self._tick_time = self.clock()
        # controller state
        self.alarm_code = 0
        self.error = self.estop = self.hold = False
        self.remote = self.play = True
        self.servo_on = False
        self.job_running = self.job_waiting = False
        self.inc_move_error = False
        self._frozen = False
        self.status_override = {}
        self.io_memory = {}                      # address -> value (bits 0/1, M registers)
        # records
        self.received = []
        self.replies = []
        self.underruns = 0
        self.record_to(record)
        # networking
        self._motion = None                      # _Session
        self._io = None                          # _Session
        self._state = []                         # Connection, oldest first
        self._conn_lock = threading.Lock()
        self._motion_handlers = {
            sm.PING: (0, self._on_ping),
            sm.JOINT_TRAJ_PT_FULL: (PAYLOAD_POINT, self._on_point),
            mm.MOTO_MOTION_CTRL: (PAYLOAD_CTRL, self._on_motion_ctrl),
            mm.JOINT_TRAJ_PT_FULL_EX: (8, self._on_point_ex),
            mm.MOTO_SELECT_TOOL: (PAYLOAD_TOOL, self._on_select_tool),
            mm.MOTO_GET_DH_PARAMETERS: (0, self._on_dh_parameters),
        }
        self._io_handlers = {
            mm.MOTO_READ_IO_BIT: (4, self._io_read_bit),
            mm.MOTO_WRITE_IO_BIT: (8, self._io_write_bit),
            mm.MOTO_READ_IO_GROUP: (4, self._io_read_group),
            mm.MOTO_WRITE_IO_GROUP: (8, self._io_write_group),
            mm.MOTO_READ_MREGISTER: (4, self._io_read_register),
            mm.MOTO_WRITE_MREGISTER: (8, self._io_write_register),
        }
        for t in (mm.MOTO_READ_IO_BIT, mm.MOTO_WRITE_IO_BIT, mm.MOTO_READ_IO_GROUP, mm.MOTO_WRITE_IO_GROUP):
            self._motion_handlers[t] = self._io_handlers[t]
        self._commands = {
            mm.CHECK_MOTION_READY: self._cmd_check_motion_ready,
            mm.CHECK_QUEUE_CNT: self._cmd_check_queue_cnt,
            mm.STOP_MOTION: self._cmd_stop_motion,
            mm.START_SERVOS: self._cmd_start_servos,
            mm.STOP_SERVOS: self._cmd_stop_servos,
            mm.RESET_ALARM: self._cmd_reset_alarm,
            mm.START_TRAJ_MODE: self._cmd_start_traj_mode,
            mm.STOP_TRAJ_MODE: self._cmd_stop_traj_mode,
            mm.DISCONNECT: self._cmd_disconnect,
        }

    def _initial(self, initial):
        if initial is None:
            return np.zeros((self.n_groups, self.n))
        a = np.asarray(initial, dtype=float)
        if a.shape == (self.n,):
            return np.tile(a, (self.n_groups, 1))
        if a.shape == (self.n_groups, self.n):
            return a.copy()
        raise ValueError(f"initial positions of shape {a.shape}; ({self.n},) or "
                         f"({self.n_groups}, {self.n}) expected")

    # life cycle -------------------------------------------------------------------------
    def start(self):
        self._listen()
        self._spawn(self._accept_loop)
        self.log.info("simulated MotoROS controller on %s: motion %d, state %d, io %d (%d groups of "
                      "%d axes, %s-endian)", self.host, self.motion_port, self.state_port, self.io_port,
                      self.n_groups, self.n, self.codec.byte_order)
        return self

    @property
    def io_port(self):
        return self.ports["io"]

    def _open_connections(self):
        with self._conn_lock:
            return [s.conn for s in (self._motion, self._io) if s is not None] + list(self._state)

    # controller state ---------------------------------------------------------------------
    def _advance(self):
        """Run the interpolation clocks that passed since the last call."""
        ticks = int((self.clock() - self._tick_time) / self.period)
        if ticks <= 0:
            return
        self._tick_time += ticks * self.period
        if self._frozen or not self.motion_ready():
            return
        for g, group in enumerate(self.groups):
            rejected = group.consume(ticks)
            if rejected is not None:
                self.log.warning("group %d: the controller rejected an increment (%s); INC_MOVE_ERROR, "
                                 "motion stopped until START_TRAJ_MODE", g, rejected.rejected)
                self.inc_move_error = True
                self._clear_queues()
                return

    def _clear_queues(self):
        for group in self.groups:
            group.clear()

    def _has_data(self):
        return any(group.queued for group in self.groups)

    def motion_ready(self):
        return self.job_running and self.job_waiting and self.remote and not self.inc_move_error

    def not_ready_subcode(self):
        checks = ((self.alarm_code != 0, mm.NOT_READY_ALARM), (self.error, mm.NOT_READY_ERROR),
                  (self.estop, mm.NOT_READY_ESTOP), (not self.play, mm.NOT_READY_NOT_PLAY),
                  (not self.remote, mm.NOT_READY_NOT_REMOTE), (not self.servo_on, mm.NOT_READY_SERVO_OFF),
                  (self.hold, mm.NOT_READY_HOLD), (self.inc_move_error, 5012),
                  (not self.job_running, mm.NOT_READY_NOT_STARTED),
                  (not self.job_waiting, mm.NOT_READY_WAITING_ROS))
        return next((code for hit, code in checks if hit), mm.NOT_READY_UNSPECIFIED)

    def _stop_job(self):
        self.job_running = self.job_waiting = False

    def _fault(self, what, stop_job=True, servo_off=False):
        self._advance()
        if stop_job:
            self._stop_job()
        if servo_off:
            self.servo_on = False
        self._clear_queues()
        self.log.warning("controller: %s; queues cleared, motion stopped", what)

    def raise_alarm(self, code=4321):
        with self._lock:
            self.alarm_code = int(code)
            self._fault(f"alarm {code}", servo_off=True)

    def set_estop(self, on):
        with self._lock:
            self.estop = bool(on)
            if on:
                self._fault("E-stop", servo_off=True)

    def set_remote(self, on):
        with self._lock:
            was, self.remote = self.remote, bool(on)
            if was and not on:
                self._fault("left REMOTE", stop_job=False)

    def set_hold(self, on):
        with self._lock:
            self.hold = bool(on)
            if on:
                self._fault("HOLD")

    def set_play(self, on):
        with self._lock:
            was, self.play = self.play, bool(on)
            if was and not on:
                self._fault("left PLAY (TEACH mode)")

    def set_error(self, on):
        with self._lock:
            self.error = bool(on)
            if on:
                self._fault("error state")

    def freeze(self, on):
        with self._lock:
            self._advance()
            self._frozen = bool(on)

    def snapshot(self, group=0):
        """(commanded positions, commanded velocities, moving) of a group, now."""
        with self._lock:
            self._advance()
            g = self.groups[group]
            return g.cmd.copy(), g.cmd_vel.copy(), g.queued > 0

    def queue_count(self, group=0):
        """Increments in the group's FIFO now (what CHECK_QUEUE_CNT answers)."""
        with self._lock:
            self._advance()
            return self.groups[group].fifo_count()

    # accepting ----------------------------------------------------------------------------
    def _accept_loop(self):
        kinds = {s: k for k, s in self._listeners.items()}
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select(list(kinds), [], [], 0.2)
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                continue
            for lsock in readable:
                try:
                    sock, addr = lsock.accept()
                except OSError:
                    continue
                if self._stop.is_set():
                    sock.close()
                    return
                self._admit(kinds[lsock], sock, addr)

    def _admit(self, kind, sock, addr):
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        except OSError:
            pass
        conn = Connection(sock, self.codec, f"motoros {kind} port, client {addr[0]}:{addr[1]}", self.log)
        with self._lock:
            self._advance()
            busy = self._has_data()
        with self._conn_lock:
            full = (self._motion if kind == "motion" else self._io if kind == "io"
                    else (self._state[0] if len(self._state) >= 4 else None))
            if full is not None and busy:
                self.log.warning("%s: already connected and a queue has data; new client closed", conn.name)
                conn.close()
                return
            old = full.conn if isinstance(full, _Session) else full
            client = conn
            if kind == "state":
                if old is not None:
                    self._state.remove(old)
                self._state.append(conn)
            else:
                client = _Session(conn)
                setattr(self, "_" + kind, client)
        if old is not None:
            self.log.warning("%s: already connected; closing the old connection", conn.name)
            old.close()
        self.log.info("%s: connected", conn.name)
        target = {"motion": self._motion_loop, "io": self._io_loop, "state": self._state_loop}[kind]
        self._spawn(target, client)

    # request loops --------------------------------------------------------------------------
    def _request_loop(self, conn, handle):
        try:
            while not self._stop.is_set():
                for frame in conn.poll(0.1):
                    if not handle(frame):
                        return
        except ConnectionClosed as exc:
            if not self._stop.is_set():
                self.log.info("%s", exc)
        except Exception:                                    # a bug: log it, keep serving others
            self.log.exception("%s: internal error; connection closed", conn.name)
        finally:
            conn.close()

    def _motion_loop(self, session):
        try:
            self._request_loop(session.conn, lambda f: self._serve(session, f, self._motion_frame))
        finally:
            with self._conn_lock:
                current = self._motion is session
                if current:
                    self._motion = None
            if current and not self._stop.is_set():
                with self._lock:
                    self._advance()
                    self._clear_queues()
                self.log.info("motion connection closed: the robot stops where it is")

    def _io_loop(self, session):
        try:
            self._request_loop(session.conn, lambda f: self._serve(session, f, self._io_frame))
        finally:
            with self._conn_lock:
                if self._io is session:
                    self._io = None

    def _serve(self, session, frame, handle):
        """Handle one frame; False when the connection must close."""
        out = handle(session, frame)
        if out.data is not None:
            session.last = out
            if frame.comm_type != sm.SERVICE_REPLY:
                session.conn.send(out.data)
                if out.sequence is not None and session is self._motion:
                    with self._lock:
                        self.replies.append((frame.msg_type, out.sequence) + tuple(out.result))
        if out.close:
            self.log.warning("%s: closing the connection after %s", session.conn.name, frame.name)
        return not out.close

    # motion port ----------------------------------------------------------------------------
    def _motion_frame(self, session, frame):
        rec = self._record(frame)
        out = self._dispatch_motion(session, frame)
        with self._lock:
            rec["reply"] = out.result
            self.received.append(rec)
        self.write_record(rec)
        return out

    def _dispatch_motion(self, session, frame):
        t = frame.msg_type
        if t in mm.CLOSES_CONNECTION:
            self.log.warning("motion port: %s has no handler in MotoROS; connection closed", frame.name)
            return _Out(close=True)
        if t not in self._motion_handlers:
            self.log.warning("motion port: unknown message type %d; INVALID / 3003", t)
            return self._reply(-1, -1, t, mm.RESULT_INVALID, mm.SUBCODE_MSGTYPE)
        need, handler = self._motion_handlers[t]
        if len(frame.payload) < need:
            return self._msgsize(frame)
        return handler(session, frame)

    def _reply(self, robot_id, sequence, command, result, subcode):
        msg = mm.MotionReply(robot_id, sequence, command, result, subcode)
        data = self.codec.pack(msg, sm.SERVICE_REPLY, sm.SUCCESS)
        return _Out(data=data, result=(result, subcode), sequence=sequence)

    def _msgsize(self, frame):
        """INVALID / MSGSIZE, echoing MotoROS's zero-filled receive buffer."""
        t = frame.msg_type
        self.log.warning("motion port: %s payload of %d bytes lacks data the type needs; INVALID / 3001",
                         frame.name, len(frame.payload))
        if t not in ECHOING_TYPES:
            return self._reply(-1, -1, t, mm.RESULT_INVALID, mm.SUBCODE_MSGSIZE)
        p = frame.payload + bytes(PAYLOAD_CTRL)
        seq_at = {mm.MOTO_SELECT_TOOL: 8}.get(t, 4)
        command = self._i32.unpack_from(p, 8)[0] if t == mm.MOTO_MOTION_CTRL else t
        return self._reply(0, self._i32.unpack_from(p, seq_at)[0], command, mm.RESULT_INVALID,
                           mm.SUBCODE_MSGSIZE)

    def _surplus(self, frame, size):
        if len(frame.payload) > size:
            self.log.warning("%s: %d surplus payload bytes ignored (MotoROS would read them as the next "
                             "message)", frame.name, len(frame.payload) - size)
        return sm.Frame(frame.msg_type, frame.comm_type, frame.reply_code, frame.payload[:size])

    def _record(self, frame):
        rec = {"t": time.monotonic(), "msg_type": frame.msg_type, "comm_type": frame.comm_type,
               "robot_id": None, "sequence": None, "command": None, "time": None, "positions": None,
               "velocities": None, "valid_fields": None, "reply": None}
        p, t = frame.payload, frame.msg_type
        try:
            if t == mm.MOTO_MOTION_CTRL and len(p) >= PAYLOAD_CTRL:
                m = self.codec.decode(self._surplus_free(frame, PAYLOAD_CTRL))
                rec.update(robot_id=m.robot_id, sequence=m.sequence, command=m.command)
            elif t == sm.JOINT_TRAJ_PT_FULL and len(p) >= PAYLOAD_POINT:
                m = self.codec.decode(self._surplus_free(frame, PAYLOAD_POINT))
                rec.update(robot_id=m.robot_id, sequence=m.sequence, time=m.time,
                           valid_fields=m.valid_fields, positions=list(m.positions[:self.n]),
                           velocities=list(m.velocities[:self.n]))
            elif t == mm.JOINT_TRAJ_PT_FULL_EX:
                self._record_ex(rec, p)
            elif t == mm.MOTO_SELECT_TOOL and len(p) >= PAYLOAD_TOOL:
                m = self.codec.decode(self._surplus_free(frame, PAYLOAD_TOOL))
                rec.update(robot_id=m.group, sequence=m.sequence, tool=m.tool)
        except sm.SimpleMessageError:
            pass
        return rec

    @staticmethod
    def _surplus_free(frame, size):
        return sm.Frame(frame.msg_type, frame.comm_type, frame.reply_code, frame.payload[:size])

    def _record_ex(self, rec, p):
        if len(p) < 8:
            return
        num, seq = self._i32.unpack_from(p, 0)[0], self._i32.unpack_from(p, 4)[0]
        rec.update(sequence=seq, num_groups=num)
        if not 1 <= num <= mm.MAX_GROUPS or len(p) < 8 + PAYLOAD_BLOCK * num:
            return
        blocks = self._blocks(p, num)
        rec["groups"] = [{"robot_id": b.robot_id, "valid_fields": b.valid_fields, "time": b.time,
                          "positions": list(b.positions[:self.n]),
                          "velocities": list(b.velocities[:self.n])} for b in blocks]
        rec.update({k: rec["groups"][0][k] for k in ("robot_id", "valid_fields", "time", "positions",
                                                     "velocities")})

    def _blocks(self, p, num):
        frame = sm.Frame(mm.JOINT_TRAJ_PT_FULL_EX, sm.TOPIC, 0, p[:8 + PAYLOAD_BLOCK * num])
        return self.codec.decode(frame).groups

    def _previous_reply(self, session, what):
        if session.last is not None:
            self.log.warning("motion port: %s; MotoROS builds no reply and re-sends the previous one", what)
            return session.last
        self.log.warning("motion port: %s and no previous reply; INVALID / 3000", what)
        return None

    # PING, DH parameters, tool --------------------------------------------------------------
    def _on_ping(self, session, frame):
        if frame.payload:
            self._surplus(frame, 0)
        return _Out(data=self.codec.pack_frame(sm.PING, sm.SERVICE_REPLY, sm.SUCCESS))

    def _on_dh_parameters(self, session, frame):
        self.log.warning("motion port: GET_DH_PARAMETERS - the simulated controller has no DH "
                         "parameters (a failed read); connection closed without reply")
        return _Out(close=True)

    def _on_select_tool(self, session, frame):
        m = self.codec.decode(self._surplus(frame, PAYLOAD_TOOL))
        if not 0 <= m.group < self.n_groups:
            self.log.warning("SELECT_TOOL: group %d invalid; INVALID / 3004", m.group)
            return self._reply(m.group, m.sequence, frame.msg_type, mm.RESULT_INVALID, mm.SUBCODE_GROUPNO)
        if not 0 <= m.tool <= MAX_TOOL:
            self.log.warning("SELECT_TOOL: tool %d invalid; INVALID / 3017", m.tool)
            return self._reply(m.group, m.sequence, frame.msg_type, mm.RESULT_INVALID, mm.SUBCODE_TOOLNO)
        with self._lock:
            self.groups[m.group].tool = m.tool
        return self._reply(m.group, m.sequence, frame.msg_type, mm.RESULT_SUCCESS, 0)

    # MOTION_CTRL ------------------------------------------------------------------------------
    def _on_motion_ctrl(self, session, frame):
        m = self.codec.decode(self._surplus(frame, PAYLOAD_CTRL))
        command = self._commands.get(m.command)
        if command is None:
            prev = self._previous_reply(session, f"unknown MOTION_CTRL command {m.command}")
            if prev is not None:
                return prev
            return self._reply(m.robot_id, m.sequence, m.command, mm.RESULT_INVALID, 3000)
        result = command(m)
        if isinstance(result, _Out):
            return result
        res, sub = result
        if res != mm.RESULT_SUCCESS and m.command != mm.CHECK_QUEUE_CNT:
            self.log.warning("MOTION_CTRL %s: %s", mm.COMMANDS[m.command], mm.describe(res, sub))
        return self._reply(m.robot_id, m.sequence, m.command, res, sub)

    def _cmd_check_motion_ready(self, m):
        with self._lock:
            self._advance()
            if self.motion_ready():
                return mm.RESULT_SUCCESS, 0
            return mm.RESULT_FAILURE, self.not_ready_subcode()

    def _cmd_check_queue_cnt(self, m):
        with self._lock:
            self._advance()
            if not 0 <= m.robot_id < self.n_groups:
                return mm.RESULT_FAILURE, -1
            return mm.RESULT_SUCCESS, self.groups[m.robot_id].fifo_count()

    def _cmd_stop_motion(self, m):
        with self._lock:
            self._advance()
            self._clear_queues()
        return mm.RESULT_SUCCESS, 0

    def _servo_on(self):
        """Switch the servos on (taking servo_on_delay s, the lock released meanwhile); True
        when they are on. Refused under E-stop or an active alarm."""
        with self._lock:
            if self.servo_on:
                return True
            if self.estop or self.alarm_code:
                return False
        time.sleep(self.servo_on_delay)
        with self._lock:
            if self.estop or self.alarm_code:
                return False
            self.servo_on = True
            return True

    def _cmd_start_servos(self, m):
        return (mm.RESULT_SUCCESS, 0) if self._servo_on() else (mm.RESULT_FAILURE, 0)

    def _cmd_stop_servos(self, m):
        with self._lock:
            self._advance()
            self._clear_queues()
            self.servo_on = False
            self._stop_job()
        return mm.RESULT_SUCCESS, 0

    def _cmd_reset_alarm(self, m):
        with self._lock:
            self.alarm_code, self.error = 0, False
        return mm.RESULT_SUCCESS, 0

    def _cmd_start_traj_mode(self, m):
        with self._lock:
            self._advance()
            self.inc_move_error = False
            if self.motion_ready():
                return mm.RESULT_SUCCESS, 0
            if self.job_running or self.estop or self.hold or not self.remote:
                return mm.RESULT_NOT_READY, self.not_ready_subcode()
            self.error, self.alarm_code = False, 0
        if not self._servo_on():
            with self._lock:
                return mm.RESULT_NOT_READY, self.not_ready_subcode()
        with self._lock:
            self._advance()
            if self.estop or self.hold or not self.remote or not self.play:
                return mm.RESULT_NOT_READY, self.not_ready_subcode()
            self._clear_queues()
            for group in self.groups:
                group.prev = group.cmd.copy()
                group.offset = np.zeros_like(group.cmd)
            self.job_running = self.job_waiting = True
            self.log.info("START_TRAJ_MODE: INIT_ROS running, motion ready")
        return mm.RESULT_SUCCESS, 0

    def _cmd_stop_traj_mode(self, m):
        with self._lock:
            self._advance()
            if self._has_data():
                return mm.RESULT_FAILURE, 0
            self._clear_queues()
            self._stop_job()
        return mm.RESULT_SUCCESS, 0

    def _cmd_disconnect(self, m):
        res, sub = self._cmd_stop_traj_mode(m)
        if res == mm.RESULT_SUCCESS:
            self.log.info("MOTION_CTRL DISCONNECT: connection closed without reply")
            return _Out(close=True, result=(res, sub))
        return res, sub

    # points -------------------------------------------------------------------------------------
    def _on_point(self, session, frame):
        m = self.codec.decode(self._surplus(frame, PAYLOAD_POINT))
        res, sub = self._point(m.robot_id, m.sequence, m.valid_fields, m.time, m.positions,
                               m.velocities, check_time=True)
        return self._reply(m.robot_id, m.sequence, frame.msg_type, res, sub)

    def _point(self, group, sequence, valid_fields, t, positions, velocities, check_time):
        """The checks and the effect of one JOINT_TRAJ_PT_FULL; (result, subcode)."""
        with self._lock:
            self._advance()
            if not self.motion_ready():
                return self._refused(group, sequence, mm.RESULT_NOT_READY, self.not_ready_subcode())
            if not 0 <= group < self.n_groups:
                return self._refused(group, sequence, mm.RESULT_INVALID, mm.SUBCODE_GROUPNO)
            if valid_fields & REQUIRED_FIELDS != REQUIRED_FIELDS:
                return self._refused(group, sequence, mm.RESULT_INVALID, mm.SUBCODE_INSUFFICIENT)
            if check_time and t >= MAX_TRAJECTORY_TIME:
                return self._refused(group, sequence, mm.RESULT_INVALID, mm.SUBCODE_TIME)
            return self._apply(group, sequence, t, positions, velocities)

    def _apply(self, group, sequence, t, positions, velocities):
        pos = np.array(positions[:self.n], dtype=float)
        vel = np.array(velocities[:self.n], dtype=float)
        if sequence == 0:
            return self._start_point(group, sequence, t, pos, vel)
        if sequence > 0:
            return self._add_point(group, sequence, t, pos, vel)
        return self._refused(group, sequence, mm.RESULT_INVALID, mm.SUBCODE_SEQUENCE)

    def _refused(self, group, sequence, result, subcode, detail=""):
        self.log.warning("point %d for group %d refused: %s%s", sequence, group,
                         mm.describe(result, subcode), detail)
        return result, subcode

    def _start_point(self, group, sequence, t, pos, vel):
        g = self.groups[group]
        g.start(time_ms(t), pos, vel)
        with np.errstate(invalid="ignore", over="ignore"):
            pulses = np.abs(pos - g.cmd) * self.pulses_per_rad
        for axis in range(self.n):
            if not pulses[axis] <= START_MAX_PULSE_DEVIATION:
                return self._refused(group, sequence, mm.RESULT_INVALID, mm.SUBCODE_START_POS,
                                     f" (axis {axis}: {pos[axis]:.6f} vs commanded {g.cmd[axis]:.6f}, "
                                     f"{pulses[axis]:.0f} pulses)")
            if abs(vel[axis]) > self.max_speed[axis]:
                return self._speed_refused(group, sequence, axis, vel)
        return mm.RESULT_SUCCESS, 0

    def _speed_refused(self, group, sequence, axis, vel):
        return self._refused(group, sequence, mm.RESULT_INVALID, mm.SUBCODE_SPEED,
                             f" (axis {axis}: |{vel[axis]:.4f}| > {self.max_speed[axis]:.4f} rad/s)")

    def _add_point(self, group, sequence, t, pos, vel):
        g = self.groups[group]
        if g.busy():
            return mm.RESULT_BUSY, 0
        for axis in range(self.n):
            if abs(vel[axis]) > self.max_speed[axis]:
                return self._speed_refused(group, sequence, axis, vel)
        t_ms = time_ms(t)
        seg = g.add(t_ms, pos, vel)
        if seg is None:
            self.log.warning("point %d for group %d: time %d ms does not follow %d ms; dropped (SUCCESS)",
                             sequence, group, t_ms, g.t_ms)
            return mm.RESULT_SUCCESS, 0
        self._judge(group, sequence, seg)
        if g.accepted():
            self.underruns += 1
            self.log.warning("point %d for group %d: the increment queue had run empty (underrun)",
                             sequence, group)
        return mm.RESULT_SUCCESS, 0

    def _judge(self, group, sequence, seg):
        """Mark a segment whose increments the controller would refuse."""
        data = np.concatenate([seg.p0, seg.v0, seg.p1, seg.v1])
        if not np.all(np.isfinite(data)):
            seg.rejected = f"point {sequence}: non-finite position or velocity"
            return
        ratio = seg.peak_speed() / self.max_speed
        axis = int(np.argmax(np.where(np.isfinite(ratio), ratio, np.inf)))
        if not ratio[axis] <= REJECT_SPEED_FACTOR:
            seg.rejected = (f"point {sequence}: axis {axis} needs {ratio[axis]:.3g} x its max speed "
                            f"between the points")
        elif ratio[axis] > 1 + 1e-6:
            self.log.warning("point %d for group %d: the interpolation reaches %.3f x the max speed of "
                             "axis %d between the points", sequence, group, ratio[axis], axis)

    def _on_point_ex(self, session, frame):
        p = frame.payload
        num, seq = self._i32.unpack_from(p, 0)[0], self._i32.unpack_from(p, 4)[0]
        size = 8 + PAYLOAD_BLOCK * max(num, 0)
        if num > mm.MAX_GROUPS or len(p) < size:
            return self._msgsize(frame)
        if num <= 0:
            prev = self._previous_reply(session, f"JOINT_TRAJ_PT_FULL_EX with num_groups {num}")
            return prev if prev is not None else self._reply(0, seq, frame.msg_type, mm.RESULT_INVALID, 3000)
        if len(p) != 8 + PAYLOAD_BLOCK * mm.MAX_GROUPS:
            self._surplus(frame, size)
        blocks = self._blocks(p, num)
        group, res, sub = self._point_ex(seq, blocks)
        return self._reply(group, seq, frame.msg_type, res, sub)

    def _point_ex(self, seq, blocks):
        """(group replied for, result, subcode) of a FULL_EX message."""
        with self._lock:
            self._advance()
            if not self.motion_ready():
                last = blocks[-1].robot_id
                return (last,) + self._refused(last, seq, mm.RESULT_NOT_READY, self.not_ready_subcode())
            for b in blocks:
                precheck = self._precheck_block(b)
                if precheck is not None:
                    return (b.robot_id,) + (precheck if precheck[0] == mm.RESULT_BUSY else
                                            self._refused(b.robot_id, seq, *precheck))
            for b in blocks:
                res, sub = self._apply(b.robot_id, seq, b.time, b.positions, b.velocities)
                if res != mm.RESULT_SUCCESS:
                    return b.robot_id, res, sub
            return blocks[-1].robot_id, mm.RESULT_SUCCESS, 0

    def _precheck_block(self, b):
        if not 0 <= b.robot_id < self.n_groups:
            return mm.RESULT_INVALID, mm.SUBCODE_GROUPNO
        if self.groups[b.robot_id].busy():
            return mm.RESULT_BUSY, 0
        if b.valid_fields & REQUIRED_FIELDS != REQUIRED_FIELDS:
            return mm.RESULT_INVALID, mm.SUBCODE_INSUFFICIENT
        return None

    # I/O ----------------------------------------------------------------------------------------
    def status(self):
        """The ROBOT_STATUS now (status_override applied)."""
        with self._lock:
            self._advance()
            st = sm.Status(drives_powered=int(self.servo_on), e_stopped=int(self.estop),
                           error_code=self.alarm_code, in_error=int(self.alarm_code != 0),
                           in_motion=int(self._has_data()),
                           mode=sm.MODE_AUTO if self.play else sm.MODE_MANUAL,
                           motion_possible=int(self.motion_ready()))
            for k, v in dict(self.status_override).items():
                setattr(st, k, v)
        return st

    def state_frames(self):
        """One cycle of the state server: JOINT_FEEDBACK per group, FEEDBACK_EX (>= 2 groups),
        ROBOT_STATUS."""
        with self._lock:
            self._advance()
            blocks = [mm.GroupBlock(g, sm.VALID_POSITION | sm.VALID_VELOCITY, 0.0, list(grp.cmd),
                                    list(grp.cmd_vel)) for g, grp in enumerate(self.groups)]
            status = self.status()
        out = b"".join(self.codec.pack(sm.JointFeedback(b.robot_id, b.valid_fields, b.time, b.positions,
                                                        b.velocities)) for b in blocks)
        if self.n_groups >= 2:
            out += self.codec.pack(mm.JointFeedbackEx(blocks))
        return out + self.codec.pack(status)

    def _state_loop(self, conn):
        try:
            while not self._stop.is_set() and not conn.closed:
                conn.send(self.state_frames())
                self._stop.wait(self.state_period)
        except ConnectionClosed as exc:
            if not self._stop.is_set():
                self.log.info("%s", exc)
        except Exception:
            self.log.exception("%s: internal error; connection closed", conn.name)
        finally:
            conn.close()
            with self._conn_lock:
                if conn in self._state:
                    self._state.remove(conn)


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m lfd_robot_control.simulated.motoros",
                                 description="Simulated Yaskawa controller running MotoROS 1.9.12.")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    ap.add_argument("--motion-port", type=int, default=mm.MOTION_PORT)
    ap.add_argument("--state-port", type=int, default=mm.STATE_PORT)
    ap.add_argument("--io-port", type=int, default=mm.IO_PORT)
    ap.add_argument("--joints", type=int, default=6, help="axes per control group (<= 8)")
    ap.add_argument("--groups", type=int, default=1, help="control groups (1..4)")
    ap.add_argument("--byte-order", choices=("little", "big"), default="little",
                    help="the controller's byte order (FS100: big)")
    ap.add_argument("--initial", default="", help="comma-separated initial joint positions (every group)")
    ap.add_argument("--pulses-per-rad", type=float, default=1e5)
    ap.add_argument("--max-speed", type=float, default=3.0, help="axis max speed, rad/s")
    ap.add_argument("--interpolation-period", type=float, default=0.004, help="s")
    ap.add_argument("--queue-size", type=int, default=200, help="increments per group FIFO")
    ap.add_argument("--state-period", type=float, default=0.025, help="s between state messages")
    ap.add_argument("--servo-on-delay", type=float, default=0.05, help="s")
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    ctl = MotorosController(args.joints, args.groups, args.host, args.motion_port, args.state_port,
                            args.io_port, args.byte_order, float_list(args.initial), args.pulses_per_rad,
                            args.max_speed, args.interpolation_period, args.queue_size,
                            args.state_period, args.servo_on_delay)
    return ctl.serve_until_signalled()


if __name__ == "__main__":
    sys.exit(main())

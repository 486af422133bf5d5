"""The KUKA back-end: kuka_rsi_hw_interface's side of RSI on a KRC4 (XML over UDP).

As kuka_rsi_hw_interface does it (kuka_hardware_interface.cpp):
- this side listens on a UDP address and port (`rsi/listen_address`, `rsi/listen_port`,
  49152 as in ros_rsi_ethernet.xml); the controller's RSI program (RSI_ON, RSI_MOVECORR)
  sends a `<Rob>` datagram every cycle (4 ms) and expects the answer within that cycle;
- the answer carries AK: per axis, the commanded position in degrees minus ASPos as it was in
  the first datagram (the setpoint at RSI start), and the IPOC of the datagram it answers;
  the controller counts a late answer (its Delay D) and stops RSI after `Timeout` (100) of them;
- positions reported are AIPos (degrees -> rad).
What this back-end adds:
- a trajectory is sampled at each datagram's arrival (cubic Hermite with velocities, linear
  otherwise) and the step from one cycle to the next is never larger than the joint's
  velocity limit x the time since the previous datagram (a late or lost cycle cannot
  turn into a jump);
- stop() holds the commanded position where the trajectory is at that instant; it is
  confirmed by the next answer sent with it;
- no datagram for `state_timeout` s means RSI stopped at the controller (RSI_OFF, a stop,
  an e-stop, too many late answers): a running trajectory is aborted with the reason, and
  commands are refused until datagrams come again, which is a new RSI session (its own
  start setpoint);
- lost cycles (IPOC gaps) and the controller's late count are kept (`cycles_lost`,
  `late_count`) and reported in the state's fault while a trajectory runs;
- the cell's joint convention applies (identity for KUKA arms);
- RSI reports no status flags: robot_status has motion_possible TRUE while datagrams
  arrive, everything else UNKNOWN.
"""
import logging
import math
import socket
import sys
import threading
import time

import numpy as np

from ..backend import TRI_TRUE, Backend, BackendError, RobotState, RobotStatus
from ..interpolation import Sampler, from_current
from . import message as rsi

log = logging.getLogger("lfd_robot_control.kuka_rsi.client")

ERROR_NOT_CONNECTED = -1001
ERROR_CONNECTION_LOST = -1002
ERROR_LATE = -1008               # the controller counted late answers during the trajectory
SWITCH_INTERVAL = 0.0005         # s: the longest another Python thread may hold up the answer


class _Run:
    def __init__(self, trajectory, current):
        times, pos, vel = trajectory.times, trajectory.positions, trajectory.velocities
        self.sampler = Sampler(*from_current(times, pos, vel, current))
        self.t0 = None                   # clock time of trajectory time 0 (the first datagram after start)
        self.started = threading.Event()
        self.late_at_start = None

    def time(self, now):
        return 0.0 if self.t0 is None else now - self.t0


class RsiBackend(Backend):
    name = "kuka_rsi"
    title = "KUKA KRC4 with RSI (kuka_rsi_hw_interface)"
    default_ports = {"motion": rsi.DEFAULT_PORT}

    def __init__(self, joints, host="127.0.0.1", motion_port=None, state_port=None, state_timeout=0.5,
                 initial=None, convention=None, logger=None, clock=time.monotonic, reply_timeout=1.0,
                 byte_order=None, float_width=None, backoff_max=None, sen_type=rsi.SEN_TYPE):
        if len([n for n in joints.controller_slots if n]) != len(rsi.AXES) or \
                len(joints.controller_slots) != len(rsi.AXES):
            raise ValueError(f"RSI drives {len(rsi.AXES)} axes (A1..A6); controller_joint_names has "
                             f"{len(joints.controller_slots)}")
        if not (state_timeout and state_timeout > 0):
            raise ValueError("state_timeout must be > 0 s: RSI has no other sign that it stopped")
        self.joints = joints
        self.host = host
        self.port = int(motion_port or rsi.DEFAULT_PORT)
        self.state_timeout = float(state_timeout)
        self.reply_timeout = float(reply_timeout)
        self.convention = None if convention is None or convention.is_identity else convention
        self.log = logger or log
        self.clock = clock
        self.sen_type = sen_type
        self.ctrl = [joints.names.index(n) for n in joints.controller_slots]
        ctrl = set(self.ctrl)
        self.aux = np.array([i for i in range(len(joints.names)) if i not in ctrl], dtype=int)
        self._lock = threading.RLock()
        start = joints.default_positions() if initial is None else joints.clip(np.asarray(initial, float))
        self._pos = start.copy()
        self._cmd = None                 # commanded JointSet positions (None until the first datagram)
        self._start_setpoint = None      # ASPos (deg) of the session's first datagram
        self._last_rx = -math.inf
        self._last_ipoc = None
        self._ipoc_step = None
        self._run = None
        self._fault = None
        self._stop_time = -math.inf
        self._stop_confirmed = threading.Event()
        self._still_since = -math.inf
        self.cycles = 0
        self.cycles_lost = 0
        self.late_count = 0
        self.bad_datagrams = 0
        self.sessions = 0
        self._closed = threading.Event()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, self.port))
        self.port = self.sock.getsockname()[1]
        self.sock.settimeout(0.05)
        # the answer must go out within the RSI cycle (4 ms); Python's default thread switch
        # interval (5 ms) would let any other thread of the node hold it back past the cycle
        if sys.getswitchinterval() > SWITCH_INTERVAL:
            sys.setswitchinterval(SWITCH_INTERVAL)
        self._thread = threading.Thread(target=self._loop, daemon=True, name="rsi")
        self._thread.start()

    # conversion --------------------------------------------------------------------------
    def _to_controller_deg(self, q_ctrl):
        c = self.convention.to_controller(q_ctrl) if self.convention else q_ctrl
        return np.degrees(c)

    def _from_controller_deg(self, deg):
        q = np.radians(np.asarray(deg, dtype=float))
        return self.convention.from_controller(q) if self.convention else q

    # the Backend interface -----------------------------------------------------------------
    def _connected(self):
        return self._start_setpoint is not None and self.clock() - self._last_rx <= self.state_timeout

    def ready(self):
        with self._lock:
            if not self._connected():
                return False, (f"no RSI datagram from the controller on {self.host}:{self.port} within "
                               f"{self.state_timeout:.2f} s (is the RSI program running: RSI_ON, RSI_MOVECORR?)")
            return True, ""

    def start(self, trajectory):
        ok, why = self.ready()
        if not ok:
            raise BackendError(why)
        with self._lock:
            run = _Run(trajectory, self._cmd.copy())
            run.late_at_start = self.late_count
            self._run = run
        if not run.started.wait(self.reply_timeout):
            with self._lock:
                if self._run is run:
                    self._run = None
            raise BackendError(f"no RSI cycle within {self.reply_timeout:.1f} s to start the trajectory")
        with self._lock:
            self._fault = None
        return None

    def stop(self):
        with self._lock:
            now = self.clock()
            if self._run is not None and self._run.t0 is not None:
                self._cmd = self._sample(self._run, now)
            self._run = None
            self._stop_time = now
            self._stop_confirmed.clear()
            if not self._connected():
                return False
        return self._stop_confirmed.wait(max(self.reply_timeout, 0.1))

    def busy(self):
        self._check_silence()
        with self._lock:
            self._finish(self.clock())
            return self._run is not None

    def wait_standstill(self, timeout):
        deadline = self.clock() + timeout
        while self.clock() < deadline:
            with self._lock:
                if self._still_since > self._stop_time:
                    return True
            time.sleep(0.002)
        return False

    def state(self):
        self._check_silence()
        with self._lock:
            now = self.clock()
            self._finish(now)
            pos = self._pos.copy()
            desired_p = desired_v = None
            t = 0.0
            if self._run is not None:
                t = self._run.time(now)
                desired_p, desired_v = self._run.sampler.sample(t)
                if len(self.aux):
                    pos[self.aux] = desired_p[self.aux]
            elif self._cmd is not None and len(self.aux):
                pos[self.aux] = self._cmd[self.aux]
            status = RobotStatus(motion_possible=TRI_TRUE) if self._connected() else RobotStatus()
            return RobotState(pos, None, status, desired_p, desired_v, t, self._start_setpoint is not None)

    def fault(self):
        self._check_silence()
        with self._lock:
            if not self._connected():
                return (ERROR_NOT_CONNECTED, f"no RSI datagram from the controller on {self.host}:{self.port} "
                                             f"within {self.state_timeout:.2f} s")
            return self._fault

    def info(self):
        return (self.title, f"UDP {self.host}:{self.port} (this side listens; the controller's "
                            f"ros_rsi_ethernet.xml names it)")

    def close(self):
        self._closed.set()
        self._thread.join(timeout=2.0)
        self.sock.close()

    # the RSI cycle ---------------------------------------------------------------------------
    def _sample(self, run, now):
        p, _ = run.sampler.sample(run.time(now))
        return p

    def _finish(self, now):
        """The trajectory is done when its time is over and the command reached its end (the
        step limit may hold the command back after lost cycles)."""
        r = self._run
        if r is not None and r.t0 is not None and r.time(now) >= r.sampler.end_time and \
                np.array_equal(self._cmd, r.sampler.positions[-1]):
            self._run = None

    def _loop(self):
        while not self._closed.is_set():
            try:
                data, addr = self.sock.recvfrom(rsi.MAX_DATAGRAM + 1)
            except socket.timeout:
                self._check_silence()
                continue
            except OSError:
                if self._closed.is_set():
                    return
                raise
            try:
                state = rsi.parse_rob(data)
            except rsi.RsiMessageError as exc:
                self.bad_datagrams += 1
                self.log.warning("RSI datagram from %s:%d dropped: %s", addr[0], addr[1], exc)
                continue
            reply = self._cycle(state)
            try:
                self.sock.sendto(reply, addr)
            except OSError as exc:
                self.log.error("RSI answer to %s:%d not sent: %s", addr[0], addr[1], exc)
            with self._lock:
                if self._stop_time > -math.inf and not self._stop_confirmed.is_set():
                    self._stop_confirmed.set()

    def _check_silence(self):
        with self._lock:
            if self._start_setpoint is None or self.clock() - self._last_rx <= self.state_timeout:
                return
            run, self._run = self._run, None
            self._start_setpoint = None         # the next datagram starts a new RSI session
            why = (f"RSI stopped at the controller: no datagram for {self.state_timeout:.2f} s "
                   f"(RSI_OFF, a stop, an e-stop, or {self.late_count} late answers)")
            if run is not None:
                self._fault = (ERROR_CONNECTION_LOST, why)
                run.started.set()
        if run is not None:
            self.log.error("trajectory aborted: %s", why)
        else:
            self.log.warning("%s", why)

    def _cycle(self, state):
        """Handle one datagram under the lock; returns the answer."""
        with self._lock:
            now = self.clock()
            actual = self._from_controller_deg(state.actual)
            new_session = self._start_setpoint is None or (self._last_ipoc is not None and state.ipoc < self._last_ipoc)
            dt = now - self._last_rx if not new_session else 0.0
            if new_session:
                self._start_setpoint = np.asarray(state.setpoint, dtype=float)
                self._cmd = self._pos.copy()
                self._cmd[self.ctrl] = self._from_controller_deg(state.setpoint)
                self._last_ipoc, self._ipoc_step = None, None
                self.sessions += 1
                self.log.info("RSI session %d: the controller's setpoint at start %s deg", self.sessions,
                              ", ".join(f"{v:.3f}" for v in state.setpoint))
            elif self._last_ipoc is not None:
                step = state.ipoc - self._last_ipoc
                if self._ipoc_step is None or 0 < step < self._ipoc_step:
                    self._ipoc_step = step
                if self._ipoc_step and step > self._ipoc_step:
                    self.cycles_lost += step // self._ipoc_step - 1
            moved = not np.allclose(self._pos[self.ctrl], actual, atol=1e-9, rtol=0.0)
            self._pos[self.ctrl] = actual
            if not moved and not new_session:
                self._still_since = now
            if state.delay > self.late_count and self._run is not None:
                self._fault = (ERROR_LATE, f"the controller counted {state.delay} late RSI answers "
                                           f"(it stops RSI at its Timeout, 100 by default)")
            self.late_count = state.delay
            self._last_ipoc = state.ipoc
            self._last_rx = now
            self.cycles += 1
            run = self._run
            if run is not None:
                if run.t0 is None:
                    run.t0 = now
                    run.started.set()
                target = self._sample(run, now)
            else:
                target = self._cmd
            # never more than the velocity limit since the previous datagram
            if dt > 0:
                lim = self.joints.vmax * dt
                step = np.clip(target - self._cmd, -lim, lim)
                target = self._cmd + np.where(np.isfinite(lim), step, target - self._cmd)
            self._cmd = np.asarray(target, dtype=float).copy()
            self._finish(now)
            corr = self._to_controller_deg(self._cmd[self.ctrl]) - self._start_setpoint
            return rsi.pack_sen(corr, state.ipoc, self.sen_type)

"""A strict simulated KUKA KRC4 running the RSI program of kuka_rsi_hw_interface
(krl/KR_C4: ros_rsi.src, ros_rsi.rsi.xml, ros_rsi_ethernet.xml): the test oracle of the
`kuka_rsi` back-end.

- RSI_ON: the controller's setpoint now is the session's start (ASPos); every `cycle` s
  (4 ms on a KRC4, 12 ms in IPO mode) it sends `<Rob>` (AIPos, ASPos, Delay, IPOC) to the ROS
  side's address and port, IPOC growing by the cycle in ms;
- the answer must come within that cycle carrying that IPOC; a missing or late one is counted
  (Delay D) and the last correction is held (HOLDON); at `timeout` late answers (the ETHERNET
  object's Timeout, 100) RSI stops: no more datagrams;
- the axes go to start + AK (degrees), each at most `max_speed` x cycle per cycle; an AK beyond
  `max_correction` on an axis (AXISCORRMON) stops RSI with an error;
- faults for tests: `rsi_off()` (the program stops RSI, or an e-stop), `rsi_on()` (a new
  session from where the robot stands), `lose(n)` (the next n datagrams to the ROS side are
  lost), `reply_delay` (s the answers take on the way back; >= cycle makes each one late).
It stands on the simulated controllers' base (`base.SimServer`: its threads, `~record`, close,
the command-line life) but listens on no port: on RSI the controller sends first, to the ROS
side's address. The record holds every answer taken in time (IPOC, AK corrections in degrees).
Choices where facts are unconfirmed: the axis speed limit and the jump check are the
simulator's (a real drive faults on its own terms); ASPos stays the session's start (as
kuka_rsi_simulator has it); Cartesian fields are zero.
"""
import argparse
import logging
import select
import socket
import sys
import threading
import time

import numpy as np

from ..kuka_rsi import message as rsi
from .base import SimServer, float_list

log = logging.getLogger("lfd_robot_control.simulated.kuka_rsi")


class KukaRsiController(SimServer):
    def __init__(self, host="127.0.0.1", port=rsi.DEFAULT_PORT, initial=None, cycle=0.004, max_speed=3.0,
                 timeout=100, max_correction=360.0, logger=None, clock=time.monotonic, record=None):
        super().__init__(host, {})          # no port of its own: it sends to the ROS side
        self.record_to(record)
        self.target = (host, int(port))
        self.cycle = float(cycle)
        if not 0.001 <= self.cycle <= 0.1:
            raise ValueError("cycle must be 1..100 ms")
        self.max_speed = np.degrees(np.broadcast_to(np.asarray(max_speed, float), (6,)).copy())
        self.timeout = int(timeout)
        self.max_correction = float(max_correction)
        self.log = logger or log
        self.clock = clock
        init = np.zeros(6) if initial is None else np.asarray(initial, float)
        if init.shape != (6,):
            raise ValueError(f"{init.size} initial positions; RSI drives 6 axes")
        self._lock = threading.RLock()
        self.actual = np.degrees(init)
        self.start_setpoint = self.actual.copy()
        self.correction = np.zeros(6)
        self.ipoc = 0
        self.late = 0
        self.running = False
        self.stopped_reason = ""
        self.reply_delay = 0.0
        self._lose = 0
        self.received = []               # (ipoc, corrections) of every answer taken in time
        self.sent = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))

    # faults and control ----------------------------------------------------------------------
    def rsi_on(self):
        with self._lock:
            self.start_setpoint = self.actual.copy()
            self.correction = np.zeros(6)
            self.late = 0
            self.running, self.stopped_reason = True, ""
        self.log.info("RSI_ON: start setpoint %s deg", np.round(self.start_setpoint, 3))

    def rsi_off(self, reason="RSI_OFF"):
        with self._lock:
            self.running, self.stopped_reason = False, reason
        self.log.warning("RSI stopped: %s", reason)

    def lose(self, n):
        with self._lock:
            self._lose += int(n)

    def positions(self):
        """Axis positions in rad."""
        with self._lock:
            return np.radians(self.actual)

    def start(self):
        if sys.getswitchinterval() > 0.0005:      # its cycle must not wait for other threads
            sys.setswitchinterval(0.0005)
        self.rsi_on()
        self._spawn(self._loop, name="rsi-sim")
        return self

    def _open_connections(self):
        return [self.sock]

    def announcement(self):
        return f"sending RSI datagrams to {self.target[0]}:{self.target[1]} every {self.cycle * 1000:.0f} ms"

    # the cycle ----------------------------------------------------------------------------------
    def _loop(self):
        next_t = self.clock()
        while not self._stop.is_set():
            next_t += self.cycle
            with self._lock:
                running = self.running
                if running:
                    self.ipoc += int(round(self.cycle * 1000))
                    ipoc = self.ipoc
                    lost = self._lose > 0
                    self._lose -= 1 if lost else 0
                    data = rsi.pack_rob(rsi.RobState(ipoc, tuple(self.actual), tuple(self.start_setpoint), self.late))
            if running and not lost:
                try:
                    self.sock.sendto(data, self.target)
                    self.sent += 1
                except OSError:
                    pass
            answered = self._collect(ipoc if running else None, next_t) if running else False
            if not running:
                self._stop.wait(max(0.0, next_t - self.clock()))
                continue
            with self._lock:
                if not answered:
                    self.late += 1
                    if self.late >= self.timeout and self.running:
                        self.running, self.stopped_reason = False, f"{self.late} late answers (Timeout {self.timeout})"
                        self.log.error("RSI stopped: %s", self.stopped_reason)
                self._move()
            delay = next_t - self.clock()
            if delay < -5 * self.cycle:
                next_t = self.clock()    # this process fell behind: do not burst

    def _collect(self, ipoc, deadline):
        """Read answers until the cycle ends; True when the one for `ipoc` came in time."""
        got = False
        while True:
            left = deadline - self.clock()
            if left <= 0:
                return got
            try:
                readable, _, _ = select.select([self.sock], [], [], left)
            except (OSError, ValueError):
                return got
            if not readable:
                return got
            try:
                data, _ = self.sock.recvfrom(rsi.MAX_DATAGRAM + 1)
            except OSError:
                return got
            try:
                corr, their_ipoc = rsi.parse_sen(data)
            except rsi.RsiMessageError as exc:
                self.log.warning("RSI answer dropped: %s", exc)
                continue
            in_time = their_ipoc == ipoc and self.reply_delay < self.cycle
            if not in_time:
                continue                  # late: the controller counts it when the cycle ends
            with self._lock:
                self.received.append((their_ipoc, corr))
                self.write_record({"ipoc": their_ipoc, "corrections": list(corr)})
                corr = np.asarray(corr, float)
                bad = np.flatnonzero(np.abs(corr) > self.max_correction)
                if len(bad):
                    self.running = False
                    self.stopped_reason = (f"AXISCORRMON: A{bad[0] + 1} correction {corr[bad[0]]:.3f} deg "
                                           f"beyond {self.max_correction} deg")
                    self.log.error("RSI stopped: %s", self.stopped_reason)
                else:
                    self.correction = corr
            got = True

    def _move(self):
        goal = self.start_setpoint + self.correction
        step = np.clip(goal - self.actual, -self.max_speed * self.cycle, self.max_speed * self.cycle)
        self.actual = self.actual + step


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m lfd_robot_control.simulated.kuka_rsi",
                                 description="Simulated KUKA KRC4 running kuka_rsi_hw_interface's RSI program.")
    ap.add_argument("--host", default="127.0.0.1", help="the ROS side's address (rsi/listen_address)")
    ap.add_argument("--port", type=int, default=rsi.DEFAULT_PORT, help="the ROS side's port (rsi/listen_port)")
    ap.add_argument("--initial", default="", help="comma-separated axes in rad")
    ap.add_argument("--cycle", type=float, default=0.004, help="RSI cycle in s (0.004, or 0.012 in IPO mode)")
    ap.add_argument("--max-speed", type=float, default=3.0, help="axis speed limit in rad/s")
    ap.add_argument("--record", default=None, help="append every answer taken (JSON lines) to this file")
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    try:
        ctl = KukaRsiController(args.host, args.port, float_list(args.initial) or None, args.cycle, args.max_speed,
                                record=args.record)
    except ValueError as exc:
        print(f"kuka_rsi: {exc}", file=sys.stderr)
        return 2
    return ctl.serve_until_signalled()


if __name__ == "__main__":
    sys.exit(main())

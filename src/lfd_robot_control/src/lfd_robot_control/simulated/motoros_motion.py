"""MotoROS's motion of one control group, as the simulated controller (`motoros`) runs it:
integer-millisecond times, a cubic per segment through positions and velocities sampled on
the interpolation grid, the increment FIFO that drains one increment per clock, evaluated
lazily from the clock (facts: MotoROS 1.9.12 MotionServer.c, see `motoros`'s docstring)."""
import collections
import math

import numpy as np

REJECT_SPEED_FACTOR = 2.0           # segment speed (x max_speed) whose increments the controller rejects
INT_MIN = -2 ** 31                  # what a non-finite float becomes as a C int on x86


def time_ms(t):
    """MotoROS's (int)(time * 1000): the product in float32, truncated; INT_MIN when it does
    not fit an int (NaN, inf, huge)."""
    with np.errstate(over="ignore", invalid="ignore"):
        x = np.float32(t) * np.float32(1000.0)
    if not math.isfinite(x) or not INT_MIN <= x < 2 ** 31:
        return INT_MIN
    return int(x)


# --- interpolation ------------------------------------------------------------------------

class _Segment:
    """The increments of one point: k grid samples strictly before te, then one reaching te."""
    __slots__ = ("start", "count", "k", "period", "ts", "te", "first", "p0", "v0", "c1", "c2",
                 "p1", "v1", "offset", "leftover_after", "rejected")

    def time(self, j):
        return self.first + j * self.period if j < self.k else self.te

    def sample(self, j):
        """(time ms, position, velocity) of increment j, in trajectory space."""
        if j >= self.k:
            return self.te, self.p1, self.v1
        tau = (self.first + j * self.period - self.ts) / 1000.0
        with np.errstate(all="ignore"):           # garbage in (non-finite, huge): garbage out
            pos = self.p0 + self.v0 * tau + self.c1 * tau * tau / 2 + self.c2 * tau ** 3 / 6
            vel = self.v0 + self.c1 * tau + self.c2 * tau * tau / 2
        return self.first + j * self.period, pos, vel

    def peak_speed(self):
        """Per axis, the max |velocity| of the cubic over the segment."""
        span = (self.te - self.ts) / 1000.0
        peaks = np.maximum(np.abs(self.v0), np.abs(self.v1))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            tau = np.where(self.c2 != 0, -self.c1 / self.c2, -1.0)
            inside = (tau > 0) & (tau < span)
            v_mid = np.abs(self.v0 + self.c1 * tau + self.c2 * tau * tau / 2)
        return np.where(inside, np.maximum(peaks, v_mid), peaks)


class GroupMotion:
    """One control group: MotoROS's interpolation state, its pending point and increment FIFO,
    and the commanded position they produce, all evaluated lazily.

    Entries are counted globally (`total` accepted, `consumed` executed); the FIFO holds
    min(total - consumed, queue_size) of them, the rest belong to the pending point. Positions
    are in trajectory space; the robot is at entry + segment.offset (the increments are
    relative to MotoROS's prevPulsePos, which need not equal where the robot is)."""

    def __init__(self, initial, period_ms, queue_size):
        self.period = period_ms
        self.queue_size = queue_size
        self.cmd = np.array(initial, dtype=float)
        self.cmd_vel = np.zeros_like(self.cmd)
        self.segments = collections.deque()
        self.total = self.consumed = 0
        self.t_ms, self.pos, self.vel = 0, self.cmd.copy(), np.zeros_like(self.cmd)
        self.leftover = 0                       # ms of the clock period still open (timeLeftover_ms)
        self.q_time = 0                         # time of the last increment executed
        self.prev = self.cmd.copy()             # where the increments are counted from
        self.offset = np.zeros_like(self.cmd)   # robot position after the queue = prev + offset
        self.starved = False                    # the FIFO ran empty since the last accepted point
        self.fresh = True                       # no point accepted since the start / the last clear
        self.tool = 0

    # queue ------------------------------------------------------------------------------
    @property
    def queued(self):
        return self.total - self.consumed

    def fifo_count(self):
        return min(self.queued, self.queue_size)

    def busy(self):
        """The pending-point slot is occupied: its increments do not all fit the FIFO yet."""
        return self.queued > self.queue_size

    def _locate(self, index):
        for seg in self.segments:
            if index < seg.start + seg.count:
                return seg, index - seg.start
        raise IndexError(index)

    def _robot_after_queue(self):
        if not self.queued:
            return self.cmd.copy()
        seg = self.segments[-1]
        return seg.p1 + seg.offset

    # points -----------------------------------------------------------------------------
    def start(self, t_ms, pos, vel):
        """Sequence 0: the interpolation state is this point, the increments count from the
        commanded position (done before the start checks, as MotoROS does)."""
        end = self._robot_after_queue()
        self.t_ms, self.pos, self.vel = t_ms, pos.copy(), vel.copy()
        self.leftover = 0
        self.q_time = t_ms
        self.prev = self.cmd.copy()
        with np.errstate(all="ignore"):
            self.offset = end - self.cmd
        self.starved, self.fresh = False, True

    def add(self, t_ms, pos, vel):
        """A point with sequence > 0 from the current interpolation state; the new segment,
        or None when its time does not advance (dropped)."""
        ts, period = self.t_ms, self.period
        if t_ms - ts <= 0:
            return None
        inc0 = self.leftover or period
        first = ts + inc0
        k = 0 if first >= t_ms else -(-(t_ms - first) // period)
        leftover = self.leftover
        if k >= 1 and inc0 < period:
            leftover = 0
        if first + k * period > t_ms:
            leftover = first + k * period - t_ms
        span = (t_ms - ts) / 1000.0
        dp = pos - self.pos
        seg = _Segment()
        seg.start, seg.count, seg.k, seg.period = self.total, k + 1, k, period
        seg.ts, seg.te, seg.first = ts, t_ms, first
        seg.p0, seg.v0, seg.p1, seg.v1 = self.pos, self.vel, pos.copy(), vel.copy()
        with np.errstate(over="ignore", invalid="ignore"):
            seg.c1 = 6 * dp / span ** 2 - 2 * (vel + 2 * self.vel) / span
            seg.c2 = -12 * dp / span ** 3 + 6 * (self.vel + vel) / span ** 2
        seg.offset = self.offset.copy()
        seg.leftover_after = leftover
        seg.rejected = None
        self.segments.append(seg)
        self.total += seg.count
        self.t_ms, self.pos, self.vel, self.leftover = t_ms, seg.p1, seg.v1, leftover
        self.prev = seg.p1
        return seg

    def accepted(self):
        """Bookkeeping of an accepted point (sequence > 0): True when it is an underrun."""
        underrun = self.starved and not self.fresh
        self.starved = self.fresh = False
        return underrun

    # execution --------------------------------------------------------------------------
    def _merges(self, t):
        return self.q_time <= t and t - self.q_time <= self.period

    def consume(self, ticks):
        """Execute `ticks` interpolation clocks; the rejected segment reached, if any."""
        last = None
        while ticks > 0:
            if self.consumed >= self.total:
                self.starved = self.starved or not self.fresh
                break
            seg, j = self._locate(self.consumed)
            if seg.rejected:
                self._settle(last)
                return seg
            if j + 1 < seg.k and not self._merges(seg.time(j + 1)):
                m = min(ticks, seg.k - 1 - j)          # plain grid increments: one per clock
                self.consumed += m
                self.q_time = seg.time(j + m - 1)
                last, ticks = (seg, j + m - 1), ticks - m
                continue
            last = self._tick(seg, j)
            ticks -= 1
        self._settle(last)
        return None

    def _tick(self, seg, j):
        """One clock: this increment plus the following ones within the same period."""
        self.consumed += 1
        last, q_time = (seg, j), seg.time(j)
        while self.consumed < self.total:
            nseg, nj = self._locate(self.consumed)
            t = nseg.time(nj)
            if nseg.rejected or not self._merges(t):
                break
            self.consumed += 1
            last, q_time = (nseg, nj), t
        self.q_time = q_time
        return last

    def _settle(self, last):
        if last is not None:
            seg, j = last
            _, pos, vel = seg.sample(j)
            with np.errstate(all="ignore"):
                self.cmd = pos + seg.offset
            self.cmd_vel = vel.copy() if self.queued else np.zeros_like(self.cmd)
        elif not self.queued:
            self.cmd_vel = np.zeros_like(self.cmd)
        while self.segments and self.segments[0].start + self.segments[0].count <= self.consumed:
            self.segments.popleft()

    def clear(self):
        """Queue and pending point gone (STOP_MOTION, faults): the robot holds its commanded
        position; the interpolation state is the last increment that had been generated."""
        if self.queued > self.queue_size:
            seg, j = self._locate(self.consumed + self.queue_size - 1)
            self.t_ms, pos, vel = seg.sample(j)
            self.pos, self.vel = np.array(pos, dtype=float), np.array(vel, dtype=float)
            self.leftover = 0 if j < seg.k else seg.leftover_after
            self.prev = self.pos.copy()
        self.segments.clear()
        self.total = self.consumed = 0
        with np.errstate(all="ignore"):
            self.offset = self.cmd - self.prev
        self.cmd_vel = np.zeros_like(self.cmd)
        self.starved, self.fresh = False, True

"""The downloading simple_message back-end, as industrial_robot_client's
JointTrajectoryDownloader: every point of a trajectory as a JOINT_TRAJ_PT TOPIC message,
back to back and without replies, the first with sequence -1 (START_TRAJECTORY_DOWNLOAD),
the last with -3 (END_TRAJECTORY), the others their index; a 1-point trajectory is sent
twice (-1, then -3). The controller starts moving at the END. Stop is the STOP_TRAJECTORY
request (-4), as with streaming.

A trajectory longer than the controller's buffer (`max_points`) is sent in consecutive
downloads: each starts at the previous one's last point. It goes out only once the
controller confirmed the previous part reached its end: STATUS in_motion FALSE after that
part's time, a joint position within `part_end_tolerance` of the part's last point, and no
e-stop, error or "motion not possible". Otherwise (the robot was stopped mid-part by an
e-stop, a motion error or at the pendant) the rest is not sent: a controller would take the
next download from wherever the robot stands and jump to its first point. The robot stops
at each boundary (a controller cannot splice downloads), so the boundaries are put where
the trajectory stands still anyway when there is such a point in reach, else where it is
slowest; the start note says how many stops that makes.
"""
import numpy as np

from .. import waypoints
from . import message as sm
from .streaming import ERROR_NOT_AT_END, SimpleMessageBackend, _Stream


class DownloadStream(_Stream):
    """A trajectory sent as one or more whole downloads. `keep`: indices of the dense
    trajectory's points to send (all by default); the desired state follows the dense one."""

    def __init__(self, backend, trajectory, current, keep=None, max_points=None):
        super().__init__(backend, trajectory, current)
        self.keep = list(range(len(trajectory))) if keep is None else list(keep)
        self.parts = [(0, len(self.keep) - 1)]
        self.still_boundaries = 0           # boundaries where the plan stands still anyway
        if max_points and len(self.keep) > max_points:
            # split where the robot stands anyway (grasps, releases), so the stops cost nothing,
            # else where the path is slowest
            ctrl = self.ctrl
            times, pos = trajectory.times[self.keep], trajectory.positions[self.keep][:, ctrl]
            vel = None if trajectory.velocities is None else trajectory.velocities[self.keep][:, ctrl]
            still = waypoints.standstill(pos, vel)
            self.parts = waypoints.chunks(len(self.keep), max_points, still,
                                          waypoints.point_speeds(times, pos))
            self.still_boundaries = len(set(still) & {last for _, last in self.parts[:-1]})
        self.part = 0                       # index of the next part to send
        self.part_end = None                # clock time the part sent last is due to end
        self.part_end_time = float(trajectory.times[-1])   # its trajectory time at its end
        self.velocity_override = backend.download_velocity

    def part_points(self, k, current_ctrl):
        """(points, duration, trajectory time at its start) of part k: the JOINT_TRAJ_PT
        messages (controller units, download sequence numbers). current_ctrl: the robot's
        controller-joint positions, for the duration of a later part's first point."""
        first, last = self.parts[k]
        idx = [self.keep[j] for j in range(first, last + 1)]
        times = self.traj.times
        pts = []
        for j, i in enumerate(idx):
            if j == 0:
                dur = float(self.durations[0]) if i == 0 else self._full_speed_time(i, current_ctrl)
            else:
                dur = float(times[i] - times[idx[j - 1]])
            vel = self.velocity_fraction(i) if self.velocity_override is None else self.velocity_override
            pts.append(sm.JointTrajPt(j, self.joints(i), vel, dur))
        if len(pts) == 1:
            pts.append(sm.JointTrajPt(0, pts[0].joints, pts[0].velocity, pts[0].duration))
        pts[0].sequence = sm.START_TRAJECTORY_DOWNLOAD
        pts[-1].sequence = sm.END_TRAJECTORY
        t_start = 0.0 if first == 0 else float(times[idx[0]])     # trajectory time when the part goes out
        return pts, float(times[idx[-1]] - times[idx[0]]) + pts[0].duration, t_start

    def _full_speed_time(self, i, current_ctrl):
        gaps = np.abs(self.traj.positions[i, self.ctrl] - current_ctrl) / self.vmax[self.ctrl]
        gaps = gaps[np.isfinite(gaps)]
        return float(gaps.max()) if len(gaps) else 0.0

    def time(self, now):
        """Trajectory time; it waits at a part's end until the next part goes out (the
        joints the controller does not drive must not run ahead of the arm)."""
        return min(super().time(now), self.part_end_time)

    @property
    def all_sent(self):
        return self.part >= len(self.parts)

    @property
    def stops(self):
        """Stops the robot makes at download boundaries (beyond the trajectory's end)."""
        return len(self.parts) - 1

    @property
    def note(self):
        if self.stops == 0:
            return None
        return (f"{len(self.keep)} points in {len(self.parts)} downloads: the robot stops {self.stops} "
                f"time{'s' if self.stops != 1 else ''} at download boundaries ({self.still_boundaries} "
                f"where the plan stands still anyway)")


class DownloadBackend(SimpleMessageBackend):
    """Generic ROS-Industrial controller, each trajectory downloaded whole before it runs."""
    name = "ros_industrial_download"
    title = "ROS-Industrial simple_message controller (download)"
    download_velocity = None            # None: industrial_robot_client's velocity fraction
    max_points = None                   # the controller's trajectory buffer (None: unlimited)
    part_end_tolerance = 1e-3           # rad or m: how close to a part's end the robot must stand
    part_end_timeout = 2.0              # s after a part's time: its end must be confirmed by then

    def _make_stream(self, trajectory, current):
        return DownloadStream(self, trajectory, current, max_points=self.max_points)

    def _part_end_problem(self, s, now):
        """Held under the lock, for part s.part > 0: None while waiting, "" when the previous
        part is confirmed at its end, else why the rest must not be sent."""
        st = self._ctrl_status
        k = s.part                          # the part to send next; k - 1 ran last
        late = now > s.part_end + max(self.part_end_timeout, self.reply_timeout)
        standing = (now >= s.part_end and self._status_time > s.part_end and self._pos_time > s.part_end
                    and st is not None and st.in_motion != sm.TRI_TRUE)
        if not standing:
            if not late:
                return None
            return (f"the controller did not report the robot standing at the end of download {k} of "
                    f"{len(s.parts)} within {max(self.part_end_timeout, self.reply_timeout):.1f} s of its time")
        end = s.keep[s.parts[k - 1][1]]
        target = s.traj.positions[end, s.ctrl]
        here = self._pos[s.ctrl]
        off = np.abs(here - target)
        j = int(np.argmax(off))
        if off[j] > self.part_end_tolerance:
            return (f"download {k} of {len(s.parts)} did not reach its end: the robot stands "
                    f"{off[j]:.4f} {self.joints.unit(self.joints.names[s.ctrl[j]])} from it on "
                    f"'{self.joints.names[s.ctrl[j]]}' (stopped at the controller: e-stop, motion error "
                    f"or stop); the rest is not sent, the next download would jump to its first point")
        why = self._status_refusal(st)
        if why is None and st.in_error == sm.TRI_TRUE:
            why = f"the controller reports an error (error_code {st.error_code})"
        if why:
            return f"download {k} of {len(s.parts)} reached its end but {why}; the rest is not sent"
        return ""

    def _send_stream(self, conn):
        """Download the next part when the controller confirmed the previous one ended."""
        with self._lock:
            s = self._stream
            if s is None or s.all_sent:
                return
            now = self.clock()
            abort = self._part_end_problem(s, now) if s.part > 0 else ""
            if abort is None:
                return                      # the previous part is still running
            if not abort:
                current = self._pos[[k for k in self.slot_index if k is not None]]
                pts, duration, t_start = s.part_points(s.part, current)
                k, s.part = s.part, s.part + 1
                s.next = s.keep[s.parts[k][1]] + 1
                s.part_end_time = float(s.traj.times[s.keep[s.parts[k][1]]]) if s.part < len(s.parts) \
                    else float(s.sampler.end_time)
                s.t0 = now - t_start
                s.part_end = now + duration
        if abort:
            self._refused(conn, s, abort, ERROR_NOT_AT_END)
            return
        conn.send(b"".join(conn.codec.pack(p, sm.TOPIC) for p in pts))
        self.points_sent += len(pts)
        if k == 0:
            self._accepted(s)
        if len(s.parts) > 1:
            self.log.info("download %d of %d sent (%d points)", k + 1, len(s.parts), len(pts))
        if s.all_sent:
            with self._lock:
                s.next = s.n

    def _check_reply_deadline(self, conn):
        """Downloads get no replies."""

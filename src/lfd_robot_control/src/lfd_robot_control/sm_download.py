"""The downloading simple_message back-end, as industrial_robot_client's
JointTrajectoryDownloader: every point of a trajectory as a JOINT_TRAJ_PT TOPIC message,
back to back and without replies, the first with sequence -1 (START_TRAJECTORY_DOWNLOAD),
the last with -3 (END_TRAJECTORY), the others their index; a 1-point trajectory is sent
twice (-1, then -3). The controller starts moving at the END. Stop is the STOP_TRAJECTORY
request (-4), as with streaming.

A trajectory longer than the controller's buffer (`max_points`) is sent in consecutive
downloads: each starts at the previous one's last point and goes out once the controller
reports the robot standing there (STATUS in_motion FALSE after that part's time). The
robot stops at each boundary (a controller cannot splice downloads), so the boundaries are
put where the trajectory stands still anyway when there is such a point in reach.
"""
import numpy as np

from . import simple_message as sm
from . import waypoints
from .sm_client import SimpleMessageBackend, _Stream


class DownloadStream(_Stream):
    """A trajectory sent as one or more whole downloads. `keep`: indices of the dense
    trajectory's points to send (all by default); the desired state follows the dense one."""

    def __init__(self, backend, trajectory, current, keep=None, max_points=None):
        super().__init__(backend, trajectory, current)
        self.keep = list(range(len(trajectory))) if keep is None else list(keep)
        self.parts = [(0, len(self.keep) - 1)]
        if max_points and len(self.keep) > max_points:
            # split where the robot stands anyway (grasps, releases), so the stops cost nothing
            ctrl = self.ctrl
            vel = None if trajectory.velocities is None else trajectory.velocities[self.keep][:, ctrl]
            still = waypoints.standstill(trajectory.positions[self.keep][:, ctrl], vel)
            self.parts = waypoints.chunks(len(self.keep), max_points, still)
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


class DownloadBackend(SimpleMessageBackend):
    """Generic ROS-Industrial controller, each trajectory downloaded whole before it runs."""
    name = "ros_industrial_download"
    title = "ROS-Industrial simple_message controller (download)"
    download_velocity = None            # None: industrial_robot_client's velocity fraction
    max_points = None                   # the controller's trajectory buffer (None: unlimited)

    def _make_stream(self, trajectory, current):
        return DownloadStream(self, trajectory, current, max_points=self.max_points)

    def _send_stream(self, conn):
        """Download the next part when the robot finished the previous one."""
        with self._lock:
            s = self._stream
            if s is None or s.all_sent:
                return
            now = self.clock()
            if s.part > 0:
                st = self._ctrl_status
                if now < s.part_end or self._status_time <= s.part_end or st is None or \
                        st.in_motion == sm.TRI_TRUE:
                    return
            current = self._pos[[k for k in self.slot_index if k is not None]]
            pts, duration, t_start = s.part_points(s.part, current)
            k, s.part = s.part, s.part + 1
            s.next = s.keep[s.parts[k][1]] + 1
            s.part_end_time = float(s.traj.times[s.keep[s.parts[k][1]]]) if s.part < len(s.parts) \
                else float(s.sampler.end_time)
            s.t0 = now - t_start
            s.part_end = now + duration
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

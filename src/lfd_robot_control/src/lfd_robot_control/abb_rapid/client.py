"""The ABB back-end: abb_driver's ROS side in front of the RAPID server on an IRC5
(ROS_motionServer on port 11000, ROS_stateServer on 11002).

What abb_driver sends and the RAPID modules accept:
- a trajectory is downloaded (ros_industrial.download): JOINT_TRAJ_PT TOPIC messages -1, 1..N-2, -3,
  no replies; the robot moves when the END arrives, each point one joint move whose time is
  the point's `duration`; the velocity field is ignored, so it is sent as 0;
- the RAPID buffer holds MAX_TRAJ_LENGTH = 100 points and silently drops the rest. Longer
  trajectories are first reduced to via points within `path_tolerance` (rad) of every
  dropped point (joint-linear moves between via points are what MoveAbsJ does), keeping
  every point where the gripper starts or stops moving; if that is still too long they are split into consecutive downloads (the robot stops at each
  boundary), or refused with `long_trajectories="refuse"`;
- STOP is the -4 request; the RAPID server answers every request with a header-only
  SUCCESS (12-byte frame), which counts as the reply;
- the state server sends JOINT_POSITION (sequence 0) and STATUS at about 10 Hz and never
  reads: nothing is ever sent on that connection;
- with `j23_coupled` (abb_driver's J23_coupled, for arms with a parallel linkage such as the
  IRB 2400): joint 3 is sent as joint3 + joint2 and read back as joint3 - joint2 (radians,
  positions only; abb_driver's J2/J3 correction in its robot_state joint handler and its
  downloader, ros-industrial/abb_driver src/); the cell's joint convention (controller.yaml) says the same thing
  and is the usual way to set it;
- the first point: ROS_motion.mod skips it when every axis is within 0.1 degree of the
  robot's position, otherwise it is a MoveAbsJ in the point's duration. So a first point
  beyond 0.09 degree is approached in a bounded time (the server's approach speed), never
  with `\\T` of a few ms;
- consecutive downloads: each goes out only after the previous one reached its end (the
  robot within 0.09 degree of its last point, standing, no e-stop or ExecutionError): after
  an e-stop or a motion error the path is cleared, and RAPID would move from wherever the
  robot stands straight to the next download's first point.
Wire units are ROS units (rad, m); RAPID converts to degrees and millimetres itself.
"""
import math

from lfd_task_planner.description.joint_convention import j23_coupling

from .. import waypoints
from ..backend import BackendError
from ..ros_industrial.download import DownloadBackend, DownloadStream

RAPID_MAX_TRAJ_LENGTH = 100
RAPID_SKIP_TOLERANCE = math.radians(0.1)     # ROS_motion.mod: first point skipped within 0.1 deg
LONG_TRAJECTORY_POLICIES = ("split", "refuse")


class AbbBackend(DownloadBackend):
    name = "abb_rapid"
    title = "ABB IRC5 RAPID server (abb_driver)"
    default_ports = {"motion": 11000, "state": 11002}
    download_velocity = 0.0
    # below RAPID's own 0.1 deg, so a first point taken as "already there" is skipped by RAPID
    start_point_tolerance = 0.9 * RAPID_SKIP_TOLERANCE
    part_end_tolerance = 0.9 * RAPID_SKIP_TOLERANCE

    def __init__(self, joints, max_points=RAPID_MAX_TRAJ_LENGTH, path_tolerance=1e-3,
                 long_trajectories="split", j23_coupled=False, **kw):
        if int(max_points) < 2:
            raise ValueError(f"max_points {max_points}: the RAPID buffer must hold at least 2 points")
        if long_trajectories not in LONG_TRAJECTORY_POLICIES:
            raise ValueError(f"long_trajectories must be one of {LONG_TRAJECTORY_POLICIES}, "
                             f"not {long_trajectories!r}")
        if not (math.isfinite(path_tolerance) and path_tolerance >= 0):
            raise ValueError(f"path_tolerance must be a finite value >= 0, not {path_tolerance!r}")
        self.max_points = int(max_points)
        self.path_tolerance = float(path_tolerance)
        self.long_trajectories = long_trajectories
        self.j23_coupled = bool(j23_coupled)
        self.last_reduction = None          # (points given, points sent, downloads, max deviation)
        kw.setdefault("float_width", 4)
        kw.setdefault("byte_order", "little")
        if kw["float_width"] != 4 or kw["byte_order"] != "little":
            raise ValueError("the RAPID server speaks little-endian float32 simple_message only")
        if self.j23_coupled:
            given = kw.get("convention")
            if given is not None and not given.is_identity:
                raise ValueError("both ~J23_coupled and a joint_convention are set: give the coupling once "
                                 "(the cell's controller.yaml joint_convention)")
            kw["convention"] = j23_coupling(1.0, "abb_driver J23_coupled (~J23_coupled:=true)",
                                            len([n for n in joints.controller_slots if n]))
        super().__init__(joints, **kw)

    def _make_stream(self, trajectory, current):
        ctrl = [k for k in self.slot_index if k is not None]
        pos = trajectory.positions[:, ctrl]
        keep = list(range(len(trajectory)))
        if len(keep) > self.max_points:
            # the arm must be exactly at the points where the other joints (the gripper) act
            required = waypoints.motion_boundaries(trajectory.positions[:, self.aux_index])
            keep = waypoints.reduce(trajectory.times, pos, self.path_tolerance, required)
        dev = waypoints.max_deviation(trajectory.times, pos, keep)
        stream = DownloadStream(self, trajectory, current, keep, self.max_points)
        parts = len(stream.parts)
        self.last_reduction = (len(trajectory), len(keep), parts, dev)
        if parts > 1 and self.long_trajectories == "refuse":
            raise BackendError(
                f"{len(trajectory)} points; the RAPID server holds {self.max_points} per trajectory "
                f"(MAX_TRAJ_LENGTH) and {len(keep)} via points remain within the path tolerance "
                f"{self.path_tolerance:g} rad; raise ~path_tolerance, set ~long_trajectories:=split, "
                f"or raise MAX_TRAJ_LENGTH in ROS_common.sys and ~max_trajectory_points")
        if len(keep) < len(trajectory):
            self.log.info("%d points reduced to %d via points (largest deviation %.2g rad) for the "
                          "RAPID buffer of %d", len(trajectory), len(keep), dev, self.max_points)
        if parts > 1:
            self.log.warning("%d via points exceed the RAPID buffer of %d: sending %d consecutive "
                             "downloads; the robot stops at each boundary", len(keep), self.max_points, parts)
        return stream

    def info(self):
        return (self.title, f"{self.host}:{self.ports['motion']} (motion), {self.ports['state']} (state); "
                            f"{self.max_points} points per download")

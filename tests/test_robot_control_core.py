"""The ROS-free core of lfd_robot_control: joint set from the robot description,
trajectory validation (every rejection names the point and the joint), interpolation, the
simulated back-end on a fake clock, and the server logic (reordering, stop, pre-emption,
empty trajectory), plus the planner's use-case trajectory run to its last point."""
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_robot_control.interpolation import Sampler
from lfd_robot_control.joints import JointConfigError, JointSet
from lfd_robot_control.server import ControlServer
from lfd_robot_control.simulated_robot import SimulatedBackend
from lfd_robot_control.trajectory_check import TrajectoryRejected, validate
from lfd_task_planner.description.model import RobotModel, expand_xacro

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def models():
    return {c: RobotModel.from_xml(expand_xacro(REPO / f"robots/{c}/urdf/{c}_cell.xacro"))
            for c in ("gp8", "irb1600")}


def controller_names(cell):
    return yaml.safe_load((REPO / f"robots/{cell}/config/joint_names.yaml").read_text())["controller_joint_names"]


@pytest.fixture(scope="module")
def joints(models):
    return JointSet.from_model(models["gp8"], controller_names("gp8"))


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


# --- joints ----------------------------------------------------------------------------------

@pytest.mark.parametrize("cell", ["gp8", "irb1600"])
def test_joint_set_from_the_cells(models, cell):
    names = controller_names(cell)
    js = JointSet.from_model(models[cell], names)
    assert js.names == names + ["joint_left_finger", "joint_right_finger"]
    assert js.controller == names and js.auxiliary == ["joint_left_finger", "joint_right_finger"]
    m = models[cell]
    for i, n in enumerate(js.names):
        assert (js.lower[i], js.upper[i], js.vmax[i]) == (m.joints[n].lower, m.joints[n].upper, m.joints[n].velocity)
    assert js.unit("joint_left_finger") == "m" and js.unit(names[0]) == "rad"
    default = JointSet.from_model(m)                      # no controller_joint_names: every movable joint
    assert default.controller == m.joint_names and default.auxiliary == []
    # controller order wins, placeholders are allowed
    odd = JointSet.from_model(m, [names[2], "", names[0]] + names[3:] + [names[1]])
    assert odd.names[:3] == [names[2], names[0], names[3]] and odd.controller_slots[1] == ""


def test_joint_set_errors(models):
    m = models["gp8"]
    with pytest.raises(JointConfigError, match="'nope' is not a joint"):
        JointSet.from_model(m, ["nope"])
    with pytest.raises(JointConfigError, match="twice"):
        JointSet.from_model(m, ["joint_1_s", "joint_1_s"])
    fixed = next(n for n, j in m.joints.items() if j.type == "fixed")
    with pytest.raises(JointConfigError, match="not movable"):
        JointSet.from_model(m, [fixed])
    with pytest.raises(JointConfigError, match="only placeholders"):
        JointSet.from_model(m, ["", ""])


# --- validation --------------------------------------------------------------------------------

def good(joints, n=5, seconds=1.0):
    """n points moving joint_1_s by 0.2 rad and the fingers closed->open, from zero."""
    t = np.linspace(0.0, seconds, n)
    pos = np.zeros((n, len(joints.names)))
    pos[:, 0] = np.linspace(0, 0.2, n)
    pos[:, 6] = np.linspace(0, 0.009, n)
    pos[:, 7] = -pos[:, 6]
    return t, pos


def check(joints, names, pos, vel, t, current=None, **kw):
    current = np.zeros(len(joints.names)) if current is None else current
    return validate(joints, names, [list(p) for p in pos], [list(v) for v in vel], list(t), current, **kw)


def test_valid_trajectory_is_reordered_and_unnamed_joints_are_held(joints):
    t, pos = good(joints)
    names = list(reversed(joints.names[:6])) + ["joint_right_finger", "joint_left_finger"]
    idx = joints.index(names)
    vel = np.zeros_like(pos)
    tr = check(joints, names, pos[:, idx], vel[:, idx], t)
    assert tr.joint_names == joints.names
    assert np.array_equal(tr.positions, pos) and np.array_equal(tr.velocities, vel)
    # fingers not in the command: held at their current value
    current = np.zeros(8)
    current[6], current[7] = 0.004, -0.004
    tr = check(joints, joints.names[:6], pos[:, :6], [[]] * 5, t, current)
    assert tr.velocities is None
    assert np.all(tr.positions[:, 6] == 0.004) and np.all(tr.positions[:, 7] == -0.004)
    assert list(tr.commanded) == [True] * 6 + [False] * 2


def rejected(joints, names, pos, vel, t, **kw):
    with pytest.raises(TrajectoryRejected) as info:
        check(joints, names, pos, vel, t, **kw)
    return info.value


def test_every_bad_trajectory_names_point_and_joint(joints):
    names = joints.names
    t, pos = good(joints)
    vel = np.zeros_like(pos)

    p = pos.copy(); p[3, 1] = np.nan
    e = rejected(joints, names, p, vel, t)
    assert (e.point, e.joint) == (3, "joint_2_l") and "not finite" in str(e) and str(e).startswith("point 3, joint 'joint_2_l'")
    v = vel.copy(); v[2, 4] = np.inf
    e = rejected(joints, names, pos, v, t)
    assert (e.point, e.joint) == (2, "joint_5_b") and "velocity inf is not finite" in str(e)
    tt = t.copy(); tt[4] = np.nan
    assert rejected(joints, names, pos, vel, tt).point == 4
    e = rejected(joints, names[:-1] + ["joint_7"], pos, vel, t)
    assert e.joint == "joint_7" and "not a movable joint of the robot" in str(e)
    e = rejected(joints, names[:-1] + ["joint_1_s"], pos, vel, t)
    assert e.joint == "joint_1_s" and "twice" in str(e)
    e = rejected(joints, names[1:], pos[:, 1:], vel[:, 1:], t)
    assert e.joint == "joint_1_s" and "controller joint missing" in str(e)
    e = rejected(joints, [], pos[:, :0], vel[:, :0], t)
    assert "no joint_names" in str(e)
    p = pos.copy(); p[2, 2] = 3.4
    e = rejected(joints, names, p, vel, t)
    assert (e.point, e.joint) == (2, "joint_3_u") and "above the upper limit 3.316100" in str(e)
    p = pos.copy(); p[1, 6] = -0.001
    e = rejected(joints, names, p, vel, t)
    assert (e.point, e.joint) == (1, "joint_left_finger") and "below the lower limit" in str(e)
    v = vel.copy(); v[1, 0] = 8.0
    e = rejected(joints, names, pos, v, t)
    assert (e.point, e.joint) == (1, "joint_1_s") and "exceeds the limit 7.941200 rad/s" in str(e)
    assert check(joints, names, pos, v, t, velocity_tolerance=0.01) is not None   # 8.0 < 7.9412 * 1.01
    # a jump: 1 rad in 0.1 s on a 6.7495 rad/s joint
    p = pos.copy(); p[3:, 1] = 1.0
    tt = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    e = rejected(joints, names, p, vel, tt)
    assert (e.point, e.joint) == (3, "joint_2_l") and "implies 10.000000 rad/s" in str(e) \
        and "velocity limit 6.749500" in str(e)
    tt = t.copy(); tt[3] = tt[2]
    e = rejected(joints, names, pos, vel, tt)
    assert e.point == 3 and "not after point 2" in str(e) and "strictly increasing" in str(e)
    tt = t - 0.5
    assert "negative" in str(rejected(joints, names, pos, vel, tt))
    e = rejected(joints, names, pos, vel, t, current=np.r_[0.05, np.zeros(7)])
    assert (e.point, e.joint) == (0, "joint_1_s") and "from the current position 0.050000" in str(e)
    assert check(joints, names, pos, vel, t, current=np.r_[0.05, np.zeros(7)], start_tolerance=0.06)
    e = rejected(joints, names, [list(p) for p in pos[:, :7]], vel, t)
    assert e.point == 0 and "7 positions for 8 joint names" in str(e)
    e = rejected(joints, names, pos, [list(v) for v in vel[:2]] + [[]] * 3, t)
    assert e.point == 2 and "0 velocities for 8 joint names" in str(e)
    with pytest.raises(TrajectoryRejected, match="no points"):
        validate(joints, names, [], [], [], np.zeros(8))
    e = rejected(joints, names, pos, vel, t, max_points=4)
    assert "5 points; at most 4" in str(e)


def test_100000_points_validate_quickly(joints):
    n = 100_000
    t = np.arange(n) * 0.001
    pos = np.zeros((n, 8))
    pos[:, 0] = np.linspace(0, 1.0, n)
    t0 = time.perf_counter()
    tr = validate(joints, joints.names, pos.tolist(), [[]] * n, t.tolist(), np.zeros(8))
    assert len(tr) == n and time.perf_counter() - t0 < 3.0
    with pytest.raises(TrajectoryRejected, match="100001 points; at most 100000"):
        validate(joints, joints.names, [[0.0] * 8] * (n + 1), [[]] * (n + 1), list(range(n + 1)), np.zeros(8))


# --- interpolation -----------------------------------------------------------------------------

def test_linear_and_hermite_interpolation():
    s = Sampler([0.0, 1.0, 3.0], [[0.0], [1.0], [0.0]])
    assert s.sample(0.5)[0][0] == pytest.approx(0.5) and s.sample(0.5)[1][0] == pytest.approx(1.0)
    assert s.sample(2.0)[0][0] == pytest.approx(0.5) and s.sample(2.0)[1][0] == pytest.approx(-0.5)
    assert s.sample(-1.0)[0][0] == 0.0 and s.sample(9.0)[0][0] == 0.0 and s.sample(9.0)[1][0] == 0.0
    # a cubic is reproduced exactly from its positions and velocities at the knots
    f = lambda t: 0.3 * t ** 3 - t ** 2 + 0.5 * t + 0.2    # noqa: E731
    df = lambda t: 0.9 * t ** 2 - 2 * t + 0.5              # noqa: E731
    knots = np.array([0.0, 0.7, 1.5, 2.0])
    h = Sampler(knots, f(knots)[:, None], df(knots)[:, None])
    assert h.hermite
    for t in np.linspace(0.0, 2.0, 41)[:-1]:
        p, v = h.sample(t)
        assert p[0] == pytest.approx(f(t), abs=1e-12) and v[0] == pytest.approx(df(t), abs=1e-12)
    with pytest.raises(ValueError):
        Sampler([0.0, 0.0], [[0.0], [1.0]])


# --- simulated back-end and server -----------------------------------------------------------

def test_simulated_backend_moves_in_time_and_stops_at_once(joints):
    clock = Clock()
    b = SimulatedBackend(joints, clock=clock)
    server = ControlServer(joints, b)
    t, pos = good(joints, n=3, seconds=2.0)
    t = t + 1.0                                       # first point at 1 s: move there from the current state
    res = server.execute(joints.names, pos.tolist(), [[]] * 3, t.tolist())
    assert res.ok and res.message == "executing 3 points over 3.000 s"
    st = b.state()
    assert st.status.in_motion == 1 and st.status.motion_possible == 1 and st.status.in_error == 0
    clock.t += 1.5                                   # t = 1.5 s: halfway between points 0 and 1
    st = b.state()
    assert st.positions[0] == pytest.approx(0.05) and st.velocities[0] == pytest.approx(0.1)
    assert st.desired_positions is not None and st.trajectory_time == pytest.approx(1.5)
    clock.t += 0.25
    assert server.stop().ok
    held = b.state().positions.copy()
    assert held[0] == pytest.approx(0.075)
    clock.t += 5.0
    st = b.state()
    assert np.array_equal(st.positions, held) and st.status.in_motion == 0 and not b.busy()
    assert np.all(st.velocities == 0)


def test_new_trajectory_while_running_stops_then_runs_it(joints):
    clock = Clock()
    b = SimulatedBackend(joints, clock=clock)
    server = ControlServer(joints, b)
    t, pos = good(joints, n=11, seconds=2.0)
    assert server.execute(joints.names, pos.tolist(), [[]] * 11, t.tolist()).ok
    clock.t += 1.0
    now = b.state().positions
    # a bad new one (starts far away): rejected, the running one goes on untouched
    far = np.repeat(now[None, :], 11, axis=0); far[:, 1] += 0.5
    res = server.execute(joints.names, far.tolist(), [[]] * 11, t.tolist())
    assert not res.ok and "point 0, joint 'joint_2_l'" in res.message and b.busy()
    # a good one from where the robot is: the running one stops, the new one runs to its end
    t2 = np.array([0.0, 0.5])
    p2 = np.vstack([now, now]); p2[1, 2] = 0.1
    res = server.execute(joints.names, p2.tolist(), [[]] * 2, t2.tolist())
    assert res.ok and res.preempted and "stopped first" in res.message
    clock.t += 10.0
    assert np.allclose(b.state().positions, p2[1]) and not b.busy()
    # an empty trajectory is a stop (industrial_robot_client convention)
    assert server.execute(joints.names, [], [], []).ok


def test_use_case_trajectory_runs_to_its_last_point(joints):
    from lfd_demo import usecase
    from lfd_task_planner import mtdf

    planner = usecase.planner("gp8")
    objs, origin = usecase.workcell()
    task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text())
    traj = planner.plan(task, objs, origin, {}).trajectory
    clock = Clock()
    b = SimulatedBackend(joints, clock=clock)
    server = ControlServer(joints, b)
    order = list(traj.joint_names)
    res = server.execute(order, [list(p) for p in traj.positions], [list(v) for v in traj.velocities],
                         list(traj.times))
    assert res.ok, res.message
    end = np.asarray(traj.positions[-1])[[order.index(n) for n in joints.names]]
    for _ in range(int(traj.times[-1] / 0.02) + 5):
        clock.t += 0.02
        st = b.state()
        assert np.all(st.positions >= joints.lower - 1e-9) and np.all(st.positions <= joints.upper + 1e-9)
    assert not b.busy() and np.allclose(b.state().positions, end, atol=1e-12)


def test_the_module_names_of_before_are_the_new_modules():
    """The protocol folders moved modules; the old import paths still give the same objects."""
    import importlib
    moved = {"simple_message": "ros_industrial.message", "connection": "ros_industrial.connection",
             "sm_client": "ros_industrial.streaming", "sm_download": "ros_industrial.download",
             "abb_client": "abb_rapid.client", "motoman_message": "motoros.message",
             "motoman_client": "motoros.client", "sim_server": "simulated.base",
             "sm_controller": "simulated.ros_industrial", "abb_controller": "simulated.abb_rapid",
             "motoros_controller": "simulated.motoros"}
    for old, new in moved.items():
        assert importlib.import_module(f"lfd_robot_control.{old}") is \
            importlib.import_module(f"lfd_robot_control.{new}"), old
    from lfd_robot_control.protocols import PROTOCOLS
    from lfd_robot_control.simulated import SimulatedBackend
    from lfd_robot_control.simulated_robot import SimulatedBackend as moved_backend
    assert SimulatedBackend is moved_backend
    assert PROTOCOLS["abb_rapid"].simulated_controller().__name__ == "AbbController"
    assert PROTOCOLS["motoros"].simulated_controller().__module__ == "lfd_robot_control.simulated.motoros"
    # the MotoROS I/O constants moved to simulated/motoros_io; the old module still offers them
    from lfd_robot_control import motoros_controller
    from lfd_robot_control.simulated import motoros_io
    for name in ("READABLE_RANGES", "WRITABLE_RANGES", "REGISTER_MIN", "REGISTER_MAX_READ", "REGISTER_MAX_WRITE",
                 "WRITE_VALUE_MAX"):
        assert getattr(motoros_controller, name) is getattr(motoros_io, name), name


@pytest.mark.parametrize("old, new", [("sm_controller", "ros_industrial"), ("abb_controller", "abb_rapid"),
                                      ("motoros_controller", "motoros")])
def test_the_module_names_of_before_still_run_as_commands(old, new):
    """`python -m lfd_robot_control.<old name>` runs the moved simulated controller's command line."""
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-m", f"lfd_robot_control.{old}", "--help"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"usage: python -m lfd_robot_control.simulated.{new}"), proc.stdout

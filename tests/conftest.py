"""Fixtures: a real rosmaster on a free port, a rospy client, and rosrun-started nodes.

Tests that use none of these fixtures (the ROS-free core) run without any master.
"""
import os
from pathlib import Path

import pytest

from lfd_demo.processes import Node, RosMaster, stop_all

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared_dir():
    """../shared (read-only project material); the test skips where a clone has none."""
    if not SHARED.is_dir():
        pytest.skip("../shared is absent")
    return SHARED


@pytest.fixture(scope="session")
def gp8_joints():
    """The GP8 cell's joints as the control server sees them (controller joints from
    joint_names.yaml, then the fingers)."""
    import yaml
    from lfd_robot_control.joints import JointSet
    from lfd_task_planner.description.model import RobotModel, expand_xacro
    model = RobotModel.from_xml(expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    names = yaml.safe_load((REPO / "robots/gp8/config/joint_names.yaml").read_text())["controller_joint_names"]
    return JointSet.from_model(model, names)


@pytest.fixture(scope="session")
def ros_master(tmp_path_factory):
    """One rosmaster for the session; ROS_MASTER_URI points at it for this process."""
    master = RosMaster(log_dir=tmp_path_factory.mktemp("ros")).start()
    saved = {k: os.environ.get(k) for k in ("ROS_MASTER_URI", "ROS_HOME", "ROS_LOG_DIR", "ROS_IP")}
    os.environ.update({k: v for k, v in master.env().items() if k in saved})
    try:
        yield master
    finally:
        master.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


BASE_PACKAGE_PATH = os.environ.get("ROS_PACKAGE_PATH")      # before any test module was imported


def _set_package_path(value):
    if value is None:
        os.environ.pop("ROS_PACKAGE_PATH", None)
    else:
        os.environ["ROS_PACKAGE_PATH"] = value


@pytest.fixture(autouse=True, scope="module")
def package_path_of_the_environment():
    """Each test module starts with ROS_PACKAGE_PATH as the environment gave it (what another
    module added, e.g. ../shared's support packages, would change what a twin draws or a
    lookup finds), and what it adds is taken away after it."""
    _set_package_path(BASE_PACKAGE_PATH)
    yield
    _set_package_path(BASE_PACKAGE_PATH)


@pytest.fixture(scope="session")
def rospy_client(ros_master):
    """This test process as a rospy node (init_node may run only once per process)."""
    import rospy
    rospy.init_node("pytest_client", anonymous=True, disable_signals=True)
    yield rospy
    rospy.signal_shutdown("tests finished")


@pytest.fixture
def rosrun(ros_master, request):
    """Factory: rosrun(pkg, exe, *args) starts a node; every node stops at teardown,
    also when the test failed (their logs are then printed)."""
    started = []

    def start(package, executable, *args, name=None, env=None):
        node = Node(ros_master, package, executable, args, name=name).start(env)
        started.append(node)
        return node

    yield start
    failed = getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed
    stop_all(started)
    if failed:
        for node in started:
            print(f"--- log of {node.package}/{node.executable} ---\n{node.log_text()}")


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Record each phase's report on the item so fixtures can see whether the test failed."""
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)

"""The set-up step produced a usable environment: Debian's numerics under the venv, the
pinned PyPI packages on top, and the ROS tools every later test relies on."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_runs_inside_project_venv_over_debian_python():
    expected = Path(os.environ.get("LFD_VENV", REPO / ".venv")).resolve()
    assert Path(sys.prefix).resolve() == expected
    assert sys.base_prefix == "/usr", "the venv must be made from Debian's /usr/bin/python3"


def test_numpy_and_scipy_are_debians_and_work_together():
    import numpy
    import scipy
    from scipy.spatial.transform import Rotation

    assert numpy.__file__.startswith("/usr/lib/python3/dist-packages/"), numpy.__file__
    assert scipy.__file__.startswith("/usr/lib/python3/dist-packages/"), scipy.__file__
    r = Rotation.from_euler("xyz", [0.1, 0.2, 0.3])
    assert numpy.allclose(r.as_matrix() @ r.inv().as_matrix(), numpy.eye(3))


def test_pinned_pypi_packages_import_at_pinned_versions():
    from importlib.metadata import version

    pins = {}
    for line in (REPO / "requirements.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, ver = line.split("==")
            pins[name] = ver
    for name, ver in pins.items():
        assert version(name) == ver, name
    import fcl  # noqa: F401
    import ompl.base  # noqa: F401
    import ompl.geometric  # noqa: F401
    import toppra  # noqa: F401
    import trimesh  # noqa: F401
    import xacro  # noqa: F401
    import PyKDL  # noqa: F401


def test_pip_check_is_clean():
    out = subprocess.run([sys.executable, "-m", "pip", "check"], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_ros_tools_present():
    for tool in ("rosmaster", "rosrun", "rosservice", "rostopic", "rosmsg", "rossrv",
                 "check_urdf", "xacro", "catkin_make", "rviz", "Xvfb"):
        assert shutil.which(tool), tool


def test_workspace_packages_are_found_by_rospack():
    for pkg in ("lfd_msgs", "lfd_task_planner", "lfd_scene_sync", "lfd_robot_control",
                "lfd_bridge", "lfd_robots"):
        out = subprocess.run(["rospack", "find", pkg], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr


def test_setup_is_quick_when_nothing_changed():
    """Second run of the set-up step does no work (every part is skipped by its stamp)."""
    out = subprocess.run(["bash", str(REPO / "scripts" / "setup.sh")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines() == ["[setup] ready (source scripts/env.sh)"], out.stdout

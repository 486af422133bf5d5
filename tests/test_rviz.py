"""rviz with the project's configuration, under Xvfb, draws a cell: robot_state_publisher
and rviz started with rosrun in the cell's namespace, a screenshot taken and kept in
test-artifacts/, and the robot's colour found where the empty view shows only the grid."""
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from lfd_demo import usecase
from lfd_task_planner.description.model import expand_xacro

REPO = Path(__file__).resolve().parents[1]
ARTIFACTS = REPO / "test-artifacts"
YASKAWA_BLUE = np.array([33, 38, 191])


def free_display():
    for n in range(90, 160):
        if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists():
            return n
    raise RuntimeError("no free X display number")


@pytest.fixture
def xvfb():
    if not shutil.which("Xvfb"):
        pytest.skip("Xvfb is not installed")
    n = free_display()
    proc = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", "1280x960x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 10
    while not Path(f"/tmp/.X11-unix/X{n}").exists():
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            raise RuntimeError("Xvfb did not start")
        time.sleep(0.05)
    yield f":{n}"
    proc.terminate()
    proc.wait(5)


def screenshot(display_name):
    from PIL import Image
    from Xlib import X, display
    d = display.Display(display_name)
    try:
        root = d.screen().root
        g = root.get_geometry()
        raw = root.get_image(0, 0, g.width, g.height, X.ZPixmap, 0xFFFFFFFF)
        return Image.frombytes("RGB", (g.width, g.height), raw.data, "raw", "BGRX")
    finally:
        d.close()


def robot_pixels(img):
    """Pixels of the robot's blue (shaded or not) in the 3D view; the grid is grey."""
    a = np.asarray(img).astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    return int(((b > 90) & (b > r + 50) & (b > g + 50)).sum())


def test_rviz_draws_the_robot(xvfb, rosrun, rospy_client):
    """A running cell: control server (simulated) publishing joint_states, scene server with
    the use-case workcell publishing its markers, robot_state_publisher, and rviz."""
    xacro, srdf, _ = usecase.cell_paths("gp8")
    rospy_client.set_param("/gp8/robot_description", expand_xacro(xacro))
    rospy_client.set_param("/gp8/robot_description_semantic", srdf.read_text())
    remaps = ["__ns:=/gp8", "/tf:=/gp8/tf", "/tf_static:=/gp8/tf_static"]
    control = rosrun("lfd_robot_control", "control_server_node", "__ns:=/gp8", name="control_gp8")
    scene = rosrun("lfd_scene_sync", "scene_server_node", "__ns:=/gp8",
                   "_scene_file:=package://lfd_scene_sync/scenes/usecase_workcell.yaml", name="scene_gp8")
    control.wait_for_service("/gp8/joint_path_command", timeout=60)
    scene.wait_for_service("/gp8/get_planning_scene", timeout=60)
    rosrun("robot_state_publisher", "robot_state_publisher", *remaps, name="rsp_gp8")
    view = rosrun("rviz", "rviz", "-d", str(REPO / "src/lfd_demo/rviz/cell.rviz"), *remaps, name="rviz_gp8",
                  env={"DISPLAY": xvfb, "LIBGL_ALWAYS_SOFTWARE": "1"})
    ARTIFACTS.mkdir(exist_ok=True)
    deadline = time.monotonic() + 60
    robot, boxes = 0, 0
    while time.monotonic() < deadline:
        time.sleep(1.0)
        assert view.alive(), view.log_text()
        img = screenshot(xvfb)
        robot, boxes = robot_pixels(img), box_pixels(img)
        if robot > 3000 and boxes > 50:
            break
    img.save(ARTIFACTS / "rviz_gp8.png")
    assert robot > 3000, f"only {robot} robot-coloured pixels; see {ARTIFACTS / 'rviz_gp8.png'}"
    assert boxes > 50, f"the workcell's red/yellow/green boxes hardly show ({boxes} pixels)"


def box_pixels(img):
    """Pixels of the red, yellow or green boxes drawn from the scene server's markers."""
    a = np.asarray(img).astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    red = (r > 150) & (g < 90) & (b < 90)
    yellow = (r > 150) & (g > 130) & (b < 80)
    green = (g > 120) & (r < 90) & (b < 100)
    return int((red | yellow | green).sum())

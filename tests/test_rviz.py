"""rviz with the project's configuration, under Xvfb, draws a cell: robot_state_publisher
and rviz started with rosrun in the cell's namespace, a screenshot taken and kept in
test-artifacts/, and the robot's colour found where the empty view shows only the grid."""
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from lfd_demo import usecase
from lfd_task_planner.robot_model import expand_xacro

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
    from sensor_msgs.msg import JointState

    xacro, _, _ = usecase.cell_paths("gp8")
    rospy_client.set_param("/gp8/robot_description", expand_xacro(xacro))
    remaps = ["__ns:=/gp8", "/tf:=/gp8/tf", "/tf_static:=/gp8/tf_static"]
    rosrun("robot_state_publisher", "robot_state_publisher", *remaps, name="rsp_gp8")
    pub = rospy_client.Publisher("/gp8/joint_states", JointState, queue_size=1)
    names = ["joint_1_s", "joint_2_l", "joint_3_u", "joint_4_r", "joint_5_b", "joint_6_t",
             "joint_left_finger", "joint_right_finger"]
    stop = threading.Event()

    def publish():
        while not stop.is_set():
            msg = JointState(name=names, position=[0.3, 0.3, -0.2, 0.0, -0.8, 0.0, 0.005, -0.005])
            msg.header.stamp = rospy_client.Time.now()
            pub.publish(msg)
            time.sleep(0.1)

    thread = threading.Thread(target=publish, daemon=True)
    thread.start()
    try:
        view = rosrun("rviz", "rviz", "-d", str(REPO / "src/lfd_demo/rviz/cell.rviz"), *remaps, name="rviz_gp8",
                      env={"DISPLAY": xvfb, "LIBGL_ALWAYS_SOFTWARE": "1"})
        ARTIFACTS.mkdir(exist_ok=True)
        deadline = time.monotonic() + 60
        best = 0
        while time.monotonic() < deadline:
            time.sleep(1.0)
            assert view.alive(), view.log_text()
            img = screenshot(xvfb)
            best = robot_pixels(img)
            if best > 3000:
                break
        img.save(ARTIFACTS / "rviz_gp8.png")
        assert best > 3000, f"only {best} robot-coloured pixels; see {ARTIFACTS / 'rviz_gp8.png'}"
    finally:
        stop.set()
        thread.join(2)

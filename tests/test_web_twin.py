"""The web twin (web_twin_node) in a real browser: Debian's Chromium, headless, driven by
selenium through chromedriver, with pointer events sent through the DevTools protocol
(Input.dispatchMouseEvent: the browser's own input pipeline, fractional pixels).

On real nodes of the gp8 cell (scene server with the use-case workcell, kinematics, task
planner, control server with the simulated robot) and a web twin with the operator
profile: the page loads the robot from robot_description and the scene server's objects;
the thesis's use case is demonstrated with the mouse (each box grabbed, carried, turned
with the wheel and set down on the stack), a wrong move is undone, the recorded MTDF must
match the intended places of tests/data/usecase_task.mtdf.yaml, the plan must succeed and
its preview plays with the stages named; Execute moves the robot (live joint_states); a
place out of reach shows the planner's message at its keyframe. A screenshot is kept
(the test's tmp dir; with LFD_UPDATE_DOCS=1 also docs/web_twin.png for the README).

Without a browser: the HTTP side (rights in config.json, only the visual meshes of the
robot the page draws are served, no path escapes, the token with its cookie) and the
choice of that robot (the display description: the cell's xacro with use_meshes:=true when
the vendor's meshes are on ROS_PACKAGE_PATH, robot_description otherwise). With
../shared/ros-industrial there, a twin with the defaults draws the GP8 with its vendor's
meshes, moved by joint_states as the planner's model moves (screenshot vendor_meshes.png).

Skipped, with the reason, only when Chromium cannot start.
"""
import json
import math
import os
import shutil
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_demo.processes import Node
from lfd_task_planner.description.model import expand_xacro
from polling import bound_port, wait_until

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
TASK = REPO / "tests/data/usecase_task.mtdf.yaml"
SUPPORT = REPO.parent / "shared/ros-industrial"      # the vendors' support packages (meshes), if here
WHEEL_DEG = 0.05                    # the page's degrees per wheel delta unit
POS_TOL, ANG_TOL = 0.002, 0.01      # m, rad: recorded place vs the intended one


def quat_mul(a, b):
    x1, y1, z1, w1 = a
    x2, y2, z2, w2 = b
    return np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])


def quat_inv(q):
    return np.array([-q[0], -q[1], -q[2], q[3]]) / np.dot(q, q)


def angle_between(a, b):
    d = quat_mul(quat_inv(np.asarray(a, float)), np.asarray(b, float))
    return 2 * math.atan2(np.linalg.norm(d[:3]), abs(d[3]))


def yaw_of(q):
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def intended_places():
    """(object, position, orientation) in base_link of each place of the use case: the
    recorded Unity poses relative to the workcell's task origin, in ROS axes."""
    from lfd_scene_sync.unity import position_to_ros, quaternion_to_ros
    origin = np.array(yaml.safe_load(SCENE.read_text())["task_origin"]["position"])
    out = []
    for kf in yaml.safe_load(TASK.read_text())["keyframes"]:
        if kf["type"] == "place":
            q = np.array(quaternion_to_ros(kf["place_pose"]["orientation"]))
            out.append((kf["object_descriptor"], origin + np.array(position_to_ros(kf["place_pose"]["position"])),
                        q / np.linalg.norm(q)))
    return out


def cell_params(rospy, ns, cell):
    rospy.set_param(f"{ns}/robot_description", expand_xacro(REPO / f"robots/{cell}/urdf/{cell}_cell.xacro"))
    rospy.set_param(f"{ns}/robot_description_semantic", (REPO / f"robots/{cell}/config/{cell}.srdf").read_text())
    for name in ("joint_names.yaml", "controller.yaml"):
        for key, value in yaml.safe_load((REPO / f"robots/{cell}/config/{name}").read_text()).items():
            rospy.set_param(f"{ns}/{key}", value)


@pytest.fixture(scope="module")
def twin(ros_master, rospy_client, tmp_path_factory):
    rospy = rospy_client
    cell_params(rospy, "/gp8", "gp8")
    cell_params(rospy, "/irb1600", "irb1600")
    ns = "__ns:=/gp8"
    nodes = [Node(ros_master, "lfd_scene_sync", "scene_server_node", [ns, f"_scene_file:={SCENE}"], name="wt_scene"),
             Node(ros_master, "lfd_task_planner", "kinematics_node", [ns], name="wt_kin"),
             Node(ros_master, "lfd_task_planner", "task_planner_node",
                  [ns, f"_grasp_data:={REPO}/robots/gp8/config/grasp_data.yaml", "_physics_check:=true"],
                  name="wt_planner"),
             Node(ros_master, "lfd_robot_control", "control_server_node", [ns], name="wt_control"),
             Node(ros_master, "lfd_bridge", "web_twin_node",
                  [ns, "_port:=0", "_profile:=operator", f"_scene_file:={SCENE}", "_recording_services:=true",
                   f"_task_library:={tmp_path_factory.mktemp('wt_tasks')}"], name="wt_twin")]
    meshes = (SUPPORT / "motoman_gp8_support").is_dir()
    if meshes:      # the cell's robot_description as the planner has it (primitives); the
        # vendor's support package on the twin's ROS_PACKAGE_PATH: the page draws its meshes
        cell_params(rospy, "/gp8_meshes", "gp8")
    others = [Node(ros_master, "lfd_bridge", "web_twin_node", [ns, "__name:=wt_recorder", "_port:=0"], name="wt_rec"),
              Node(ros_master, "lfd_bridge", "web_twin_node",
                   ["__ns:=/irb1600", "__name:=wt_irb", "_port:=0", "_token:=s3cret",
                    f"_task_library:={tmp_path_factory.mktemp('wt_irb_tasks')}"], name="wt_irb")]
    if meshes:
        package_path = f"{SUPPORT}:{os.environ.get('ROS_PACKAGE_PATH', '')}"
        others.append(Node(ros_master, "lfd_bridge", "web_twin_node",
                           ["__ns:=/gp8_meshes", "__name:=wt_meshes", "_port:=0", "_recording_services:=false"],
                           name="wt_meshes", env={"ROS_PACKAGE_PATH": package_path}))
    try:
        for n in nodes:
            n.start()
        nodes[4].wait_for_service("/gp8/web_twin/ready", timeout=60)
        for n in others:                  # after the first twin: they use its recording services
            n.start()
        others[0].wait_for_service("/gp8/wt_recorder/ready", timeout=60)
        others[1].wait_for_service("/irb1600/wt_irb/ready", timeout=60)
        if meshes:
            others[2].wait_for_service("/gp8_meshes/wt_meshes/ready", timeout=60)
        nodes[2].wait_for_service("/gp8/compute_motion_plan_from_task", timeout=180)
        nodes[3].wait_for_service("/gp8/joint_path_command", timeout=60)
        ports = {"operator": bound_port(rospy, "gp8/web_twin", nodes[4]),
                 "recorder": bound_port(rospy, "gp8/wt_recorder", others[0]),
                 "irb": bound_port(rospy, "irb1600/wt_irb", others[1])}
        if meshes:
            ports["meshes"] = bound_port(rospy, "gp8_meshes/wt_meshes", others[2])
        yield {"ports": ports, "rospy": rospy, "nodes": nodes + others,
               "url": rospy.get_param("/gp8/web_twin/url")}
    finally:
        for n in reversed(nodes + others):
            n.stop()


def get(port, path, headers=None):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as e:
        return e.code, e.read(), dict(e.headers)


def test_http_rights_meshes_and_token(twin):
    ports = twin["ports"]
    assert twin["url"] == f"http://127.0.0.1:{ports['operator']}/"
    op = json.loads(get(ports["operator"], "/config.json")[1])
    rec = json.loads(get(ports["recorder"], "/config.json")[1])
    assert op["can_execute"] and op["can_plan"] and op["can_record"] and op["profile"] == "operator"
    assert not rec["can_execute"] and rec["can_plan"] and rec["profile"] == "recorder"
    assert rec["recording_services"] == "the namespace's bridge"          # the first twin's
    assert op["task_origin"]["position"] == [0.309, 0.534, -0.001]
    status, body, _ = get(ports["recorder"], "/robot_description")
    assert status == 200 and b"<robot" in body
    assert get(ports["recorder"], "/vendor/three/build/three.module.js")[0] == 200
    for bad in ("/app/../../src/lfd_bridge/web_twin.py", "/vendor/../app/../../../../etc/passwd",
                "/package/lfd_bridge/src/lfd_bridge/web_twin.py", "/package/lfd_robots/gp8/config/gp8.srdf"):
        assert get(ports["recorder"], bad)[0] == 404, bad
    # the irb1600 twin: its meshes are served from package://, with the token only
    mesh = "/package/lfd_robots/irb1600/meshes/collision/base_link_hull.stl"
    assert get(ports["irb"], mesh)[0] == 401
    assert get(ports["irb"], "/")[0] == 401
    status, body, headers = get(ports["irb"], "/?token=s3cret")
    assert status == 200 and b"importmap" in body
    cookie = headers["Set-Cookie"].split(";")[0]
    assert cookie == "lfd_token=s3cret" and "HttpOnly" in headers["Set-Cookie"]
    status, body, _ = get(ports["irb"], mesh, {"Cookie": cookie})
    assert status == 200 and body == (REPO / "robots/irb1600/meshes/collision/base_link_hull.stl").read_bytes()
    assert get(ports["irb"], "/package/lfd_robots/irb1600/config/irb1600.srdf", {"Cookie": cookie})[0] == 404
    assert get(ports["irb"], "/robot_description", {"Cookie": "lfd_token=guess"})[0] == 401
    assert get(ports["irb"], "/visual_description")[0] == 401
    # the page may plan when it may call the planner (it calls compute_motion_plan_from_task itself)
    assert op["planner_service"] == rec["planner_service"] == "/gp8/compute_motion_plan_from_task"
    # without the vendor's support package: robot_description is drawn, and config.json says why
    assert not rec["display"]["vendor_meshes"] and rec["display"]["source"] == "robot_description", rec["display"]
    if not (SUPPORT / "motoman_gp8_support").is_dir() or "shared" not in os.environ.get("ROS_PACKAGE_PATH", ""):
        assert "motoman_gp8_support is not on ROS_PACKAGE_PATH" in rec["display"]["reason"], rec["display"]
    assert get(ports["recorder"], "/visual_description")[1] == get(ports["recorder"], "/robot_description")[1]
    assert get(ports["recorder"], "/package/motoman_gp8_support/meshes/visual/gp8_base_link.stl")[0] == 404


def test_display_description_is_chosen_from_the_cell_when_its_meshes_resolve():
    """Without ROS: the display description of each cell is its xacro with use_meshes:=true
    when the vendor's package is on the package path (same links and joints as the
    planner's robot_description), robot_description otherwise; a given description of
    another robot is refused, naming the parameter and the joint."""
    import rospkg
    from lfd_bridge.web_twin import DisplayError, choose_display, kinematics_difference, _urdf_root
    plain = rospkg.RosPack(ros_paths=[str(REPO / "robots")])
    for cell, package in (("gp8", "motoman_gp8_support"), ("irb1600", "abb_irb1600_support")):
        urdf = expand_xacro(REPO / f"robots/{cell}/urdf/{cell}_cell.xacro")
        text, info = choose_display(urdf, plain.get_path)
        assert text == urdf and not info["vendor_meshes"], info
        assert info["reason"].endswith(f"package {package} is not on ROS_PACKAGE_PATH (add the folder that holds it "
                                       f"for the vendor's meshes)"), info
        assert choose_display(urdf, plain.get_path, visual_xacro="")[1]["reason"].startswith("~visual_xacro is off")
        if not (SUPPORT / package).is_dir():
            continue
        vendor = rospkg.RosPack(ros_paths=[str(REPO / "robots"), str(SUPPORT)])
        text, info = choose_display(urdf, vendor.get_path)
        assert info["vendor_meshes"] and info["packages"] == [package] and info["meshes"] == 7, info
        assert f"package://{package}/" in text and f"package://{package}/" not in urdf
        assert kinematics_difference(_urdf_root(text, "x"), _urdf_root(urdf, "y")) is None
        other = text.replace('name="joint_3', 'name="joint_3x')
        with pytest.raises(DisplayError, match=r"~visual_description: not the robot of robot_description: "
                                               r"it has no joint 'joint_3"):
            choose_display(urdf, vendor.get_path, visual_description=other)
        if cell == "gp8":
            moved = text.replace('rpy="0 0 0" xyz="0.040 0 0"', 'rpy="0 0 0" xyz="0.041 0 0"')
            assert moved != text
            with pytest.raises(DisplayError, match=r"joint 'joint_2_l': origin xyz 0.041 0 0 here, 0.04 0 0 in "
                                                   r"robot_description"):
                choose_display(urdf, vendor.get_path, visual_description=moved)
    with pytest.raises(DisplayError, match=r"~visual_xacro /nowhere.xacro: no such file"):
        choose_display(urdf, plain.get_path, visual_xacro="/nowhere.xacro")
    with pytest.raises(DisplayError, match=r"~visual_description: not a URDF"):
        choose_display(urdf, plain.get_path, visual_description="<sdf/>")


def test_a_given_display_description_of_another_robot_stops_the_node(twin, rosrun):
    """~visual_description with other joints than robot_description: the node stops at its
    start, naming the parameter and the joint (a page would draw a robot joint_states
    cannot move)."""
    rospy = twin["rospy"]
    urdf = rospy.get_param("/gp8/robot_description")
    rospy.set_param("/gp8/wt_bad/visual_description", urdf.replace('name="joint_5_b"', 'name="wrist"'))
    node = rosrun("lfd_bridge", "web_twin_node", "__ns:=/gp8", "__name:=wt_bad", "_port:=0",
                  "_recording_services:=false", name="wt_bad")
    assert wait_until(lambda: not node.alive(), 30), node.log_text()
    assert "web_twin_node: ~visual_description: not the robot of robot_description: it has no joint " \
           "'joint_5_b' (robot_description has)" in node.log_text(), node.log_text()

# -- the browser ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser():
    if not shutil.which("chromium") or not shutil.which("chromedriver"):
        pytest.skip("chromium or chromedriver is not installed (scripts/setup.sh installs both)")
    from selenium import webdriver
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--window-size=1400,900", "--hide-scrollbars"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    try:
        driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    except WebDriverException as exc:
        pytest.skip(f"chromium cannot start here: {exc.msg}")
    driver.set_script_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


class Page:
    def __init__(self, driver):
        self.d = driver

    def js(self, script, *args):
        return self.d.execute_script(script, *args)

    def twin(self, expr, *args):
        return self.js(f"return window.lfdTwin.{expr}", *args)

    def mouse(self, kind, x, y, **extra):
        event = {"type": kind, "x": x, "y": y, "button": "left" if kind != "mouseMoved" else "none",
                 "buttons": 0 if kind == "mouseReleased" else 1, "clickCount": 1, **extra}
        if kind == "mouseMoved" and "buttons" not in extra:
            event["buttons"] = 0
        self.d.execute_cdp_cmd("Input.dispatchMouseEvent", event)

    def project(self, p):
        return self.twin("project(...arguments)", *[float(v) for v in p])

    def wait(self, cond, timeout, what):
        if not wait_until(cond, timeout, step=0.05):
            status = self.js("return document.getElementById('status').textContent")
            raise AssertionError(f"{what}; the page says: {status}")

    def key(self, k):
        """A key pressed and let go, through the browser's input pipeline."""
        for kind in ("keyDown", "keyUp"):
            self.d.execute_cdp_cmd("Input.dispatchKeyEvent", {
                "type": kind, "key": k, "code": f"Key{k.upper()}", "windowsVirtualKeyCode": ord(k.upper()),
                **({"text": k} if kind == "keyDown" else {})})

    def move_box(self, obj, target, yaw_deg=0.0, keys=""):
        """Grab obj where it is, carry it over target (x, y), turn it by yaw_deg with the
        wheel and press `keys` while holding, let go; returns the new keyframe."""
        count = len(self.twin("keyframes"))
        pose = self.twin("pose(arguments[0])", obj)
        at = self.project(pose["position"])
        self.mouse("mouseMoved", at["x"], at["y"])
        self.mouse("mousePressed", at["x"], at["y"])
        drag = self.twin("drag")
        assert drag and drag["id"] == obj, f"the pointer did not grab {obj}: {drag}"
        # the pointer's point on the carrying plane, so that the box centre is over target
        for step in range(3):
            to = self.project((target[0] - drag["offset"][0], target[1] - drag["offset"][1], drag["z"]))
            self.mouse("mouseMoved", to["x"], to["y"], buttons=1)
            now = self.twin("pose(arguments[0])", obj)["position"]
            if max(abs(now[0] - target[0]), abs(now[1] - target[1])) < 2e-4:
                break
        if abs(yaw_deg) > 1e-9:
            self.d.execute_cdp_cmd("Input.dispatchMouseEvent", {"type": "mouseWheel", "x": to["x"], "y": to["y"],
                                                                "deltaX": 0, "deltaY": -yaw_deg / WHEEL_DEG,
                                                                "buttons": 1})
        for k in keys:
            self.key(k)
        self.mouse("mouseReleased", to["x"], to["y"])
        self.wait(lambda: len(self.twin("keyframes")) >= count + 2, 15, f"no keyframes for {obj}")
        return self.twin("keyframes")[-1]

    def click(self, element_id):
        """Click the element as a person would: where it is on screen, once it stands still
        there and nothing covers it (a list filling in above it moves it)."""
        seen = []

        def still():
            seen.append(self.js(
                "const el = document.getElementById(arguments[0]); const r = el.getBoundingClientRect();"
                "const x = r.left + r.width / 2, y = r.top + r.height / 2; const at = document.elementFromPoint(x, y);"
                "return {x: x, y: y, hit: !!at && (at === el || el.contains(at))}", element_id))
            return len(seen) > 1 and seen[-1]["hit"] and seen[-1] == seen[-2]
        self.wait(still, 10, f"#{element_id} did not stand still uncovered on the page")
        r = seen[-1]
        self.mouse("mouseMoved", r["x"], r["y"])
        self.mouse("mousePressed", r["x"], r["y"])
        self.mouse("mouseReleased", r["x"], r["y"])


def open_page(browser, url, fresh=True):
    """The page at url; fresh: a new demonstration (?fresh=1), not the one this tab restores."""
    if fresh:
        url += ("&" if "?" in url else "?") + "fresh=1"
    browser.get(url)
    page = Page(browser)
    page.wait(lambda: page.js("return !!(window.lfdTwin && (window.lfdTwin.ready || window.lfdTwin.error))"), 30,
              "the page did not start")
    assert page.twin("error") is None, page.twin("error")
    return page


def test_demonstrate_plan_and_execute_in_the_browser(twin, browser, tmp_path):
    rospy = twin["rospy"]
    page = open_page(browser, twin["url"] + "?pixelratio=1")      # the screenshot at full resolution
    objects = {o["id"]: o["movable"] for o in page.twin("objects()")}
    assert objects == {"table": False, "blue_box": True, "yellow_box": True, "red_box": True, "green_box": True}
    assert page.js("return document.getElementById('execute').hidden") is False
    assert page.twin("renderer.software") is True            # headless: SwiftShader, no GPU

    places = intended_places()
    start = {obj: page.twin("pose(arguments[0])", obj) for obj, _, _ in places}
    # blue and yellow; then a wrong move of the red box, undone (its pick too)
    for obj, pos, q in places[:2]:
        yaw = math.degrees(yaw_of(quat_mul(q, quat_inv(start[obj]["orientation"]))))
        page.move_box(obj, pos[:2], yaw)
    page.move_box("red_box", (0.30, 0.10), 30.0)
    assert len(page.twin("keyframes")) == 6
    page.click("undo")
    page.wait(lambda: len(page.twin("keyframes")) == 5 and page.twin("held") == "red_box", 10, "undo of the place")
    page.click("undo")
    page.wait(lambda: len(page.twin("keyframes")) == 4 and page.twin("held") is None, 10, "undo of the pick")
    back = page.twin("pose(arguments[0])", "red_box")
    assert np.allclose(back["position"], start["red_box"]["position"], atol=1e-9)
    for obj, pos, q in places[2:]:
        yaw = math.degrees(yaw_of(quat_mul(q, quat_inv(start[obj]["orientation"]))))
        page.move_box(obj, pos[:2], yaw)

    # the keyframes the page shows are the recorded ones; each release shows at once
    keyframes = page.twin("keyframes")
    assert [(k["type"], k["object"]) for k in keyframes] == [
        (t, o) for o, _, _ in places for t in ("pick", "place")]
    latencies = [k["latency_ms"] for k in keyframes if "latency_ms" in k]
    assert len(latencies) == 4 and max(latencies) < 500, latencies

    page.click("plan")
    page.wait(lambda: page.twin("plan.state") not in ("idle", "planning"), 90, "no plan")
    plan = page.twin("plan")
    assert plan["state"] == "ok", plan
    assert 10 < plan["duration"] < 40 and plan["points"] > 100
    # the physics verdict beside the plan (the planner runs ~physics_check)
    assert plan["physics"] and plan["physics"].startswith("physics: ") and " stand after " in plan["physics"], plan
    assert page.js("return document.getElementById('plan-physics').className") == "ok"

    # the MTDF the recording service made: the intended places within tolerance
    from lfd_task_planner import mtdf
    task = mtdf.parse(page.twin("mtdf"))
    origin = np.array(yaml.safe_load(SCENE.read_text())["task_origin"]["position"])
    recorded = [kf for kf in task.keyframes if kf.type == "place"]
    assert [kf.object for kf in recorded] == [o for o, _, _ in places]
    for kf, (obj, pos, q) in zip(recorded, places):
        err = np.linalg.norm(origin + np.asarray(kf.position) - pos)
        ang = angle_between(kf.orientation, q)
        assert err < POS_TOL and ang < ANG_TOL, f"{obj}: {err * 1000:.2f} mm, {ang:.4f} rad from the intended place"

    # the preview, fast, to its end: the stages are named, the boxes end stacked
    page.js("document.getElementById('speed').value = '8'")
    page.wait(lambda: not page.twin("preview.playing"), 30, "the preview did not end")
    assert page.twin("preview.stage") == "keyframe 7 (place green_box): retreat"
    for obj, pos, q in places:
        end = page.twin("pose(arguments[0])", obj)
        assert np.linalg.norm(np.array(end["position"]) - pos) < 0.003, (obj, end)
    stages = page.js("return [...document.querySelectorAll('#keyframes .kf-stage')].map(e => e.textContent)")
    assert all(stages), stages
    shot = tmp_path / "web_twin.png"
    browser.save_screenshot(str(shot))
    assert shot.stat().st_size > 20000
    (REPO / "docs").mkdir(exist_ok=True)
    if os.environ.get("LFD_UPDATE_DOCS"):              # LFD_UPDATE_DOCS=1: refresh the README's picture
        shutil.copyfile(shot, REPO / "docs/web_twin.png")

    # Execute (operator profile): the control server moves the robot, the page follows live
    from sensor_msgs.msg import JointState
    before = rospy.wait_for_message("/gp8/joint_states", JointState, timeout=10)
    page.click("execute")
    page.wait(lambda: (page.twin("execution") or {}).get("index", 0) > 100, 30, "the robot did not move")
    hidden, text, top, _ = top_of_panel(page)          # progress while it runs, at the top
    assert not hidden and text.startswith("Execute: running, ") and "% of the plan" in text and top < 80, text
    assert page.js("return !!document.querySelector('#execute-result progress')")
    after = rospy.wait_for_message("/gp8/joint_states", JointState, timeout=10)
    assert np.abs(np.array(after.position) - np.array(before.position)).max() > 0.05
    rospy.ServiceProxy("/gp8/stop_motion", __import__("lfd_msgs.srv", fromlist=["StopMotion"]).StopMotion)()
    logs = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not logs, logs


def test_a_failed_plan_shows_the_message_at_its_keyframe(twin, browser):
    page = open_page(browser, f"http://127.0.0.1:{twin['ports']['recorder']}/")
    assert page.js("return document.getElementById('execute').hidden") is True
    page.js("document.getElementById('task-name').value = 'out_of_reach'")
    # the WebXR path: a controller pointed at the red box selects it, carries it 10 cm
    # (the box moves with the hand) and lets go; both events are keyframes; undone
    red = page.twin("pose('red_box')")["position"]
    page.js("const c = window.lfdTwin.xrController(0, [arguments[0], arguments[1], 0.5], arguments[2]);"
            "c.dispatchEvent({type: 'selectstart'});"
            "window.lfdTwin.xrController(0, [arguments[0] + 0.1, arguments[1], 0.5], [arguments[0] + 0.1, arguments[1], 0]);"
            "c.dispatchEvent({type: 'selectend'});", red[0], red[1], red)
    page.wait(lambda: len(page.twin("keyframes")) == 2, 10, "no keyframes from the XR controller")
    kf = page.twin("keyframes")[-1]
    assert kf["type"] == "place" and kf["object"] == "red_box"
    assert abs(kf["position"][0] - red[0] - 0.1) < 1e-6 and abs(kf["position"][2] - red[2]) < 1e-6
    page.click("undo")
    page.wait(lambda: len(page.twin("keyframes")) == 1, 10, "undo")
    page.click("undo")
    page.wait(lambda: len(page.twin("keyframes")) == 0 and page.twin("held") is None, 10, "undo")
    page.move_box("blue_box", (0.02, 0.0))                       # into the robot's base
    # the verdict arrives after the keyframe, in one line: nothing below it (Plan) moves
    page.wait(lambda: page.js("return !document.querySelector('#keyframes .kf-check.pending')"), 30, "no verdict")
    heights = page.js("return [...document.querySelectorAll('#keyframes .kf-check')].map((e) => e.getBoundingClientRect().height)")
    assert heights and max(heights) < 1.6 * 12 * 1.35, heights
    page.click("plan")
    page.wait(lambda: page.twin("plan.state") not in ("idle", "planning"), 90, "no answer from the planner")
    plan = page.twin("plan")
    assert len(page.twin("keyframes")) == 2
    assert plan["state"] == "failed" and plan["failed_keyframe"] == 1, plan
    row = page.js("const li = document.querySelector('#keyframes li.failed'); "
                  "return li && [li.dataset.index, li.querySelector('.kf-message').textContent]")
    assert row and row[0] == "1" and row[1] == plan["message"] and "keyframe 1" in plan["message"], row


def joint_state(rospy, ns="/gp8"):
    from sensor_msgs.msg import JointState
    m = rospy.wait_for_message(f"{ns}/joint_states", JointState, timeout=10)
    return dict(zip(m.name, m.position))


def standing(rospy, ns="/gp8"):
    """Where the robot stands, once robot_status says it is not moving and joint_states is still."""
    from lfd_msgs.msg import RobotStatus
    seen = []

    def still():
        if rospy.wait_for_message(f"{ns}/robot_status", RobotStatus, timeout=10).in_motion.val != 0:
            return False
        seen.append(joint_state(rospy, ns))
        return len(seen) > 1 and all(abs(seen[-2][j] - v) < 1e-9 for j, v in seen[-1].items())
    assert wait_until(still, 60, step=0.05), "the robot did not come to a stand"
    return seen[-1]


def top_of_panel(page):
    """(hidden, text, distance of the execute result from the panel's top in px, its class)."""
    return page.js("const e = document.getElementById('execute-result'), p = document.getElementById('panel');"
                   "return [e.hidden, e.textContent, e.getBoundingClientRect().top - p.getBoundingClientRect().top,"
                   " e.className]")


def test_demonstrate_plan_execute_twice_in_one_session_from_where_the_robot_stands(twin, browser):
    """The operator twin, one page: demonstrate -> plan -> execute -> demonstrate -> plan ->
    execute. Each plan starts where the robot stands (the first after the earlier test's
    stopped execution, the second where the first execution ended), both executions are
    accepted and run to the end, and the control server's words are at the top of the
    panel; a plan whose start the robot has left is refused with the control server's
    reason there, and planning again starts from the new place."""
    from lfd_msgs.srv import CmdJointTrajectory
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    rospy = twin["rospy"]
    page = open_page(browser, twin["url"])
    page.js("document.getElementById('task-name').value = 'cycles'")
    obj, pos, q = intended_places()[0]
    start = page.twin("pose(arguments[0])", obj)
    yaw = math.degrees(yaw_of(quat_mul(q, quat_inv(start["orientation"]))))

    def demonstrate_and_plan():
        stood = standing(rospy)
        page.move_box(obj, pos[:2], yaw)
        page.click("plan")
        page.wait(lambda: page.twin("plan.state") not in ("idle", "planning"), 90, "no plan")
        plan = page.twin("plan")
        assert plan["state"] == "ok", plan
        first = dict(zip(plan["joint_names"], plan["first"]))
        assert set(first) <= set(stood) and len(first) == 8
        off = max(abs(first[j] - stood[j]) for j in first)
        assert off < 1e-9, f"the plan starts {off:.4f} rad from where the robot stands: {plan['message']}"
        assert "from the robot's current state (/gp8/joint_states" in plan["message"], plan["message"]
        shown = page.js("return document.getElementById('plan-start').textContent")
        assert shown == plan["message"]
        return plan, stood

    def where(element_id):
        return page.js("const r = document.getElementById(arguments[0]).getBoundingClientRect(); "
                       "return [r.left, r.top]", element_id)

    ends = []
    for cycle in range(2):
        plan, stood = demonstrate_and_plan()
        if cycle == 0:
            # Play turning into Pause and back does not move Execute (a click aimed at it landed
            # beside it when the preview ended in between)
            at, playing = where("execute"), page.twin("preview.playing")
            page.wait(lambda: not page.twin("preview.playing"), 60, "the preview did not end")
            assert not playing or where("execute") == at, (at, where("execute"))
        if cycle == 1:
            assert max(abs(stood[j] - ends[0][j]) for j in ends[0]) < 1e-4     # where the first one ended
        page.click("execute")
        page.wait(lambda: (page.twin("execution") or {}).get("state") in ("done", "refused", "failed"), 90,
                  f"cycle {cycle}: the execution did not end")
        execution = page.twin("execution")
        assert execution["state"] == "done", (execution, top_of_panel(page))
        # the control server's line comes on its own topic: wait for it to be shown
        page.wait(lambda: top_of_panel(page)[1].startswith("Executed: the robot reached the end of the plan")
                  and (page.twin("execution") or {}).get("message"), 15, f"cycle {cycle}: no result line on top")
        execution = page.twin("execution")
        hidden, text, top, kind = top_of_panel(page)
        assert not hidden and kind == "ok" and text.startswith("Executed: the robot reached the end of the plan")
        assert execution["message"] and execution["message"] in text      # the control server's own line
        assert top < 80, top                                              # under the title, not below the fold
        ends.append(standing(rospy))
        page.click("back")
        page.click("reset")
        page.wait(lambda: not page.twin("keyframes") and page.twin("held") is None, 10, "reset")

    # the robot moved away after planning: Execute is refused, and the page says why, on top
    plan, stood = demonstrate_and_plan()
    names = sorted(stood)
    away = {j: stood[j] + (0.2 if j == "joint_1_s" else 0.0) for j in names}
    traj = JointTrajectory(joint_names=names, points=[
        JointTrajectoryPoint(positions=[stood[j] for j in names], velocities=[0.0] * len(names),
                             time_from_start=rospy.Duration(0.0)),
        JointTrajectoryPoint(positions=[away[j] for j in names], velocities=[0.0] * len(names),
                             time_from_start=rospy.Duration(1.0))])
    assert rospy.ServiceProxy("/gp8/joint_path_command", CmdJointTrajectory)(traj).code.val == 1
    moved = standing(rospy)
    assert abs(moved["joint_1_s"] - away["joint_1_s"]) < 1e-6
    page.click("execute")
    page.wait(lambda: (page.twin("execution") or {}).get("state") in ("refused", "failed", "running"), 30,
              "no answer to Execute")
    execution = page.twin("execution")
    hidden, text, top, kind = top_of_panel(page)
    assert execution["state"] == "refused" and execution["code"] == -1, execution
    assert "joint_1_s" in execution["message"] and "from the current position" in execution["message"], execution
    assert not hidden and kind == "error" and text == f"Execute refused: {execution['message']}" and top < 80
    assert "code -1" not in text
    # planning again starts from where the robot now is
    page.click("plan")
    page.wait(lambda: page.twin("plan.state") not in ("idle", "planning"), 90, "no plan")
    plan = page.twin("plan")
    assert plan["state"] == "ok" and abs(dict(zip(plan["joint_names"], plan["first"]))["joint_1_s"] -
                                         moved["joint_1_s"]) < 1e-9, plan
    assert top_of_panel(page)[0] is True                        # a new plan clears the last result
    logs = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not logs, logs


def test_demo_web_prints_the_twin_url(tmp_path):
    """scripts/demo.sh --web: the demo starts the cell's web twin and prints its URL; the
    page is served there with the operator profile, the GP8 drawn with its vendor's meshes
    when the support package is on ROS_PACKAGE_PATH (../shared/ros-industrial, if here);
    Ctrl-C stops everything."""
    import os
    import signal
    import subprocess
    import sys
    vendor = (SUPPORT / "motoman_gp8_support").is_dir()
    env = dict(os.environ)
    if vendor:
        env["ROS_PACKAGE_PATH"] = f"{SUPPORT}:{env.get('ROS_PACKAGE_PATH', '')}"
    proc = subprocess.Popen([sys.executable, "-m", "lfd_demo.demo", "--robots", "gp8", "--web",
                             "--report", str(tmp_path / "report")], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True, env=env)
    lines = []
    try:
        url = None
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and url is None:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "web twin at http://" in line:
                url = line.split("web twin at ", 1)[1].split()[0]
        assert url and url.startswith("http://127.0.0.1:"), "".join(lines)
        port = int(url.rsplit(":", 1)[1].strip("/"))
        config = json.loads(get(port, "/config.json")[1])
        assert config["namespace"] == "/gp8" and config["can_execute"]
        assert b"importmap" in get(port, "/")[1]
        assert config["display"]["vendor_meshes"] is vendor, config["display"]
        line = proc.stdout.readline()
        lines.append(line)
        said = ("the robot with 7 visual meshes of motoman_gp8_support" if vendor else
                "robot_description (0 visual meshes): the cell ")
        assert line.startswith(f"[demo] /gp8: web twin: the page draws {said}"), "".join(lines)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        rest = proc.communicate(timeout=60)[0]
    assert "stopped every process it started" in rest, "".join(lines) + rest


# -- issue 21: tabs, keys, feedback at release, state, the view -----------------------------------
def kf_check(page, index, timeout=30):
    """The recording service's verdict on the place at keyframe `index`, once shown."""
    def shown():
        checks = {c["keyframe"]: c for c in page.twin("checks") or []}
        return checks.get(index)
    page.wait(lambda: shown() is not None, timeout, f"no check of keyframe {index}")
    row = page.js("const li = [...document.querySelectorAll('#keyframes li')].find(l => l.dataset.index == arguments[0]);"
                  "const c = li.querySelector('.kf-check'); const d = c.querySelector('details');"
                  "return {cls: c.className, text: c.textContent, summary: d && d.querySelector('summary').textContent,"
                  " detail: d && d.querySelector('.kf-detail').textContent}", index)
    return shown(), row


def reset(page):
    page.click("reset")
    page.wait(lambda: not page.twin("keyframes") and page.twin("held") is None, 10, "reset")


def test_keys_while_dragging_turn_the_held_box_after_typing_a_task_name(twin, browser):
    """Typing a task name leaves the focus in the field; Q / E while dragging must still turn
    the box (not type into the name): 5 deg by the wheel and 2 x 15 deg by Q."""
    page = open_page(browser, f"http://127.0.0.1:{twin['ports']['recorder']}/")
    field = browser.find_element("id", "task-name")
    field.clear()
    field.send_keys("side_by_side")
    assert page.js("return document.activeElement.id") == "task-name"
    start = page.twin("pose('blue_box')")
    kf = page.move_box("blue_box", (0.40, 0.12), 5.0, keys="qq")
    assert page.js("return document.getElementById('task-name').value") == "side_by_side"
    turned = math.degrees(yaw_of(kf["orientation"]) - yaw_of(start["orientation"]))
    assert abs(turned - 35.0) < 0.01, turned
    check, row = kf_check(page, 1)
    assert check["state"] == "ok" and row["cls"] == "kf-check ok", (check, row)
    assert row["text"] == "✓ the robot can pick it up and put it here"
    reset(page)


def test_each_place_is_checked_at_release_in_plain_words(twin, browser, tmp_path):
    """A box set down out of reach or beside the table: the keyframe is in the list at once,
    and a moment later it says why the robot cannot do it, in plain words, with the
    planner's message behind a click."""
    page = open_page(browser, f"http://127.0.0.1:{twin['ports']['recorder']}/")
    page.move_box("blue_box", (0.78, 0.55))                   # on the table, beyond the arm's reach
    kf = page.twin("keyframes")[-1]
    assert kf["latency_ms"] < 500
    check, row = kf_check(page, 1)
    assert check["state"] == "problem" and row["cls"] == "kf-check problem", (check, row)
    assert __import__("re").fullmatch(r"the robot cannot reach this spot: 1[0-9] cm too far", check["text"]), check
    assert row["summary"] == f"✗ {check['text']}"
    assert "out of reach (no IK solution)" in row["detail"] and "grasp candidates failed" in row["detail"], row
    page.js("document.querySelector('#keyframes li.problem details').open = true")
    assert page.js("return document.getElementById('status').textContent") == f"keyframe 1: {check['text']}"
    browser.save_screenshot(str(tmp_path / "out_of_reach.png"))
    page.click("undo")
    page.wait(lambda: len(page.twin("keyframes")) == 1, 10, "undo")
    page.click("undo")
    page.wait(lambda: not page.twin("keyframes"), 10, "undo")
    page.move_box("blue_box", (0.92, 0.0))                    # beyond the table's front edge
    check, row = kf_check(page, 1)
    assert check["state"] == "problem" and check["text"] == \
        "nothing under the box: set it down on the table or on another box", check
    assert "resting on nothing" in row["detail"]
    browser.save_screenshot(str(tmp_path / "nothing_under.png"))
    reset(page)


def test_two_tabs_record_apart_and_a_reload_restores_the_demonstration(twin, browser, tmp_path):
    """Two tabs with the default task name, moves interleaved: each gets its own recording
    and plans its own MTDF; a reload of one brings its demonstration back from the
    recording service; after Plan, dragging a box starts demonstrating again."""
    url = f"http://127.0.0.1:{twin['ports']['recorder']}/"
    first = browser.current_window_handle
    a = open_page(browser, url)
    browser.switch_to.new_window("tab")
    second = browser.current_window_handle
    b = open_page(browser, url)
    try:
        browser.switch_to.window(first)
        a.move_box("blue_box", (0.40, 0.12))
        browser.switch_to.window(second)
        b.move_box("yellow_box", (0.40, -0.12))
        rid_b = b.twin("recording")["id"]
        browser.switch_to.window(first)
        a.move_box("red_box", (0.30, 0.30))
        rid = a.twin("recording")["id"]
        assert rid and rid_b and rid != rid_b
        places = {k["object"]: k["position"] for k in a.twin("keyframes") if k["type"] == "place"}
        # a reload in the middle of the demonstration: it comes back from the recording service
        open_page(browser, url, fresh=False)         # a reload
        assert a.twin("restored") == {"recording_id": rid, "keyframes": 4, "open": True}
        assert [(k["type"], k["object"]) for k in a.twin("keyframes")] == [
            ("pick", "blue_box"), ("place", "blue_box"), ("pick", "red_box"), ("place", "red_box")]
        for obj, pos in places.items():
            assert np.allclose(a.twin("pose(arguments[0])", obj)["position"], pos, atol=1e-9), obj
        assert "restored this tab's demonstration from the recording service: 4 keyframes" in \
            a.js("return document.getElementById('status').textContent")
        browser.save_screenshot(str(tmp_path / "restored.png"))
        # both plan their own task, the later one first
        browser.switch_to.window(second)
        b.click("plan")
        b.wait(lambda: b.twin("plan.state") not in ("idle", "planning"), 90, "no plan in the second tab")
        assert b.twin("plan.state") == "ok", b.twin("plan")
        mtdf_b = b.twin("mtdf")
        browser.switch_to.window(first)
        a.click("plan")
        a.wait(lambda: a.twin("plan.state") not in ("idle", "planning"), 90, "no plan in the first tab")
        assert a.twin("plan.state") == "ok", a.twin("plan")
        from lfd_task_planner import mtdf
        origin = np.array(json.loads(get(twin["ports"]["recorder"], "/config.json")[1])["task_origin"]["position"])
        task_a, task_b = mtdf.parse(a.twin("mtdf")), mtdf.parse(mtdf_b)
        assert [k.object for k in task_a.keyframes] == ["blue_box", "blue_box", "red_box", "red_box"]
        assert [k.object for k in task_b.keyframes] == ["yellow_box", "yellow_box"]
        for kf in task_a.keyframes[1::2]:
            assert np.allclose(origin + kf.position, places[kf.object], atol=1e-6)
        # after Plan (the preview playing) a drag demonstrates again, in a new recording
        assert a.twin("mode") == "preview"
        a.move_box("green_box", (0.35, -0.25))
        assert a.twin("mode") == "demo" and len(a.twin("keyframes")) == 6
        assert a.twin("recording")["open"] and a.twin("recording")["id"] != rid
        reset(a)
    finally:
        browser.switch_to.window(second)
        browser.close()
        browser.switch_to.window(first)


def test_the_view_shows_every_object_labelled_and_the_controls_beside_it(twin, browser, tmp_path):
    page = open_page(browser, f"http://127.0.0.1:{twin['ports']['recorder']}/")
    width, height = page.js("return [window.innerWidth, window.innerHeight]")
    panel = page.js("const r = document.getElementById('panel').getBoundingClientRect();"
                    "return {left: r.left, right: r.right, top: r.top, bottom: r.bottom}")
    for o in page.twin("inView()"):
        if not o["movable"]:
            continue
        assert not o["hidden"], f"{o['id']} is hidden behind the robot in the default view"
        assert 0 < o["x"] < panel["left"] and 0 < o["y"] < height, o
    labels = {lab["id"]: lab for lab in page.twin("labels()")}
    assert set(labels) == {"table", "blue_box", "yellow_box", "red_box", "green_box"}
    for lab in labels.values():
        assert not lab["hidden"] and lab["text"] == lab["id"].replace("_", " ")
        assert 0 < lab["x"] < panel["left"], lab
    vr = page.js("const b = document.getElementById('VRButton'); if (!b) return null;"
                 "const r = b.getBoundingClientRect(); return {left: r.left, right: r.right, top: r.top, bottom: r.bottom}")
    assert vr and panel["left"] <= vr["left"] and vr["right"] <= panel["right"] and \
        panel["top"] <= vr["top"] and vr["bottom"] <= panel["bottom"], (vr, panel)
    browser.save_screenshot(str(tmp_path / "default_view.png"))
    # without the vendor's support package the cell's URDF has primitives only
    stats = page.twin("robotMeshes()")
    assert stats["requested"] == 0 and stats["primitives"] >= 10, stats
    assert stats["display"]["vendor_meshes"] is False


def test_the_robot_is_drawn_with_its_vendors_meshes(twin, browser, tmp_path):
    """A twin with the defaults, the cell's robot_description (primitives, as the planner
    has it) and the vendor's support package on its ROS_PACKAGE_PATH: the page draws the
    GP8 with the vendor's 7 visual STL meshes, which joint_states move as the planner's
    model moves; only those meshes are served (not the collision meshes)."""
    if "meshes" not in twin["ports"]:
        pytest.skip(f"the vendors' support packages are not at {SUPPORT}")
    rospy, port = twin["rospy"], twin["ports"]["meshes"]
    config = json.loads(get(port, "/config.json")[1])
    assert config["display"]["vendor_meshes"] and config["display"]["packages"] == ["motoman_gp8_support"], config
    assert "gp8_cell.xacro with use_meshes:=true" in config["display"]["source"]
    assert b"package://motoman_gp8_support/" in get(port, "/visual_description")[1]
    assert b"package://motoman_gp8_support/" not in get(port, "/robot_description")[1]   # the planner's: primitives
    assert "planning keeps robot_description" in rospy.get_param("/gp8_meshes/wt_meshes/display")
    stl = "meshes/visual/gp8_link_2_l.stl"
    status, body, _ = get(port, f"/package/motoman_gp8_support/{stl}")
    assert status == 200 and body == (SUPPORT / "motoman_gp8_support" / stl).read_bytes()
    assert get(port, "/package/motoman_gp8_support/meshes/collision/gp8_link_2_l.stl")[0] == 404
    assert get(port, "/package/motoman_gp8_support/package.xml")[0] == 404
    page = open_page(browser, f"http://127.0.0.1:{port}/")
    stats = page.twin("robotMeshes()")
    assert stats["requested"] == 7 and stats["loaded"] == 7 and not stats["failed"], stats
    # joint_states move the drawn robot as they move the planner's model
    from lfd_task_planner.description.model import RobotModel
    from sensor_msgs.msg import JointState
    q = {"joint_1_s": 0.6, "joint_2_l": 0.3, "joint_3_u": -0.4, "joint_4_r": 0.5, "joint_5_b": -0.7, "joint_6_t": 1.1}
    pub = rospy.Publisher("/gp8_meshes/joint_states", JointState, queue_size=1, latch=True)
    pub.publish(JointState(name=list(q), position=list(q.values())))
    tool = RobotModel.from_xml(rospy.get_param("/gp8_meshes/robot_description")).link_transforms(q)["tool0"][:3, 3]
    page.wait(lambda: np.allclose(page.twin("linkPosition('tool0')"), tool, atol=1e-6), 15,
              f"tool0 is not drawn at {tool} after joint_states")
    browser.save_screenshot(str(tmp_path / "vendor_meshes.png"))
    pub.unregister()
    logs = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not logs, logs

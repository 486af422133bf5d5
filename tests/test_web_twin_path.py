"""The web twin's path mode (issue 25.5) in headless Chromium (the browser and page helpers of
tests/test_web_twin.py): with *Path mode* on, a held box dragged along an L (turned by Q at
the corner) records its path through the recording service's record_path, shown as a line
in the scene, and the MTDF the page sends to the planner has the trajectory keyframe between
the pick and the place, with the L's corner kept and the times of the drag; the place after
the path is checked as a place; a reload brings the path back; undo takes the place, then the
path (and its line) back; in plain mode a drag is a pick and a place as before. The planner here is this test's own
service (it keeps what the page and the place checks send it), so no planning is waited
for. A screenshot (path_mode.png) is kept in the test's tmp dir."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_demo.processes import Node
from lfd_task_planner import mtdf
from lfd_task_planner.description.model import expand_xacro
from polling import bound_port
from test_web_twin import browser, kf_check, open_page, yaw_of  # noqa: F401 - browser: a fixture

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
PLANNER = "/capture/compute_motion_plan_from_task"
ORIGIN = np.array(yaml.safe_load(SCENE.read_text())["task_origin"]["position"])


@pytest.fixture(scope="module")
def twin(ros_master, rospy_client, tmp_path_factory):
    rospy = rospy_client
    from lfd_msgs.msg import MoveItErrorCodes
    from lfd_msgs.srv import TaskPlanning, TaskPlanningResponse
    rospy.set_param("/gp8/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    rospy.set_param("/gp8/robot_description_semantic", (REPO / "robots/gp8/config/gp8.srdf").read_text())
    asked = []

    def plan(req):
        asked.append((req.planning_time, req.task_description))
        res = TaskPlanningResponse()
        if req.planning_time < 10:                  # a place check: the robot can do it
            res.error_code.val = MoveItErrorCodes.SUCCESS
            return res
        res.error_code.val = MoveItErrorCodes.PLANNING_FAILED
        res.failed_keyframe = 1
        res.message = "keyframe 1 (trajectory 'blue_box'): this test's planner plans nothing"
        return res
    service = rospy.Service(PLANNER, TaskPlanning, plan)
    nodes = [Node(ros_master, "lfd_scene_sync", "scene_server_node", ["__ns:=/gp8", f"_scene_file:={SCENE}"],
                  name="wtp_scene"),
             Node(ros_master, "lfd_bridge", "web_twin_node",
                  ["__ns:=/gp8", "_port:=0", f"_scene_file:={SCENE}", "_recording_services:=true",
                   f"_planner_service:={PLANNER}", f"_task_library:={tmp_path_factory.mktemp('wtp_tasks')}"],
                  name="wtp_twin")]
    try:
        for n in nodes:
            n.start()
        nodes[0].wait_for_service("/gp8/get_planning_scene", timeout=60)
        nodes[1].wait_for_service("/gp8/web_twin/ready", timeout=60)
        bound_port(rospy, "gp8/web_twin", nodes[1])
        yield {"url": rospy.get_param("/gp8/web_twin/url"), "asked": asked}
    finally:
        for n in reversed(nodes):
            n.stop()
        service.shutdown()


def drag_along(page, obj, waypoints, steps=30, keys_at=None):
    """Press on obj, move the pointer so that the box centre passes through each waypoint
    (x, y) in `steps` moves per leg (keys pressed on arriving at waypoint keys_at[0]),
    release; returns the box's positions at the waypoints."""
    pose = page.twin("pose(arguments[0])", obj)
    at = page.project(pose["position"])
    page.mouse("mouseMoved", at["x"], at["y"])
    page.mouse("mousePressed", at["x"], at["y"])
    drag = page.twin("drag")
    assert drag and drag["id"] == obj, f"the pointer did not grab {obj}: {drag}"
    start = page.twin("pose(arguments[0])", obj)["position"]
    reached = []
    for w, (x, y) in enumerate(waypoints):
        here = page.twin("pose(arguments[0])", obj)["position"]
        for s in range(1, steps + 1):
            f = s / steps
            tx, ty = here[0] + (x - here[0]) * f, here[1] + (y - here[1]) * f
            to = page.project((tx - drag["offset"][0], ty - drag["offset"][1], drag["z"]))
            page.mouse("mouseMoved", to["x"], to["y"], buttons=1)
        reached.append(page.twin("pose(arguments[0])", obj)["position"])
        if keys_at and keys_at[0] == w:
            for k in keys_at[1]:
                page.key(k)
    page.mouse("mouseReleased", to["x"], to["y"])
    return start, reached


def test_path_mode_records_a_dragged_box_path_as_a_trajectory_keyframe(twin, browser, tmp_path):
    page = open_page(browser, twin["url"] + "?pixelratio=1")
    assert page.twin("pathMode") is False
    page.click("path-mode")
    page.wait(lambda: page.twin("pathMode") is True, 5, "path mode did not turn on")
    assert page.js("return document.getElementById('path-mode').getAttribute('aria-pressed')") == "true"
    assert page.js("return document.activeElement.id") == "path-mode"
    start = page.twin("pose('blue_box')")
    x0, y0 = start["position"][:2]
    corner, end = (x0 + 0.08, y0), (x0 + 0.08, y0 - 0.10)
    lifted, (at_corner, at_end) = drag_along(page, "blue_box", [corner, end], keys_at=(0, "q"))
    page.wait(lambda: [k["type"] for k in page.twin("keyframes")] == ["pick", "trajectory", "place"], 15,
              "no pick, trajectory and place keyframes")
    paths = page.twin("paths()")
    assert len(paths) == 1 and paths[0]["object"] == "blue_box" and paths[0]["drawn"]
    poses = np.array(paths[0]["poses"])
    assert paths[0]["line"] == len(poses) > 40                       # every pose of the drag, drawn
    assert np.allclose(poses[0], lifted, atol=1e-9) and np.all(np.diff(paths[0]["times"]) > 0)
    row = page.js("return [...document.querySelectorAll('#keyframes li')][1].textContent")
    assert row.startswith("pathblue_box") and "kept" in row and "mm" in row, row
    check, line = kf_check(page, 2)                                   # the place after the path: a place
    assert check["state"] == "ok" and line["cls"] == "kf-check ok", (check, line)
    browser.save_screenshot(str(tmp_path / "path_mode.png"))

    # a reload brings the path back from the recording service (its event log), line and all
    page = open_page(browser, twin["url"] + "?pixelratio=1", fresh=False)
    page.wait(lambda: (page.twin("restored") or {}).get("keyframes") == 3, 15, "the demonstration was not restored")
    assert [k["type"] for k in page.twin("keyframes")] == ["pick", "trajectory", "place"]
    again = page.twin("paths()")
    assert len(again) == 1 and again[0]["drawn"] and np.allclose(again[0]["poses"], poses, atol=1e-12)
    assert again[0]["times"] == paths[0]["times"] and again[0]["line"] == len(poses)
    assert page.twin("pathMode") is False                              # a reloaded page starts in plain mode

    page.click("plan")
    page.wait(lambda: page.twin("plan.state") == "failed", 30, "the plan did not come back")
    assert page.twin("plan.failed_keyframe") == 1
    sent = [text for t, text in twin["asked"] if t >= 10]
    assert len(sent) == 1 and sent[0] == page.twin("mtdf")            # what the page sent to the planner
    task = mtdf.parse(sent[0])
    assert task.version == 2 and [k.type for k in task.keyframes] == ["pick", "trajectory", "place"]
    kf = task.keyframes[1]
    assert kf.object == "blue_box" and kf.times is not None and kf.times[0] == 0.0 and 3 <= len(kf.poses) <= 12
    rel = lambda p: np.asarray(p) - ORIGIN                          # noqa: E731 - the origin is not turned
    assert np.allclose(kf.poses[0, :3], rel(lifted), atol=1e-8) and np.allclose(kf.poses[-1, :3], rel(at_end),
                                                                                atol=1e-8)
    near = np.linalg.norm(kf.poses[:, :3] - rel(at_corner), axis=1)
    assert near.min() < 1e-8, (kf.poses, at_corner)                  # the L's corner is kept
    turned = [math.degrees(yaw_of(q)) - math.degrees(yaw_of(start["orientation"])) for q in kf.poses[:, 3:]]
    assert abs(turned[0]) < 1e-6 and abs(turned[-1] - 15.0) < 1e-6, turned      # Q at the corner
    # every pose of the drag within 1 mm of the thinned path
    from lfd_bridge import path_thinning
    kept = [int(np.argmin(np.linalg.norm(rel(poses) - p[:3], axis=1))) for p in kf.poses]
    unit = np.tile([0.0, 0.0, 0.0, 1.0], (len(poses), 1))
    assert path_thinning.max_deviation(rel(poses), unit, sorted(set(kept)))[0] <= 0.001
    assert page.js("return document.getElementById('mtdf').textContent").startswith("# Recorded by lfd_bridge")

    # undo: the place (held at the path's end), then the path and its line
    page.click("undo")
    page.wait(lambda: len(page.twin("keyframes")) == 2 and page.twin("held") == "blue_box", 10, "undo of the place")
    assert np.allclose(page.twin("pose('blue_box')")["position"], at_end, atol=1e-9)
    page.click("undo")
    page.wait(lambda: len(page.twin("keyframes")) == 1 and not page.twin("paths()"), 10, "undo of the path")
    page.click("undo")
    page.wait(lambda: not page.twin("keyframes") and page.twin("held") is None, 10, "undo of the pick")
    assert page.js("return window.lfdTwin.objects().length") == 5

    # plain mode: a drag is a pick and a place, as before
    kf = page.move_box("red_box", (x0 + 0.05, y0 - 0.12))
    assert [k["type"] for k in page.twin("keyframes")] == ["pick", "place"] and not page.twin("paths()")
    page.click("plan")
    page.wait(lambda: page.twin("plan.state") == "failed" and len([1 for t, _ in twin["asked"] if t >= 10]) == 2, 30,
              "the second plan did not come back")
    plain = mtdf.parse(page.twin("mtdf"))
    assert plain.version == 1 and [k.type for k in plain.keyframes] == ["pick", "place"]
    assert np.allclose(plain.keyframes[1].position[:2], rel(kf["position"])[:2], atol=1e-8)

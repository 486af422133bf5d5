"""Web twin benchmark (not a test): a real rosmaster, the gp8 cell's nodes (scene server with
the use-case workcell, kinematics, task planner, control server) and web_twin_node, all
started with rosrun, and the page in Debian's headless Chromium (selenium, chromedriver;
WebGL through SwiftShader, the software renderer: no GPU here). Prints Markdown tables:

1. frame rate: frames drawn per second with the page drawing every frame (?continuous=1),
   idle and while the plan's preview plays, without and with multisampling (the page
   turns it off by itself on a software renderer), and the time the render call takes;
2. release -> keyframe: a box is grabbed and released --releases times with pointer
   events sent through the DevTools protocol; for each release the page measures from the
   pointerup handler to the keyframe's row in the list (the record_event answer of the
   recording service through the rosbridge endpoint), and to the next animation frame
   (the frame that shows it); the same record_event round trip from Python over the
   WebSocket (no browser) for reference.

    source scripts/env.sh && python bench/web_bench.py [--releases 40] [--seconds 5]
"""
import argparse
import json
import os
import shutil
import statistics
import sys
import time
from pathlib import Path

from markdown import out, table

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"


def pct(values, q):
    values = sorted(values)
    if not values:
        return float("nan")
    return values[min(len(values) - 1, int(round(q / 100.0 * (len(values) - 1))))]


def start_cell(tmp):
    import rospy
    import yaml
    from lfd_demo.processes import Node, RosMaster
    from lfd_task_planner.description.model import expand_xacro
    (tmp / "ros").mkdir(parents=True, exist_ok=True)
    master = RosMaster(log_dir=tmp / "ros").start()
    os.environ.update({k: v for k, v in master.env().items() if k.startswith("ROS_")})
    rospy.init_node("web_bench", anonymous=True, disable_signals=True)
    rospy.set_param("/gp8/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    rospy.set_param("/gp8/robot_description_semantic", (REPO / "robots/gp8/config/gp8.srdf").read_text())
    for name in ("joint_names.yaml", "controller.yaml"):
        for key, value in yaml.safe_load((REPO / "robots/gp8/config" / name).read_text()).items():
            rospy.set_param(f"/gp8/{key}", value)
    ns = "__ns:=/gp8"
    nodes = [Node(master, "lfd_scene_sync", "scene_server_node", [ns, f"_scene_file:={SCENE}"]),
             Node(master, "lfd_task_planner", "kinematics_node", [ns]),
             Node(master, "lfd_task_planner", "task_planner_node",
                  [ns, f"_grasp_data:={REPO}/robots/gp8/config/grasp_data.yaml"]),
             Node(master, "lfd_robot_control", "control_server_node", [ns]),
             Node(master, "lfd_bridge", "web_twin_node", [ns, "_port:=0", "_profile:=operator",
                                                          "_recording_services:=true", f"_scene_file:={SCENE}",
                                                          f"_task_library:={tmp / 'tasks'}"])]
    for n in nodes:
        n.start()
    nodes[4].wait_for_service("/gp8/web_twin/ready", timeout=60)
    nodes[2].wait_for_service("/gp8/compute_motion_plan_from_task", timeout=180)
    return master, nodes, rospy.get_param("/gp8/web_twin/url")


def browser(width, height):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", f"--window-size={width},{height}"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)


def open_page(d, url):
    d.get(url)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if d.execute_script("return !!(window.lfdTwin && (window.lfdTwin.ready || window.lfdTwin.error))"):
            break
        time.sleep(0.05)
    err = d.execute_script("return window.lfdTwin.error")
    if err:
        raise SystemExit(f"the page did not start: {err}")


def mouse(d, kind, x, y, buttons):
    d.execute_cdp_cmd("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "buttons": buttons,
                                                    "button": "none" if kind == "mouseMoved" else "left",
                                                    "clickCount": 1})


def move(d, obj, x, y):
    js = d.execute_script
    pose = js("return window.lfdTwin.pose(arguments[0])", obj)
    at = js("return window.lfdTwin.project(...arguments)", *pose["position"])
    mouse(d, "mouseMoved", at["x"], at["y"], 0)
    mouse(d, "mousePressed", at["x"], at["y"], 1)
    drag = js("return window.lfdTwin.drag")
    to = js("return window.lfdTwin.project(...arguments)", x - drag["offset"][0], y - drag["offset"][1], drag["z"])
    mouse(d, "mouseMoved", to["x"], to["y"], 1)
    time.sleep(0.15)                    # let a frame or two show the carried box
    mouse(d, "mouseReleased", to["x"], to["y"], 0)


def frames_per_second(d, seconds):
    js = d.execute_script
    f0, t0 = js("return window.lfdTwin.frames"), time.monotonic()
    samples = []
    while time.monotonic() - t0 < seconds:
        time.sleep(0.25)
        samples.append(js("return window.lfdTwin.renderMs"))
    f1, t1 = js("return window.lfdTwin.frames"), time.monotonic()
    return (f1 - f0) / (t1 - t0), statistics.median([s for s in samples if s is not None] or [float("nan")])


def plan_and_preview(d):
    js = d.execute_script
    for obj, (x, y) in (("blue_box", (0.63, 0.0)), ("yellow_box", (0.633, 0.0))):
        move(d, obj, x, y)
        n = len(js("return window.lfdTwin.keyframes"))
        deadline = time.monotonic() + 10
        while len(js("return window.lfdTwin.keyframes")) < n and time.monotonic() < deadline:
            time.sleep(0.05)
    time.sleep(0.5)
    js("document.getElementById('plan').click()")
    deadline = time.monotonic() + 90
    while js("return window.lfdTwin.plan.state") in ("idle", "planning") and time.monotonic() < deadline:
        time.sleep(0.1)
    js("document.getElementById('speed').value = '1'")
    return js("return window.lfdTwin.plan")


def fps_part(url, seconds, width, height):
    rows = []
    for label, query in (("default on a software renderer (at most 0.5 Mpx, no multisampling)", "?continuous=1"),
                         ("full resolution (pixelratio=1), no multisampling", "?continuous=1&pixelratio=1"),
                         ("full resolution with multisampling (pixelratio=1&antialias=1)",
                          "?continuous=1&pixelratio=1&antialias=1")):
        d = browser(width, height)
        try:
            open_page(d, url + query)
            gpu = d.execute_script("return window.lfdTwin.renderer.gpu")
            ratio = d.execute_script("return window.lfdTwin.renderer.pixelRatio")
            size = d.execute_script("return [innerWidth, innerHeight]")
            time.sleep(1.0)
            idle, idle_ms = frames_per_second(d, seconds)
            plan = plan_and_preview(d)
            playing, play_ms = frames_per_second(d, min(seconds, 10)) if plan.get("state") == "ok" else (float("nan"),) * 2
            px = f"{round(size[0] * ratio)} x {round(size[1] * ratio)}"
            rows.append((label, px, f"{idle:.1f}", f"{idle_ms:.2f}", f"{playing:.1f}", f"{play_ms:.2f}"))
            d.execute_script("window.lfdTwin.continuous = false")
        finally:
            d.quit()
    return gpu, rows


def latency_part(url, releases, width, height, query=""):
    d = browser(width, height)
    js = d.execute_script
    try:
        open_page(d, url + query)
        spots = [(0.45, 0.10), (0.45, 0.30)]
        for i in range(releases):
            n = len(js("return window.lfdTwin.keyframes"))
            move(d, "blue_box", *spots[i % 2])
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                kfs = js("return window.lfdTwin.keyframes")
                if len(kfs) >= n + 2 and kfs[-1].get("frame_ms") is not None:
                    break
                time.sleep(0.02)
            time.sleep(0.1)
        kfs = [k for k in js("return window.lfdTwin.keyframes") if k.get("latency_ms") is not None]
    finally:
        d.quit()
    return kfs


def python_round_trip(port, calls):
    from websockets.sync.client import connect
    times = []
    with connect(f"ws://127.0.0.1:{port}/") as ws:
        def call(i, service, args):
            t = time.perf_counter()
            ws.send(json.dumps({"op": "call_service", "id": f"b{i}", "service": service, "args": args}))
            while True:
                m = json.loads(ws.recv(timeout=10))
                if m.get("id") == f"b{i}":
                    return m, (time.perf_counter() - t) * 1000
        m, _ = call(0, "/gp8/start_recording", {"task_name": "bench_rt", "overwrite": True,
                                                "task_origin": {"orientation": {"w": 1.0}}})
        rid = m["values"]["recording_id"]
        pose = {"position": {"x": 0.45, "y": 0.3, "z": 0.0227}, "orientation": {"w": 1.0}}
        for i in range(calls):
            m, dt = call(i + 1, "/gp8/record_event", {"recording_id": rid, "event": 1 + i % 2, "object_id": "blue_box",
                                                     "pose": pose})
            assert m["values"]["success"], m
            times.append(dt)
    return times


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--releases", type=int, default=40)
    parser.add_argument("--seconds", type=float, default=5.0, help="per frame-rate measurement")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=800)
    args = parser.parse_args()
    if not shutil.which("chromium") or not shutil.which("chromedriver"):
        raise SystemExit("chromium and chromedriver are needed (scripts/setup.sh installs them)")
    import tempfile
    from lfd_demo.processes import stop_all
    tmp = Path(tempfile.mkdtemp(prefix="web_bench_"))
    master, nodes, url = start_cell(tmp)
    try:
        out(f"web twin {url}; window {args.width} x {args.height}; {os.cpu_count()} cores, "
            f"load average {os.getloadavg()[0]:.2f}")
        gpu, rows = fps_part(url, args.seconds, args.width, args.height)
        out(f"\n### 1. Frame rate (headless Chromium, WebGL renderer: {gpu})\n")
        table(["page", "drawn pixels", "idle fps", "render call ms", "preview playing fps", "render call ms "], rows)
        runs = [("", latency_part(url, args.releases, args.width, args.height)),
                (" (full resolution)", latency_part(url, args.releases // 2, args.width, args.height, "?pixelratio=1"))]
        kfs = runs[0][1]
        port = int(url.rsplit(":", 1)[1].strip("/").split("/")[0])
        rt = python_round_trip(port, 200)
        out(f"\n### 2. Release -> keyframe ({len(kfs)} releases; {len(runs[1][1])} at full resolution)\n")
        rows = []
        for suffix, found in runs:
            for label, key in (("pointerup -> keyframe row in the list", "latency_ms"),
                               ("pointerup -> record_event answered", "answered_ms"),
                               ("pointerup -> the next frame (shows it)", "frame_ms")):
                v = [k[key] for k in found if k.get(key) is not None]
                rows.append((label + suffix, len(v), f"{statistics.median(v):.1f}", f"{pct(v, 95):.1f}",
                             f"{max(v):.1f}", f"{100.0 * sum(x < 50 for x in v) / len(v):.0f} %"))
        rows.append(("record_event over the WebSocket from Python (no browser)", len(rt), f"{statistics.median(rt):.1f}",
                     f"{pct(rt, 95):.1f}", f"{max(rt):.1f}", f"{100.0 * sum(x < 50 for x in rt) / len(rt):.0f} %"))
        table(["path", "n", "median ms", "p95 ms", "max ms", "under 50 ms"], rows)
        v = [k["latency_ms"] for k in kfs]
        out(f"\ntarget: release -> keyframe median < 50 ms -> {'met' if statistics.median(v) < 50 else 'NOT met'} "
            f"(load average now {os.getloadavg()[0]:.2f})")
    finally:
        stop_all(nodes)
        master.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())

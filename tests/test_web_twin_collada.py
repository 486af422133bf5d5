"""The web twin draws a robot whose visual meshes are COLLADA (issue 21, item 6: "STL and
COLLADA through three.js's own loaders"): a KR 6 R900 sixx cell made with generate_cell from
../shared/ros-industrial/kuka_kr6_support (visual meshes .dae, Z_UP, millimetre node
transforms, each file with a Blender camera and lamp), its robot_description on a real
master, a web_twin_node with that support package on its ROS_PACKAGE_PATH, the page in
headless Chromium (the browser of tests/test_web_twin.py):

- every visual mesh URL of the description is requested by the page and answered 200 (the
  file's bytes; no 404 in the browser's resource timing or console), and every one loads;
- each link draws its mesh whole: the triangles of the file, and the box around its vertices
  in base_link where the planner's model (RobotModel FK of robot_description) puts the
  file's geometry (read here from the COLLADA XML: node matrices and <unit>, Z_UP kept as
  the link's z, as rviz draws it; cross-checked against the vendor's collision STL);
- the file's own camera and lamp are not added to the scene (the page keeps its two lights);
- joint_states move the drawn links as they move the planner's model (flange, tool0, and
  every link's mesh box at the new joint values).

A screenshot (kr6_collada.png) is kept in the test's tmp dir. Skipped without ../shared."""
import json
import math
import os
import re
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from lfd_demo.processes import Node
from polling import bound_port
from test_web_twin import browser, get, open_page  # noqa: F401 - browser: a fixture (this module's Chromium)

REPO = Path(__file__).resolve().parents[1]
SUPPORT = REPO.parent / "shared/ros-industrial"
KR6 = SUPPORT / "kuka_kr6_support"
pytestmark = pytest.mark.skipif(not KR6.is_dir(), reason=f"needs ../shared ({KR6} is absent)")
NS = "/kr6r900"
BOX_TOL = 2e-4          # m: the page's float32 vertices against this reading of the file
Q = {"joint_a1": 0.5, "joint_a2": -1.2, "joint_a3": 0.9, "joint_a4": 0.7, "joint_a5": -0.6, "joint_a6": 1.3}


# -- the COLLADA files read here, without three.js ----------------------------------------------
def dae_triangles(path):
    """The triangles of a COLLADA file in the frame its visual scene gives them ((n, 3, 3)):
    each node's <matrix> applied down the tree, times the asset's <unit>; the up axis is kept
    (a Z_UP file's z is the link's z, as rviz draws it)."""
    root = ET.parse(path).getroot()
    ns = root.tag[1:].split("}")[0]

    def q(*names):
        return "/".join(f"{{{ns}}}{n}" for n in names)
    unit = root.find(q("asset", "unit"))
    meter = float(unit.get("meter", 1)) if unit is not None else 1.0
    geometries = {g.get("id"): g for g in root.iter(q("geometry"))}

    def triangles(geometry):
        mesh = geometry.find(q("mesh"))
        arrays = {}
        for s in mesh.findall(q("source")):
            stride = int(s.find(q("technique_common", "accessor")).get("stride", 1))
            arrays[s.get("id")] = np.array(s.find(q("float_array")).text.split(), float).reshape(-1, stride)
        positions = {v.get("id"): arrays[i.get("source")[1:]] for v in mesh.findall(q("vertices"))
                     for i in v.findall(q("input")) if i.get("semantic") == "POSITION"}
        out = []
        for prim in mesh.findall(q("triangles")) + mesh.findall(q("polylist")):
            inputs = prim.findall(q("input"))
            stride = max(int(i.get("offset")) for i in inputs) + 1
            vertex = next(i for i in inputs if i.get("semantic") == "VERTEX")
            index = np.array(prim.find(q("p")).text.split(), int).reshape(-1, stride)[:, int(vertex.get("offset"))]
            points = positions[vertex.get("source")[1:]][index]
            if prim.tag.endswith("polylist"):         # fans of each polygon
                counts = np.array(prim.find(q("vcount")).text.split(), int)
                starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
                out.append(np.array([points[[s, s + k, s + k + 1]] for s, n in zip(starts, counts)
                                     for k in range(1, n - 1)]).reshape(-1, 3, 3))
            else:
                out.append(points.reshape(-1, 3, 3))
        return np.concatenate(out)

    def walk(node, parent):
        m = parent.copy()
        for child in node:
            tag = child.tag.split("}")[1]
            if tag == "matrix":
                m = m @ np.array(child.text.split(), float).reshape(4, 4)
            elif tag in ("translate", "rotate", "scale", "lookat", "skew"):
                raise NotImplementedError(f"{path}: <{tag}> in a node (this reader knows <matrix> only)")
        for instance in node.findall(q("instance_geometry")):
            t = triangles(geometries[instance.get("url")[1:]])
            yield (np.concatenate([t, np.ones(t.shape[:2] + (1,))], axis=2) @ m.T)[..., :3] * meter
        for child in node.findall(q("node")):
            yield from walk(child, m)

    return np.concatenate([t for scene in root.iter(q("visual_scene")) for n in scene.findall(q("node"))
                           for t in walk(n, np.eye(4))])


def stl_points(path):
    """The vertices of a binary STL file (n, 3)."""
    data = Path(path).read_bytes()
    count = int.from_bytes(data[80:84], "little")
    record = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    return np.frombuffer(data[84:84 + record.itemsize * count], dtype=record)["v"].reshape(-1, 3).astype(float)


def origin_matrix(el):
    """The 4x4 of a URDF <origin> (xyz, fixed-axis rpy)."""
    o = el.find("origin")
    xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    r, p, y = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    m = np.eye(4)
    m[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    m[:3, 3] = xyz
    return m


def package_file(uri):
    pkg, _, rel = uri[len("package://"):].partition("/")
    assert pkg == "kuka_kr6_support", uri
    return KR6 / rel


def collada_visuals(urdf):
    """link -> (package:// URL, visual origin @ scale, collision STL or None) of each link
    whose visual is a COLLADA mesh."""
    out = {}
    for link in ET.fromstring(urdf).findall("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is None or not mesh.get("filename", "").lower().endswith(".dae"):
                continue
            assert link.get("name") not in out, f"{link.get('name')}: more than one COLLADA visual"
            scale = np.diag([float(v) for v in mesh.get("scale", "1 1 1").split()] + [1.0])
            collision = link.find("collision/geometry/mesh")
            out[link.get("name")] = (mesh.get("filename"), origin_matrix(visual) @ scale,
                                     package_file(collision.get("filename")) if collision is not None else None)
    return out


def box_of(points, transform):
    p = points @ transform[:3, :3].T + transform[:3, 3]
    return np.array([p.min(0), p.max(0)])


# -- the cell and its twin -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def kr6_twin(ros_master, rospy_client, tmp_path_factory):
    """The KR 6 R900 sixx cell made with generate_cell (defaults: the gripper on tool0), its
    robot_description and joint names in /kr6r900, and a web twin with the defaults there
    (its ROS_PACKAGE_PATH: ../shared/ros-industrial and the cell's folder)."""
    rospy = rospy_client
    root = tmp_path_factory.mktemp("kr6_cell")
    package_path = os.pathsep.join([str(SUPPORT), str(root), os.environ.get("ROS_PACKAGE_PATH", "")])
    os.environ["ROS_PACKAGE_PATH"] = package_path      # conftest restores it after this module
    made = subprocess.run(["rosrun", "lfd_task_planner", "generate_cell", str(KR6 / "urdf/kr6r900sixx_macro.xacro"),
                           "--name", "kr6r900", "--out", str(root / "kr6r900"), "--samples", "20000"],
                          capture_output=True, text=True, timeout=300,
                          env={k: v for k, v in os.environ.items() if k != "ROS_MASTER_URI"})
    assert made.returncode == 0, made.stdout + made.stderr
    from lfd_task_planner.description.model import expand_xacro
    import yaml
    urdf = expand_xacro(root / "kr6r900/urdf/kr6r900_cell.xacro")
    rospy.set_param(f"{NS}/robot_description", urdf)
    for key, value in yaml.safe_load((root / "kr6r900/config/joint_names.yaml").read_text()).items():
        rospy.set_param(f"{NS}/{key}", value)
    node = Node(ros_master, "lfd_bridge", "web_twin_node",
                [f"__ns:={NS}", "__name:=wt_kr6", "_port:=0", "_recording_services:=false"],
                name="wt_kr6", env={"ROS_PACKAGE_PATH": package_path})
    try:
        node.start()
        node.wait_for_service(f"{NS}/wt_kr6/ready", timeout=60)
        yield {"port": bound_port(rospy, f"{NS[1:]}/wt_kr6", node), "node": node, "rospy": rospy, "urdf": urdf}
    finally:
        node.stop()


def link_boxes(page, links):
    return {name: page.twin("linkVisuals(arguments[0])", name) for name in links}


def test_the_kr6_is_drawn_with_its_collada_meshes(kr6_twin, browser, tmp_path):  # noqa: F811
    from lfd_task_planner.description.model import RobotModel
    from sensor_msgs.msg import JointState
    rospy, port, urdf = kr6_twin["rospy"], kr6_twin["port"], kr6_twin["urdf"]
    visuals = collada_visuals(urdf)
    assert sorted(visuals) == ["base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6"], visuals
    urls = {f"/package/{uri[len('package://'):]}" for uri, _, _ in visuals.values()}
    # what the node serves: the display description's visual meshes (here robot_description's
    # own COLLADA files), byte for byte; not the collision meshes
    config = json.loads(get(port, "/config.json")[1])
    display = config["display"]
    assert display["meshes"] == len(visuals) and display["packages"] == ["kuka_kr6_support"], display
    # and it says so: the vendor's meshes, robot_description's own (no extra set-up needed)
    assert display["vendor_meshes"] is True and "robot_description's own 7 visual meshes" in display["reason"], display
    assert get(port, "/visual_description")[1].decode() == urdf
    for uri, _, collision in visuals.values():
        status, body, _ = get(port, f"/package/{uri[len('package://'):]}")
        assert status == 200 and body == package_file(uri).read_bytes(), uri
        rel = collision.relative_to(KR6)
        assert get(port, f"/package/kuka_kr6_support/{rel}")[0] == 404, rel

    # the page: every mesh asked for, answered and loaded
    page = open_page(browser, f"http://127.0.0.1:{port}/?pixelratio=1")
    stats = page.twin("robotMeshes()")
    assert stats["requested"] == len(visuals) and stats["loaded"] == len(visuals) and not stats["failed"], stats
    fetched = page.js("return performance.getEntriesByType('resource').filter((e) => "
                      "new URL(e.name).pathname.startsWith('/package/')).map((e) => "
                      "({path: new URL(e.name).pathname, status: e.responseStatus}))")
    assert {f["path"] for f in fetched} == urls, fetched
    assert all(f["status"] == 200 for f in fetched), fetched
    # the file's camera and lamp stay out of the scene: the page's two lights only
    assert sorted(page.twin("lights()")) == ["DirectionalLight", "HemisphereLight"], page.twin("lights()")

    model = RobotModel.from_xml(rospy.get_param(f"{NS}/robot_description"))
    geometry = {link: dae_triangles(package_file(uri)) for link, (uri, _, _) in visuals.items()}

    def check_links(q):
        """Each COLLADA link drawn whole where the planner's model puts it at q."""
        poses = model.link_transforms(q)
        drawn = link_boxes(page, visuals)
        for link, (uri, local, collision) in visuals.items():
            seen, tris = drawn[link], geometry[link]
            assert seen and seen["meshes"] >= 1 and seen["triangles"] == len(tris), (link, seen, len(tris))
            assert seen["lights"] == 0 and seen["cameras"] == 0, (link, seen)
            expected = box_of(tris.reshape(-1, 3), poses[link] @ local)
            assert np.allclose(seen["box"], expected, atol=BOX_TOL), (link, uri, seen["box"], expected.tolist())
            if collision is not None:     # this reading of the file is the vendor's geometry
                assert np.allclose(expected, box_of(stl_points(collision), poses[link]), atol=0.005), (link, uri)

    check_links({})
    # joint_states move the drawn robot as they move the planner's model
    pub = rospy.Publisher(f"{NS}/joint_states", JointState, queue_size=1, latch=True)
    try:
        pub.publish(JointState(name=list(Q), position=list(Q.values())))
        poses = model.link_transforms(Q)
        for frame in ("flange", "tool0"):
            page.wait(lambda: np.allclose(page.twin("linkPosition(arguments[0])", frame), poses[frame][:3, 3],
                                          atol=1e-6), 15, f"{frame} is not drawn at {poses[frame][:3, 3]}")
        check_links(Q)
        shot = tmp_path / "kr6_collada.png"
        browser.save_screenshot(str(shot))
        assert shot.stat().st_size > 20000
    finally:
        pub.unregister()
    logs = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not logs, logs
    assert not re.search(r"Traceback|\[ERROR\]", kr6_twin["node"].log_text(20000)), kr6_twin["node"].log_text()

"""Issue 27: a robot added from the recorder, no ROS commands. Through the real nodes (a
rosmaster, rosrun cell_manager_node with a library in tmp, two TCP bridges at the root: one
with the operator profile, one with the default recorder profile), a ROS-TCP-Connector
client as a Unity recorder would be:

- uploads the KR 6 R900 sixx of ../shared (its xacro expanded to URDF text and its 14
  meshes, package://kuka_kr6_support/..., which the manager's ROS_PACKAGE_PATH lacks): the
  cell comes up in /kr6 (scene server with the use-case workcell, kinematics, task planner,
  control server on the simulated controller, robot_state_publisher), is listed as running, plans the use case through the bridge, and
  the plan executes on the simulated controller (joint_states end at the plan's last point);
- a recorder profile lists the cells but may neither add nor remove (refused by the bridge
  naming the right), through the TCP bridge and the rosbridge WebSocket endpoint; the
  operator's rosbridge reaches the manager;
- a malformed URDF, a 7-axis chain and an upload over the limit are refused with one-line
  reasons, and nothing of them is in the library or on the master;
- a manager restart brings the cell back in /kr6; removing it stops its nodes, clears its
  parameters and takes it out of the library.

Skipped without ../shared."""
import re
import time
from pathlib import Path

import pytest

from lfd_bridge.client import BridgeError, ConnectorClient, pose_msg
from lfd_demo.processes import Node
from polling import bound_port, wait_until
from test_arm_reach import iiwa_like_urdf

REPO = Path(__file__).resolve().parents[1]
SUPPORT = REPO.parent / "shared/ros-industrial"
KR6 = SUPPORT / "kuka_kr6_support"
pytestmark = pytest.mark.skipif(not KR6.is_dir(), reason=f"needs ../shared ({KR6} is absent)")
TASK_TEXT = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()
WORKCELL = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
ORIGIN = ((0.309, 0.534, -0.001), (0.0, 0.0, 0.0, 1.0))
MAX_TOTAL = 6_000_000          # the manager's ~max_total_bytes here: the KR 6 upload is 4.2 MB
ADD, LIST, REMOVE = "/add_robot_cell", "/list_robot_cells", "/remove_robot_cell"
CELL_SERVICES = ("get_planning_scene", "compute_ik", "compute_motion_plan_from_task", "joint_path_command")


def kr6_upload(monkeypatch=None):
    """(URDF text, [CellFile]) of the KR 6 R900 sixx as a recorder holds it."""
    import os
    from lfd_msgs.msg import CellFile
    from lfd_task_planner.description.model import expand_xacro, resolve_uri
    saved = os.environ.get("ROS_PACKAGE_PATH", "")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join([str(SUPPORT), saved])
    try:
        urdf = expand_xacro(KR6 / "urdf/kr6r900sixx.xacro")
        names = sorted(set(re.findall(r'filename="(package://[^"]+)"', urdf)))
        meshes = [CellFile(n, Path(resolve_uri(n)).read_bytes()) for n in names]
    finally:
        os.environ["ROS_PACKAGE_PATH"] = saved
    return urdf, meshes


def start_manager(ros_master, library, name="cm"):
    node = Node(ros_master, "lfd_cells", "cell_manager_node",
                [f"_library:={library}", f"_scene_file:={WORKCELL}", f"_max_total_bytes:={MAX_TOTAL}"],
                name=name).start()
    node.wait_for_service("/cell_manager/ready", timeout=240)
    return node


@pytest.fixture(scope="module")
def stack(ros_master, rospy_client, tmp_path_factory):
    library = tmp_path_factory.mktemp("cells")
    bridges = {
        "operator": Node(ros_master, "lfd_bridge", "tcp_bridge_node",
                         ["__name:=cm_operator", "_tcp_port:=0", "_profile:=operator", "_service_timeout:=120",
                          "_recording_services:=false"], name="cm_operator"),
        "recorder": Node(ros_master, "lfd_bridge", "tcp_bridge_node",
                         ["__name:=cm_recorder", "_tcp_port:=0", "_recording_services:=false"], name="cm_recorder"),
        "ws_operator": Node(ros_master, "lfd_bridge", "rosbridge_websocket_node",
                            ["__name:=cm_ws_operator", "_port:=0", "_profile:=operator"], name="cm_ws_operator"),
        "ws_recorder": Node(ros_master, "lfd_bridge", "rosbridge_websocket_node",
                            ["__name:=cm_ws_recorder", "_port:=0"], name="cm_ws_recorder"),
    }
    state = {"library": library, "rospy": rospy_client, "master": ros_master, "bridges": bridges}
    try:
        for b in bridges.values():
            b.start()
        state["manager"] = start_manager(ros_master, library)
        for k in ("ws_operator", "ws_recorder"):
            bridges[k].wait_for_service(f"/cm_{k}/ready", timeout=60)
        state["ports"] = {k: bound_port(rospy_client, f"cm_{k}", b) for k, b in bridges.items()}
        yield state
    finally:
        for n in [state.get("manager")] + list(bridges.values()):
            if n is not None:
                n.stop()


def client(stack, which="operator"):
    return ConnectorClient(port=stack["ports"][which], timeout=30.0)


def add(c, timeout=120, **fields):
    from lfd_msgs.srv import AddRobotCellRequest
    return c.call(ADD, "lfd_msgs/AddRobotCell", AddRobotCellRequest(**fields), timeout=timeout)


def cells(c):
    from lfd_msgs.srv import ListRobotCellsRequest
    return {i.name: i for i in c.call(LIST, "lfd_msgs/ListRobotCells", ListRobotCellsRequest()).cells}


def served(master, ns):
    return all(master.lookup_service(f"{ns}/{s}") for s in CELL_SERVICES)


def gone(master, ns):
    return not any(master.lookup_service(f"{ns}/{s}") for s in CELL_SERVICES)


@pytest.fixture(scope="module")
def kr6(stack):
    """The KR 6 uploaded through the operator's bridge."""
    urdf, meshes = kr6_upload()
    t0 = time.perf_counter()
    with client(stack) as c:
        res = add(c, name="kr6", urdf=urdf, meshes=meshes)
    seconds = time.perf_counter() - t0
    assert res.success, res.message + "\n" + stack["manager"].log_text()
    return {"response": res, "seconds": seconds, "urdf": urdf}


def test_the_uploaded_kr6_comes_up_in_its_namespace(stack, kr6):
    res, master = kr6["response"], stack["master"]
    assert res.namespace == "/kr6" and "kuka_kr6r900sixx" in res.message and "kuka_rsi" in res.message
    assert served(master, "/kr6"), res.message
    # the < 15 s target is measured by bench/cell_manager_bench.py on a quiet machine; here the
    # suite shares the cores, so only a bound far off it
    assert 0 < res.generation_seconds and 0 < res.start_seconds and kr6["seconds"] < 90, res.message
    rospy = stack["rospy"]
    description = rospy.get_param("/kr6/robot_description")
    assert "package://kr6_cell/meshes/kuka_kr6_support/meshes/kr6_agilus/visual/link_1.dae" in description
    assert rospy.get_param("/kr6/controller_protocol") == "kuka_rsi"
    folder = stack["library"] / "kr6"
    for line in kr6["urdf"].split('filename="')[1:]:
        uri = line.split('"', 1)[0]
        assert (folder / "meshes" / uri[len("package://"):]).is_file(), uri
    with client(stack, "recorder") as c:          # the recorder profile lists
        listed = cells(c)
    info = listed["kr6"]
    assert info.state == "running" and info.namespace == "/kr6" and info.robot == "kuka_kr6r900sixx"
    assert info.controller == "simulated" and info.controller_protocol == "kuka_rsi"
    assert "14 uploaded mesh(es)" in info.source


def test_the_use_case_plans_and_executes_on_it_through_the_bridge(stack, kr6):
    from lfd_msgs.msg import MoveItErrorCodes
    from lfd_msgs.srv import CmdJointTrajectoryRequest, TaskPlanningRequest
    from sensor_msgs.msg import JointState
    rospy = stack["rospy"]
    with client(stack) as c:
        res = c.call("/kr6/compute_motion_plan_from_task", "lfd_msgs/TaskPlanning",
                     TaskPlanningRequest(TASK_TEXT, pose_msg(*ORIGIN), 30.0), timeout=120)
        assert res.error_code.val == MoveItErrorCodes.SUCCESS, res.message
        assert {s.keyframe_index for s in res.segments} == set(range(8)) and res.failed_keyframe == -1
        traj = res.trajectory
        done = c.call("/kr6/joint_path_command", "industrial_msgs/CmdJointTrajectory",
                      CmdJointTrajectoryRequest(traj), timeout=30)
        assert done.code.val == 1
    end = dict(zip(traj.joint_names, traj.points[-1].positions))
    last = {}

    def at_end():
        msg = rospy.wait_for_message("/kr6/joint_states", JointState, timeout=5.0)
        last.update(zip(msg.name, msg.position))
        return all(abs(last.get(j, 1e9) - v) < 1e-3 for j, v in end.items())
    duration = traj.points[-1].time_from_start.to_sec()
    assert wait_until(at_end, duration + 60, step=0.2), (end, last)


def test_a_recorder_may_list_but_not_add_or_remove(stack, kr6):
    from lfd_msgs.srv import RemoveRobotCellRequest
    with client(stack, "recorder") as c:
        assert "kr6" in cells(c)
        with pytest.raises(BridgeError, match=r"refused: no right to call /add_robot_cell"):
            add(c, name="rec", robot="package://lfd_robots/gp8/urdf/gp8_macro.xacro")
        with pytest.raises(BridgeError, match=r"refused: no right to call /remove_robot_cell"):
            c.call(REMOVE, "lfd_msgs/RemoveRobotCell", RemoveRobotCellRequest("kr6"))
    assert not (stack["library"] / "rec").exists() and served(stack["master"], "/kr6")


def ws_call(stack, which, service, args):
    """One call_service over the rosbridge v2 WebSocket endpoint: (result, values)."""
    import json
    from websockets.sync.client import connect
    with connect(f"ws://127.0.0.1:{stack['ports'][which]}/") as ws:
        ws.send(json.dumps({"op": "call_service", "id": "c", "service": service, "args": args}))
        while True:
            answer = json.loads(ws.recv(timeout=60))
            if answer.get("op") == "service_response":
                return answer["result"], answer["values"]


def test_through_rosbridge_the_recorder_lists_and_only_the_operator_adds(stack, kr6):
    pytest.importorskip("websockets.sync.client")
    ok, values = ws_call(stack, "ws_recorder", LIST, {})
    assert ok and [c["name"] for c in values["cells"]] == ["kr6"] and values["cells"][0]["state"] == "running"
    ok, values = ws_call(stack, "ws_recorder", ADD, {"name": "web", "robot": "package://lfd_robots/gp8/urdf/x.xacro"})
    assert not ok and "no right to call /add_robot_cell" in str(values), values
    assert "adding and removing robot cells comes with ~profile:=operator" in str(values), values
    ok, values = ws_call(stack, "ws_recorder", REMOVE, {"name": "kr6"})
    assert not ok and "no right to call /remove_robot_cell" in str(values), values
    # a namespace another cell uses is not taken over
    stack["rospy"].set_param("/taken/robot_description", "<robot name='other'/>")
    try:
        ok, values = ws_call(stack, "ws_operator", ADD, {"name": "taken", "robot": "package://lfd_robots/gp8/x.xacro"})
    finally:
        stack["rospy"].delete_param("/taken")
    assert ok and not values["success"] and "the namespace /taken is in use" in values["message"], values
    # the operator reaches the manager, which answers (here: a name it refuses)
    ok, values = ws_call(stack, "ws_operator", ADD, {"name": "my cell", "robot": "package://lfd_robots/gp8/x.xacro"})
    assert ok and values["success"] is False and "a cell name is a letter" in values["message"], values
    assert served(stack["master"], "/kr6")


@pytest.mark.parametrize("case, needles", [
    ("malformed", ("the URDF text: cannot parse the robot description",)),
    ("seven_axes", ("6-axis arms", "has 7 moving joints")),
    ("too_big", ("over the limit of 6000000 bytes (~max_total_bytes)",)),
    ("too_many", ("65 meshes uploaded, over the limit of 64 (~max_meshes)",)),
    ("traversal", ("is not a relative path of plain segments",)),
])
def test_bad_uploads_are_refused_with_reasons_and_nothing_is_kept(stack, kr6, case, needles):
    from lfd_msgs.msg import CellFile
    urdf, meshes = kr6["urdf"], []
    if case == "malformed":
        urdf = urdf[: len(urdf) // 2]
    elif case == "seven_axes":
        urdf = iiwa_like_urdf()
    elif case == "too_big":
        _, meshes = kr6_upload()
        meshes[0].data = bytes(meshes[0].data) + b"\0" * MAX_TOTAL
    elif case == "too_many":
        meshes = [CellFile(f"package://x/m{i}.stl", b"solid m") for i in range(65)]
    elif case == "traversal":
        meshes = [CellFile("package://kuka_kr6_support/../../../etc/evil.stl", b"solid m")]
    with client(stack) as c:
        res = add(c, name="bad", urdf=urdf, meshes=meshes)
    assert not res.success and res.message.startswith("refused: ") and "\n" not in res.message, res.message
    assert all(n in res.message for n in needles), res.message
    assert sorted(p.name for p in stack["library"].iterdir() if not p.name.startswith(".")) == ["kr6"]
    assert not stack["rospy"].has_param("/bad") and gone(stack["master"], "/bad")


def test_a_manager_restart_brings_the_cell_back_and_remove_takes_it_away(stack, kr6):
    from lfd_msgs.srv import RemoveRobotCellRequest
    master, rospy = stack["master"], stack["rospy"]
    stack["manager"].stop()
    assert wait_until(lambda: gone(master, "/kr6"), 30), "the cell's nodes outlived their manager"
    stack["manager"] = start_manager(master, stack["library"], name="cm_again")
    assert served(master, "/kr6")
    with client(stack) as c:
        assert cells(c)["kr6"].state == "running"
        res = c.call(REMOVE, "lfd_msgs/RemoveRobotCell", RemoveRobotCellRequest("kr6"))
        assert res.success, res.message
        assert cells(c) == {}
        res = c.call(REMOVE, "lfd_msgs/RemoveRobotCell", RemoveRobotCellRequest("kr6"))
        assert not res.success and "no cell 'kr6' in the library" in res.message
    assert wait_until(lambda: gone(master, "/kr6"), 30)
    assert not rospy.has_param("/kr6/robot_description") and not (stack["library"] / "kr6").exists()

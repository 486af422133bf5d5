"""rosbridge compatibility where roslibjs apps need it (issue 21, item 7), on real nodes
started with rosrun (the gp8 control server, rosbridge_websocket_node with the recorder and
the operator profile), with roslibpy and with roslibjs 1.4.1 and 2.1.0 in node.js (from the
npm registry, installed by scripts/setup.sh into .cache/npm):

- rosapi's read-only services with rosapi's wire types (md5sums pinned to the upstream
  rosapi 0.11.17 definitions), cut to the profile's rights; no set_param / delete_param;
  parameters only where ~read_params says (never a token);
- advertise of a topic with a type other than its publishers' is refused, and the master
  keeps the topic's type;
- `_allowed_origins:=[null]` exits at start with the reason, no traceback;
- a client that disconnects while serving a ROS caller's request: the caller gets an error
  naming it, no traceback in the node's log.
"""
import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest
import yaml

roslibpy = pytest.importorskip("roslibpy")
websockets_sync = pytest.importorskip("websockets.sync.client")

from lfd_demo.processes import Node  # noqa: E402
from lfd_task_planner.description.model import expand_xacro  # noqa: E402
from polling import bound_port, wait_until  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
NPM = REPO / ".cache/npm"
CONTROLLER_JOINTS = yaml.safe_load((REPO / "robots/gp8/config/joint_names.yaml").read_text())["controller_joint_names"]

# md5sums of rosapi 0.11.17's types (computed by genmsg from the upstream srv/msg files)
ROSAPI_MD5 = {
    "TypeDef": "80597571d79bbeef6c9c4d98f30116a0", "GetActionServers": "46807ba271844ac5ba4730a47556b236",
    "GetParam": "e36fd90759dbac1c5159140a7fa8c644", "GetParamNames": "dc7ae3609524b18034e49294a4ce670e",
    "GetTime": "556a4fb76023a469987922359d08a844", "HasParam": "ed3df286bd6dff9b961770f577454ea9",
    "MessageDetails": "f9c88144f6f6bd888dd99d4e0411905d", "NodeDetails": "e1d0ced5ab8d5edb5fc09c98eb1d46f6",
    "Nodes": "3d07bfda1268b4f76b16b7ba8a82665d", "Publishers": "cb37f09944e7ba1fc08ee38f7a94291d",
    "SearchParam": "dfadc39f113c1cc6d7759508d8461d5a", "ServiceHost": "a1b60006f8ee69637c856c94dd192f5a",
    "ServiceNode": "bd2a0a45fd7a73a86c8d6051d5a6db8a", "ServiceProviders": "f30b41d5e347454ae5483ee95eef5cc6",
    "ServiceRequestDetails": "f9c88144f6f6bd888dd99d4e0411905d",
    "ServiceResponseDetails": "f9c88144f6f6bd888dd99d4e0411905d",
    "ServiceType": "0e24a2dcdf70e483afc092a35a1f15f7", "Services": "e44a7e7bcb900acadbcc28b132378f0c",
    "ServicesForType": "93e9fe8ae5a9136008e260fe510bd2b0", "Subscribers": "cb387b68f5b29bc1456398ee8476b973",
    "TopicType": "0d30b3f53a0fd5036523a7141e524ddf", "Topics": "d966d98fc333fa1f3135af765eac1ba8",
    "TopicsAndRawTypes": "e1432466c8f64316723276ba07c59d12", "TopicsForType": "56f77ff6da756dd27c1ed16ec721072a",
}


def test_rosapi_types_are_wire_identical():
    import lfd_msgs.msg
    import lfd_msgs.srv
    from lfd_bridge.rosapi import SERVICES
    got = {n: (getattr(lfd_msgs.srv, n, None) or getattr(lfd_msgs.msg, n))._md5sum for n in ROSAPI_MD5}
    assert got == ROSAPI_MD5
    assert set(SERVICES.values()) <= set(ROSAPI_MD5)


BRIDGES = {"recorder": [], "operator": ["_profile:=operator"], "token": ["_token:=s3cret"]}


@pytest.fixture(scope="module")
def cell(ros_master, rospy_client):
    rospy = rospy_client
    rospy.set_param("/gp8/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    rospy.set_param("/gp8/controller_joint_names", CONTROLLER_JOINTS)
    rospy.set_param("/gp8/secret_setting", 42)
    nodes = {"control": Node(ros_master, "lfd_robot_control", "control_server_node", ["__ns:=/gp8"],
                             name="rc_control")}
    for key, args in BRIDGES.items():
        nodes[key] = Node(ros_master, "lfd_bridge", "rosbridge_websocket_node",
                          [f"__name:=rb_compat_{key}", "_port:=0", *args], name=f"rb_compat_{key}")
    for n in nodes.values():
        n.start()
    try:
        nodes["control"].wait_for_service("/gp8/get_robot_info", timeout=60)
        ports = {}
        for key in BRIDGES:
            nodes[key].wait_for_service(f"/rb_compat_{key}/ready", timeout=60)
            ports[key] = bound_port(rospy, f"rb_compat_{key}", nodes[key])
        yield {"nodes": nodes, "ports": ports, "rospy": rospy}
    finally:
        for n in reversed(list(nodes.values())):
            n.stop()


def url(cell, which):
    return f"ws://127.0.0.1:{cell['ports'][which]}/"


class Client:
    def __init__(self, address):
        self.ros = roslibpy.Ros(host=address)
        self.ros.run(timeout=10)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.ros.close()

    def call(self, name, stype, args=None):
        return roslibpy.Service(self.ros, name, stype).call(roslibpy.ServiceRequest(args or {}), timeout=10)


def rospy_has(name):
    import rospy
    return rospy.has_param(name)


def test_rosapi_with_roslibpy_within_the_profile(cell):
    with Client(url(cell, "recorder")) as rec, Client(url(cell, "operator")) as op:
        topics = rec.call("/rosapi/topics", "rosapi/Topics")
        pairs = dict(zip(topics["topics"], topics["types"]))
        assert pairs["/gp8/joint_states"] == "sensor_msgs/JointState"
        assert "/rosout" not in pairs and "/gp8/joint_path_command" not in pairs     # not usable
        services = rec.call("/rosapi/services", "rosapi/Services")["services"]
        assert "/gp8/get_robot_info" in services and "/rosapi/topics" in services
        assert "/gp8/joint_path_command" not in services and "/gp8/stop_motion" not in services
        assert not [s for s in services if s.endswith(("/get_loggers", "/set_logger_level"))]
        op_services = op.call("/rosapi/services", "rosapi/Services")["services"]
        assert "/gp8/joint_path_command" in op_services and "/gp8/stop_motion" in op_services
        assert rec.call("/rosapi/topic_type", "rosapi/TopicType", {"topic": "/gp8/joint_states"})["type"] == \
            "sensor_msgs/JointState"
        assert rec.call("/rosapi/topic_type", "rosapi/TopicType", {"topic": "/rosout"})["type"] == ""
        assert rec.call("/rosapi/service_type", "rosapi/ServiceType",
                        {"service": "/gp8/get_robot_info"})["type"] == "industrial_msgs/GetRobotInfo"
        assert rec.call("/rosapi/service_type", "rosapi/ServiceType",
                        {"service": "/gp8/joint_path_command"})["type"] == ""
        assert op.call("/rosapi/service_type", "rosapi/ServiceType",
                       {"service": "/gp8/joint_path_command"})["type"] == "industrial_msgs/CmdJointTrajectory"
        assert rec.call("/rosapi/publishers", "rosapi/Publishers",
                        {"topic": "/gp8/joint_states"})["publishers"] == ["/gp8/control_server_node"]
        assert rec.call("/rosapi/publishers", "rosapi/Publishers", {"topic": "/rosout"})["publishers"] == []
        details = rec.call("/rosapi/node_details", "rosapi/NodeDetails", {"node": "/gp8/control_server_node"})
        assert "/gp8/joint_states" in details["publishing"] and "/rosout" not in details["publishing"]
        assert "/gp8/get_robot_info" in details["services"] and "/gp8/joint_path_command" not in details["services"]
        assert "/gp8/control_server_node" in rec.call("/rosapi/nodes", "rosapi/Nodes")["nodes"]
        for_type = rec.call("/rosapi/services_for_type", "rosapi/ServicesForType",
                            {"type": "industrial_msgs/GetRobotInfo"})["services"]
        assert for_type == ["/gp8/get_robot_info"]
        typedefs = rec.call("/rosapi/message_details", "rosapi/MessageDetails",
                            {"type": "sensor_msgs/JointState"})["typedefs"]
        assert [t["type"] for t in typedefs] == ["sensor_msgs/JointState", "std_msgs/Header", "time"]
        assert typedefs[0]["fieldnames"] == ["header", "name", "position", "velocity", "effort"]
        assert typedefs[0]["fieldarraylen"] == [-1, 0, 0, 0, 0]
        req = rec.call("/rosapi/service_request_details", "rosapi/ServiceRequestDetails",
                       {"type": "industrial_msgs/GetRobotInfo"})["typedefs"]
        assert req[0]["fieldnames"] == []
        t = rec.call("/rosapi/get_time", "rosapi/GetTime")["time"]
        assert t["secs"] > 0
        # parameters: robot_description yes; others and any token no; nothing written
        value = rec.call("/rosapi/get_param", "rosapi/GetParam", {"name": "/gp8/robot_description"})["value"]
        assert json.loads(value).startswith("<?xml") or "<robot" in json.loads(value)
        ns = json.loads(rec.call("/rosapi/get_param", "rosapi/GetParam", {"name": "/gp8"})["value"])
        # a namespace: only what may be read (other tests of this session's master may have set
        # the semantic description too; controller_joint_names and secret_setting are set here)
        readable = {"robot_description"} | ({"robot_description_semantic"}
                                            if rospy_has("/gp8/robot_description_semantic") else set())
        assert set(ns) == readable
        for name in ("/gp8/secret_setting", "/rb_compat_token/token", "/rb_compat_token"):
            with pytest.raises(roslibpy.core.ServiceException) as refused:
                rec.call("/rosapi/get_param", "rosapi/GetParam", {"name": name})
            assert "no right to read" in str(refused.value), name
        names = rec.call("/rosapi/get_param_names", "rosapi/GetParamNames")["names"]
        assert "/gp8/robot_description" in names and not [n for n in names if "token" in n or "secret" in n]
        assert rec.call("/rosapi/has_param", "rosapi/HasParam", {"name": "/gp8/robot_description"})["exists"]
        assert not rec.call("/rosapi/has_param", "rosapi/HasParam", {"name": "/gp8/secret_setting"})["exists"]
        for name, stype, args in (("/rosapi/set_param", "rosapi/SetParam", {"name": "/gp8/x", "value": "1"}),
                                  ("/rosapi/delete_param", "rosapi/DeleteParam", {"name": "/gp8/robot_description"})):
            with pytest.raises(roslibpy.core.ServiceException) as refused:
                op.call(name, stype, args)
            assert "read-only" in str(refused.value)
        assert cell["rospy"].has_param("/gp8/robot_description") and not cell["rospy"].has_param("/gp8/x")


def test_advertise_with_another_type_is_refused(cell):
    rospy = cell["rospy"]
    from lfd_msgs.msg import PlanTaskActionGoal
    pub = rospy.Publisher("/gp8/plan_task/goal", PlanTaskActionGoal, queue_size=1)
    try:
        with websockets_sync.connect(url(cell, "recorder"), open_timeout=10) as ws:
            ws.send(json.dumps({"op": "advertise", "id": "w", "topic": "/gp8/plan_task/goal", "type": "std_msgs/String"}))
            status = json.loads(ws.recv(timeout=10))
            assert status["op"] == "status" and status["level"] == "error" and status["id"] == "w"
            assert "already has type lfd_msgs/PlanTaskActionGoal" in status["msg"], status
            ws.send(json.dumps({"op": "publish", "topic": "/gp8/plan_task/goal", "msg": {"data": "x"}}))
            ws.send(json.dumps({"op": "call_service", "id": "c", "service": "/rosapi/topic_type",
                                "args": {"topic": "/gp8/plan_task/goal"}}))
            answer = json.loads(ws.recv(timeout=10))
            while answer.get("op") != "service_response":
                answer = json.loads(ws.recv(timeout=10))
            assert answer["values"]["type"] == "lfd_msgs/PlanTaskActionGoal", answer
            # the same type (by its upstream-free name) is fine
            ws.send(json.dumps({"op": "advertise", "id": "ok", "topic": "/gp8/plan_task/goal",
                                "type": "lfd_msgs/PlanTaskActionGoal"}))
            ws.send(json.dumps({"op": "call_service", "id": "c2", "service": "/rosapi/publishers",
                                "args": {"topic": "/gp8/plan_task/goal"}}))
            answer = json.loads(ws.recv(timeout=10))
            assert answer["op"] == "service_response" and "/rb_compat_recorder" in answer["values"]["publishers"]
        import rosgraph
        types = dict(rosgraph.Master("/pytest").getTopicTypes())
        assert types["/gp8/plan_task/goal"] == "lfd_msgs/PlanTaskActionGoal"
    finally:
        pub.unregister()


def test_null_in_allowed_origins_exits_with_the_reason(ros_master):
    env = dict(__import__("os").environ, **ros_master.env())
    out = subprocess.run(["rosrun", "lfd_bridge", "rosbridge_websocket_node", "__name:=rb_null", "_port:=0",
                          "_allowed_origins:=[null]"], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out
    assert "~allowed_origins:=[null]: [0] is YAML null" in out.stderr and '["null"]' in out.stderr, out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    out = subprocess.run(["rosrun", "lfd_bridge", "rosbridge_websocket_node", "__name:=rb_bad", "_port:=0",
                          "_allowed_origins:=[http://x.example/path]"], env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode != 0 and "is not an origin" in out.stderr + out.stdout, out
    assert "Traceback" not in out.stderr + out.stdout


def test_client_gone_while_serving_a_call(cell, ros_master, rosrun):
    rospy = cell["rospy"]
    from std_srvs.srv import Trigger
    node = rosrun("lfd_bridge", "rosbridge_websocket_node", "__name:=rb_gone", "_port:=0",
                  "_extra_provide:=[/webclient/**]", name="rb_gone")
    node.wait_for_service("/rb_gone/ready", timeout=60)
    port = bound_port(rospy, "rb_gone", node)
    ws = websockets_sync.connect(f"ws://127.0.0.1:{port}/", open_timeout=10)
    ws.send(json.dumps({"op": "advertise_service", "service": "/webclient/slow", "type": "std_srvs/Trigger"}))
    assert wait_until(lambda: "/webclient/slow" in [s for s, _ in __import__("rosgraph").Master("/pytest")
                                                    .getSystemState()[2]], 10)
    result = {}

    def call():
        try:
            result["ok"] = rospy.ServiceProxy("/webclient/slow", Trigger)()
        except Exception as exc:    # noqa: BLE001
            result["error"] = str(exc)
    import threading
    t = threading.Thread(target=call)
    t.start()
    request = json.loads(ws.recv(timeout=10))
    assert request["op"] == "call_service"
    ws.close()                      # gone without answering
    t.join(15)
    assert "disconnected before answering /webclient/slow" in result.get("error", ""), result
    time.sleep(0.5)
    log = node.log_text()
    assert "Traceback" not in log and "list index out of range" not in log, log


def _roslibjs(version):
    entry = {"1.4.1": "node_modules/roslib/src/RosLibNode.js", "2.1.0": "node_modules/roslib/dist/RosLib.js"}[version]
    path = NPM / f"roslib-{version}" / entry
    if not shutil.which("node"):
        pytest.skip("node.js is not installed")
    if not path.is_file():
        log = NPM / f"roslib-{version}/install.log"
        pytest.skip(f"roslib@{version} is not installed in {NPM} (scripts/setup.sh fetches it from the npm "
                    f"registry; {log.read_text()[-300:] if log.is_file() else 'never tried'})")
    return path


@pytest.mark.parametrize("version", ["1.4.1", "2.1.0"])
def test_roslibjs_in_node(cell, version):
    entry = _roslibjs(version)
    results = {}
    for profile in ("recorder", "operator"):
        out = subprocess.run(["node", str(REPO / "tests/js/roslib_client.mjs"), str(entry), url(cell, profile), "/gp8"],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        results[profile] = json.loads(out.stdout.strip().splitlines()[-1])
    rec, op = results["recorder"], results["operator"]
    assert "timeout" not in rec and "connection_error" not in rec, rec
    topics = rec["topics"]["ok"]
    assert "/gp8/joint_states" in topics["topics"] and "/rosout" not in topics["topics"]
    assert topics["types"][topics["topics"].index("/gp8/joint_states")] == "sensor_msgs/JointState"
    assert "/gp8/get_robot_info" in rec["services"]["ok"] and "/gp8/joint_path_command" not in rec["services"]["ok"]
    assert "/gp8/joint_path_command" in op["services"]["ok"]
    assert rec["topic_type"]["ok"] == "sensor_msgs/JointState"
    assert rec["service_type"]["ok"] == "industrial_msgs/GetRobotInfo"
    assert "/gp8/robot_description" in rec["params"]["ok"]
    assert "<robot" in rec["robot_description"]["ok"]
    assert "no right to read" in rec["token"]["error"]
    assert "read-only" in op["set_param"]["error"]
    assert rec["message_details"]["ok"][0]["type"] == "sensor_msgs/JointState"
    assert rec["robot_info"]["ok"]["code"]["val"] == 1
    assert rec["joint_states"]["ok"] >= 6
    # with the token in the URL the same works; without it the handshake is refused
    tok = subprocess.run(["node", str(REPO / "tests/js/roslib_client.mjs"), str(entry),
                          url(cell, "token") + "?token=s3cret", "/gp8"], capture_output=True, text=True, timeout=60)
    assert json.loads(tok.stdout.strip().splitlines()[-1])["robot_info"]["ok"]["code"]["val"] == 1
    bad = subprocess.run(["node", str(REPO / "tests/js/roslib_client.mjs"), str(entry), url(cell, "token"), "/gp8"],
                         capture_output=True, text=True, timeout=60)
    refused = json.loads(bad.stdout.strip().splitlines()[-1])
    assert "connection_error" in refused and "robot_info" not in refused, refused

"""The rosbridge v2 WebSocket endpoint (rosbridge_websocket_node), driven by roslibpy (PyPI,
an independent client) on real nodes started with rosrun: the gp8 control server with its
simulated robot and the recording services of a TCP bridge.

- subscribe (joint_states), publish where allowed (the planning action's goal topic),
  call services (get_robot_info, the recorder's start_recording / record_event /
  finish_recording), provide a service where allowed;
- refused where not allowed: a motion service and the trajectory topic with the default
  recorder profile (granted with ~profile:=operator), a robot-state topic to publish on,
  a topic outside the subscribe list, a service to provide; the connection keeps serving;
- limits: a frame over ~max_frame_bytes closes that connection (1009) and others keep
  working; ~max_clients; the token (query parameter, Authorization header; none, a wrong
  one or the cookie alone: 401 at the handshake); browser origins (exact), the Host header;
  loopback by default.
"""
import json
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
CONTROLLER_JOINTS = yaml.safe_load((REPO / "robots/gp8/config/joint_names.yaml").read_text())["controller_joint_names"]

BRIDGES = {
    "recorder": ["_max_frame_bytes:=1048576", "_max_clients:=4"],
    "operator": ["_profile:=operator", "_extra_provide:=[/webclient/**]"],
    "token": ["_token:=s3cret"],
}


@pytest.fixture(scope="module")
def cell(ros_master, rospy_client, tmp_path_factory):
    rospy = rospy_client
    rospy.set_param("/gp8/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    rospy.set_param("/gp8/controller_joint_names", CONTROLLER_JOINTS)
    nodes = {"control": Node(ros_master, "lfd_robot_control", "control_server_node", ["__ns:=/gp8"],
                             name="rb_control"),
             "tcp": Node(ros_master, "lfd_bridge", "tcp_bridge_node",
                         ["__ns:=/gp8", "__name:=rb_tcp", "_tcp_port:=0",
                          f"_task_library:={tmp_path_factory.mktemp('rb_tasks')}"], name="rb_tcp")}
    for key, args in BRIDGES.items():
        nodes[key] = Node(ros_master, "lfd_bridge", "rosbridge_websocket_node",
                          [f"__name:=rosbridge_{key}", "_port:=0", *args], name=f"rosbridge_{key}")
    for n in nodes.values():
        n.start()
    try:
        nodes["control"].wait_for_service("/gp8/get_robot_info", timeout=60)
        nodes["tcp"].wait_for_service("/gp8/start_recording", timeout=60)
        ports = {}
        for key in BRIDGES:
            nodes[key].wait_for_service(f"/rosbridge_{key}/ready", timeout=60)
            ports[key] = bound_port(rospy, f"rosbridge_{key}", nodes[key])
        yield {"nodes": nodes, "ports": ports, "rospy": rospy}
    finally:
        for n in reversed(list(nodes.values())):
            n.stop()


class Client:
    """A roslibpy connection (the reactor runs once per process: close, never terminate)."""

    def __init__(self, url, headers=None):
        self.ros = roslibpy.Ros(host=url, headers=headers)
        self.ros.run(timeout=10)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.ros.close()


def url(cell, which, query=""):
    return f"ws://127.0.0.1:{cell['ports'][which]}/{query}"


def test_subscribe_publish_call_with_roslibpy(cell):
    rospy = cell["rospy"]
    from lfd_msgs.msg import PlanTaskActionGoal
    goals = []
    sub = rospy.Subscriber("/gp8/plan_task/goal", PlanTaskActionGoal, goals.append)
    with Client(url(cell, "recorder")) as c:
        states = []
        topic = roslibpy.Topic(c.ros, "/gp8/joint_states", "sensor_msgs/JointState")
        topic.subscribe(states.append)
        assert wait_until(lambda: len(states) >= 3, 15)
        assert states[-1]["name"][:6] == CONTROLLER_JOINTS
        assert len(states[-1]["position"]) == len(states[-1]["name"])
        assert set(states[-1]["header"]["stamp"]) == {"secs", "nsecs"}
        topic.unsubscribe()

        info = roslibpy.Service(c.ros, "/gp8/get_robot_info", "industrial_msgs/GetRobotInfo")
        res = info.call(roslibpy.ServiceRequest({}), timeout=10)
        assert res["code"]["val"] == 1, res

        # publish where allowed: the planning action's goal (roslibpy advertises first)
        pub = roslibpy.Topic(c.ros, "/gp8/plan_task/goal", "lfd_msgs/PlanTaskActionGoal")
        assert wait_until(lambda: (pub.publish(roslibpy.Message({"header": {"frame_id": "web"},
                                                                  "goal_id": {"id": "web-1"},
                                                                  "goal": {"planning_time": 2.5}})),
                                   goals)[1], 10, step=0.3)
        assert goals[0].goal_id.id == "web-1" and goals[0].goal.planning_time == 2.5
        assert goals[0].header.stamp.to_sec() > 0          # a present header gets stamp = now
        pub.unadvertise()

        # the recorder's services: one grab and release, completed into an MTDF
        def call(name, stype, args):
            return roslibpy.Service(c.ros, f"/gp8/{name}", stype).call(roslibpy.ServiceRequest(args), timeout=10)

        res = call("start_recording", "lfd_msgs/StartRecording",
                   {"task_name": "rosbridge_task", "task_origin": {"orientation": {"w": 1.0}}, "overwrite": True})
        assert res["success"], res
        pose = {"position": {"x": 0.4, "y": 0.1, "z": 0.02}, "orientation": {"w": 1.0}}
        assert call("record_event", "lfd_msgs/RecordEvent", {"event": 1, "object_id": "box", "pose": pose})["success"]
        pose["position"]["x"] = 0.5
        res = call("record_event", "lfd_msgs/RecordEvent", {"event": 2, "object_id": "box", "pose": pose})
        assert res["success"] and res["keyframe_count"] == 2, res
        res = call("finish_recording", "lfd_msgs/FinishRecording", {})
        assert res["success"] and "place_pose" in res["mtdf"], res
    sub.unregister()


def test_refusals_keep_the_connection(cell):
    rospy = cell["rospy"]
    with Client(url(cell, "recorder")) as c:
        move = roslibpy.Service(c.ros, "/gp8/joint_path_command", "industrial_msgs/CmdJointTrajectory")
        with pytest.raises(roslibpy.core.ServiceException) as refused:
            move.call(roslibpy.ServiceRequest({}), timeout=10)
        assert "no right to call /gp8/joint_path_command" in str(refused.value)
        assert "profile 'recorder'" in str(refused.value) and "~profile:=operator" in str(refused.value)
        # a robot-state topic may not be published on, a private topic not read
        from sensor_msgs.msg import JointState
        fakes = []
        sub = rospy.Subscriber("/gp8/joint_states", JointState,
                               lambda m: fakes.append(m) if m.name == ["fake"] else None)
        fake = roslibpy.Topic(c.ros, "/gp8/joint_states", "sensor_msgs/JointState")
        fake.publish(roslibpy.Message({"name": ["fake"], "position": [1.0]}))
        trajectory = roslibpy.Topic(c.ros, "/gp8/joint_path_command", "trajectory_msgs/JointTrajectory")
        trajectory.publish(roslibpy.Message({"joint_names": ["joint_1_s"]}))
        got = []
        roslibpy.Topic(c.ros, "/rosout", "rosgraph_msgs/Log").subscribe(got.append)
        time.sleep(1.0)
        assert not fakes and not got
        sub.unregister()
        # still serving
        res = roslibpy.Service(c.ros, "/gp8/get_robot_info", "industrial_msgs/GetRobotInfo").call(
            roslibpy.ServiceRequest({}), timeout=10)
        assert res["code"]["val"] == 1
        pubs = dict(rospy.get_published_topics())
        assert "/gp8/joint_path_command" not in pubs


def raw(cell, which, query="", **kw):
    return websockets_sync.connect(url(cell, which, query), open_timeout=10, **kw)


def test_refusals_are_status_messages_naming_the_right(cell):
    with raw(cell, "recorder") as ws:
        ws.send(json.dumps({"op": "advertise", "id": "a1", "topic": "/gp8/joint_states",
                            "type": "sensor_msgs/JointState"}))
        status = json.loads(ws.recv(timeout=5))
        assert status["op"] == "status" and status["level"] == "error" and status["id"] == "a1"
        assert "no right to publish on /gp8/joint_states" in status["msg"]
        ws.send(json.dumps({"op": "publish", "topic": "/gp8/joint_states", "msg": {}}))   # refused again: quiet
        ws.send(json.dumps({"op": "advertise_service", "service": "/webclient/hello", "type": "std_srvs/Trigger"}))
        assert "no right to provide /webclient/hello" in json.loads(ws.recv(timeout=5))["msg"]
        ws.send(json.dumps({"op": "subscribe", "id": "s1", "topic": "/rosout", "type": "rosgraph_msgs/Log"}))
        assert "no right to subscribe to /rosout" in json.loads(ws.recv(timeout=5))["msg"]
        ws.send("not json")
        assert "not JSON" in json.loads(ws.recv(timeout=5))["msg"]
        ws.send(json.dumps({"op": "frobnicate"}))
        assert "unknown op 'frobnicate'" in json.loads(ws.recv(timeout=5))["msg"]
        ws.send(json.dumps({"op": "call_service", "id": "c1", "service": "/gp8/get_robot_info", "args": {"x": 1}}))
        answer = json.loads(ws.recv(timeout=10))
        assert answer["op"] == "service_response" and answer["result"] is False and answer["id"] == "c1"
        assert "has no field(s) 'x'" in answer["values"]
        ws.send(json.dumps({"op": "set_level", "level": "none"}))
        ws.send(json.dumps({"op": "subscribe", "topic": "/rosout", "type": "rosgraph_msgs/Log"}))
        ws.send(json.dumps({"op": "call_service", "id": "c2", "service": "/gp8/get_robot_info"}))
        assert json.loads(ws.recv(timeout=10))["id"] == "c2"     # no status before the answer


def test_operator_profile_moves_and_provides(cell):
    rospy = cell["rospy"]
    from std_srvs.srv import Trigger
    with Client(url(cell, "operator")) as c:
        stop = roslibpy.Service(c.ros, "/gp8/stop_motion", "industrial_msgs/StopMotion")
        assert stop.call(roslibpy.ServiceRequest({}), timeout=10)["code"]["val"] == 1
        hello = roslibpy.Service(c.ros, "/webclient/hello", "std_srvs/Trigger")

        def handler(request, response):
            response["success"] = True
            response["message"] = "hello from roslibpy"
            return True

        hello.advertise(handler)
        assert wait_until(lambda: _provided("/webclient/hello"), 10)
        res = rospy.ServiceProxy("/webclient/hello", Trigger)()
        assert res.success and res.message == "hello from roslibpy"
        hello.unadvertise()
        assert wait_until(lambda: not _provided("/webclient/hello"), 10)


def _provided(name):
    import rosgraph
    return any(s == name for s, _ in rosgraph.Master("/pytest").getSystemState()[2])


def test_oversize_frame_closes_only_that_connection(cell):
    from websockets.exceptions import ConnectionClosed
    with raw(cell, "recorder", max_size=None) as big, raw(cell, "recorder") as other:
        big.send(json.dumps({"op": "publish", "topic": "/gp8/plan_task/goal",
                             "msg": {"goal_id": {"id": "x" * (2 * 1024 * 1024)}}}))
        with pytest.raises(ConnectionClosed) as closed:
            big.recv(timeout=10)
        assert closed.value.rcvd.code == 1009           # message too big
        other.send(json.dumps({"op": "call_service", "id": "c", "service": "/gp8/get_robot_info"}))
        assert json.loads(other.recv(timeout=10))["result"] is True


def test_max_clients(cell):
    from websockets.exceptions import InvalidStatus
    conns = [raw(cell, "recorder") for _ in range(4)]
    try:
        with pytest.raises(InvalidStatus) as full:
            raw(cell, "recorder")
        assert full.value.response.status_code == 503
    finally:
        for c in conns:
            c.close()


def test_token(cell):
    from websockets.exceptions import InvalidStatus
    # query parameter (roslibpy takes the URL as it is)
    with Client(url(cell, "token", "?token=s3cret")) as c:
        res = roslibpy.Service(c.ros, "/gp8/get_robot_info", "industrial_msgs/GetRobotInfo").call(
            roslibpy.ServiceRequest({}), timeout=10)
        assert res["code"]["val"] == 1
    # Authorization header
    with raw(cell, "token", additional_headers={"Authorization": "Bearer s3cret"}) as ws:
        ws.send(json.dumps({"op": "call_service", "id": "h", "service": "/gp8/get_robot_info"}))
        assert json.loads(ws.recv(timeout=10))["result"] is True
    # wrong, none, or only the cookie without the twin's own Origin: refused at the handshake
    for query, headers in (("?token=wrong", {}), ("", {}), ("", {"Cookie": "lfd_token=s3cret"}),
                           ("", {"Authorization": "Bearer guess"})):
        with pytest.raises(InvalidStatus) as refused:
            raw(cell, "token", query, additional_headers=headers)
        assert refused.value.response.status_code == 401, (query, headers)
        assert b"token" in refused.value.response.body


def test_origins_hosts_and_loopback(cell):
    from websockets.exceptions import InvalidStatus
    port = cell["ports"]["recorder"]
    for origin in ("http://evil.example", "http://localhost:8000", f"http://127.0.0.1:{port + 1}",
                   f"http://127.0.0.1.evil.example:{port}", f"http://127.0.0.2:{port}", "null"):
        with pytest.raises(InvalidStatus) as refused:
            raw(cell, "recorder", origin=origin)
        assert refused.value.response.status_code == 403, origin
    # the server's own origin (a page it served) and clients without Origin are accepted
    for origin in (f"http://127.0.0.1:{port}", None):
        with raw(cell, "recorder", origin=origin) as ws:
            ws.send(json.dumps({"op": "call_service", "id": "o", "service": "/gp8/get_robot_info"}))
            assert json.loads(ws.recv(timeout=10))["result"] is True
    # a Host the server does not serve (DNS rebinding) is refused, also without Origin
    from websockets.sync.client import connect
    with pytest.raises(InvalidStatus) as refused:
        connect(f"ws://127.0.0.1.evil.example:{port}/", open_timeout=10,
                sock=__import__("socket").create_connection(("127.0.0.1", port)))
    assert refused.value.response.status_code == 403
    assert b"is not served here" in refused.value.response.body
    listening = [ln.split()[1] for ln in open("/proc/net/tcp").read().splitlines()[1:]
                 if ln.split()[3] == "0A" and int(ln.split()[1].split(":")[1], 16) == port]
    assert listening == ["0100007F:%04X" % port], listening     # 127.0.0.1 only, by default
    assert not [ln for ln in open("/proc/net/tcp6").read().splitlines()[1:]
                if ln.split()[3] == "0A" and int(ln.split()[1].split(":")[1], 16) == port]


def _rss_mib(pid):
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def test_frames_announcing_the_limit_hold_only_what_arrived(cell):
    """24 connections each announce a 16 MiB text frame (the default ~max_frame_bytes) and
    send 28 bytes of it: the bridge buffers what arrived, not what was announced, and keeps
    serving."""
    import struct
    pid = cell["nodes"]["operator"].proc.pid
    before = _rss_mib(pid)
    conns = []
    try:
        for _ in range(24):
            ws = raw(cell, "operator")
            header = bytes([0x81, 0x80 | 127]) + struct.pack(">Q", 16 * 1024 * 1024 - 64) + b"\x01\x02\x03\x04"
            ws.socket.sendall(header + b"x" * 28)
            conns.append(ws)
        time.sleep(1.0)
        grown = _rss_mib(pid) - before
        assert grown < 40, f"the bridge grew by {grown:.1f} MiB for 24 announced 16 MiB frames"
        with raw(cell, "operator") as ws:
            ws.send(json.dumps({"op": "call_service", "id": "m", "service": "/gp8/get_robot_info"}))
            assert json.loads(ws.recv(timeout=10))["result"] is True
    finally:
        for ws in conns:
            ws.socket.close()

"""The bridge's defaults, on real nodes started with rosrun (the bridge, the gp8 control
server with its simulated robot) and driven by the connector-side client:

- rights: each of subscribe, publish, call and provide refused and granted, for the
  default `recorder` profile, `~profile:=operator` and explicit parameters; a refusal is
  an __error naming the right and the name, and the connection keeps serving;
- binding: only the private ~tcp_ip binds beyond loopback (a global /ROS_IP is ignored,
  with the reason logged), and beyond loopback without a ~token is warned about;
- failed calls: an __error followed by the type's default __response (so an unmodified
  Unity app's await completes), unless ~default_response_on_error is false.
"""
import json
import struct
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_bridge.client import BridgeError, ConnectorClient, RecorderClient
from lfd_demo.processes import Node
from lfd_task_planner.description.model import expand_xacro
from polling import wait_until, bound_port

REPO = Path(__file__).resolve().parents[1]
CONTROLLER_JOINTS = yaml.safe_load((REPO / "robots/gp8/config/joint_names.yaml").read_text())["controller_joint_names"]
JOINTS = CONTROLLER_JOINTS + ["joint_left_finger", "joint_right_finger"]


def system_state():
    import rosgraph
    pubs, subs, srvs = rosgraph.Master("/pytest").getSystemState()
    return {"pubs": dict(pubs), "subs": dict(subs), "srvs": dict(srvs)}


BRIDGES = {
    "recorder": [],                                            # the defaults
    "operator": ["_profile:=operator", "_extra_call:=[/defaults/**]"],
    "custom": ["_profile:=none", "_extra_call:=[/gp8/joint_path_command, /defaults/**]",
               "_extra_provide:=[/unity/**]", "_default_response_on_error:=false"],
}


@pytest.fixture(scope="module")
def cell(ros_master, rospy_client, tmp_path_factory):
    """The gp8 control server (simulated robot) and three bridges in the root namespace."""
    rospy = rospy_client
    rospy.set_param("/gp8/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    rospy.set_param("/gp8/controller_joint_names", CONTROLLER_JOINTS)
    nodes = {"control": Node(ros_master, "lfd_robot_control", "control_server_node", ["__ns:=/gp8"],
                             name="defaults_control")}
    for key, args in BRIDGES.items():
        nodes[key] = Node(ros_master, "lfd_bridge", "tcp_bridge_node",
                          [f"__name:=bridge_{key}", "_tcp_port:=0",
                           f"_task_library:={tmp_path_factory.mktemp('tasks_' + key)}", *args],
                          name=f"bridge_{key}")
    for n in nodes.values():
        n.start()
    try:
        nodes["control"].wait_for_service("/gp8/get_robot_info", timeout=60)
        ports = {}
        for key in BRIDGES:
            nodes[key].wait_for_service(f"/bridge_{key}/ready", timeout=60)
            ports[key] = bound_port(rospy, f"bridge_{key}", nodes[key])
        from sensor_msgs.msg import JointState
        states = []
        sub = rospy.Subscriber("/gp8/joint_states", JointState, states.append)
        assert wait_until(lambda: states, 20), nodes["control"].log_text()
        yield {"nodes": nodes, "ports": ports, "rospy": rospy, "states": states}
        sub.unregister()
    finally:
        for n in reversed(list(nodes.values())):
            n.stop()


def client(cell, which, **kw):
    return ConnectorClient(port=cell["ports"][which], **kw)


def position(cell):
    msg = cell["states"][-1]
    return np.array([dict(zip(msg.name, msg.position))[n] for n in JOINTS])


def trajectory(start, joint_1_to, seconds=0.5, n=6):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    import rospy
    traj = JointTrajectory(joint_names=list(JOINTS))
    for i, t in enumerate(np.linspace(0.0, seconds, n)):
        p = np.array(start, float)
        p[0] += (joint_1_to - start[0]) * t / seconds
        traj.points.append(JointTrajectoryPoint(positions=list(p), time_from_start=rospy.Duration.from_sec(t)))
    return traj


def refused(c, right, name):
    """The __error of a refusal names the right and the name; the connection serves on."""
    c.ping()
    text = f"no right to {dict(subscribe='subscribe to', publish='publish on', call='call', provide='provide')[right]} {name}"
    hits = [e for e in c.errors if text in e and f"allow-list for '{right}'" in e]
    assert hits, (text, c.errors)
    assert not c.closed.is_set() and c.ping() < 1.0
    return hits[-1]


def robot_stays(cell, seconds=1.0):
    before = position(cell)
    time.sleep(seconds)
    return np.allclose(position(cell), before, atol=1e-12)


# ---- rights --------------------------------------------------------------------------------
def test_the_recorder_profile_reads_state_and_calls_recorder_and_info_services(cell):
    from lfd_msgs.msg import PlanTaskActionGoal
    from lfd_msgs.srv import GetRobotInfoRequest
    rospy = cell["rospy"]
    goals = []
    goal_sub = rospy.Subscriber("/gp8/plan_task/goal", PlanTaskActionGoal, goals.append)
    try:
        with client(cell, "recorder") as c:
            states = c.subscribe("/gp8/joint_states", "sensor_msgs/JointState")               # subscribe
            status = c.subscribe("/gp8/robot_status", "industrial_msgs/RobotStatus")
            assert states.get(5).name == JOINTS and status.get(5) is not None
            info = c.call("/gp8/get_robot_info", "industrial_msgs/GetRobotInfo", GetRobotInfoRequest())  # call
            assert "simulated" in info.controller.model
            r = RecorderClient(c)
            assert r.start("rights probe").success and r.abort().success
            assert isinstance(r.list_tasks().names, list)
            c.advertise("/gp8/plan_task/goal", "lfd_msgs/PlanTaskActionGoal")                 # publish
            c.ping()
            assert not c.errors, c.errors
            assert wait_until(lambda: goal_sub.get_num_connections() > 0)
            assert wait_until(lambda: c.publish("/gp8/plan_task/goal", PlanTaskActionGoal()) or
                              time.sleep(0.1) or goals, 5)
    finally:
        goal_sub.unregister()


def test_the_recorder_profile_cannot_move_the_robot_nor_fake_its_state(cell):
    from lfd_msgs.srv import CmdJointTrajectoryRequest, StopMotionRequest
    from sensor_msgs.msg import JointState
    from std_srvs.srv import TriggerRequest
    rospy = cell["rospy"]
    fake = []
    fake_sub = rospy.Subscriber("/gp8/joint_states", JointState,
                                lambda m: fake.append(m) if m.name == ["fake"] else None)
    start = position(cell)
    try:
        with client(cell, "recorder") as c:
            # call: motion services
            with pytest.raises(BridgeError, match=r"/gp8/joint_path_command \(srv_id \d+\) failed: refused: no "
                                                  r"right to call /gp8/joint_path_command"):
                c.call("/gp8/joint_path_command", "industrial_msgs/CmdJointTrajectory",
                       CmdJointTrajectoryRequest(trajectory(start, start[0] + 0.1)), timeout=5)
            text = refused(c, "call", "/gp8/joint_path_command")
            assert "profile 'recorder'" in text and "~profile:=operator" in text
            for name, srv, req in (("/gp8/stop_motion", "industrial_msgs/StopMotion", StopMotionRequest()),
                                   ("/gp8/robot_enable", "std_srvs/Trigger", TriggerRequest()),
                                   ("/gp8/delete_task", "lfd_msgs/DeleteTask", None)):
                if req is None:
                    from lfd_msgs.srv import DeleteTaskRequest
                    req = DeleteTaskRequest(name="anything")
                with pytest.raises(BridgeError, match=f"no right to call {name}"):
                    c.call(name, srv, req, timeout=5)
                refused(c, "call", name)
            # publish: the command topic and the robot's state
            c.advertise("/gp8/joint_path_command", "trajectory_msgs/JointTrajectory")
            refused(c, "publish", "/gp8/joint_path_command")
            c.publish("/gp8/joint_path_command", trajectory(start, start[0] + 0.1))
            c.advertise("/gp8/joint_states", "sensor_msgs/JointState")
            refused(c, "publish", "/gp8/joint_states")
            for _ in range(5):
                c.publish("/gp8/joint_states", JointState(name=["fake"], position=[1.0]))
            c.ping()
            assert any("topic /gp8/joint_path_command: refused: no right to publish" in e for e in c.errors)
            # provide: under a robot namespace (also where no robot runs) and anywhere else
            for name in ("/irb1600/joint_path_command", "/gp8/compute_ik", "/unity/gripper"):
                c.implement_service(name, "industrial_msgs/CmdJointTrajectory", lambda req: None)
                refused(c, "provide", name)
            # subscribe: outside the state topics
            c.subscribe("/rosout", "rosgraph_msgs/Log")
            refused(c, "subscribe", "/rosout")
            # the robot never moved, nobody got the fake state, nothing was registered for it
            assert robot_stays(cell) and np.allclose(position(cell), start, atol=1e-12)
            assert not fake
            graph = system_state()
            assert "/bridge_recorder" not in graph["pubs"].get("/gp8/joint_states", [])
            assert "/bridge_recorder" not in graph["pubs"].get("/gp8/joint_path_command", [])
            assert "/irb1600/joint_path_command" not in graph["srvs"] and "/unity/gripper" not in graph["srvs"]
            # and the connection still does what the recorder may
            assert c.subscribe("/gp8/robot_status", "industrial_msgs/RobotStatus").get(5) is not None
    finally:
        fake_sub.unregister()


def test_the_operator_profile_moves_and_stops_the_robot(cell):
    from lfd_msgs.msg import ServiceReturnCode as Code
    from lfd_msgs.srv import CmdJointTrajectoryRequest, StopMotionRequest
    start = position(cell)
    with client(cell, "operator") as c:
        # call: joint_path_command moves joint 1 by 0.1 rad; stop_motion is granted with it
        res = c.call("/gp8/joint_path_command", "industrial_msgs/CmdJointTrajectory",
                     CmdJointTrajectoryRequest(trajectory(start, start[0] + 0.1)), timeout=10)
        assert res.code.val == Code.SUCCESS
        assert wait_until(lambda: abs(position(cell)[0] - (start[0] + 0.1)) < 1e-9, 5)
        assert c.call("/gp8/stop_motion", "industrial_msgs/StopMotion", StopMotionRequest()).code.val == Code.SUCCESS
        # publish: the command topic moves it back
        c.advertise("/gp8/joint_path_command", "trajectory_msgs/JointTrajectory")
        c.ping()
        assert not c.errors, c.errors
        here = position(cell)
        assert wait_until(lambda: "/bridge_operator" in system_state()["pubs"].get("/gp8/joint_path_command", []))
        time.sleep(0.5)         # the control server connects to the new publisher
        c.publish("/gp8/joint_path_command", trajectory(here, start[0]))
        assert wait_until(lambda: abs(position(cell)[0] - start[0]) < 1e-9, 5)
        # still refused: faking the robot's state, providing services under a robot namespace
        c.advertise("/gp8/joint_states", "sensor_msgs/JointState")
        refused(c, "publish", "/gp8/joint_states")
        c.implement_service("/irb1600/joint_path_command", "industrial_msgs/CmdJointTrajectory", lambda req: None)
        text = refused(c, "provide", "/irb1600/joint_path_command")
        assert "profile 'operator" in text
        c.subscribe("/rosout", "rosgraph_msgs/Log")
        refused(c, "subscribe", "/rosout")


def test_explicit_rights_bring_stop_motion_with_motion_and_provide_where_given(cell):
    from lfd_msgs.msg import ServiceReturnCode as Code
    from lfd_msgs.srv import StopMotionRequest
    from std_srvs.srv import SetBool, SetBoolResponse
    rospy = cell["rospy"]
    with client(cell, "custom") as c:
        # profile none + joint_path_command: stop_motion of /gp8 comes with it, nothing else
        assert c.call("/gp8/stop_motion", "industrial_msgs/StopMotion", StopMotionRequest()).code.val == Code.SUCCESS
        c.register_service("/gp8/get_robot_info", "industrial_msgs/GetRobotInfo")
        refused(c, "call", "/gp8/get_robot_info")
        c.subscribe("/gp8/joint_states", "sensor_msgs/JointState")
        refused(c, "subscribe", "/gp8/joint_states")
        # provide: granted under /unity, served to a real ROS caller
        c.implement_service("/unity/gripper", "std_srvs/SetBool", lambda req: SetBoolResponse(req.data, "ok"))
        c.ping()
        assert not [e for e in c.errors if "/unity/gripper" in e]
        rospy.wait_for_service("/unity/gripper", timeout=5)
        assert rospy.ServiceProxy("/unity/gripper", SetBool)(True).success
        c.implement_service("/gp8/robot_enable", "std_srvs/Trigger", lambda req: None)
        refused(c, "provide", "/gp8/robot_enable")
    assert "stop_motion granted with the motion rights" in cell["nodes"]["custom"].log_text(20000)


# ---- binding -------------------------------------------------------------------------------
def listening(port):
    """The addresses (hex, as in /proc/net/tcp) that listen on this port."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.rsplit(":", 1)
            if int(p, 16) == port and state == "0A":
                found.append(addr)
    return found


def test_only_the_private_tcp_ip_binds_beyond_loopback(ros_master, rospy_client, rosrun):
    rospy = rospy_client
    rospy.set_param("/ROS_IP", "0.0.0.0")              # what old Endpoint launch files set
    try:
        legacy = rosrun("lfd_bridge", "tcp_bridge_node", "__name:=bridge_legacy_ip", "_tcp_port:=0",
                        "_recording_services:=false", name="bridge_legacy_ip")
        legacy.wait_for_service("/bridge_legacy_ip/ready", timeout=60)
        port = bound_port(rospy, "bridge_legacy_ip", legacy)
    finally:
        rospy.delete_param("/ROS_IP")
    assert listening(port) == ["0100007F"], listening(port)             # 127.0.0.1 only
    log = legacy.log_text(20000)
    assert "ignoring the global parameter /ROS_IP ('0.0.0.0') for the listen address" in log
    assert "only the private ~tcp_ip makes the bridge listen beyond loopback" in log
    assert "beyond loopback with no ~token" not in log
    with ConnectorClient(port=port) as c:
        assert c.ping() < 1.0

    wide = rosrun("lfd_bridge", "tcp_bridge_node", "__name:=bridge_wide", "_tcp_port:=0", "_tcp_ip:=0.0.0.0",
                  "_recording_services:=false", name="bridge_wide")
    locked = rosrun("lfd_bridge", "tcp_bridge_node", "__name:=bridge_locked", "_tcp_port:=0", "_tcp_ip:=0.0.0.0",
                    "_token:=s3cret", "_recording_services:=false", name="bridge_locked")
    wide.wait_for_service("/bridge_wide/ready", timeout=60)
    locked.wait_for_service("/bridge_locked/ready", timeout=60)
    wide_port = bound_port(rospy, "bridge_wide", wide)
    assert listening(wide_port) == ["00000000"]
    assert wait_until(lambda: "beyond loopback with no ~token: every host that reaches this port has the rights "
                              "of profile 'recorder'" in wide.log_text(20000), 5), wide.log_text()
    locked_port = bound_port(rospy, "bridge_locked", locked)
    assert listening(locked_port) == ["00000000"]
    assert wait_until(lambda: "clients must send the ~token first" in locked.log_text(20000), 5)
    assert "no ~token" not in locked.log_text(20000)


# ---- failed calls ----------------------------------------------------------------------------
def frames_until(sock_client, predicate, timeout=10.0):
    """Frames (dest, payload) read from a raw connection until predicate(frames) holds."""
    sock_client.sock.settimeout(timeout)
    frames = []
    while not predicate(frames):
        frames.append(sock_client.read_frame())
    return frames


def raw_command(name, params):
    d, p = name.encode(), json.dumps(params).encode()
    return struct.pack("<I", len(d)) + d + struct.pack("<I", len(p)) + p


def raw_frame(dest, payload):
    d = dest.encode()
    return struct.pack("<I", len(d)) + d + struct.pack("<I", len(payload)) + payload


def unity_call(c, service, srv_type, srv_id, request_body=b""):
    """What an unmodified Unity app sends: __ros_service, then __request with its payload."""
    c.send_raw(raw_command("__ros_service", {"topic": service, "message_name": srv_type}) +
               raw_command("__request", {"srv_id": srv_id}) + raw_frame(service, request_body))


def test_a_failed_call_gets_an_error_then_the_default_response(cell):
    import io
    from lfd_msgs.srv import CmdJointTrajectoryResponse
    from std_srvs.srv import SetBool, SetBoolRequest, SetBoolResponse
    rospy = cell["rospy"]

    def handler(req):
        raise rospy.ServiceException("refused on purpose")

    def body(msg):
        b = io.BytesIO()
        msg.serialize(b)
        return b.getvalue()
    service = rospy.Service("/defaults/failing", SetBool, handler)
    try:
        # the default bridge: a refused call and one that is not available, each an
        # __error naming it, then the type's default __response with the same srv_id
        c = client(cell, "recorder", read=False)
        assert c.read_frame()[0] == "__handshake"
        unity_call(c, "/gp8/joint_path_command", "industrial_msgs/CmdJointTrajectory", 7)
        from lfd_msgs.srv import GetPositionIKRequest
        unity_call(c, "/gp8/compute_ik", "moveit_msgs/GetPositionIK", 8, body(GetPositionIKRequest()))
        frames = frames_until(c, lambda f: sum(d == "__response" for d, _ in f) == 2 and
                              f[-1][0] != "__response")
        i = next(k for k, (d, p) in enumerate(frames) if d == "__error" and b"(srv_id 7)" in p)
        assert "no right to call /gp8/joint_path_command" in json.loads(frames[i][1])["text"]
        assert frames[i + 1] == ("__response", b'{"srv_id":7}')
        assert frames[i + 2] == ("/gp8/joint_path_command", body(CmdJointTrajectoryResponse()))
        j = next(k for k, (d, p) in enumerate(frames) if d == "__error" and b"(srv_id 8)" in p)
        assert "service /gp8/compute_ik is not available" in json.loads(frames[j][1])["text"]
        assert frames[j + 1] == ("__response", b'{"srv_id":8}') and frames[j + 2][0] == "/gp8/compute_ik"
        c.close()

        # the service's own failure (the operator bridge may call it)
        c = client(cell, "operator", read=False)
        c.read_frame()
        unity_call(c, "/defaults/failing", "std_srvs/SetBool", 9, body(SetBoolRequest(True)))
        frames = frames_until(c, lambda f: len(f) >= 3 and f[-2][0] == "__response")
        errors = [json.loads(p)["text"] for d, p in frames if d == "__error"]
        assert any("/defaults/failing (srv_id 9) failed" in e and "refused on purpose" in e for e in errors), errors
        assert frames[-2:] == [("__response", b'{"srv_id":9}'), ("/defaults/failing", body(SetBoolResponse()))]
        assert frames[-3][0] == "__error"
        c.close()

        # ~default_response_on_error:=false: only the __error
        c = client(cell, "custom", read=False)
        c.read_frame()
        unity_call(c, "/defaults/failing", "std_srvs/SetBool", 10, body(SetBoolRequest(True)))
        frames = frames_until(c, lambda f: any(d == "__error" and b"(srv_id 10)" in p for d, p in f))
        c.send_raw(raw_command("__ping", {"request_time": "after"}))        # anything queued came before its answer
        frames += frames_until(c, lambda f: any(d == "__ping_response" for d, _ in f))
        errors = [json.loads(p)["text"] for d, p in frames if d == "__error"]
        assert any("(srv_id 10) failed" in e and "refused on purpose" in e for e in errors), errors
        assert not any(d == "__response" for d, _ in frames)
        c.close()

        # the connector client: the call fails with the __error, the connection serves on
        with client(cell, "operator") as c:
            with pytest.raises(BridgeError, match="refused on purpose"):
                c.call("/defaults/failing", "std_srvs/SetBool", SetBoolRequest(True), timeout=5)
            assert c.ping() < 1.0
    finally:
        service.shutdown()

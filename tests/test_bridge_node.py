"""The real tcp_bridge_node (rosrun) against the real stack over loopback, driven by the
connector-side client: handshake, topics both ways, apply_planning_scene on the scene
server, the use case through the task planner, a client-implemented service, several
clients at once (one of them stalled), broken connections, unknown types, the allow-list,
failing and slow services, the token, and the recorder with its task library."""
import socket
import struct
import time
from pathlib import Path

import pytest

from lfd_bridge.client import BridgeError, ConnectorClient, RecorderClient, pose_msg
from lfd_demo import usecase
from lfd_demo.processes import Node
from lfd_task_planner.description.model import expand_xacro
from polling import wait_until, bound_port

REPO = Path(__file__).resolve().parents[1]
TASK_TEXT = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()
WORKCELL = "package://lfd_scene_sync/scenes/usecase_workcell.yaml"
ORIGIN = ((0.309, 0.534, -0.001), (0.0, 0.0, 0.0, 1.0))


@pytest.fixture(scope="module")
def stack(ros_master, rospy_client, tmp_path_factory):
    """gp8 scene server and task planner, and two bridges: `main` (the default recorder
    profile plus test names, recorder services on) and `strict` (token, 1 s service
    timeout, no recorder)."""
    xacro, srdf, grasp = usecase.cell_paths("gp8")
    rospy_client.set_param("/gp8/robot_description", expand_xacro(xacro))
    rospy_client.set_param("/gp8/robot_description_semantic", srdf.read_text())
    library = tmp_path_factory.mktemp("tasks")
    nodes = {
        "scene": Node(ros_master, "lfd_scene_sync", "scene_server_node",
                      ["__ns:=/gp8", f"_scene_file:={WORKCELL}"], name="bridge_scene"),
        "planner": Node(ros_master, "lfd_task_planner", "task_planner_node",
                        ["__ns:=/gp8", f"_grasp_data:={grasp}"], name="bridge_planner"),
        "main": Node(ros_master, "lfd_bridge", "tcp_bridge_node",
                     ["__name:=bridge_main", "_tcp_port:=0", f"_task_library:={library}",
                      "_extra_subscribe:=[/chatter, /bench/blob]", "_extra_publish:=[/unity/**]",
                      "_extra_provide:=[/unity/**]",
                      "_unity_service_timeout:=1.0", "_send_queue_messages:=100", "_max_frame_bytes:=1048576"],
                     name="bridge_main"),
        "strict": Node(ros_master, "lfd_bridge", "tcp_bridge_node",
                       ["__name:=bridge_strict", "_tcp_port:=0", "_token:=s3cret", "_service_timeout:=1.0",
                        "_recording_services:=false", "_extra_call:=[/slow_service]"],
                       name="bridge_strict"),
    }
    for n in nodes.values():
        n.start()
    try:
        nodes["main"].wait_for_service("/bridge_main/ready")
        nodes["strict"].wait_for_service("/bridge_strict/ready")
        nodes["scene"].wait_for_service("/gp8/apply_planning_scene", timeout=60)
        nodes["planner"].wait_for_service("/gp8/compute_motion_plan_from_task", timeout=120)
        ports = {k: bound_port(rospy_client, f"bridge_{k}", nodes[k]) for k in ("main", "strict")}
        yield {"nodes": nodes, "ports": ports, "library": library, "rospy": rospy_client}
    finally:
        for n in reversed(list(nodes.values())):
            n.stop()


def client(stack, which="main", **kw):
    return ConnectorClient(port=stack["ports"][which], **kw)


def system_state(name):
    import rosgraph
    pubs, subs, srvs = rosgraph.Master("/pytest").getSystemState()
    return {"pubs": {t: n for t, n in pubs}, "subs": {t: n for t, n in subs}, "srvs": {t: n for t, n in srvs}}[name]


def test_started_with_rosrun_answers_ready_and_the_handshake(stack):
    from std_srvs.srv import Trigger
    rospy = stack["rospy"]
    reply = rospy.ServiceProxy("/bridge_main/ready", Trigger)()
    assert reply.success and reply.message == "lfd_bridge/tcp_bridge_node"
    with client(stack) as c:
        assert c.first_frame == "__handshake"
        assert c.handshake["version"] == "v0.7.0"
        assert c.handshake["metadata"] == '{"protocol": "ROS1"}'
        assert c.ping() < 1.0
    assert "listening on 127.0.0.1:" in stack["nodes"]["main"].log_text()


def test_topics_both_ways_with_unity_type_names(stack):
    from lfd_msgs.msg import RobotStatus
    from sensor_msgs.msg import JointState
    rospy = stack["rospy"]
    got = []
    sub = rospy.Subscriber("/unity/joint_states", JointState, got.append)
    status_pub = rospy.Publisher("/gp8/robot_status", RobotStatus, queue_size=10)
    try:
        with client(stack) as c:
            c.advertise("/unity/joint_states", "sensor_msgs/JointState")    # the recorder may not fake /gp8's
            statuses = c.subscribe("/gp8/robot_status", "industrial_msgs/RobotStatus")
            c.ping()
            assert wait_until(lambda: sub.get_num_connections() > 0 and status_pub.get_num_connections() > 0)
            # the subscriber may count the connection a moment before the publisher does:
            # publish until the first message arrives
            assert wait_until(lambda: c.publish("/unity/joint_states", JointState(name=["joint_1"], position=[0.25]))
                              or time.sleep(0.1) or got)
            status = RobotStatus()
            status.in_motion.val = 1
            status_pub.publish(status)
            assert statuses.get(5).in_motion.val == 1
            assert wait_until(lambda: got) and got[0].name == ["joint_1"] and got[0].position == (0.25,)
            listed = c.topic_list()
            assert "/gp8/robot_status" in listed["topics"]
            assert listed["types"][listed["topics"].index("/gp8/robot_status")] == "industrial_msgs/RobotStatus"
            assert "/rosout" not in listed["topics"]                    # outside the allow-list
        # the client's publisher is unregistered with it
        assert wait_until(lambda: "/bridge_main" not in system_state("pubs").get("/unity/joint_states", []))
    finally:
        sub.unregister()
        status_pub.unregister()


def box(oid, x, y, z, size=0.05):
    from lfd_msgs.msg import CollisionObject
    from shape_msgs.msg import SolidPrimitive
    obj = CollisionObject(id=oid, operation=CollisionObject.ADD)
    obj.header.frame_id = "base_link"
    obj.pose.position.x, obj.pose.position.y, obj.pose.position.z = x, y, z
    obj.pose.orientation.w = 1.0
    obj.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[size] * 3)]
    obj.primitive_poses = [pose_msg()]
    return obj


def test_apply_planning_scene_and_the_use_case_through_the_bridge(stack):
    from lfd_msgs.msg import CollisionObject, MoveItErrorCodes, PlanningScene, PlanningSceneComponents
    from lfd_msgs.srv import ApplyPlanningSceneRequest, GetPlanningSceneRequest, TaskPlanningRequest
    with client(stack) as c:
        scene = PlanningScene(is_diff=True)
        scene.world.collision_objects = [box("bridge_probe", -0.8, -0.8, 0.5)]   # far from the task
        assert c.call("/gp8/apply_planning_scene", "moveit_msgs/ApplyPlanningScene",
                      ApplyPlanningSceneRequest(scene)).success
        req = GetPlanningSceneRequest()
        req.components.components = PlanningSceneComponents.WORLD_OBJECT_NAMES
        names = [o.id for o in c.call("/gp8/get_planning_scene", "moveit_msgs/GetPlanningScene",
                                      req).scene.world.collision_objects]
        assert "bridge_probe" in names and "blue_box" in names
        gone = PlanningScene(is_diff=True)
        gone.world.collision_objects = [CollisionObject(id="bridge_probe", operation=CollisionObject.REMOVE)]
        assert c.call("/gp8/apply_planning_scene", "moveit_msgs/ApplyPlanningScene",
                      ApplyPlanningSceneRequest(gone)).success
        # the thesis use case, planned through the bridge
        res = c.call("/gp8/compute_motion_plan_from_task", "lfd_msgs/TaskPlanning",
                     TaskPlanningRequest(TASK_TEXT, pose_msg(*ORIGIN), 30.0), timeout=60)
        assert res.error_code.val == MoveItErrorCodes.SUCCESS, res.message
        assert {s.keyframe_index for s in res.segments} == set(range(8))
        assert res.trajectory.points and res.failed_keyframe == -1
        # a bad request is answered by the planner, not dropped
        res = c.call("/gp8/compute_motion_plan_from_task", "lfd_msgs/TaskPlanning",
                     TaskPlanningRequest("keyframes: [", pose_msg(*ORIGIN), 5.0))
        assert res.error_code.val == MoveItErrorCodes.INVALID_GOAL_CONSTRAINTS and "not valid YAML" in res.message


def test_a_client_implemented_service_answers_or_times_out(stack):
    from std_srvs.srv import SetBool, SetBoolResponse
    rospy = stack["rospy"]
    taken = rospy.Service("/unity/taken", SetBool, lambda req: SetBoolResponse(True, "the node's"))
    with client(stack) as c:
        c.implement_service("/unity/gripper", "std_srvs/SetBool",
                            lambda req: SetBoolResponse(True, f"gripper {'closed' if req.data else 'open'}"))
        c.implement_service("/unity/frozen", "std_srvs/SetBool", lambda req: None)
        c.implement_service("/unity/taken", "std_srvs/SetBool", lambda req: None)
        c.implement_service("/gp8/apply_planning_scene", "moveit_msgs/ApplyPlanningScene", lambda req: None)
        c.ping()
        # a name another node provides cannot be taken over; none under a robot namespace
        assert any("service /unity/taken is already provided by /pytest_client" in e for e in c.errors), c.errors
        assert rospy.ServiceProxy("/unity/taken", SetBool)(True).message == "the node's"
        assert any("no right to provide /gp8/apply_planning_scene" in e for e in c.errors), c.errors
        rospy.wait_for_service("/unity/gripper", timeout=5)
        assert rospy.ServiceProxy("/unity/gripper", SetBool)(True).message == "gripper closed"
        t0 = time.monotonic()
        with pytest.raises(rospy.ServiceException, match="did not answer within 1 s"):
            rospy.ServiceProxy("/unity/frozen", SetBool)(True)
        assert time.monotonic() - t0 < 3.0
        c.ping()
        assert any("no __response within 1 s" in w for w in c.warnings)
    # withdrawn from the master with the client
    assert wait_until(lambda: "/unity/gripper" not in system_state("srvs"))
    taken.shutdown()


def test_many_clients_at_once_and_a_stalled_one_delays_nobody(stack):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import UInt8MultiArray
    rospy = stack["rospy"]
    states = rospy.Publisher("/irb1600/joint_states", JointState, queue_size=100)
    blobs = rospy.Publisher("/bench/blob", UInt8MultiArray, queue_size=300)
    stalled = socket.socket()
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stalled.connect(("127.0.0.1", stack["ports"]["main"]))
    stalled.sendall(bytes(8) + subscribe_frame("/bench/blob", "std_msgs/UInt8MultiArray"))
    try:
        a, b = client(stack), client(stack)
        subs = [c.subscribe("/irb1600/joint_states", "sensor_msgs/JointState") for c in (a, b)]
        blob_counts = [c.subscribe("/bench/blob", "std_msgs/UInt8MultiArray", raw=True) for c in (a, b)]
        a.ping(), b.ping()
        assert wait_until(lambda: states.get_num_connections() == 1 and blobs.get_num_connections() == 1)
        for i in range(50):
            states.publish(JointState(name=["joint_1"], position=[i * 0.01]))
            time.sleep(0.01)
        for s in subs:
            assert [s.get(5).position[0] for _ in range(50)] == pytest.approx([i * 0.01 for i in range(50)])
        # 300 blobs of 64 kB at 100 Hz: the stalled client's queue overflows, the others get all
        for i in range(300):
            blobs.publish(UInt8MultiArray(data=struct.pack("<I", i) + bytes(64 * 1024)))
            time.sleep(0.01)
        assert wait_until(lambda: all(s.count == 300 for s in blob_counts), 20), [s.count for s in blob_counts]
        assert a.ping() < 1.0
        a.close()
        time.sleep(0.2)
        states.publish(JointState(name=["joint_1"], position=[9.0]))
        assert subs[1].get(5).position[0] == 9.0                    # b is still served
        b.close()
        stalled.close()
        # every registration of the clients is gone
        assert wait_until(lambda: "/bridge_main" not in system_state("subs").get("/irb1600/joint_states", []) and
                          "/bridge_main" not in system_state("subs").get("/bench/blob", []))
    finally:
        states.unregister()
        blobs.unregister()


def subscribe_frame(topic, type_name):
    import json
    d = b"__subscribe"
    p = json.dumps({"topic": topic, "message_name": type_name}).encode()
    return struct.pack("<I", len(d)) + d + struct.pack("<I", len(p)) + p


def test_broken_connections_close_alone(stack):
    good = client(stack)
    cases = {
        "2 GiB prefix": struct.pack("<I", 11) + b"/gp8/joints" + struct.pack("<I", 2 ** 31),
        "garbage": bytes((i * 37 + 11) % 256 for i in range(300)),
        "mid-frame": struct.pack("<I", 8) + b"/chatter" + struct.pack("<I", 1000) + b"only the start",
    }
    for what, data in cases.items():
        bad = client(stack, keepalive=None)
        bad.send_raw(data)
        if what == "mid-frame":
            bad.sock.shutdown(socket.SHUT_WR)
        assert bad.wait_closed(5), what
        if what != "mid-frame":
            assert any("exceeds the limit" in e for e in bad.errors), (what, bad.errors)
        bad.close()
    log = stack["nodes"]["main"].log_text(20000)
    assert "payload length 2147483648 exceeds the limit of 1048576 bytes; closing the connection" in log
    assert "connection closed inside a frame" in log
    assert stack["nodes"]["main"].alive() and good.ping() < 1.0
    good.close()


def test_unknown_types_and_names_outside_the_allow_list_are_refused(stack):
    from std_srvs.srv import TriggerRequest
    with client(stack) as c:
        c.subscribe("/gp8/joint_states", "moveit_msgs/MoveGroupActionGoal")
        c.subscribe("/rosout", "rosgraph_msgs/Log")
        with pytest.raises(BridgeError, match=r"\(srv_id \d+\) failed: refused: no right to call /bridge_main/ready"):
            c.call("/bridge_main/ready", "std_srvs/Trigger", TriggerRequest(), timeout=5)
        c.ping()
        errors = "\n".join(c.errors)
        assert "unknown type 'moveit_msgs/MoveGroupActionGoal'" in errors
        assert "no right to subscribe to /rosout: it is not in the bridge's allow-list for 'subscribe'" in errors
        assert "__ros_service /bridge_main/ready: refused: no right to call /bridge_main/ready" in errors
        assert not c.closed.is_set()
    assert "/bridge_main" not in system_state("subs").get("/rosout", [])


def test_failed_and_slow_service_calls_get_an_error_naming_the_call(stack):
    from lfd_msgs.srv import GetPositionIKRequest
    from std_srvs.srv import SetBool, SetBoolRequest, SetBoolResponse
    rospy = stack["rospy"]
    with client(stack) as c:
        with pytest.raises(BridgeError, match=r"/irb1600/compute_ik \(srv_id \d+\) failed: service "
                                              r"/irb1600/compute_ik is not available"):
            c.call("/irb1600/compute_ik", "moveit_msgs/GetPositionIK", GetPositionIKRequest(), timeout=5)
    # a service that raises, and one slower than the strict bridge's 1 s timeout
    def handler(req):
        if req.data:
            time.sleep(3)
            return SetBoolResponse(True, "late")
        raise rospy.ServiceException("refused on purpose")
    service = rospy.Service("/slow_service", SetBool, handler)
    try:
        with client(stack, "strict", token="s3cret") as c:
            with pytest.raises(BridgeError, match="refused on purpose"):
                c.call("/slow_service", "std_srvs/SetBool", SetBoolRequest(False), timeout=5)
            t0 = time.monotonic()
            with pytest.raises(BridgeError, match=r"/slow_service \(srv_id \d+\) failed: service /slow_service "
                                                  r"did not answer within 1 s"):
                c.call("/slow_service", "std_srvs/SetBool", SetBoolRequest(True), timeout=5)
            assert time.monotonic() - t0 < 2.5
            assert c.ping() < 1.0
        # without the token the strict bridge closes the connection
        c = client(stack, "strict")
        c.subscribe("/gp8/joint_states", "sensor_msgs/JointState")
        assert c.wait_closed(5) and "authentication required" in c.errors[-1]
        c.close()
    finally:
        service.shutdown()


def unity_events(origin):
    """The use-case demonstration as a Unity recorder reports it: world poses in Unity's
    frame, the task origin at `origin` (a Pose in the Unity world)."""
    import numpy as np
    import yaml
    from lfd_scene_sync.geometry import Pose
    events = []
    for kf in yaml.safe_load(TASK_TEXT)["keyframes"]:
        if kf["type"] == "pick":
            events.append(("grab", kf["object_descriptor"], ((0.1, 0.2, 0.3), (0.0, 0.0, 0.0, 1.0))))
        else:
            q = np.array(kf["place_pose"]["orientation"])
            world = origin * Pose(tuple(kf["place_pose"]["position"]), tuple(q / np.linalg.norm(q)))
            events.append(("release", kf["object_descriptor"], (world.position, world.orientation)))
    return events


def test_recording_through_the_bridge_and_planning_it_by_name(stack):
    from lfd_msgs.msg import MoveItErrorCodes
    with client(stack) as c:
        from lfd_scene_sync.geometry import Pose
        from lfd_scene_sync.unity import position_to_unity
        # the Unity world placed so that the robot's base_link is its origin: the task
        # origin of the use case is then the recorded one, too
        origin = Pose(position_to_unity(ORIGIN[0]), (0.0, 0.0, 0.0, 1.0))
        r = RecorderClient(c)
        assert r.start("bridge use case", (origin.position, origin.orientation), unity_frame=True).success
        bad = r.release("red_box", ((0, 0, 0), (0, 0, 0, 1)), unity_frame=True)
        assert not bad.success and bad.message == "release of 'red_box', which was never grabbed"
        for kind, obj, pose in unity_events(origin):
            res = getattr(r, kind)(obj, pose, unity_frame=True)
            assert res.success, res.message
        assert res.keyframe_count == 8
        done = r.complete()
        assert done.success, done.message
        assert Path(done.path) == stack["library"] / "bridge use case.mtdf.yaml"
        listed = r.list_tasks()
        assert "bridge use case" in listed.names
        assert listed.keyframe_counts[listed.names.index("bridge use case")] == 8
        fetched = r.get_task("bridge use case")
        assert fetched.success and fetched.mtdf == done.mtdf and '"event": "release"' in fetched.event_log
        planned = r.plan("bridge use case", robot="gp8", origin=ORIGIN, planning_time=30.0)
        assert planned.error_code.val == MoveItErrorCodes.SUCCESS, planned.message
        assert {s.keyframe_index for s in planned.segments} == set(range(8))
        again = r.plan("bridge use case", robot="/gp8", use_recorded_origin=True, planning_time=30.0)
        assert again.error_code.val == MoveItErrorCodes.SUCCESS, again.message
        assert len(again.trajectory.points) == len(planned.trajectory.points)
        missing = r.plan("no such task", robot="gp8", origin=ORIGIN)
        assert missing.error_code.val == MoveItErrorCodes.FAILURE and "no task named" in missing.message
        nowhere = r.plan("bridge use case", robot="ur5", origin=ORIGIN)
        assert nowhere.error_code.val == MoveItErrorCodes.COMMUNICATION_FAILURE and "/ur5/" in nowhere.message
        # completing with an object held is refused and leaves the recording open
        assert r.start("unfinished").success
        assert r.grab("blue_box").success
        held = r.complete()
        assert not held.success and "'blue_box' (grabbed at keyframe 0) is still held" in held.message
        assert r.grab("red_box").message.startswith("grab of 'red_box' while holding 'blue_box'")
        assert r.abort().success and "unfinished" not in r.list_tasks().names
        # deleting is not a recorder's right (operator profile); the service itself works
        with pytest.raises(BridgeError, match="no right to call /delete_task"):
            r.delete_task("bridge use case")
        from lfd_msgs.srv import DeleteTask
        assert stack["rospy"].ServiceProxy("/delete_task", DeleteTask)(name="bridge use case").success
        assert "bridge use case" not in r.list_tasks().names
        assert not r.get_task("bridge use case").success

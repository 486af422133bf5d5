"""Path events and rule descriptors (issue 25.5) through the real recording services of a
tcp_bridge_node (rosrun, /gp8), next to the gp8 scene server with the use-case workcell
(its boxes carry type and colour): with rospy (record_path, describe_object with the
object's type and colour from the planning scene), through the TCP bridge
(lfd_bridge.client, the Unity connector's protocol) and through the rosbridge endpoint
(roslibpy), each as the existing events travel. The MTDF that finish_recording returns is
read by lfd_task_planner.mtdf.parse as version 2 with a trajectory keyframe whose corners are
the drawing's; the event log replays to the same MTDF; record_event's wire type is the one it
always was."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from lfd_bridge.client import ConnectorClient, RecorderClient, pose_msg
from lfd_bridge.recorder import replay
from lfd_demo.processes import Node
from lfd_task_planner import mtdf
from lfd_task_planner.description.model import expand_xacro
from polling import bound_port, wait_until

REPO = Path(__file__).resolve().parents[1]
WORKCELL = "package://lfd_scene_sync/scenes/usecase_workcell.yaml"
ORIGIN = ((0.309, 0.534, -0.001), (0.0, 0.0, 0.0, 1.0))
CORNERS = [(0.45, -0.05), (0.55, -0.05), (0.55, 0.05), (0.45, 0.05)]      # an L-shaped stroke and back
HEIGHT = 0.08
# record_event and the other recorder services before issue 25: their md5sums stay
WIRE = {"RecordEvent": "c4122a8826c34301fee1e5c3aabb017b", "StartRecording": "3631652967d8de3ad1a838d45309784f",
        "FinishRecording": "3cb949bb23ddc461fd782c494d1ba131", "GetTask": "1c77b6427271b4947793a9c0b5b4a8b9"}


@pytest.fixture(scope="module")
def bridge(ros_master, rospy_client, tmp_path_factory):
    library = tmp_path_factory.mktemp("path_tasks")
    rospy_client.set_param("/gp8/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    nodes = {"scene": Node(ros_master, "lfd_scene_sync", "scene_server_node",
                           ["__ns:=/gp8", f"_scene_file:={WORKCELL}"], name="rp_scene"),
             "tcp": Node(ros_master, "lfd_bridge", "tcp_bridge_node",
                         ["__ns:=/gp8", "__name:=rp_tcp", "_tcp_port:=0", f"_task_library:={library}"],
                         name="rp_tcp"),
             "ws": Node(ros_master, "lfd_bridge", "rosbridge_websocket_node",
                        ["__name:=rp_ws", "_port:=0"], name="rp_ws")}
    for n in nodes.values():
        n.start()
    try:
        nodes["scene"].wait_for_service("/gp8/get_planning_scene", timeout=60)
        nodes["tcp"].wait_for_service("/gp8/record_path", timeout=60)
        nodes["ws"].wait_for_service("/rp_ws/ready", timeout=60)
        yield {"rospy": rospy_client, "library": library, "nodes": nodes,
               "tcp_port": bound_port(rospy_client, "gp8/rp_tcp", nodes["tcp"]),
               "ws_port": bound_port(rospy_client, "rp_ws", nodes["ws"])}
    finally:
        for n in reversed(list(nodes.values())):
            n.stop()


def stroke(step=0.001):
    """World poses (ROS, base_link) and times of the box carried along the corners, a pose
    every `step` m, 0.3 mm of wobble between the corners."""
    rng = np.random.default_rng(3)
    pts = []
    for (x0, y0), (x1, y1) in zip(CORNERS, CORNERS[1:]):
        n = int(round(math.hypot(x1 - x0, y1 - y0) / step))
        for k in range(n):
            off = 0.0 if k == 0 else rng.uniform(-0.0003, 0.0003)
            pts.append((x0 + (x1 - x0) * k / n + off * (y1 - y0) / 0.1, y0 + (y1 - y0) * k / n, HEIGHT))
    pts.append((*CORNERS[-1], HEIGHT))
    poses = [(tuple(np.add(p, ORIGIN[0])), (0.0, 0.0, 0.0, 1.0)) for p in pts]
    return poses, [1000.0 + 0.01 * k for k in range(len(poses))]


def check_task(text, name="blue_box"):
    task = mtdf.parse(text)
    assert task.version == 2 and [k.type for k in task.keyframes] == ["pick", "trajectory", "place"]
    kf = task.keyframes[1]
    assert kf.object == name and 4 <= len(kf.poses) <= 6, kf.poses
    # the corners are kept, at their times (Douglas-Peucker may keep a wobble beside them)
    for k, corner in enumerate(CORNERS):
        at = np.flatnonzero(np.abs(kf.poses[:, :2] - corner).max(axis=1) < 1e-9)
        assert len(at) == 1 and abs(kf.times[at[0]] - k) < 1e-9, (corner, kf.poses, kf.times)
    assert np.allclose(kf.poses[:, 2], HEIGHT) and kf.times[0] == 0.0
    return task


def test_wire_types_of_the_existing_recorder_services_are_unchanged():
    import lfd_msgs.srv as srv
    assert {n: getattr(srv, n)._md5sum for n in WIRE} == WIRE
    assert srv.RecordPath._request_class.__slots__ == ["recording_id", "object_id", "poses", "times", "speed",
                                                       "position_tolerance", "rotation_tolerance", "unity_frame"]
    assert srv.DescribeObject._request_class.__slots__ == ["recording_id", "object_id", "name", "type", "color",
                                                           "rule", "from_scene", "robot", "unity_frame"]


def test_a_path_and_a_rule_through_the_recording_services_with_rospy(bridge):
    rospy = bridge["rospy"]
    from lfd_msgs.srv import DescribeObject, FinishRecording, GetTask, RecordEvent, RecordPath, StartRecording
    call = {name: rospy.ServiceProxy(f"/gp8/{name}", t) for name, t in (
        ("start_recording", StartRecording), ("record_event", RecordEvent), ("record_path", RecordPath),
        ("describe_object", DescribeObject), ("finish_recording", FinishRecording), ("get_task", GetTask))}
    started = call["start_recording"](task_name="rospy path", task_origin=pose_msg(*ORIGIN), overwrite=True)
    assert started.success, started.message
    rid = started.recording_id
    poses, times = stroke()
    early = call["record_path"](recording_id=rid, object_id="blue_box", poses=[pose_msg(*p) for p in poses[:5]],
                                times=times[:5])
    assert not early.success and early.keyframe_index == -1 and early.message == \
        "path event 1 ('blue_box'): 'blue_box' is not held; a path is recorded between a grab and its release"
    assert call["record_event"](recording_id=rid, event=1, object_id="blue_box", pose=pose_msg(*poses[0])).success
    for i in range(0, len(poses), 100):
        res = call["record_path"](recording_id=rid, object_id="blue_box",
                                  poses=[pose_msg(*p) for p in poses[i:i + 100]], times=times[i:i + 100])
        assert res.success, res.message
    assert (res.keyframe_index, res.keyframe_count, res.path_poses) == (1, 2, 301)
    assert res.message == f"keyframe 1: trajectory 'blue_box': 301 poses received, {res.kept_poses} kept (within " \
                          f"1 mm, 0.01 rad), 3.000 s"
    bad = call["record_path"](recording_id=rid, object_id="blue_box", poses=[pose_msg(*poses[-1])], times=[0.0])
    assert not bad.success and bad.message.startswith("path event 6 ('blue_box'): time 0 (0.0 s) is not after")
    place = ((0.6, 0.3, 0.0237), (0.0, 0.0, 0.0, 1.0))
    done = call["record_event"](recording_id=rid, event=2, object_id="blue_box", pose=pose_msg(*place))
    assert done.success and done.keyframe_index == 2
    # the box is found by what it is: its type and colour from the planning scene
    rule = call["describe_object"](recording_id=rid, object_id="blue_box", name="blue_part", from_scene=True)
    assert rule.success, rule.message
    assert rule.descriptor == "blue_part" and json.loads(rule.rule) == {"type": "box", "color": "blue"}
    assert rule.message == "'blue_box' is found by the rule 'blue_part': type box, color blue"
    nowhere = call["describe_object"](recording_id=rid, object_id="marker", from_scene=True)
    assert not nowhere.success and nowhere.message.startswith(
        "from_scene: 'marker' is not an object of the planning scene /gp8/get_planning_scene (blue_box, ")
    teal = call["describe_object"](recording_id=rid, object_id="red_box", color="teal")
    assert not teal.success and "rule event 8 ('red_box'): rule.color: 'teal' is not a colour name" in teal.message
    more = call["describe_object"](recording_id=rid, object_id="red_box", type="box",
                                   rule='{"nearest_to": [0, 0, 0], "rank": 1}')
    assert more.success and json.loads(more.rule) == {"type": "box", "nearest_to": [0.0, 0.0, 0.0], "rank": 1}
    finished = call["finish_recording"](recording_id=rid)
    assert finished.success, finished.message
    task = check_task(finished.mtdf, "blue_part")
    assert task.object_descriptors == ["blue_part"] and task.rules["blue_part"].color == "blue"
    assert np.allclose(task.keyframes[2].position, np.subtract(place[0], ORIGIN[0]))
    stored = call["get_task"](name="rospy path")
    assert stored.mtdf == finished.mtdf
    assert replay(stored.event_log)[1] == finished.mtdf
    kinds = [json.loads(line)["event"] for line in stored.event_log.splitlines()]
    assert kinds == ["start", "grab"] + ["path"] * 4 + ["release", "rule", "rule", "complete"]


def test_the_tcp_bridge_and_rosbridge_reach_them_as_the_other_events(bridge):
    poses, times = stroke()
    with ConnectorClient(port=bridge["tcp_port"]) as c:
        r = RecorderClient(c, namespace="gp8")
        assert r.start("tcp path", ORIGIN, overwrite=True).success
        assert r.grab("blue_box", poses[0]).success
        for i in range(0, len(poses), 150):
            res = r.path("blue_box", poses[i:i + 150], times[i:i + 150])
            assert res.success, res.message
        assert 4 <= res.kept_poses <= 6
        assert r.release("blue_box", ((0.6, 0.3, 0.0237), (0, 0, 0, 1))).success
        described = r.describe("blue_box", type="box", color="blue")
        assert described.success and described.descriptor == "blue_box", described.message
        done = r.complete()
        assert done.success, done.message
    task = check_task(done.mtdf)
    assert task.rules["blue_box"].type == "box"
    tcp_text = done.mtdf

    roslibpy = pytest.importorskip("roslibpy")
    ros = roslibpy.Ros(host=f"ws://127.0.0.1:{bridge['ws_port']}/")
    ros.run(timeout=10)
    try:
        def call(name, stype, args):
            return roslibpy.Service(ros, f"/gp8/{name}", stype).call(roslibpy.ServiceRequest(args), timeout=20)

        def msg(p):
            return {"position": dict(zip("xyz", p[0])), "orientation": dict(zip("xyzw", p[1]))}
        res = call("start_recording", "lfd_msgs/StartRecording",
                   {"task_name": "ws path", "task_origin": msg(ORIGIN), "overwrite": True})
        rid = res["recording_id"]
        assert call("record_event", "lfd_msgs/RecordEvent",
                    {"recording_id": rid, "event": 1, "object_id": "blue_box", "pose": msg(poses[0])})["success"]
        for i in range(0, len(poses), 150):
            res = call("record_path", "lfd_msgs/RecordPath", {"recording_id": rid, "object_id": "blue_box",
                                                              "poses": [msg(p) for p in poses[i:i + 150]],
                                                              "times": times[i:i + 150]})
            assert res["success"], res
        assert 4 <= res["kept_poses"] <= 6 and res["keyframe_index"] == 1
        assert call("record_event", "lfd_msgs/RecordEvent",
                    {"recording_id": rid, "event": 2, "object_id": "blue_box",
                     "pose": msg(((0.6, 0.3, 0.0237), (0, 0, 0, 1)))})["success"]
        res = call("describe_object", "lfd_msgs/DescribeObject",
                   {"recording_id": rid, "object_id": "blue_box", "from_scene": True, "robot": "gp8"})
        assert res["success"] and json.loads(res["rule"]) == {"type": "box", "color": "blue"}, res
        done = call("finish_recording", "lfd_msgs/FinishRecording", {"recording_id": rid})
        assert done["success"], done
    finally:
        ros.close()
    check_task(done["mtdf"])
    # the same events by the three ways: the same task (the name, the comment's time and the
    # rule's colour, given here by hand there, aside)
    strip = lambda t: [line for line in t.splitlines()[1:] if not line.startswith("name:")]      # noqa: E731
    assert strip(done["mtdf"]) == strip(tcp_text)
    assert wait_until(lambda: (bridge["library"] / "ws path.events.jsonl").is_file(), 5)

"""rosbridge compatibility, item 7 of issue 21, through the client libraries a web or Python
app uses (tests/test_rosapi.py checks the same with a raw WebSocket): roslibpy (the venv's)
and roslibjs 1.4.1 and 2.1.0 in node.js (.cache/npm, from the npm registry through
scripts/setup.sh), against rosbridge_websocket_node on a real master (rosrun):

- a client's `advertise` of a topic with a type other than its publishers' is refused: the
  client gets a status message at level error (to its advertise id) naming the topic's
  type, its connection stays open, a publish that follows is taken as the topic's own type
  and refused (the message has none of its fields), and the master (and rosapi's
  topic_type to this and every other client) keeps the original type;
- a client that disconnects while a ROS caller's request to a service it provides is being
  served (a close frame from the library, or the process killed): the caller gets an error
  naming the client and the service, the bridge withdraws the service, and its log has no
  traceback and no "list index out of range".
"""
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

roslibpy = pytest.importorskip("roslibpy")

from polling import bound_port, wait_until  # noqa: E402
from test_rosapi import _roslibjs  # noqa: E402 - skips without node.js or the npm package

REPO = Path(__file__).resolve().parents[1]
NS = "/rbclients"
TOPIC = f"{NS}/plan_task/goal"          # the recorder profile may publish */plan_task/goal
WRONG_TYPE = "std_msgs/String"
RIGHT_TYPE = "lfd_msgs/PlanTaskActionGoal"
JS = REPO / "tests/js/roslib_item7.mjs"
ROSLIBJS = ["1.4.1", "2.1.0"]

# a roslibpy app that provides a service and, at the first request, closes its connection
# without answering (close) or hangs until killed (hang)
ROSLIBPY_SERVER = r"""
import json, os, sys, threading
import roslibpy
url, name, how = sys.argv[1:4]
ros = roslibpy.Ros(host=url)
ros.run(timeout=10)
def serve(request, response):
    print(json.dumps({"request": request}), flush=True)
    if how == "hang":
        threading.Event().wait()            # the client's event loop blocks until the process is killed
    ros.close()                             # a close frame; the response queued after it is never sent
    threading.Timer(0.5, os._exit, (0,)).start()
    return True
roslibpy.Service(ros, name, "std_srvs/Trigger").advertise(serve)
print(json.dumps({"advertised": name}), flush=True)
threading.Event().wait()
"""


def master():
    import rosgraph
    return rosgraph.Master("/pytest_rbclients")


def topic_type(name):
    return dict(master().getTopicTypes()).get(name)


def service_providers(name):
    return dict((s, nodes) for s, nodes in master().getSystemState()[2]).get(name, [])


@pytest.fixture(scope="module")
def bridge(rospy_client, ros_master):
    """A recorder-profile bridge and a rospy publisher of TOPIC with its own type."""
    from lfd_demo.processes import Node
    from lfd_msgs.msg import PlanTaskActionGoal
    rospy = rospy_client
    node = Node(ros_master, "lfd_bridge", "rosbridge_websocket_node", ["__name:=rb_clients", "_port:=0"],
                name="rb_clients")
    pub = rospy.Publisher(TOPIC, PlanTaskActionGoal, queue_size=1)
    try:
        node.start()
        node.wait_for_service("/rb_clients/ready", timeout=60)
        port = bound_port(rospy, "rb_clients", node)
        assert wait_until(lambda: topic_type(TOPIC) == RIGHT_TYPE, 10)
        yield {"url": f"ws://127.0.0.1:{port}/", "node": node, "rospy": rospy}
    finally:
        pub.unregister()
        node.stop()


def assert_refused_and_unchanged(statuses, answered_type, node):
    """statuses: the status messages the client got, by the id of its operation."""
    advertise = [m for i, m in statuses.items() if i.startswith(f"advertise:{TOPIC}:")]
    publish = [m for i, m in statuses.items() if i.startswith(f"publish:{TOPIC}:")]
    assert len(advertise) == 1 and len(publish) == 1, statuses
    assert advertise[0]["level"] == "error", advertise
    assert f"advertise {TOPIC}: the topic already has type {RIGHT_TYPE}" in advertise[0]["msg"], advertise
    assert f"cannot advertise it as {WRONG_TYPE}" in advertise[0]["msg"], advertise
    # the publish that follows is taken as the topic's own type, and refused as such
    assert publish[0]["level"] == "error" and f"{RIGHT_TYPE} has no field(s) 'data'" in publish[0]["msg"], publish
    assert answered_type == RIGHT_TYPE
    assert topic_type(TOPIC) == RIGHT_TYPE
    assert "Traceback" not in node.log_text(100000), node.log_text()


# -- advertise with another type -----------------------------------------------------------------
def test_roslibpy_advertise_with_another_type_is_refused(bridge):
    ros = roslibpy.Ros(host=bridge["url"])
    ros.run(timeout=10)
    try:
        statuses, hooked = {}, threading.Event()

        def hook(proto):                    # roslibpy has no handler for op "status": see them here
            proto._message_handlers["status"] = lambda m: statuses.__setitem__(m.get("id", ""), dict(m))
            hooked.set()
        ros.factory.on_ready(hook)
        assert hooked.wait(10)
        topic = roslibpy.Topic(ros, TOPIC, WRONG_TYPE)
        topic.advertise()
        topic.publish(roslibpy.Message({"data": "not the topic type"}))
        assert wait_until(lambda: len(statuses) >= 2, 10), statuses
        assert topic._advertise_id in statuses, statuses
        answered = roslibpy.Service(ros, "/rosapi/topic_type", "rosapi/TopicType").call(
            roslibpy.ServiceRequest({"topic": TOPIC}), timeout=10)["type"]
        assert ros.is_connected
        assert_refused_and_unchanged(statuses, answered, bridge["node"])
        # another client (a roslibpy of its own) sees the topic's own type too
        other = roslibpy.Ros(host=bridge["url"])
        other.run(timeout=10)
        try:
            assert other.get_topic_type(TOPIC) == RIGHT_TYPE
        finally:
            other.close()
    finally:
        ros.close()


@pytest.mark.parametrize("version", ROSLIBJS)
def test_roslibjs_advertise_with_another_type_is_refused(bridge, version):
    entry = _roslibjs(version)
    out = subprocess.run(["node", str(JS), str(entry), bridge["url"], "advertise", TOPIC, WRONG_TYPE],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert "timeout" not in result and "connection_error" not in result, result
    assert result["advertise_id"] in result["statuses"], result
    assert result["open"] is True, result
    assert_refused_and_unchanged(result["statuses"], result["topic_type"], bridge["node"])


# -- a client gone while serving a call ----------------------------------------------------------
@pytest.fixture
def serving_bridge(ros_master, rosrun, rospy_client):
    """A bridge of its own (its log holds only this test's client) that lets clients provide
    /rbclients/webclient/**."""
    node = rosrun("lfd_bridge", "rosbridge_websocket_node", "__name:=rb_serve", "_port:=0",
                  f"_extra_provide:=[{NS}/webclient/**]", name="rb_serve")
    node.wait_for_service("/rb_serve/ready", timeout=60)
    return {"node": node, "url": f"ws://127.0.0.1:{bound_port(rospy_client, 'rb_serve', node)}/",
            "rospy": rospy_client}


def client_gone_while_serving(bridge, command, how, service):
    """Start the client app (command), call its service from rospy, and let the app go away
    while the call is served: closing (how == "close") or killed (how == "hang")."""
    from std_srvs.srv import Trigger
    rospy, node = bridge["rospy"], bridge["node"]
    app = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           start_new_session=True)
    try:
        assert json.loads(app.stdout.readline()) == {"advertised": service}, app.stderr.read()
        assert wait_until(lambda: service_providers(service) == ["/rb_serve"], 15), service_providers(service)
        result = {}

        def call():
            try:
                result["ok"] = rospy.ServiceProxy(service, Trigger)()
            except Exception as exc:    # noqa: BLE001 - the error is what is checked
                result["error"] = str(exc)
        caller = threading.Thread(target=call, daemon=True)
        caller.start()
        line = app.stdout.readline()
        assert json.loads(line) == {"request": {}}, line + app.stderr.read()
        if how == "hang":
            os.killpg(app.pid, signal.SIGKILL)      # the app dies with the request unanswered
        caller.join(30)
        assert not caller.is_alive(), "the ROS caller got no answer"
        assert "ok" not in result, result
        assert "disconnected before answering " + service in result["error"], result
        assert "list index out of range" not in result["error"], result
        # the bridge has cleaned up after the client: the service is withdrawn, the session
        # closed (its last log line); then nothing in the log went wrong
        assert wait_until(lambda: not service_providers(service), 15), service_providers(service)
        assert wait_until(lambda: " disconnected" in node.log_text(100000), 15), node.log_text()
        log = node.log_text(100000)
        assert "Traceback" not in log and "list index out of range" not in log, log
        assert node.alive()
    finally:
        if app.poll() is None:
            os.killpg(app.pid, signal.SIGKILL)
        app.communicate(timeout=30)


@pytest.mark.parametrize("how", ["close", "hang"])
def test_roslibpy_client_gone_while_serving_a_call(serving_bridge, how):
    service = f"{NS}/webclient/slow_py_{how}"
    client_gone_while_serving(serving_bridge, [sys.executable, "-c", ROSLIBPY_SERVER, serving_bridge["url"],
                                               service, how], how, service)


@pytest.mark.parametrize("how", ["close", "hang"])
@pytest.mark.parametrize("version", ROSLIBJS)
def test_roslibjs_client_gone_while_serving_a_call(serving_bridge, version, how):
    entry = _roslibjs(version)
    service = f"{NS}/webclient/slow_js_{how}"
    client_gone_while_serving(serving_bridge, ["node", str(JS), str(entry), serving_bridge["url"], "serve", service,
                                               "std_srvs/Trigger", how], how, service)

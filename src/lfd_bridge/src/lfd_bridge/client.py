"""The connector side of the ROS-TCP-Connector 0.7 protocol in Python: what a Unity app
does through ROSConnection, for tests, benchmarks and the demo's recorder.

Written from the protocol description, independently of the bridge's own framing code:
connect, send one keepalive, read the `__handshake` (it must be the first frame), register
topics and services with system commands, call ROS services with `__request` + payload
(srv_id from 101, answers matched by srv_id; an `__error` naming "(srv_id N)" fails that
call at once), answer the bridge's `__request`s for services this client implements, and
send a keepalive every second while idle.

    with ConnectorClient(port=10000) as c:
        c.subscribe("/gp8/joint_states", "sensor_msgs/JointState", print)
        res = c.call("/gp8/compute_fk", "moveit_msgs/GetPositionFK", request)

RecorderClient adds the recording and task library services.
"""
import io
import json
import queue
import re
import socket
import struct
import threading
import time

from .types import resolve_message, resolve_service

_U32 = struct.Struct("<I")
_SRV_ID = re.compile(r"\(srv_id (\d+)\)")


class BridgeError(Exception):
    """The bridge answered with __error (or never answered)."""


def _serialize(msg):
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return bytes(msg)
    buff = io.BytesIO()
    msg.serialize(buff)
    return buff.getvalue()


def _frame(dest, payload):
    d = dest.encode("utf-8")
    return _U32.pack(len(d)) + d + _U32.pack(len(payload)) + payload


class Subscription:
    def __init__(self, topic, cls, callback, raw):
        self.topic, self.cls, self.callback, self.raw = topic, cls, callback, raw
        self.messages = queue.Queue()
        self.count = 0
        self.bytes = 0

    def _deliver(self, payload):
        self.count += 1
        self.bytes += len(payload)
        msg = payload if self.raw or self.cls is None else self.cls().deserialize(payload)
        if self.callback is not None:
            self.callback(msg)
        else:
            self.messages.put(msg)

    def get(self, timeout=5.0):
        return self.messages.get(timeout=timeout)


class ConnectorClient:
    def __init__(self, host="127.0.0.1", port=10000, token=None, timeout=10.0, keepalive=1.0,
                 read=True, connect_timeout=5.0):
        self.host, self.port = host, port
        self.timeout = timeout
        self.sock = socket.create_connection((host, port), timeout=connect_timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(None)
        self._wlock = threading.Lock()
        self._plock = threading.Lock()
        self._next_id = 101
        self._pending = {}                  # srv_id -> [event, payload, error]
        self._services = {}                 # dest -> (ServiceType, handler)
        self.subscriptions = {}
        self.handshake = None
        self._handshake_event = threading.Event()
        self.errors, self.warnings, self.logs = [], [], []
        self.frames = queue.Queue()         # system frames other than the handled ones
        self.topic_lists = queue.Queue()
        self.pings = queue.Queue()
        self.closed = threading.Event()
        self.close_reason = None
        self.first_frame = None
        self._last_send = time.monotonic()
        self._send(b"\x00" * 8)              # what Unity sends first
        if token is not None:
            self.command("__handshake", {"token": token})
        self._reader = None
        if read:
            self._reader = threading.Thread(target=self._read_loop, daemon=True, name="connector-read")
            self._reader.start()
            if not self._handshake_event.wait(timeout):
                raise BridgeError(f"no __handshake from {host}:{port} within {timeout} s")
        self._keepalive = keepalive
        if keepalive:
            threading.Thread(target=self._keepalive_loop, daemon=True, name="connector-keepalive").start()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- low level -------------------------------------------------------------------------
    def _send(self, data):
        with self._wlock:
            self.sock.sendall(data)
            self._last_send = time.monotonic()

    def send_frame(self, dest, payload=b""):
        self._send(_frame(dest, bytes(payload)))

    def send_raw(self, data):
        self._send(bytes(data))

    def command(self, name, params):
        self.send_frame(name, json.dumps(params).encode("utf-8"))

    def _keepalive_loop(self):
        while not self.closed.wait(0.25):
            if time.monotonic() - self._last_send >= self._keepalive:
                try:
                    self._send(b"\x00" * 8)
                except OSError:
                    return

    def _recv_exact(self, n):
        buf = bytearray(n)
        view = memoryview(buf)
        got = 0
        while got < n:
            k = self.sock.recv_into(view[got:], min(n - got, 1 << 20))
            if k == 0:
                raise ConnectionError("the bridge closed the connection")
            got += k
        return buf

    def read_frame(self):
        (n,) = _U32.unpack(self._recv_exact(4))
        dest = bytes(self._recv_exact(n)).decode("utf-8") if n else ""
        (m,) = _U32.unpack(self._recv_exact(4))
        return dest, bytes(self._recv_exact(m)) if m else b""

    def _read_loop(self):
        payload_for = None
        try:
            while True:
                dest, payload = self.read_frame()
                if self.first_frame is None:
                    self.first_frame = dest
                if payload_for is not None:
                    kind, srv_id = payload_for
                    payload_for = None
                    if kind == "__response":
                        self._answer(srv_id, payload, None)
                    else:
                        threading.Thread(target=self._serve, args=(srv_id, dest, payload), daemon=True).start()
                    continue
                if dest.startswith("__"):
                    params = json.loads(payload.decode("utf-8")) if payload else {}
                    if dest in ("__response", "__request"):
                        payload_for = (dest, int(params["srv_id"]))
                    elif dest == "__handshake":
                        self.handshake = params
                        self._handshake_event.set()
                    elif dest == "__error":
                        text = params.get("text", "")
                        self.errors.append(text)
                        m = _SRV_ID.search(text)
                        if m:
                            self._answer(int(m.group(1)), None, text)
                    elif dest == "__warn":
                        self.warnings.append(params.get("text", ""))
                    elif dest == "__log":
                        self.logs.append(params.get("text", ""))
                    elif dest == "__topic_list":
                        self.topic_lists.put(params)
                    elif dest == "__ping_response":
                        self.pings.put(params)
                    else:
                        self.frames.put((dest, params))
                else:
                    sub = self.subscriptions.get(dest)
                    if sub is not None:
                        sub._deliver(payload)
        except (OSError, ConnectionError, ValueError, struct.error) as exc:
            self.close_reason = str(exc)
        finally:
            self.closed.set()
            with self._plock:
                pending, self._pending = self._pending, {}
            for slot in pending.values():
                slot[2] = slot[2] or f"connection closed ({self.close_reason})"
                slot[0].set()

    def wait_closed(self, timeout=5.0):
        return self.closed.wait(timeout)

    def close(self):
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()
        self.closed.wait(2.0)

    # -- topics --------------------------------------------------------------------------
    def subscribe(self, topic, message_name, callback=None, raw=False):
        cls = None
        if not raw:
            try:
                cls = resolve_message(message_name).cls
            except ValueError:
                raw = True              # unknown here too: hand over the bytes
        sub = self.subscriptions[topic] = Subscription(topic, cls, callback, raw)
        self.command("__subscribe", {"topic": topic, "message_name": message_name})
        return sub

    def unsubscribe(self, topic):
        self.command("__remove_subscriber", {"topic": topic})
        self.subscriptions.pop(topic, None)

    def advertise(self, topic, message_name, queue_size=10, latch=False):
        self.command("__publish", {"topic": topic, "message_name": message_name,
                                   "queue_size": queue_size, "latch": latch})

    def publish(self, topic, msg):
        self.send_frame(topic, _serialize(msg))

    def unadvertise(self, topic):
        self.command("__remove_publisher", {"topic": topic})

    # -- services --------------------------------------------------------------------------
    def register_service(self, service, srv_name):
        self.command("__ros_service", {"topic": service, "message_name": srv_name})

    def call_async(self, service, request):
        with self._plock:
            srv_id = self._next_id
            self._next_id += 1
            slot = self._pending[srv_id] = [threading.Event(), None, None]
        self._send(_frame("__request", json.dumps({"srv_id": srv_id}).encode()) + _frame(service, _serialize(request)))
        return srv_id, slot

    def wait(self, srv_id, slot, timeout=None, response_class=None):
        if not slot[0].wait(self.timeout if timeout is None else timeout):
            with self._plock:
                self._pending.pop(srv_id, None)
            raise BridgeError(f"no answer to srv_id {srv_id} within {timeout or self.timeout} s")
        if slot[2]:
            raise BridgeError(slot[2])
        return slot[1] if response_class is None else response_class().deserialize(slot[1])

    def call(self, service, srv_name, request, timeout=None, register=True, raw=False):
        """The deserialized response; BridgeError on __error or timeout."""
        if register:
            self.register_service(service, srv_name)
        srv_id, slot = self.call_async(service, request)
        return self.wait(srv_id, slot, timeout, None if raw else resolve_service(srv_name).response)

    def _answer(self, srv_id, payload, error):
        with self._plock:
            slot = self._pending.pop(srv_id, None)
        if slot is not None:
            slot[1], slot[2] = payload, error
            slot[0].set()

    def implement_service(self, service, srv_name, handler):
        """handler(request message) -> response message (or None: never answer)."""
        stype = resolve_service(srv_name)
        self._services[service] = (stype, handler)
        self.command("__unity_service", {"topic": service, "message_name": srv_name})

    def _serve(self, srv_id, dest, payload):
        entry = self._services.get(dest)
        if entry is None:
            return
        stype, handler = entry
        response = handler(stype.request().deserialize(payload))
        if response is None:
            return
        try:
            self._send(_frame("__response", json.dumps({"srv_id": srv_id}).encode()) +
                       _frame(dest, _serialize(response)))
        except OSError:
            pass

    # -- the rest ----------------------------------------------------------------------------
    def topic_list(self, timeout=5.0):
        self.command("__topic_list", {})
        return self.topic_lists.get(timeout=timeout)

    def ping(self, timeout=5.0):
        """Round trip of a __ping in seconds (the commands before it have been processed)."""
        stamp = f"{time.time():.6f}"
        t0 = time.monotonic()
        self.command("__ping", {"request_time": stamp})
        while True:
            reply = self.pings.get(timeout=timeout)
            if reply.get("request_time") == stamp:
                return time.monotonic() - t0


def pose_msg(position=(0.0, 0.0, 0.0), orientation=(0.0, 0.0, 0.0, 1.0)):
    from geometry_msgs.msg import Pose
    p = Pose()
    p.position.x, p.position.y, p.position.z = position
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = orientation
    return p


class RecorderClient:
    """The recording and task library services through a bridge connection (what a thin
    VR recorder needs). `namespace` is where the bridge node's services live ("" = root)."""

    def __init__(self, client, namespace=""):
        self.c = client
        self.ns = "/" + namespace.strip("/") + "/" if namespace.strip("/") else "/"
        self.recording_id = ""

    def _call(self, service, srv, timeout=None, **fields):
        return self.c.call(self.ns + service, srv, resolve_service(srv).request(**fields), timeout)

    def start(self, task_name, origin=((0, 0, 0), (0, 0, 0, 1)), unity_frame=False, overwrite=False):
        res = self._call("start_recording", "lfd_msgs/StartRecording", task_name=task_name,
                         task_origin=pose_msg(*origin), unity_frame=unity_frame, overwrite=overwrite)
        if res.success:
            self.recording_id = res.recording_id
        return res

    def _event(self, kind, object_id, pose, unity_frame):
        return self._call("record_event", "lfd_msgs/RecordEvent", recording_id=self.recording_id,
                          event=kind, object_id=object_id, pose=pose_msg(*pose), unity_frame=unity_frame)

    def grab(self, object_id, pose=((0, 0, 0), (0, 0, 0, 1)), unity_frame=False):
        from lfd_msgs.srv import RecordEventRequest
        return self._event(RecordEventRequest.GRAB, object_id, pose, unity_frame)

    def release(self, object_id, pose, unity_frame=False):
        from lfd_msgs.srv import RecordEventRequest
        return self._event(RecordEventRequest.RELEASE, object_id, pose, unity_frame)

    def path(self, object_id, poses, times=(), speed=0.0, tolerance=(0.0, 0.0), unity_frame=False):
        """Poses [(position, orientation)] of the held object while it moves (record_path)."""
        return self._call("record_path", "lfd_msgs/RecordPath", recording_id=self.recording_id,
                          object_id=object_id, poses=[pose_msg(*p) for p in poses], times=list(times),
                          speed=speed, position_tolerance=tolerance[0], rotation_tolerance=tolerance[1],
                          unity_frame=unity_frame)

    def describe(self, object_id, name="", type="", color="", rule="", from_scene=False, robot="",
                 unity_frame=False):
        """Name an object by a rule (describe_object); `rule` a YAML / JSON text of more keys."""
        return self._call("describe_object", "lfd_msgs/DescribeObject", recording_id=self.recording_id,
                          object_id=object_id, name=name, type=type, color=color, rule=rule,
                          from_scene=from_scene, robot=robot, unity_frame=unity_frame)

    def complete(self):
        return self._call("finish_recording", "lfd_msgs/FinishRecording", recording_id=self.recording_id)

    def abort(self):
        return self._call("finish_recording", "lfd_msgs/FinishRecording", recording_id=self.recording_id,
                          abort=True)

    def list_tasks(self):
        return self._call("list_tasks", "lfd_msgs/ListTasks")

    def get_task(self, name):
        return self._call("get_task", "lfd_msgs/GetTask", name=name)

    def save_task(self, name, text, overwrite=False):
        return self._call("save_task", "lfd_msgs/SaveTask", name=name, mtdf=text, overwrite=overwrite)

    def delete_task(self, name):
        return self._call("delete_task", "lfd_msgs/DeleteTask", name=name)

    def plan(self, name, robot="", origin=((0, 0, 0), (0, 0, 0, 1)), planning_time=0.0,
             use_recorded_origin=False, timeout=120.0):
        return self._call("plan_stored_task", "lfd_msgs/PlanStoredTask", timeout=timeout, name=name,
                          robot=robot, task_origin=pose_msg(*origin), planning_time=planning_time,
                          use_recorded_origin=use_recorded_origin)

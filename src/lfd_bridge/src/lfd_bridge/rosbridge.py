"""A rosbridge v2 endpoint over WebSocket (JSON ops), so that roslibjs, roslibpy and ROS#
clients work unchanged, with the TCP bridge's least-privilege model and limits:

- rights: lfd_bridge.allowlist (subscribe, publish, call, provide; the `recorder` profile
  by default, `operator` adds motion); a refusal is a `status` op of level error naming
  the right and the name (a refused call gets its `service_response` with result false
  and the reason as `values`), and the connection stays open;
- binding: 127.0.0.1 unless the caller (the node's private ~host) says otherwise;
- who may connect (lfd_bridge.web_access): the Host header must name this server (DNS
  rebinding), a browser page only from this server's own origin (exactly: scheme, host,
  port) or one of `allowed_origins`; with a token, a WebSocket without it (`?token=`, an
  `Authorization: Bearer` header, or the web twin's cookie from the twin's own page only)
  is refused at the handshake with 401; clients without an Origin header (roslibpy,
  roslibjs in node.js) are not browser pages;
- limits: `max_frame_bytes` per message (a longer frame closes the connection with
  1009, by the WebSocket library, before its payload is buffered), a per-client and a
  total cap on what the bridge holds for clients (lfd_bridge.memory: a message being
  handled, queued output; topic messages give way first, lfd_bridge.send_queue),
  `max_clients`, `max_calls_per_client`, service call timeouts.

Ops from the client: advertise, unadvertise, publish, subscribe (type, throttle_rate,
queue_length), unsubscribe, call_service, service_response, advertise_service,
unadvertise_service, set_level, auth. To the client: publish, service_response,
call_service (to a client-provided service), status.

The WebSocket framing is the `websockets` library (sync server, one thread per
connection); this module is the protocol and the ROS side (rospy).
"""
import concurrent.futures
import io
import json
import threading
import time
import urllib.parse
from dataclasses import dataclass, field

import rosgraph
import rospy

from . import rosbridge_json as rj
from . import types as T
from .allowlist import AllowList
from .memory import ALLOWANCE, BufferFull, MemoryBudget
from .send_queue import QueueOverflow, SendQueue
from .tcpros import ServiceCallError, ServiceCaller
from .rosapi import Rosapi, RosapiError
from .web_access import TOKEN_COOKIE, AccessPolicy  # noqa: F401 - TOKEN_COOKIE for web_twin

MiB = 1024 * 1024
LEVELS = ("info", "warning", "error", "none")
ADMIT_SECONDS = 10.0    # a handshake let in keeps its client place this long at most before its session


@dataclass
class RosbridgeConfig:
    host: str = "127.0.0.1"
    port: int = 9090
    token: str = ""
    allow: AllowList = field(default_factory=AllowList.profile_named)
    allowed_origins: list = field(default_factory=list)   # extra origins ("*" = any)
    allowed_hosts: list = field(default_factory=list)     # extra Host names ("name" or "name:port")
    rosapi: bool = True                                   # answer rosapi's read-only services
    read_params: list = None                              # parameters rosapi may read (None: the default)
    max_frame_bytes: int = 16 * MiB
    max_client_buffer_bytes: int = 128 * MiB
    max_total_buffer_bytes: int = 256 * MiB
    memory_wait: float = 5.0
    send_queue_messages: int = 1000
    send_queue_bytes: int = 64 * MiB
    service_timeout: float = 30.0
    client_service_timeout: float = 10.0
    max_clients: int = 32
    max_calls_per_client: int = 16
    auth_timeout: float = 5.0
    ping_interval: float = 20.0
    workers: int = 16

    def checked(self):
        notes = []
        if self.max_client_buffer_bytes > self.max_total_buffer_bytes + ALLOWANCE:
            self.max_client_buffer_bytes = self.max_total_buffer_bytes + ALLOWANCE
            notes.append(f"max_client_buffer_bytes lowered to {self.max_client_buffer_bytes}")
        if self.max_frame_bytes > self.max_client_buffer_bytes:
            self.max_frame_bytes = self.max_client_buffer_bytes
            notes.append(f"max_frame_bytes lowered to {self.max_frame_bytes}")
        self.send_queue_bytes = min(self.send_queue_bytes, self.max_client_buffer_bytes)
        return notes


class ProtocolError(ValueError):
    """A refused or malformed op; the text goes back as a status message."""


class _Repeated(ProtocolError):
    """The same refusal again within REPEAT_S: not reported again."""


REPEAT_S = 5.0


def _dumps(obj):
    return json.dumps(obj, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


# -- the ROS side, shared by all sessions ------------------------------------------------------
class _Topic:
    def __init__(self, cls):
        self.cls = cls
        self.sub = None
        self.targets = {}           # session -> {client topic name: _SubState}
        self.latched = {}           # publisher callerid -> message JSON text


class _SubState:
    __slots__ = ("ids", "throttle", "last")

    def __init__(self):
        self.ids = set()
        self.throttle = 0.0
        self.last = 0.0


class _Publisher:
    def __init__(self, pub, cls, latch):
        self.pub, self.cls, self.latch = pub, cls, latch
        self.users = {}             # session -> set of ids


class Hub:
    def __init__(self, log):
        self.log = log
        self._lock = threading.RLock()
        self.topics = {}            # resolved -> _Topic
        self.publishers = {}        # resolved -> _Publisher
        self.services = {}          # resolved -> (session, rospy.Service)

    # subscriptions
    def subscribe(self, session, resolved, client_topic, cls, sub_id, throttle_ms):
        with self._lock:
            topic = self.topics.get(resolved)
            if topic is not None and topic.cls._md5sum != cls._md5sum:
                raise ProtocolError(f"subscribe {client_topic}: it is already subscribed as {topic.cls._type}, "
                                    f"not {cls._type}")
            created = topic is None
            if created:
                topic = self.topics[resolved] = _Topic(cls)
            state = topic.targets.setdefault(session, {}).setdefault(client_topic, _SubState())
            state.ids.add(sub_id)
            state.throttle = max(0.0, float(throttle_ms or 0)) / 1000.0
            latched = list(topic.latched.values())
            if created:
                try:
                    topic.sub = rospy.Subscriber(resolved, cls, lambda m: self._deliver(resolved, m),
                                                 queue_size=10, tcp_nodelay=True)
                except Exception:
                    self.topics.pop(resolved, None)
                    raise
        for text in latched:
            session.send_publish(client_topic, text)

    def unsubscribe(self, session, resolved, client_topic, sub_id=None):
        with self._lock:
            topic = self.topics.get(resolved)
            if topic is None:
                return
            mine = topic.targets.get(session, {})
            state = mine.get(client_topic)
            if state is not None:
                if sub_id is not None:
                    state.ids.discard(sub_id)
                if sub_id is None or not state.ids:
                    mine.pop(client_topic, None)
            if not mine:
                topic.targets.pop(session, None)
            if not topic.targets:
                self.topics.pop(resolved, None)
                if topic.sub is not None:
                    topic.sub.unregister()

    def _deliver(self, resolved, msg):
        with self._lock:
            topic = self.topics.get(resolved)
            if topic is None:
                return
            targets = [(s, list(d.items())) for s, d in topic.targets.items()]
        try:
            text = _dumps(rj.to_json(msg))
        except Exception as exc:    # noqa: BLE001 - a bug in a message should not kill the callback
            self.log.error(f"{resolved}: cannot convert a message to JSON: {exc}")
            return
        header = getattr(msg, "_connection_header", None) or {}
        if header.get("latching") == "1":
            with self._lock:
                topic.latched[header.get("callerid", "")] = text
        now = time.monotonic()
        for session, dests in targets:
            for client_topic, state in dests:
                if state.throttle and now - state.last < state.throttle:
                    continue
                state.last = now
                session.send_publish(client_topic, text)

    # publishers
    def advertise(self, session, resolved, cls, latch, queue_size, adv_id):
        with self._lock:
            pub = self.publishers.get(resolved)
            if pub is not None and pub.cls._md5sum != cls._md5sum:
                others = [s for s in pub.users if s is not session]
                if others:
                    raise ProtocolError(f"advertise {resolved}: already advertised as {pub.cls._type} by "
                                        f"{others[0].name}; cannot advertise it as {cls._type}")
                pub.pub.unregister()
                self.publishers.pop(resolved, None)
                pub = None
            if pub is None:
                self._check_master_type(resolved, cls)
                ros_pub = rospy.Publisher(resolved, cls, queue_size=max(1, int(queue_size or 100)),
                                          latch=bool(latch), tcp_nodelay=True)
                pub = self.publishers[resolved] = _Publisher(ros_pub, cls, latch)
            pub.users.setdefault(session, set()).add(adv_id)
            return pub

    def _check_master_type(self, resolved, cls):
        """Refuse a type other than the one the topic has on the master while another node
        publishes or subscribes to it (rosbridge_suite's TypeConflictException): a second
        publisher would overwrite the master's type for every other client."""
        topic = self.topics.get(resolved)
        if topic is not None and topic.cls._md5sum != cls._md5sum:
            raise ProtocolError(f"advertise {resolved}: this bridge subscribes to it as {topic.cls._type}; "
                                f"cannot advertise it as {cls._type}")
        try:
            master = rosgraph.Master(rospy.get_name())
            types = dict(master.getTopicTypes())
            pubs, subs, _ = master.getSystemState()
        except Exception:   # noqa: BLE001 - no master: rospy will fail on its own
            return
        known = types.get(resolved)
        me = rospy.get_name()
        users = [n for t, nodes in pubs if t == resolved for n in nodes if n != me]
        users += [n for t, nodes in subs if t == resolved for n in nodes if n != me]
        if not known or known == "*" or not users:
            return
        if known == cls._type:
            return
        try:
            same = T.resolve_message(known).cls._md5sum == cls._md5sum
        except T.UnknownType:
            same = False
        if not same:
            raise ProtocolError(f"advertise {resolved}: the topic already has type {known} "
                                f"(used by {', '.join(sorted(set(users))[:3])}); cannot advertise it as {cls._type}")

    def publisher(self, session, resolved):
        with self._lock:
            pub = self.publishers.get(resolved)
            return pub if pub is not None and session in pub.users else None

    def unadvertise(self, session, resolved, adv_id=None):
        with self._lock:
            pub = self.publishers.get(resolved)
            if pub is None or session not in pub.users:
                return
            ids = pub.users[session]
            if adv_id is not None:
                ids.discard(adv_id)
            if adv_id is None or not ids:
                pub.users.pop(session, None)
            if not pub.users:
                self.publishers.pop(resolved, None)
                pub.pub.unregister()

    # client-provided services
    def provide(self, session, resolved, stype):
        with self._lock:
            old = self.services.get(resolved)
            if old is None:
                others = [n for n in _service_providers(resolved) if n != rospy.get_name()]
                if others:
                    raise ProtocolError(f"advertise_service {resolved}: already provided by {', '.join(others)}; "
                                        f"a client may not take it over")
            else:
                old[1].shutdown("another client provides it")
                if old[0] is not session:
                    old[0].status("warning", f"service {resolved} is now provided by {session.name}")
                    old[0].provided.discard(resolved)
            service = rospy.Service(resolved, stype.cls,
                                    lambda req: session.serve_ros_call(resolved, stype, req))
            self.services[resolved] = (session, service)

    def withdraw(self, session, resolved):
        with self._lock:
            entry = self.services.get(resolved)
            if entry is None or entry[0] is not session:
                return
            self.services.pop(resolved)
        entry[1].shutdown("the client withdrew it")

    def remove_session(self, session):
        with self._lock:
            subs = [(r, list(t.targets.get(session, {}))) for r, t in self.topics.items()]
            pubs = [r for r, p in self.publishers.items() if session in p.users]
            provided = [r for r, e in self.services.items() if e[0] is session]
        for resolved, names in subs:
            for name in names:
                self.unsubscribe(session, resolved, name)
        for resolved in pubs:
            self.unadvertise(session, resolved)
        for resolved in provided:
            self.withdraw(session, resolved)

    def close(self):
        with self._lock:
            for t in self.topics.values():
                if t.sub is not None:
                    t.sub.unregister()
            for p in self.publishers.values():
                p.pub.unregister()
            for _, service in self.services.values():
                service.shutdown("bridge shutting down")
            self.topics.clear()
            self.publishers.clear()
            self.services.clear()


def _service_providers(name):
    try:
        _, _, services = rosgraph.Master(rospy.get_name()).getSystemState()
    except Exception:   # noqa: BLE001
        return []
    for service, nodes in services:
        if service == name:
            return list(nodes)
    return []


class _ServiceTypes:
    """The type of a ROS service by asking its provider (the TCPROS probe that rosservice
    does), cached per service."""

    def __init__(self):
        self._cache = {}
        self._lock = threading.Lock()

    def get(self, resolved, refresh=False):
        with self._lock:
            hit = None if refresh else self._cache.get(resolved)
        if hit is not None:
            return hit
        import rosservice
        try:
            name = rosservice.get_service_type(resolved)
        except Exception as exc:    # noqa: BLE001 - rosservice raises several kinds
            raise ServiceCallError(f"service {resolved}: cannot get its type: {exc}") from None
        if not name:
            raise ServiceCallError(f"service {resolved} is not available (no node provides it)")
        stype = T.resolve_service(name)
        with self._lock:
            self._cache[resolved] = stype
        return stype

    def forget(self, resolved):
        with self._lock:
            self._cache.pop(resolved, None)


# -- one client ----------------------------------------------------------------------------------
class Session:
    def __init__(self, server, ws, number):
        self.server, self.ws = server, ws
        self.config = server.config
        self.allow = server.config.allow
        self.hub = server.hub
        addr = ws.remote_address or ("?", 0)
        self.name = f"rosbridge client {number} ({addr[0]}:{addr[1]})"
        self.account = server.memory.account(self.config.max_client_buffer_bytes, self.name)
        self.queue = SendQueue(self.config.send_queue_messages, self.config.send_queue_bytes, account=self.account)
        self.level = "error"
        self.subscriptions = {}     # client topic -> resolved
        self.advertised = {}        # client topic -> resolved
        self.provided = set()       # resolved service names
        self.pending = {}           # call_service id -> (Event, [response])
        self.calls = 0
        self._lock = threading.Lock()
        self._counter = 0
        self._closed = threading.Event()
        self.received = 0           # ops handled (bench / tests)
        self.refused = {}           # (right, name) -> when last reported

    # output
    def _put(self, obj, droppable=False):
        data = _dumps(obj).encode("utf-8") if not isinstance(obj, bytes) else obj
        try:
            self.queue.put((data,), droppable, timeout=0 if droppable else self.config.memory_wait)
        except QueueOverflow as exc:
            self.server.log.warn(f"{self.name}: output dropped: {exc}")

    def send_publish(self, client_topic, msg_text):
        data = ('{"op":"publish","topic":' + _dumps(client_topic) + ',"msg":' + msg_text + '}').encode("utf-8")
        self._put(data, droppable=True)

    def status(self, level, text, op_id=None):
        """A status op, when the client's level lets it through (default: errors)."""
        if LEVELS.index(level) < LEVELS.index(self.level):
            return
        msg = {"op": "status", "level": level, "msg": text}
        if op_id is not None:
            msg["id"] = op_id
        self._put(msg)

    def _writer(self):
        while True:
            parts = self.queue.get(timeout=None)
            if parts is None:
                return
            try:
                self.ws.send(parts[0], text=True)
            except Exception:   # noqa: BLE001 - the connection is gone
                self.queue.sent()
                self.queue.close()
                self.queue.clear()
                return
            self.queue.sent()

    # input
    def run(self):
        writer = threading.Thread(target=self._writer, daemon=True, name="rosbridge-writer")
        writer.start()
        try:
            for message in self.ws:
                if isinstance(message, bytes):
                    self.status("error", "binary frames are not supported (JSON text frames only)")
                    continue
                self._handle_text(message)
        except Exception as exc:    # noqa: BLE001 - a closed connection ends the loop
            if not self._closed.is_set():
                self.server.log.debug(f"{self.name}: {exc}")
        finally:
            self.close()
            writer.join(2.0)

    def _handle_text(self, text):
        size = len(text)
        op = None
        try:
            self.account.reserve(size, timeout=self.config.memory_wait)
        except BufferFull as exc:
            self.status("error", f"message of {size} bytes dropped: no buffer room: {exc}")
            return
        try:
            try:
                op = json.loads(text)
            except ValueError as exc:
                raise ProtocolError(f"not JSON: {exc}") from None
            if not isinstance(op, dict) or not isinstance(op.get("op"), str):
                raise ProtocolError("a message must be a JSON object with a string 'op'")
            self.received += 1
            self._dispatch(op)
        except _Repeated:
            pass
        except ProtocolError as exc:
            self.status("error", str(exc), op.get("id") if isinstance(op, dict) else None)
        except (rj.JsonMessageError, T.UnknownType, ValueError) as exc:
            self.status("error", f"{op.get('op')}: {exc}", op.get("id"))
        except Exception as exc:    # noqa: BLE001 - one bad op must not end the session
            self.server.log.error(f"{self.name}: {op.get('op')}: {type(exc).__name__}: {exc}")
            self.status("error", f"{op.get('op')}: {type(exc).__name__}: {exc}", op.get("id"))
        finally:
            self.account.release(size)

    def _resolve(self, op, key):
        name = op.get(key)
        if not isinstance(name, str) or not name.strip():
            raise ProtocolError(f"{op['op']}: '{key}' (a ROS name) is required")
        name = name.strip()
        if not rosgraph.names.is_legal_name(name):
            raise ProtocolError(f"{op['op']}: '{name}' is not a legal ROS name")
        return name, rospy.resolve_name(name)

    def _check(self, right, resolved, op):
        if not self.allow.allowed(right, resolved):
            now = time.monotonic()
            last = self.refused.get((right, resolved))
            if last is not None and now - last < REPEAT_S:
                raise _Repeated(op)         # e.g. a client publishing at 100 Hz where it may not
            self.refused[(right, resolved)] = now
            raise ProtocolError(f"{op}: {self.allow.refusal(right, resolved)}")

    def _dispatch(self, op):
        kind = op["op"]
        handler = getattr(self, "_op_" + kind, None)
        if handler is None:
            raise ProtocolError(f"unknown op '{kind}' (this bridge knows: advertise, unadvertise, publish, "
                                f"subscribe, unsubscribe, call_service, service_response, advertise_service, "
                                f"unadvertise_service, set_level, auth)")
        handler(op)

    # ops
    def _op_auth(self, op):
        pass        # the token is checked at the handshake (a WebSocket without it got 401)

    def _op_set_level(self, op):
        level = op.get("level")
        if level not in LEVELS:
            raise ProtocolError(f"set_level: level must be one of {', '.join(LEVELS)}")
        self.level = level

    def _op_subscribe(self, op):
        name, resolved = self._resolve(op, "topic")
        self._check("subscribe", resolved, f"subscribe {name}")
        type_name = op.get("type")
        if not type_name:
            type_name = self.server.topic_type(resolved)
            if not type_name:
                raise ProtocolError(f"subscribe {name}: give 'type' (no publisher of {resolved} is known yet)")
        cls = T.resolve_message(type_name).cls
        self.hub.subscribe(self, resolved, name, cls, op.get("id"), op.get("throttle_rate", 0))
        with self._lock:
            self.subscriptions[name] = resolved

    def _op_unsubscribe(self, op):
        name, resolved = self._resolve(op, "topic")
        self.hub.unsubscribe(self, resolved, name, op.get("id"))

    def _op_advertise(self, op):
        name, resolved = self._resolve(op, "topic")
        self._check("publish", resolved, f"advertise {name}")
        if not op.get("type"):
            raise ProtocolError(f"advertise {name}: 'type' is required")
        cls = T.resolve_message(op["type"]).cls
        self.hub.advertise(self, resolved, cls, op.get("latch", False), op.get("queue_size", 100), op.get("id"))
        with self._lock:
            self.advertised[name] = resolved

    def _op_unadvertise(self, op):
        name, resolved = self._resolve(op, "topic")
        self.hub.unadvertise(self, resolved, op.get("id"))

    def _op_publish(self, op):
        name, resolved = self._resolve(op, "topic")
        self._check("publish", resolved, f"publish {name}")
        pub = self.hub.publisher(self, resolved)
        if pub is None:
            type_name = self.server.topic_type(resolved)
            if not type_name:
                raise ProtocolError(f"publish {name}: advertise it first (its type is not known)")
            pub = self.hub.advertise(self, resolved, T.resolve_message(type_name).cls,
                                     op.get("latch", False), op.get("queue_size", 100), None)
            with self._lock:
                self.advertised[name] = resolved
        msg = rj.from_json(pub.cls, op.get("msg", {}))
        buff = io.BytesIO()
        try:
            msg.serialize(buff)
        except Exception as exc:    # noqa: BLE001 - genpy raises struct errors and others
            raise ProtocolError(f"publish {name}: the message does not serialise as {pub.cls._type}: {exc}")
        pub.pub.publish(msg)

    def _op_call_service(self, op):
        call_id = op.get("id")
        service = op.get("service")
        if call_id is None and isinstance(service, str) and "#" in service:
            service, call_id = service.split("#", 1)
            op = dict(op, service=service)
        try:
            name, resolved = self._resolve(op, "service")
        except ProtocolError as exc:
            self._service_failed(service, call_id, str(exc))
            return
        local = self.server.rosapi is not None and self.server.rosapi.handles(resolved)
        if not local and not self.allow.allowed("call", resolved):
            self._service_failed(name, call_id, self.allow.refusal("call", resolved))
            return
        with self._lock:
            if self.calls >= self.config.max_calls_per_client:
                busy = True
            else:
                busy = False
                self.calls += 1
        if busy:
            self._service_failed(name, call_id, f"more than {self.config.max_calls_per_client} calls in flight "
                                                f"(~max_calls_per_client)")
            return
        if self.server.submit(self._call, name, resolved, call_id, op.get("args")) is None:
            with self._lock:
                self.calls -= 1
            self._service_failed(name, call_id, "the bridge is shutting down")

    def _service_failed(self, service, call_id, text):
        msg = {"op": "service_response", "service": service, "values": text, "result": False}
        if call_id is not None:
            msg["id"] = call_id
        self._put(msg)

    def _call(self, name, resolved, call_id, args):
        held = 0
        try:
            if self.server.rosapi is not None and self.server.rosapi.handles(resolved):
                values = self.server.rosapi.call(self, resolved, args)
                msg = {"op": "service_response", "service": name, "values": values, "result": True}
                if call_id is not None:
                    msg["id"] = call_id
                self._put(msg)
                return
            stype = self.server.service_types.get(resolved)
            request = rj.args_in(stype.request, args)
            buff = io.BytesIO()
            request.serialize(buff)
            body = buff.getvalue()
            try:
                self.account.reserve(len(body), timeout=self.config.memory_wait)
                held = len(body)
            except BufferFull as exc:
                raise ServiceCallError(f"no buffer room for the request: {exc}") from None
            try:
                answer = self.server.caller.call(resolved, stype.md5sum, body, self.config.service_timeout)
            except ServiceCallError:
                self.server.service_types.forget(resolved)
                raise
            response = stype.response().deserialize(bytes(answer))
            values = rj.to_json(response)
            msg = {"op": "service_response", "service": name, "values": values, "result": True}
            if call_id is not None:
                msg["id"] = call_id
            self._put(msg)
        except (ServiceCallError, rj.JsonMessageError, T.UnknownType, RosapiError) as exc:
            self._service_failed(name, call_id, f"service {resolved}: {exc}" if resolved not in str(exc)
                                 else str(exc))
        except Exception as exc:    # noqa: BLE001 - always answer the call
            self._service_failed(name, call_id, f"service {resolved} failed: {type(exc).__name__}: {exc}")
        finally:
            self.account.release(held)
            with self._lock:
                self.calls -= 1

    def _op_advertise_service(self, op):
        name, resolved = self._resolve(op, "service")
        self._check("provide", resolved, f"advertise_service {name}")
        if not op.get("type"):
            raise ProtocolError(f"advertise_service {name}: 'type' is required")
        stype = T.resolve_service(op["type"])
        self.hub.provide(self, resolved, stype)
        with self._lock:
            self.provided.add(resolved)

    def _op_unadvertise_service(self, op):
        name, resolved = self._resolve(op, "service")
        self.hub.withdraw(self, resolved)
        with self._lock:
            self.provided.discard(resolved)

    def _op_service_response(self, op):
        call_id = op.get("id")
        with self._lock:
            waiter = self.pending.get(call_id)
        if waiter is None:
            raise ProtocolError(f"service_response: no call with id {call_id!r} is waiting")
        waiter[1].append(op)
        waiter[0].set()

    def serve_ros_call(self, resolved, stype, request):
        """A ROS node calls a service this client provides (rospy thread)."""
        with self._lock:
            self._counter += 1
            call_id = f"service_request:{resolved}:{self._counter}"
            event, answer = threading.Event(), []
            self.pending[call_id] = (event, answer)
        try:
            if self._closed.is_set():
                raise rospy.ServiceException(f"{self.name} has disconnected")
            self._put({"op": "call_service", "id": call_id, "service": resolved, "args": rj.to_json(request)})
            if not event.wait(self.config.client_service_timeout):
                raise rospy.ServiceException(f"{self.name} did not answer {resolved} within "
                                             f"{self.config.client_service_timeout:g} s")
            if not answer:          # woken by close(): the client went away while serving it
                raise rospy.ServiceException(f"{self.name} disconnected before answering {resolved}")
            op = answer[0]
            if op.get("result") is False:
                raise rospy.ServiceException(f"{self.name}: {op.get('values')}")
            try:
                return rj.from_json(stype.response, op.get("values") or {}, "values")
            except rj.JsonMessageError as exc:
                raise rospy.ServiceException(f"{self.name}: bad response: {exc}") from None
        finally:
            with self._lock:
                self.pending.pop(call_id, None)

    def close(self):
        if self._closed.is_set():
            return
        self._closed.set()
        try:
            self.hub.remove_session(self)
        except Exception as exc:    # noqa: BLE001 - the master may be gone at shutdown
            self.server.log.warn(f"{self.name}: cleanup failed: {exc}")
        with self._lock:
            for event, _ in self.pending.values():
                event.set()
        self.queue.close()
        self.queue.clear()
        self.account.close()
        self.server.session_closed(self)


# -- the server ----------------------------------------------------------------------------------
class _Log:
    debug = staticmethod(lambda text: rospy.logdebug("%s", text))
    info = staticmethod(lambda text: rospy.loginfo("%s", text))
    warn = staticmethod(lambda text: rospy.logwarn("%s", text))
    error = staticmethod(lambda text: rospy.logerr("%s", text))


def _headers(pairs):
    from websockets.datastructures import Headers
    h = Headers()
    for k, v in pairs.items():
        h[k] = v
    return h


def http_response(status, body=b"", content_type="text/plain; charset=utf-8", extra=None):
    from websockets.http11 import Response
    import http
    reason = http.HTTPStatus(status).phrase
    if isinstance(body, str):
        body = body.encode("utf-8")
    headers = {"Content-Type": content_type, "Content-Length": str(len(body)), "Cache-Control": "no-cache",
               "X-Content-Type-Options": "nosniff", "Connection": "close"}
    headers.update(extra or {})
    return Response(status, reason, _headers(headers), body)


class RosbridgeServer:
    """The WebSocket server. `http_handler(path, query, request) -> Response or None`
    serves plain HTTP GETs on the same port (the web twin); without one, plain HTTP gets
    a short text."""

    def __init__(self, config, log=None, http_handler=None):
        self.config = config
        self.log = log or _Log()
        for note in config.checked():
            self.log.warn(f"limits: {note}")
        self.memory = MemoryBudget(config.max_total_buffer_bytes)
        self.hub = Hub(self.log)
        self.caller = ServiceCaller(rospy.get_name(), rosgraph.get_master_uri())
        self.service_types = _ServiceTypes()
        self.rosapi = Rosapi(self, config.read_params) if config.rosapi else None
        self.http_handler = http_handler
        self.sessions = set()
        self._admitted = {}              # connection -> clock time: handshakes let in, not yet sessions
        self._lock = threading.Lock()
        self._count = 0
        self._server = None
        self._thread = None
        self._pool = concurrent.futures.ThreadPoolExecutor(config.workers, thread_name_prefix="rosbridge-call")
        self._topic_types = {}
        self._topic_types_at = 0.0
        self._refusals = {}
        self.address = None
        self.access = None

    # helpers
    def submit(self, fn, *args):
        try:
            return self._pool.submit(fn, *args)
        except RuntimeError:
            return None

    def topic_type(self, resolved):
        now = time.monotonic()
        if resolved not in self._topic_types or now - self._topic_types_at > 1.0:
            try:
                self._topic_types = dict(rosgraph.Master(rospy.get_name()).getTopicTypes())
                self._topic_types_at = now
            except Exception:   # noqa: BLE001
                pass
        return self._topic_types.get(resolved)

    # websockets hooks
    def _refusal_log(self, key, text):
        """A refused request, logged at most once per 5 s per key (bounded)."""
        now = time.monotonic()
        with self._lock:
            if len(self._refusals) > 256:
                self._refusals.clear()
            last = self._refusals.get(key)
            if last is not None and now - last < REPEAT_S:
                return
            self._refusals[key] = now
        self.log.warn(text)

    def _process_request(self, connection, request):
        upgrade = "websocket" in ",".join(request.headers.get_all("Upgrade")).lower()
        refused = self.access.check(request.path, request.headers, upgrade)
        if refused is not None:
            status, text = refused
            what = "WebSocket" if upgrade else f"HTTP {urllib.parse.urlsplit(request.path).path[:80]}"
            self._refusal_log((status, str(request.headers.get_all("Host"))[:200],
                               str(request.headers.get_all("Origin"))[:200], upgrade),
                              f"refused a {what} request ({status}): {text}")
            return http_response(status, text)
        if not upgrade:
            if self.http_handler is not None:
                try:
                    response = self.http_handler(request, True)
                except Exception as exc:    # noqa: BLE001 - never let a page request kill the server
                    self.log.error(f"http {request.path}: {exc}")
                    response = http_response(500, f"error: {exc}")
                if response is not None:
                    return response
                return http_response(404, "not found")
            return http_response(426, "this is a rosbridge v2 WebSocket endpoint: connect with roslibjs, "
                                      "roslibpy or ROS# (ws://host:port)", extra={"Upgrade": "websocket"})
        with self._lock:
            # a handshake let in holds its place until its session starts, so that clients
            # connecting at once never pass the limit (a handshake that never became a
            # session gives its place back after ADMIT_SECONDS)
            now = time.monotonic()
            self._admitted = {c: t for c, t in self._admitted.items() if now - t < ADMIT_SECONDS}
            full = len(self.sessions) + len(self._admitted) >= self.config.max_clients
            if not full:
                self._admitted[connection] = now
        if full:
            return http_response(503, f"the bridge serves at most {self.config.max_clients} clients")
        return None

    def _handler(self, ws):
        with self._lock:
            self._admitted.pop(ws, None)
            if len(self.sessions) >= self.config.max_clients:
                full = True
            else:
                full = False
                self._count += 1
        if full:
            ws.close(1013, f"at most {self.config.max_clients} clients")
            return
        session = Session(self, ws, self._count)
        with self._lock:
            self.sessions.add(session)
        self.log.info(f"{session.name} connected")
        session.run()

    def session_closed(self, session):
        with self._lock:
            self.sessions.discard(session)
        self.log.info(f"{session.name} disconnected")

    def clients(self):
        with self._lock:
            return list(self.sessions)

    def start(self):
        from websockets.sync.server import serve
        import logging
        quiet = logging.getLogger("lfd_bridge.websockets")
        quiet.setLevel(logging.CRITICAL)
        self._server = serve(self._handler, self.config.host, self.config.port,
                             process_request=self._process_request, compression=None,
                             max_size=self.config.max_frame_bytes, max_queue=2,
                             ping_interval=self.config.ping_interval or None, ping_timeout=20,
                             server_header="lfd_bridge rosbridge", logger=quiet)
        self.address = self._server.socket.getsockname()[:2]
        self.access = AccessPolicy(self.config.host, self.address[1], self.config.token,
                                   self.config.allowed_hosts, self.config.allowed_origins)
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True, name="rosbridge-accept")
        self._thread.start()
        return self

    def stop(self):
        if self._server is not None:
            self._server.shutdown()
        for s in self.clients():
            try:
                s.ws.close(1001, "bridge shutting down")
            except Exception:   # noqa: BLE001
                pass
        self.hub.close()
        self._pool.shutdown(wait=False, cancel_futures=True)
        self.caller.close()


def stats(server):
    """Numbers for tests and the bench: clients and buffered bytes."""
    s = server.memory.stats()
    s["sessions"] = len(server.clients())
    return s


"""rosapi's read-only services, answered inside the rosbridge endpoint for each client
with what that client may use (roslibjs's getTopics, getServices, getTopicType, Param.get
... call these). The wire types are rosapi's (rosapi/Topics, rosapi/GetParam ...: copies
in lfd_msgs with the same md5sum, tests/test_rosapi.py pins them).

What a client sees is cut to its rights: topics it may subscribe to or publish on,
services it may call (and these rosapi services), the nodes, publishers, subscribers and
providers of those names only, parameters that the endpoint's `read_params` patterns name
(by default robot_description and robot_description_semantic, at the root and in one
namespace; never a parameter called `token`). Nothing is written: /rosapi/set_param and
/rosapi/delete_param are refused. They are not registered with the ROS master (each
client's answer differs); a rosapi node of the master, if any, is not called.
"""
import json
import threading
import urllib.parse

import rosgraph
import rospy

from . import rosbridge_json as rj
from . import types as T
from .allowlist import _compile, with_namespaces

PREFIX = "/rosapi/"
# service -> its rosapi type (the copy is lfd_msgs/<type>)
SERVICES = {
    "topics": "Topics", "topics_for_type": "TopicsForType", "topics_and_raw_types": "TopicsAndRawTypes",
    "services": "Services", "services_for_type": "ServicesForType", "nodes": "Nodes",
    "node_details": "NodeDetails", "action_servers": "GetActionServers", "topic_type": "TopicType",
    "service_type": "ServiceType", "publishers": "Publishers", "subscribers": "Subscribers",
    "service_providers": "ServiceProviders", "service_node": "ServiceNode", "service_host": "ServiceHost",
    "message_details": "MessageDetails", "service_request_details": "ServiceRequestDetails",
    "service_response_details": "ServiceResponseDetails", "get_param": "GetParam", "has_param": "HasParam",
    "search_param": "SearchParam", "get_param_names": "GetParamNames", "get_time": "GetTime",
}
WRITES = ("set_param", "delete_param")
DEFAULT_READ_PARAMS = with_namespaces(("robot_description", "robot_description_semantic"))
ATOMICS = ("bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
           "float32", "float64", "string")
MAX_TYPEDEFS = 200


class RosapiError(Exception):
    """A refused or failed rosapi call; the text is the service_response's reason."""


def service_class(name):
    import lfd_msgs.srv as srv
    return getattr(srv, name)


class Rosapi:
    def __init__(self, server, read_params=None):
        self.server = server
        self.read_params = list(DEFAULT_READ_PARAMS if read_params is None else read_params)
        self._params = [_compile(p) for p in self.read_params]
        self._local = threading.local()

    @staticmethod
    def handles(resolved):
        return resolved.startswith(PREFIX) and (resolved[len(PREFIX):] in SERVICES or resolved[len(PREFIX):] in WRITES)

    # --- the graph, read once per call ---------------------------------------------------------
    def _graph(self):
        state = getattr(self._local, "graph", None)
        if state is not None:
            return state
        master = rosgraph.Master(rospy.get_name())
        try:
            pubs, subs, srvs = master.getSystemState()
            types = dict(master.getTopicTypes())
        except Exception as exc:    # noqa: BLE001 - the master's own errors
            raise RosapiError(f"the ROS master does not answer: {exc}") from None
        state = {"pubs": {t: list(n) for t, n in pubs}, "subs": {t: list(n) for t, n in subs},
                 "srvs": {s: list(n) for s, n in srvs}, "types": types}
        self._local.graph = state
        return state

    # --- what a session may use -----------------------------------------------------------------
    @staticmethod
    def _topic_ok(session, name):
        return session.allow.allowed("subscribe", name) or session.allow.allowed("publish", name)

    @staticmethod
    def _service_ok(session, name):
        return session.allow.allowed("call", name)

    def param_ok(self, name):
        segments = [s for s in name.split("/") if s]
        if any("token" in s.lower() for s in segments):
            return False
        return any(p.match(name) for p in self._params)

    def _topics(self, session):
        g = self._graph()
        live = set(g["pubs"]) | set(g["subs"])
        return sorted((t, g["types"].get(t, "")) for t in live if self._topic_ok(session, t))

    def _services(self, session):
        g = self._graph()
        names = [s for s in g["srvs"] if self._service_ok(session, s) and not s.startswith(PREFIX)]
        return sorted(names) + sorted(PREFIX + s for s in SERVICES)

    def _service_type(self, session, name):
        if name.startswith(PREFIX) and name[len(PREFIX):] in SERVICES:
            return "rosapi/" + SERVICES[name[len(PREFIX):]]
        if not self._service_ok(session, name) or name not in self._graph()["srvs"]:
            return ""
        try:
            return T.upstream_name(self.server.service_types.get(name).name)
        except Exception:   # noqa: BLE001 - a provider that does not answer the probe
            return ""

    def _filter_param(self, name, value):
        if isinstance(value, dict):
            out = {}
            for key, sub in value.items():
                full = name.rstrip("/") + "/" + key
                kept = self._filter_param(full, sub)
                if kept is not _HIDDEN:
                    out[key] = kept
            return out if out or self.param_ok(name) else _HIDDEN
        return value if self.param_ok(name) else _HIDDEN

    # --- the call ---------------------------------------------------------------------------------
    def call(self, session, resolved, args):
        """The response values (JSON, as rosbridge sends them) or RosapiError."""
        short = resolved[len(PREFIX):]
        if short in WRITES:
            raise RosapiError(f"service {resolved}: refused: this bridge's rosapi services are read-only "
                              f"(no set_param or delete_param)")
        cls = service_class(SERVICES[short])
        request = rj.args_in(cls._request_class, args)
        response = cls._response_class()
        self._local.graph = None
        try:
            getattr(self, "_srv_" + short)(session, request, response)
        finally:
            self._local.graph = None
        return rj.to_json(response)


_HIDDEN = object()


def _same_type(a, b):
    if a == b:
        return True
    try:
        return T.resolve_message(a).cls._md5sum == T.resolve_message(b).cls._md5sum
    except Exception:   # noqa: BLE001
        return False


def _typedefs(cls_or_name, out, seen):
    """rosapi TypeDefs of a message class and the message types in it, each once."""
    if isinstance(cls_or_name, str):
        if cls_or_name in ATOMICS:
            return
        if cls_or_name in ("time", "duration"):
            if cls_or_name not in seen:
                seen.add(cls_or_name)
                out.append({"type": cls_or_name, "fieldnames": ["secs", "nsecs"], "fieldtypes": ["int32", "int32"],
                            "fieldarraylen": [-1, -1], "examples": ["0", "0"], "constnames": [],
                            "constvalues": []})
            return
        cls = T.resolve_message(cls_or_name).cls
    else:
        cls = cls_or_name
    if cls._type in seen or len(out) >= MAX_TYPEDEFS:
        return
    seen.add(cls._type)
    inst = cls()
    d = {"type": cls._type, "fieldnames": [], "fieldtypes": [], "fieldarraylen": [], "examples": [],
         "constnames": [], "constvalues": []}
    out.append(d)
    nested = []
    for name, slot in zip(cls.__slots__, cls._slot_types):
        base, arraylen = slot, -1
        if slot.endswith("]"):
            base, _, n = slot[:-1].partition("[")
            arraylen = int(n) if n else 0
        if base == "Header":
            base = "std_msgs/Header"
        d["fieldnames"].append(name)
        d["fieldtypes"].append(base)
        d["fieldarraylen"].append(arraylen)
        value = getattr(inst, name)
        d["examples"].append("[]" if arraylen >= 0 else ("{}" if base not in ATOMICS else str(value)))
        if base not in ATOMICS:
            nested.append(base)
    for key in sorted(vars(cls)):
        value = vars(cls)[key]
        if key.startswith("_") or key in cls.__slots__ or callable(value) or isinstance(value, (property,
                                                                                               staticmethod,
                                                                                               classmethod)):
            continue
        if isinstance(value, (int, float, str, bool)):
            d["constnames"].append(key)
            d["constvalues"].append(str(value))
    for base in nested:
        _typedefs(base, out, seen)


def _handlers():
    """The per-service handlers, bound onto Rosapi (one place, in rosapi's service order)."""

    def topics(self, s, req, res):
        pairs = self._topics(s)
        res.topics = [t for t, _ in pairs]
        res.types = [ty for _, ty in pairs]

    def topics_for_type(self, s, req, res):
        res.topics = [t for t, ty in self._topics(s) if ty and _same_type(ty, req.type)]

    def topics_and_raw_types(self, s, req, res):
        pairs = self._topics(s)
        res.topics = [t for t, _ in pairs]
        res.types = [ty for _, ty in pairs]
        texts = []
        for _, ty in pairs:
            try:
                texts.append(T.resolve_message(ty).cls._full_text)
            except Exception:   # noqa: BLE001 - a type not installed here
                texts.append("")
        res.typedefs_full_text = texts

    def services(self, s, req, res):
        res.services = self._services(s)

    def services_for_type(self, s, req, res):
        want = req.type
        out = []
        for name in self._services(s):
            have = self._service_type(s, name)
            if have and (have == want or T.upstream_name(have) == T.upstream_name(want) or _same_srv(have, want)):
                out.append(name)
        res.services = out

    def nodes(self, s, req, res):
        g = self._graph()
        names = set()
        for key, ok in (("pubs", self._topic_ok), ("subs", self._topic_ok), ("srvs", self._service_ok)):
            for name, nodes in g[key].items():
                if ok(s, name):
                    names.update(nodes)
        res.nodes = sorted(names)

    def node_details(self, s, req, res):
        g = self._graph()
        node = req.node
        res.subscribing = sorted(t for t, n in g["subs"].items() if node in n and self._topic_ok(s, t))
        res.publishing = sorted(t for t, n in g["pubs"].items() if node in n and self._topic_ok(s, t))
        res.services = sorted(x for x, n in g["srvs"].items() if node in n and self._service_ok(s, x))

    def action_servers(self, s, req, res):
        g = self._graph()
        out = []
        for t in g["subs"]:
            if t.endswith("/goal"):
                base = t[:-len("/goal")]
                if all(base + suffix in g["pubs"] for suffix in ("/status", "/feedback", "/result")) and \
                        s.allow.allowed("publish", t):
                    out.append(base)
        res.action_servers = sorted(out)

    def topic_type(self, s, req, res):
        name = _resolve(req.topic)
        g = self._graph()
        live = name in g["pubs"] or name in g["subs"]
        res.type = g["types"].get(name, "") if live and self._topic_ok(s, name) else ""

    def service_type(self, s, req, res):
        res.type = self._service_type(s, _resolve(req.service))

    def publishers(self, s, req, res):
        name = _resolve(req.topic)
        res.publishers = sorted(self._graph()["pubs"].get(name, [])) if self._topic_ok(s, name) else []

    def subscribers(self, s, req, res):
        name = _resolve(req.topic)
        res.subscribers = sorted(self._graph()["subs"].get(name, [])) if self._topic_ok(s, name) else []

    def service_providers(self, s, req, res):
        name = _resolve(req.service)
        res.providers = sorted(self._graph()["srvs"].get(name, [])) if self._service_ok(s, name) else []

    def service_node(self, s, req, res):
        name = _resolve(req.service)
        nodes = self._graph()["srvs"].get(name, []) if self._service_ok(s, name) else []
        res.node = nodes[0] if nodes else ""

    def service_host(self, s, req, res):
        name = _resolve(req.service)
        res.host = ""
        if self._service_ok(s, name) and name in self._graph()["srvs"]:
            try:
                uri = rosgraph.Master(rospy.get_name()).lookupService(name)
                res.host = urllib.parse.urlsplit(uri.replace("rosrpc://", "http://", 1)).hostname or ""
            except Exception:   # noqa: BLE001 - gone in between
                res.host = ""

    def message_details(self, s, req, res):
        out = []
        try:
            _typedefs(req.type, out, set())
        except T.UnknownType as exc:
            raise RosapiError(f"message_details: {exc}") from None
        res.typedefs = [_typedef_msg(d) for d in out]

    def _srv_details(which):
        def details(self, s, req, res):
            try:
                stype = T.resolve_service(req.type)
            except T.UnknownType as exc:
                raise RosapiError(f"service_{which}_details: {exc}") from None
            out = []
            _typedefs(stype.request if which == "request" else stype.response, out, set())
            res.typedefs = [_typedef_msg(d) for d in out]
        return details

    def get_param(self, s, req, res):
        name = _resolve(req.name)
        default = None
        if req.default != "":
            try:
                default = json.loads(req.default)
            except ValueError:
                default = req.default
        try:
            value = rospy.get_param(name)
        except KeyError:
            value = _HIDDEN
        if value is not _HIDDEN:
            value = self._filter_param(name, value)
        if value is _HIDDEN:
            if not self.param_ok(name):
                raise RosapiError(f"get_param {name}: refused: no right to read it (readable parameters: "
                                  f"{', '.join(self.read_params)}; ~extra_read_params adds names)")
            value = default
        res.value = json.dumps(value)

    def has_param(self, s, req, res):
        name = _resolve(req.name)
        res.exists = self.param_ok(name) and rospy.has_param(name)

    def search_param(self, s, req, res):
        found = rospy.search_param(req.name) if req.name else None
        res.global_name = found if found and self.param_ok(found) else ""

    def get_param_names(self, s, req, res):
        res.names = sorted(n for n in rospy.get_param_names() if self.param_ok(n))

    def get_time(self, s, req, res):
        res.time = rospy.get_rostime()

    local = dict(locals())
    local["service_request_details"] = _srv_details("request")
    local["service_response_details"] = _srv_details("response")
    for short in SERVICES:
        setattr(Rosapi, "_srv_" + short, local[short])


def _same_srv(a, b):
    try:
        return T.resolve_service(a).md5sum == T.resolve_service(b).md5sum
    except Exception:   # noqa: BLE001
        return False


def _resolve(name):
    if not isinstance(name, str) or not name.strip():
        return ""
    return rospy.resolve_name(name.strip())


def _typedef_msg(d):
    from lfd_msgs.msg import TypeDef
    return TypeDef(**d)


_handlers()

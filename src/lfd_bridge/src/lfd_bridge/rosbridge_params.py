"""Node parameters of the rosbridge endpoints (rosbridge_websocket_node, web_twin_node):
the same rights parameters as tcp_bridge_node (~profile, ~subscribe ..., ~extra_...), the
listen address from the private ~host only, and the limits."""
import ipaddress
import re
import socket
import sys

import rospy

from .allowlist import PROFILES, RIGHTS, AllowList
from .rosbridge import RosbridgeConfig
from .web_access import AccessError, AccessPolicy

_PRIVATE_ARG = re.compile(r"_([A-Za-z][A-Za-z0-9_/]*):=(.*)\Z", re.S)


def _null_path(value, path=""):
    """Where a YAML value holds a null (the parameter server has none), else None."""
    if value is None:
        return path or "the value"
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            found = _null_path(v, f"{path}[{i}]")
            if found:
                return found
    if isinstance(value, dict):
        for k, v in value.items():
            found = _null_path(v, f"{path}.{k}" if path else str(k))
            if found:
                return found
    return None


def check_private_args(argv=None):
    """Before rospy.init_node: a `_name:=value` argument whose YAML holds a null would make
    rospy's parameter upload fail with a traceback (XML-RPC has no null). Say which
    argument and what to write instead; returns the error text (None when fine)."""
    import yaml
    for arg in (sys.argv if argv is None else argv)[1:]:
        m = _PRIVATE_ARG.match(arg)
        if not m:
            continue
        try:
            value = yaml.safe_load(m.group(2))
        except yaml.YAMLError as exc:
            return f"~{m.group(1)}: {m.group(2)!r} is not YAML: {exc}"
        where = _null_path(value)
        if where:
            hint = ""
            if m.group(1) == "allowed_origins":
                hint = (" (to allow pages whose Origin is the text \"null\", file:// pages and sandboxed "
                        "frames, write it quoted: _allowed_origins:='[\"null\"]'; any web site can make such "
                        "a page, so that is close to \"*\")")
            return (f"~{m.group(1)}:={m.group(2)}: {where} is YAML null (an empty value), which a ROS "
                    f"parameter cannot hold{hint}")
    return None


def exit_on_bad_args(argv=None):
    """check_private_args, and exit with status 2 and the reason on stderr."""
    problem = check_private_args(argv)
    if problem:
        sys.stderr.write(f"{(argv or sys.argv)[0].rsplit('/', 1)[-1]}: {problem}\n")
        raise SystemExit(2)


def param(name, default):
    return rospy.get_param("~" + name, default)


def as_list(value, name):
    if value is None:
        return None
    if isinstance(value, str):
        value = [v for v in value.replace(",", " ").replace("[", " ").replace("]", " ").split() if v]
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise SystemExit(f"~{name} must be a list of names or patterns, got {value!r}")
    return list(value)


def allow_list_from_params():
    profile = str(param("profile", "recorder"))
    if profile not in PROFILES:
        raise SystemExit(f"~profile {profile!r} is not a profile ({', '.join(sorted(PROFILES))})")
    lists = {r: as_list(param(r, None), r) for r in RIGHTS}
    extras = {r: as_list(param("extra_" + r, []), "extra_" + r) for r in RIGHTS}
    allow = AllowList.from_params(profile, lists, extras)
    for stop in allow.derived:
        rospy.loginfo("allow-list: %s granted with the motion rights of its namespace", stop)
    return allow


def listen_host():
    """Only the private ~host binds beyond loopback (global parameters such as /ROS_IP or
    rosbridge's ~address of other launch files are not read)."""
    return str(param("host", "127.0.0.1")).strip() or "127.0.0.1"


def is_loopback(host):
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        return all(ipaddress.ip_address(info[4][0]).is_loopback
                   for info in socket.getaddrinfo(host, None, proto=socket.IPPROTO_TCP))
    except (OSError, ValueError):
        return False


def access_lists():
    """~allowed_origins and ~allowed_hosts, checked (an entry that is not one exits with
    the reason); warns about origins that let any site in."""
    origins = as_list(param("allowed_origins", []), "allowed_origins") or []
    hosts = as_list(param("allowed_hosts", []), "allowed_hosts") or []
    try:
        AccessPolicy("127.0.0.1", 1, allowed_hosts=hosts, allowed_origins=origins)
    except AccessError as exc:
        raise SystemExit(str(exc)) from None
    if "*" in origins:
        rospy.logwarn("~allowed_origins has \"*\": a page of any web site this machine's browsers open may "
                      "connect (with the token, if one is set)")
    if "null" in origins:
        rospy.logwarn("~allowed_origins has \"null\": file:// pages and sandboxed frames of any web site "
                      "send that origin")
    return origins, hosts


def read_params():
    """~read_params (replaces the default list) and ~extra_read_params: the parameters that
    rosapi's get_param ... may read."""
    from .rosapi import DEFAULT_READ_PARAMS
    base = as_list(param("read_params", None), "read_params")
    extra = as_list(param("extra_read_params", []), "extra_read_params") or []
    names = list(DEFAULT_READ_PARAMS if base is None else base)
    return names + [p for p in extra if p not in names]


def config_from_params(default_port):
    d = RosbridgeConfig()
    origins, hosts = access_lists()
    return RosbridgeConfig(
        host=listen_host(),
        port=int(param("port", default_port)),
        token=str(param("token", "")),
        allow=allow_list_from_params(),
        allowed_origins=origins,
        allowed_hosts=hosts,
        rosapi=bool(param("rosapi", True)),
        read_params=read_params(),
        max_frame_bytes=int(param("max_frame_bytes", d.max_frame_bytes)),
        max_client_buffer_bytes=int(param("max_client_buffer_bytes", d.max_client_buffer_bytes)),
        max_total_buffer_bytes=int(param("max_total_buffer_bytes", d.max_total_buffer_bytes)),
        memory_wait=float(param("memory_wait", d.memory_wait)),
        send_queue_messages=int(param("send_queue_messages", d.send_queue_messages)),
        send_queue_bytes=int(param("send_queue_bytes", d.send_queue_bytes)),
        service_timeout=float(param("service_timeout", d.service_timeout)),
        client_service_timeout=float(param("client_service_timeout", d.client_service_timeout)),
        max_clients=int(param("max_clients", d.max_clients)),
        max_calls_per_client=int(param("max_calls_per_client", d.max_calls_per_client)),
        auth_timeout=float(param("auth_timeout", d.auth_timeout)),
        ping_interval=float(param("ping_interval", d.ping_interval)),
    )


def announce(server, config, what, url=None):
    """Log where the server listens and warn when it is reachable beyond loopback without
    a token."""
    host, port = server.address
    if not is_loopback(config.host):
        if config.token:
            rospy.loginfo("%s listening on %s:%s beyond loopback; clients must give the ~token", what, host, port)
        else:
            rospy.logwarn("%s listening on %s:%s beyond loopback with no ~token: every host that reaches this "
                          "port has the rights of profile '%s'", what, host, port, config.allow.profile)
    rospy.loginfo("%s ready: %s:%s, profile '%s' (patterns: %s); frames up to %d bytes, buffers per client %d, "
                  "total %d, at most %d clients%s", what, host, port, config.allow.profile, config.allow.summary(),
                  config.max_frame_bytes, config.max_client_buffer_bytes, config.max_total_buffer_bytes,
                  config.max_clients, f"; {url}" if url else "")

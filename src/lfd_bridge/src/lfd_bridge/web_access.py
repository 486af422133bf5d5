"""Who may reach a rosbridge endpoint / web twin over HTTP and WebSocket: the Host header
(DNS rebinding), the Origin of browser pages, the token. Pure functions and one policy
object, no ROS (tests fuzz them).

- Host: every request (the page, /config.json, every file, the WebSocket) must name one
  of the names the server serves, with the port it listens on: 127.0.0.1, localhost, [::1]
  and loopback addresses; the listen address; with a wildcard listen address also the
  machine's host name, its fully qualified name and any IP address; plus the entries of
  `allowed_hosts` ("name" = on the bound port, "name:port" = exactly that, for a proxy).
  Anything else is refused with 403: a page of a DNS name that an attacker points at
  127.0.0.1 (DNS rebinding) names its own host in Host and is refused.
- Origin: a request that carries one (browsers send it on every WebSocket) must come from
  the server's own origin, `http://` (or `https://` through a proxy) followed by exactly
  the Host the request was sent to (which passed the Host check), or be listed in
  `allowed_origins` (scheme, host and port compared exactly; "*" = any origin). No prefix
  matching: `http://127.0.0.1.evil.example` and `http://127.0.0.1:<another port>` are not
  the server's origin. Requests without Origin (roslibpy, roslibjs in node.js, curl) are
  not browser pages and are not affected.
- Token (when set): `?token=` in the URL or `Authorization: Bearer`; the page's cookie
  counts only together with the server's own Origin (browsers send the cookie of
  127.0.0.1 to every port of it, so a page on another local port gets it too), or, for a
  plain HTTP GET, without any Origin (a page's own navigations and same-origin loads carry
  none; other pages cannot read the answer). A WebSocket without the right token is
  refused at the handshake with 401.
"""
import hmac
import ipaddress
import re
import socket
import urllib.parse

TOKEN_COOKIE = "lfd_token"
_NAME = re.compile(r"[a-z0-9]([a-z0-9-]*[a-z0-9])?(\.[a-z0-9]([a-z0-9-]*[a-z0-9])?)*\Z")
DEFAULT_PORTS = {"http": 80, "https": 443, "ws": 80, "wss": 443}


class AccessError(ValueError):
    """A malformed ~allowed_hosts / ~allowed_origins entry (the text names it)."""


def _host_name(text):
    """A lowercased host: an IP literal (v6 without brackets) or a DNS name; None if neither."""
    text = text.lower()
    if text.startswith("[") and text.endswith("]"):
        try:
            return str(ipaddress.IPv6Address(text[1:-1]))
        except ValueError:
            return None
    if text.endswith("."):
        text = text[:-1]
    try:
        return str(ipaddress.IPv4Address(text))
    except ValueError:
        pass
    return text if len(text) <= 253 and _NAME.match(text) else None


def parse_host(value, default_port=None):
    """`host[:port]` of a Host header (or an ~allowed_hosts entry) -> (host, port or
    default_port); None when it is not one."""
    if not isinstance(value, str) or not value or len(value) > 300 or any(c in value for c in " \t\r\n/@?#\\"):
        return None
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        host, rest = value[:end + 1], value[end + 1:]
    else:
        host, _, port_text = value.partition(":")
        rest = ":" + port_text if _ else ""
        if ":" in port_text:
            return None
    port = default_port
    if rest:
        if not rest.startswith(":") or not rest[1:].isdigit() or len(rest) > 6:
            return None
        port = int(rest[1:])
        if not 0 < port < 65536:
            return None
    name = _host_name(host)
    return None if name is None else (name, port)


def normalize_origin(value):
    """`scheme://host[:port]` -> (scheme, host, port) with the scheme's default port filled
    in; the string "null" -> "null"; None when it is neither."""
    if value == "null":
        return "null"
    if not isinstance(value, str) or len(value) > 300 or any(c in value for c in " \t\r\n"):
        return None
    scheme, sep, rest = value.partition("://")
    scheme = scheme.lower()
    if not sep or scheme not in DEFAULT_PORTS or not rest or any(c in rest for c in "/?#@"):
        return None
    parsed = parse_host(rest, DEFAULT_PORTS[scheme])
    return None if parsed is None else (scheme, parsed[0], parsed[1])


def _is_ip(name):
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


def _is_loopback_ip(name):
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def single(headers, name):
    """The one value of a header; None when absent; ValueError when it is repeated."""
    get_all = getattr(headers, "get_all", None)
    values = get_all(name) if get_all else ([headers[name]] if name in headers else [])
    if len(values) > 1:
        raise ValueError(f"{len(values)} {name} headers")
    return values[0] if values else None


class AccessPolicy:
    def __init__(self, listen_host, port, token="", allowed_hosts=(), allowed_origins=()):
        self.port = int(port)
        self.token = token or ""
        listen = _host_name(listen_host.strip("[]") if ":" in listen_host else listen_host) or listen_host
        self.wildcard = listen in ("0.0.0.0", "::")
        names = {"localhost", "127.0.0.1", "::1"}
        if not self.wildcard:
            names.add(listen)
        else:
            for name in (socket.gethostname(), socket.getfqdn()):
                parsed = _host_name(name or "")
                if parsed:
                    names.add(parsed)
        self.listen = listen
        self.names = names
        self.extra_hosts = set()            # (name, port)
        for entry in allowed_hosts:
            parsed = parse_host(entry, self.port) if isinstance(entry, str) else None
            if parsed is None:
                raise AccessError(f"~allowed_hosts: {entry!r} is not a host name or address with an optional "
                                  f":port (e.g. twin.lab.example or twin.lab.example:443)")
            self.extra_hosts.add(parsed)
        self.any_origin = False
        self.origins = set()
        for entry in allowed_origins:
            if entry == "*":
                self.any_origin = True
                continue
            parsed = normalize_origin(entry) if isinstance(entry, str) else None
            if parsed is None:
                raise AccessError(f"~allowed_origins: {entry!r} is not an origin: write scheme://host[:port] "
                                  f"without a path (e.g. http://localhost:3000), or \"*\" for any page")
            self.origins.add(parsed)

    # --- the checks ----------------------------------------------------------------------------
    def served_hosts(self):
        """The Host values accepted, for messages and the docs."""
        shown = sorted(f"[{n}]" if ":" in n else n for n in self.names)
        out = [f"{n}:{self.port}" for n in shown]
        out += sorted(f"{n}:{p}" for n, p in self.extra_hosts)
        if self.wildcard:
            out.append(f"any IP address:{self.port}")
        return out

    def host_ok(self, value):
        parsed = parse_host(value or "", 80)
        if parsed is None:
            return False
        if parsed in self.extra_hosts:
            return True
        name, port = parsed
        if port != self.port:
            return False
        if name in self.names or _is_loopback_ip(name):
            return True
        return self.wildcard and _is_ip(name)

    def own_origin(self, origin, host):
        """Origin is exactly http(s)://<the request's Host> (Host already checked)."""
        if not isinstance(origin, str) or not isinstance(host, str):
            return False
        scheme, sep, rest = origin.partition("://")
        return bool(sep) and scheme.lower() in ("http", "https") and rest.lower() == host.lower() \
            and self.host_ok(host)

    def origin_ok(self, origin, host):
        if origin is None:
            return True
        if self.own_origin(origin, host) or self.any_origin:
            return True
        parsed = normalize_origin(origin)
        return parsed is not None and parsed in self.origins

    def token_in(self, path, headers, cookie_counts):
        """The token given in the query, a Bearer header or (when cookie_counts) the cookie."""
        if not self.token:
            return True
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query)
        given = list(query.get("token", []))
        auth = single(headers, "Authorization") or ""
        if auth.lower().startswith("bearer "):
            given.append(auth[7:].strip())
        if cookie_counts:
            for part in (headers.get("Cookie", "") or "").split(";"):
                key, _, value = part.strip().partition("=")
                if key == TOKEN_COOKIE:
                    given.append(urllib.parse.unquote(value))
        secret = self.token.encode()
        return any(hmac.compare_digest(g.encode("utf-8", "replace"), secret) for g in given)

    def check(self, path, headers, websocket):
        """None when the request may go on, else (status, text)."""
        try:
            host, origin = single(headers, "Host"), single(headers, "Origin")
            single(headers, "Authorization")
        except ValueError as exc:
            return 400, f"bad request: {exc}"
        if not host or not self.host_ok(host):
            return 403, (f"host {host!r} is not served here: this server answers to "
                         f"{', '.join(self.served_hosts())} (~allowed_hosts adds names)")
        if not self.origin_ok(origin, host):
            return 403, (f"origin {origin!r} is not allowed: pages may connect only from this server's own "
                         f"origin (http://{host}) or from an origin in ~allowed_origins")
        own = origin is not None and self.own_origin(origin, host)
        cookie_counts = own or (origin is None and not websocket)
        if not self.token_in(path, headers, cookie_counts):
            if websocket:
                return 401, ("this endpoint needs its token: add ?token=... to the URL (or send "
                             "Authorization: Bearer ...); the twin's cookie counts only from its own page")
            return 401, ("this web twin needs its token: open the URL the node printed (it ends in ?token=...)")
        return None

"""A ROS 1 service client over TCPROS that carries serialized bodies as they are and never
blocks longer than a deadline (rospy's ServiceProxy has no call timeout).

Per call: look the service up at the master (cached; looked up again after a connection
failure), take an idle persistent connection to it or open one (handshake header with
callerid, service, md5sum, persistent=1), send the 4-byte length and the request body,
read the ok byte, the 4-byte length and the response body (or, ok = 0, the server's
error text). A pooled connection that turns out closed before any byte of the answer
arrived is replaced once (the server cannot have run the request on a closed socket).
"""
import socket
import struct
import threading
import time
import xmlrpc.client
from urllib.parse import urlparse

_U32 = struct.Struct("<I")
MAX_RESPONSE = 1 << 30


class ServiceCallError(Exception):
    """The call failed; the text says why (for the client's __error)."""


class ServiceUnavailable(ServiceCallError):
    pass


class ServiceTimeout(ServiceCallError):
    pass


class _Stale(Exception):
    """A reused connection was closed by the server before answering."""


class _Refused(ServiceCallError):
    """The node at the looked-up URI refused the handshake (e.g. it no longer provides
    the service, or the md5sums differ)."""


def encode_header(fields):
    body = b"".join(_U32.pack(len(f)) + f for f in
                    (f"{k}={v}".encode("utf-8") for k, v in sorted(fields.items())))
    return _U32.pack(len(body)) + body


def decode_header(body):
    fields, i = {}, 0
    while i < len(body):
        if i + 4 > len(body):
            raise ServiceCallError("malformed TCPROS header from the service")
        (n,) = _U32.unpack_from(body, i)
        i += 4
        field = bytes(body[i:i + n]).decode("utf-8", "replace")
        i += n
        key, _, value = field.partition("=")
        fields[key] = value
    return fields


class _Connection:
    def __init__(self, sock, uri):
        self.sock, self.uri = sock, uri
        self.used = 0

    def close(self):
        try:
            self.sock.close()
        except OSError:
            pass


def _recv_exact(sock, n, deadline, what):
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise socket.timeout(what)
        sock.settimeout(min(remaining, 3600.0))
        k = sock.recv_into(view[got:], min(n - got, 1 << 20))
        if k == 0:
            raise ConnectionError(f"service closed the connection while sending {what} "
                                  f"({got} of {n} bytes)" if got else "")
        got += k
    return buf


class ServiceCaller:
    """Thread-safe; one instance serves all clients of a bridge."""

    def __init__(self, caller_id, master_uri, max_idle_per_service=4):
        self.caller_id = caller_id
        self.master_uri = master_uri
        self.max_idle = max_idle_per_service
        self._lock = threading.Lock()
        self._uris = {}             # service -> rosrpc URI
        self._idle = {}             # (service, md5) -> [connection]
        self.calls = 0

    # -- master ------------------------------------------------------------------------
    def lookup(self, service, refresh=False):
        with self._lock:
            uri = None if refresh else self._uris.get(service)
        if uri:
            return uri
        try:
            code, msg, uri = xmlrpc.client.ServerProxy(self.master_uri).lookupService(self.caller_id, service)
        except (OSError, xmlrpc.client.Error) as exc:
            raise ServiceUnavailable(f"the ROS master at {self.master_uri} is unreachable: {exc}") from None
        if code != 1 or not uri:
            with self._lock:
                self._uris.pop(service, None)
            raise ServiceUnavailable(f"service {service} is not available (no node provides it)")
        with self._lock:
            self._uris[service] = uri
        return uri

    def forget(self, service):
        with self._lock:
            self._uris.pop(service, None)
            for key in [k for k in self._idle if k[0] == service]:
                for c in self._idle.pop(key):
                    c.close()

    def close(self):
        with self._lock:
            for conns in self._idle.values():
                for c in conns:
                    c.close()
            self._idle.clear()

    # -- connections ---------------------------------------------------------------------
    def _take_idle(self, key):
        with self._lock:
            conns = self._idle.get(key)
            return conns.pop() if conns else None

    def _give_back(self, key, conn):
        with self._lock:
            conns = self._idle.setdefault(key, [])
            if len(conns) < self.max_idle and self._uris.get(key[0]) == conn.uri:
                conns.append(conn)
                return
        conn.close()

    def _connect(self, service, md5sum, uri, deadline):
        parsed = urlparse(uri)
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise socket.timeout("connect")
        try:
            sock = socket.create_connection((parsed.hostname, parsed.port), timeout=remaining)
        except socket.timeout:
            raise
        except OSError as exc:
            raise ConnectionRefusedError(f"cannot connect to {uri}: {exc}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            sock.sendall(encode_header({"callerid": self.caller_id, "service": service,
                                        "md5sum": md5sum, "persistent": "1"}))
            (n,) = _U32.unpack(_recv_exact(sock, 4, deadline, "its header"))
            if n > 1 << 20:
                raise ServiceCallError(f"service {service} sent a header of {n} bytes")
            header = decode_header(_recv_exact(sock, n, deadline, "its header"))
        except BaseException:
            sock.close()
            raise
        if "error" in header:
            sock.close()
            raise _Refused(f"service {service} refused the call: {header['error']}")
        return _Connection(sock, uri)

    def _exchange(self, conn, request, deadline, reused):
        sock = conn.sock
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise socket.timeout("send")
        sock.settimeout(remaining)
        try:
            if len(request) < 65536:
                sock.sendall(_U32.pack(len(request)) + bytes(request))
            else:
                sock.sendall(_U32.pack(len(request)))
                sock.sendall(request)
            ok = _recv_exact(sock, 1, deadline, "the answer")
        except (ConnectionError, BrokenPipeError) as exc:
            if reused:
                raise _Stale() from exc
            raise
        (n,) = _U32.unpack(_recv_exact(sock, 4, deadline, "the answer"))
        if n > MAX_RESPONSE:
            raise ServiceCallError(f"response of {n} bytes is too large")
        body = _recv_exact(sock, n, deadline, "the answer") if n else bytearray()
        conn.used += 1
        return ok[0], body

    def call(self, service, md5sum, request, timeout):
        """Response body (bytes-like) of one call; raises ServiceCallError (or one of its
        subclasses) with a reason."""
        deadline = time.monotonic() + timeout
        key = (service, md5sum)
        self.calls += 1
        for attempt in range(3):
            conn = self._take_idle(key)
            reused = conn is not None
            try:
                if conn is None:
                    uri = self.lookup(service, refresh=attempt > 0)
                    try:
                        conn = self._connect(service, md5sum, uri, deadline)
                    except (ConnectionRefusedError, _Refused) as exc:
                        self.forget(service)
                        if attempt == 0:
                            continue        # the provider may have moved: look it up again
                        if isinstance(exc, _Refused):
                            raise ServiceCallError(str(exc)) from None
                        raise ServiceUnavailable(f"service {service}: {exc}") from None
                ok, body = self._exchange(conn, request, deadline, reused)
            except _Stale:
                conn.close()
                self.forget(service)    # its siblings in the pool are closed as well
                continue
            except socket.timeout:
                if conn is not None:
                    conn.close()
                raise ServiceTimeout(f"service {service} did not answer within {timeout:g} s") from None
            except ServiceCallError:
                if conn is not None:
                    conn.close()
                raise
            except (OSError, struct.error) as exc:
                if conn is not None:
                    conn.close()
                text = str(exc) or "the service closed the connection without answering"
                raise ServiceCallError(f"service {service}: {text}") from None
            if ok != 1:
                # the connection stays usable after an error reply
                self._give_back(key, conn)
                text = bytes(body).decode("utf-8", "replace")
                raise ServiceCallError(f"service {service} failed: {text}")
            self._give_back(key, conn)
            return body
        raise ServiceUnavailable(f"service {service}: connections keep closing before an answer")

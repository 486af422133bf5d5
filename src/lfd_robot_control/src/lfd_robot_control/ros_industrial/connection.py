"""One simple_message TCP connection: sending whole frames (thread-safe), receiving with a
timeout, dropping (and logging) frames whose header breaks the protocol, and telling a
clean close from a truncated frame or a corrupt stream."""
import logging
import select
import socket
import threading

from . import message as sm

log = logging.getLogger("lfd_robot_control.ros_industrial.connection")


class ConnectionClosed(ConnectionError):
    """The peer closed the connection (or the stream was corrupt and we reset it)."""


class Connection:
    def __init__(self, sock, codec, name="simple_message", logger=None):
        self.sock = sock
        self.codec = codec
        self.name = name
        self.log = logger or log
        self.reader = sm.FrameReader(codec)
        self._send_lock = threading.Lock()
        self.closed = False
        self.dropped = 0            # frames dropped for a bad header
        sock.setblocking(True)
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass

    def fileno(self):
        return self.sock.fileno()

    def send(self, data):
        with self._send_lock:
            if self.closed:
                raise ConnectionClosed(f"{self.name}: connection closed")
            try:
                self.sock.sendall(data)
            except OSError as exc:
                raise ConnectionClosed(f"{self.name}: send failed: {exc}") from exc

    def poll(self, timeout, wake=None):
        """Frames that arrive within `timeout` s (possibly none). `wake` is an optional
        readable object (e.g. one end of a socketpair) that ends the wait early; its data
        is left for the caller. Raises ConnectionClosed on EOF or a corrupt stream."""
        waiting = [self.sock] if wake is None else [self.sock, wake]
        try:
            readable, _, _ = select.select(waiting, [], [], max(0.0, timeout))
        except (OSError, ValueError) as exc:
            raise ConnectionClosed(f"{self.name}: {exc}") from exc
        if self.sock not in readable:
            return []
        try:
            data = self.sock.recv(65536)
        except OSError as exc:
            raise ConnectionClosed(f"{self.name}: receive failed: {exc}") from exc
        if not data:
            if self.reader.pending:
                self.log.warning("%s: connection closed inside a frame (%d bytes of a truncated "
                                 "frame dropped)", self.name, self.reader.pending)
            raise ConnectionClosed(f"{self.name}: closed by the peer")
        try:
            frames = self.reader.feed(data)
        except sm.FrameError as exc:
            self.log.error("%s: %s; resetting the connection", self.name, exc)
            self.close()
            raise ConnectionClosed(f"{self.name}: corrupt stream") from exc
        good = []
        for f in frames:
            problem = f.problem()
            if problem:
                self.dropped += 1
                self.log.warning("%s: dropped a malformed frame (%s)", self.name, problem)
                continue
            good.append(f)
        return good

    def close(self):
        with self._send_lock:
            if self.closed:
                return
            self.closed = True
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


def listen(host, port):
    """A listening socket with SO_REUSEADDR (a restarted controller gets its port back)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind((host, port))
    s.listen(4)
    return s

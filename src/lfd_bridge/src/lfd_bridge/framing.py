"""Frames of the ROS-TCP-Connector 0.7 wire protocol (both directions):

    uint32 LE  destination length
    bytes      destination (UTF-8, no terminator)
    uint32 LE  payload length
    bytes      payload

An empty destination with an empty payload is a keepalive (8 zero bytes). The reader
enforces limits the protocol itself lacks: a destination longer than `max_dest` or a
payload longer than `max_payload` raises FrameTooLarge before anything is allocated.
"""
import socket
import struct

LENGTH = struct.Struct("<I")
KEEPALIVE = b"\x00" * 8
DEFAULT_MAX_PAYLOAD = 64 * 1024 * 1024     # bytes; the 10 MB meshes of the use case fit
DEFAULT_MAX_DEST = 1024                    # bytes; ROS names are far shorter
_CHUNK = 1 << 20                           # largest single recv


class FrameError(Exception):
    """The byte stream cannot be read as frames; the connection must close."""


class ConnectionClosed(FrameError):
    """The peer closed the connection; `mid_frame` tells whether it did so inside a frame."""

    def __init__(self, mid_frame=False, got=0, wanted=0):
        self.mid_frame = mid_frame
        text = (f"connection closed inside a frame ({got} of {wanted} bytes of a part received)"
                if mid_frame else "connection closed")
        super().__init__(text)


class FrameTooLarge(FrameError):
    """A length prefix is above the configured maximum."""

    def __init__(self, what, length, limit):
        self.what, self.length, self.limit = what, length, limit
        super().__init__(f"{what} length {length} exceeds the limit of {limit} bytes")


class BadDestination(FrameError):
    """The destination is not UTF-8 text."""


def frame_header(dest, payload_length):
    """Everything of a frame but its payload (for scatter-gather sends)."""
    d = dest.encode("utf-8") if isinstance(dest, str) else bytes(dest)
    return LENGTH.pack(len(d)) + d + LENGTH.pack(payload_length)


def encode_frame(dest, payload=b""):
    return frame_header(dest, len(payload)) + bytes(payload)


class FrameReader:
    """Reads whole frames from a socket.

    The socket may have a timeout: on each expiry `on_idle()` is called (it may raise to
    stop reading) and reading resumes where it was, also inside a frame."""

    def __init__(self, sock, max_payload=DEFAULT_MAX_PAYLOAD, max_dest=DEFAULT_MAX_DEST, on_idle=None):
        self.sock = sock
        self.max_payload = max_payload
        self.max_dest = max_dest
        self.on_idle = on_idle or (lambda: None)
        self.frames = 0
        self.bytes = 0

    def _read_exact(self, n, first_part):
        buf = bytearray(n)
        view = memoryview(buf)
        got = 0
        while got < n:
            try:
                k = self.sock.recv_into(view[got:], min(n - got, _CHUNK))
            except socket.timeout:
                self.on_idle()
                continue
            except InterruptedError:
                continue
            if k == 0:
                raise ConnectionClosed(mid_frame=not (first_part and got == 0), got=got, wanted=n)
            got += k
        self.bytes += n
        return buf

    def read_frame(self):
        """(destination str, payload bytearray). Raises ConnectionClosed, FrameTooLarge,
        BadDestination."""
        (dest_len,) = LENGTH.unpack(self._read_exact(4, True))
        if dest_len > self.max_dest:
            raise FrameTooLarge("destination", dest_len, self.max_dest)
        raw_dest = self._read_exact(dest_len, False) if dest_len else b""
        (payload_len,) = LENGTH.unpack(self._read_exact(4, False))
        if payload_len > self.max_payload:
            raise FrameTooLarge("payload", payload_len, self.max_payload)
        payload = self._read_exact(payload_len, False) if payload_len else bytearray()
        try:
            # ROS2-mode connectors terminate strings with NUL; tolerate it
            dest = bytes(raw_dest).rstrip(b"\x00").decode("utf-8")
        except UnicodeDecodeError as exc:
            raise BadDestination(f"destination is not UTF-8 text: {bytes(raw_dest[:32])!r}") from exc
        self.frames += 1
        return dest, payload

"""The ROS-Industrial simple_message wire format (industrial_core 0.7.x): framing, the
standard message types and their payloads, with the byte order and the float width as
settings of a `Codec` (one per connection).

A frame is `int32 length` (header + payload bytes, not counting itself), `int32 msg_type`,
`int32 comm_type`, `int32 reply_code`, then the payload. Joint arrays always have 10 slots.
"""
import math
import struct
from dataclasses import dataclass, field

# message types (StandardMsgTypes)
INVALID = 0
PING = 1
GET_VERSION = 2
JOINT_POSITION = 10
JOINT_TRAJ_PT = 11
JOINT_TRAJ = 12
STATUS = 13
JOINT_TRAJ_PT_FULL = 14
JOINT_FEEDBACK = 15

MSG_NAMES = {PING: "PING", GET_VERSION: "GET_VERSION", JOINT_POSITION: "JOINT_POSITION",
             JOINT_TRAJ_PT: "JOINT_TRAJ_PT", JOINT_TRAJ: "JOINT_TRAJ", STATUS: "STATUS",
             JOINT_TRAJ_PT_FULL: "JOINT_TRAJ_PT_FULL", JOINT_FEEDBACK: "JOINT_FEEDBACK"}

# communication types
TOPIC = 1
SERVICE_REQUEST = 2
SERVICE_REPLY = 3
COMM_TYPES = (TOPIC, SERVICE_REQUEST, SERVICE_REPLY)

# reply codes
REPLY_INVALID = 0
SUCCESS = 1
FAILURE = 2

# special sequence numbers of JOINT_TRAJ_PT / JOINT_TRAJ_PT_FULL
START_TRAJECTORY_DOWNLOAD = -1
START_TRAJECTORY_STREAMING = -2
END_TRAJECTORY = -3
STOP_TRAJECTORY = -4
# ... and the different ones of JOINT_POSITION
JOINT_POSITION_END_TRAJECTORY = -1
JOINT_POSITION_STOP_TRAJECTORY = -2

# valid_fields bits of JOINT_TRAJ_PT_FULL and JOINT_FEEDBACK
VALID_TIME = 0x01
VALID_POSITION = 0x02
VALID_VELOCITY = 0x04
VALID_ACCELERATION = 0x08

# TriState / RobotMode values as carried in STATUS
TRI_UNKNOWN, TRI_FALSE, TRI_TRUE = -1, 0, 1
MODE_UNKNOWN, MODE_MANUAL, MODE_AUTO = -1, 1, 2

MAX_JOINTS = 10
HEADER_BYTES = 12            # msg_type, comm_type, reply_code (what `length` counts besides the payload)
PREFIX_BYTES = 4             # the length field itself
MAX_FRAME_LENGTH = 4096      # larger `length` values are treated as a corrupt stream


class SimpleMessageError(ValueError):
    """A frame or payload that does not follow the protocol."""


class FrameError(SimpleMessageError):
    """The stream itself is corrupt (impossible length): the connection must be reset."""


@dataclass
class Frame:
    msg_type: int
    comm_type: int = TOPIC
    reply_code: int = REPLY_INVALID
    payload: bytes = b""

    def problem(self):
        """Why the header is invalid (None when it is valid), per the library's rules."""
        if self.msg_type == INVALID:
            return "msg_type 0 (INVALID)"
        if self.comm_type not in COMM_TYPES:
            return f"comm_type {self.comm_type} is not TOPIC/SERVICE_REQUEST/SERVICE_REPLY"
        if self.comm_type == SERVICE_REPLY and self.reply_code not in (SUCCESS, FAILURE):
            return f"a SERVICE_REPLY with reply_code {self.reply_code}"
        if self.comm_type != SERVICE_REPLY and self.reply_code != REPLY_INVALID:
            return f"reply_code {self.reply_code} on a non-reply frame"
        return None

    @property
    def name(self):
        return MSG_NAMES.get(self.msg_type, str(self.msg_type))


def _joints(values):
    vals = [float(v) for v in values]
    if len(vals) > MAX_JOINTS:
        raise SimpleMessageError(f"{len(vals)} joints; simple_message carries at most {MAX_JOINTS}")
    return vals + [0.0] * (MAX_JOINTS - len(vals))


@dataclass
class JointTrajPt:
    """JOINT_TRAJ_PT: velocity is a fraction of max speed in [0, 1]; duration is the time
    to reach this point from the previous one (s)."""
    sequence: int
    joints: list = field(default_factory=lambda: [0.0] * MAX_JOINTS)
    velocity: float = 0.0
    duration: float = 0.0
    MSG_TYPE = JOINT_TRAJ_PT


@dataclass
class JointPosition:
    sequence: int = 0
    joints: list = field(default_factory=lambda: [0.0] * MAX_JOINTS)
    MSG_TYPE = JOINT_POSITION


@dataclass
class Status:
    drives_powered: int = TRI_UNKNOWN
    e_stopped: int = TRI_UNKNOWN
    error_code: int = 0
    in_error: int = TRI_UNKNOWN
    in_motion: int = TRI_UNKNOWN
    mode: int = MODE_UNKNOWN
    motion_possible: int = TRI_UNKNOWN
    MSG_TYPE = STATUS


@dataclass
class JointFeedback:
    robot_id: int = 0
    valid_fields: int = 0
    time: float = 0.0
    positions: list = field(default_factory=lambda: [0.0] * MAX_JOINTS)
    velocities: list = field(default_factory=lambda: [0.0] * MAX_JOINTS)
    accelerations: list = field(default_factory=lambda: [0.0] * MAX_JOINTS)
    MSG_TYPE = JOINT_FEEDBACK


@dataclass
class JointTrajPtFull:
    robot_id: int = 0
    sequence: int = 0
    valid_fields: int = 0
    time: float = 0.0
    positions: list = field(default_factory=lambda: [0.0] * MAX_JOINTS)
    velocities: list = field(default_factory=lambda: [0.0] * MAX_JOINTS)
    accelerations: list = field(default_factory=lambda: [0.0] * MAX_JOINTS)
    MSG_TYPE = JOINT_TRAJ_PT_FULL


class Codec:
    """Packs and unpacks frames and payloads for one connection's settings:
    byte_order 'little' (the default library on x86) or 'big' (the *_bswap nodes'
    opposite), float_width 4 (shared_real = float32) or 8 (simple_message_float64)."""

    def __init__(self, byte_order="little", float_width=4):
        if byte_order not in ("little", "big"):
            raise ValueError(f"byte_order must be 'little' or 'big', not {byte_order!r}")
        if int(float_width) not in (4, 8):
            raise ValueError(f"float_width must be 4 or 8, not {float_width!r}")
        self.byte_order, self.float_width = byte_order, int(float_width)
        e = "<" if byte_order == "little" else ">"
        r = "f" if self.float_width == 4 else "d"
        self._e = e
        self._int = struct.Struct(e + "i")
        self._header = struct.Struct(e + "4i")
        self._layouts = {
            JOINT_TRAJ_PT: struct.Struct(f"{e}i{MAX_JOINTS}{r}{r}{r}"),
            JOINT_POSITION: struct.Struct(f"{e}i{MAX_JOINTS}{r}"),
            STATUS: struct.Struct(f"{e}7i"),
            JOINT_FEEDBACK: struct.Struct(f"{e}ii{r}{3 * MAX_JOINTS}{r}"),
            JOINT_TRAJ_PT_FULL: struct.Struct(f"{e}iii{r}{3 * MAX_JOINTS}{r}"),
        }

    def __repr__(self):
        return f"Codec({self.byte_order!r}, float_width={self.float_width})"

    def payload_size(self, msg_type):
        """Expected payload bytes of a fixed-layout type (None when unknown or variable)."""
        if msg_type == PING:
            return 0
        layout = self._layouts.get(msg_type)
        return layout.size if layout is not None else None

    # frames -------------------------------------------------------------------------------
    def pack_frame(self, msg_type, comm_type=TOPIC, reply_code=REPLY_INVALID, payload=b""):
        return self._header.pack(HEADER_BYTES + len(payload), msg_type, comm_type, reply_code) + payload

    def pack(self, message, comm_type=TOPIC, reply_code=REPLY_INVALID):
        """A whole frame for one payload dataclass (JointTrajPt, JointPosition, ...)."""
        return self.pack_frame(message.MSG_TYPE, comm_type, reply_code, self.encode(message))

    def reply(self, frame, code=SUCCESS, payload=None):
        """The SERVICE_REPLY to a SERVICE_REQUEST frame: same type, echoing its payload."""
        return self.pack_frame(frame.msg_type, SERVICE_REPLY, code,
                               frame.payload if payload is None else payload)

    # payloads -----------------------------------------------------------------------------
    def encode(self, m):
        t = m.MSG_TYPE
        lay = self._layouts[t]
        if t == JOINT_TRAJ_PT:
            return lay.pack(int(m.sequence), *_joints(m.joints), float(m.velocity), float(m.duration))
        if t == JOINT_POSITION:
            return lay.pack(int(m.sequence), *_joints(m.joints))
        if t == STATUS:
            return lay.pack(int(m.drives_powered), int(m.e_stopped), int(m.error_code), int(m.in_error),
                            int(m.in_motion), int(m.mode), int(m.motion_possible))
        if t == JOINT_FEEDBACK:
            return lay.pack(int(m.robot_id), int(m.valid_fields), float(m.time), *_joints(m.positions),
                            *_joints(m.velocities), *_joints(m.accelerations))
        if t == JOINT_TRAJ_PT_FULL:
            return lay.pack(int(m.robot_id), int(m.sequence), int(m.valid_fields), float(m.time),
                            *_joints(m.positions), *_joints(m.velocities), *_joints(m.accelerations))
        raise SimpleMessageError(f"no payload layout for msg_type {t}")

    def decode(self, frame):
        """The payload dataclass of a frame (None for PING); SimpleMessageError when the
        type is unknown or the payload size does not fit the type."""
        t = frame.msg_type
        if t == PING:
            if frame.payload:
                raise SimpleMessageError(f"PING with {len(frame.payload)} payload bytes")
            return None
        lay = self._layouts.get(t)
        if lay is None:
            raise SimpleMessageError(f"unsupported msg_type {t}")
        if len(frame.payload) != lay.size:
            raise SimpleMessageError(f"{frame.name} payload of {len(frame.payload)} bytes; "
                                     f"{lay.size} expected ({self.byte_order}-endian, "
                                     f"{8 * self.float_width}-bit reals)")
        v = lay.unpack(frame.payload)
        n = MAX_JOINTS
        if t == JOINT_TRAJ_PT:
            return JointTrajPt(v[0], list(v[1:1 + n]), v[1 + n], v[2 + n])
        if t == JOINT_POSITION:
            return JointPosition(v[0], list(v[1:1 + n]))
        if t == STATUS:
            return Status(*v)
        if t == JOINT_FEEDBACK:
            return JointFeedback(v[0], v[1], v[2], list(v[3:3 + n]), list(v[3 + n:3 + 2 * n]),
                                 list(v[3 + 2 * n:3 + 3 * n]))
        return JointTrajPtFull(v[0], v[1], v[2], v[3], list(v[4:4 + n]), list(v[4 + n:4 + 2 * n]),
                               list(v[4 + 2 * n:4 + 3 * n]))


def finite(values):
    return all(math.isfinite(v) for v in values)


class FrameReader:
    """Incremental frame parser for a byte stream: feed() whatever recv() returned, get
    the complete frames. A `length` outside [12, MAX_FRAME_LENGTH] raises FrameError (the
    stream cannot be re-synchronised; reset the connection). `pending` tells how many bytes
    of an incomplete frame are buffered (non-zero at EOF = a truncated frame)."""

    def __init__(self, codec, max_length=MAX_FRAME_LENGTH):
        self.codec = codec
        self.max_length = max_length
        self._buf = bytearray()

    @property
    def pending(self):
        return len(self._buf)

    def feed(self, data):
        self._buf += data
        frames = []
        hdr = self.codec._header
        while len(self._buf) >= PREFIX_BYTES:
            (length,) = self.codec._int.unpack_from(self._buf, 0)
            if length < HEADER_BYTES or length > self.max_length:
                bad = bytes(self._buf[:PREFIX_BYTES]).hex()
                self._buf.clear()
                raise FrameError(f"impossible frame length {length} (bytes {bad}; "
                                 f"{self.codec.byte_order}-endian expected)")
            if len(self._buf) < PREFIX_BYTES + length:
                break
            _, msg_type, comm_type, reply_code = hdr.unpack_from(self._buf, 0)
            payload = bytes(self._buf[PREFIX_BYTES + HEADER_BYTES:PREFIX_BYTES + length])
            del self._buf[:PREFIX_BYTES + length]
            frames.append(Frame(msg_type, comm_type, reply_code, payload))
        return frames

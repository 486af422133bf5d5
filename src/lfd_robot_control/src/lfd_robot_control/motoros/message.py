"""The messages Yaskawa's MotoROS (1.9.x) adds to simple_message, and their payload layouts:
motion control commands and replies, the multi-group point and feedback, tool selection and
the I/O requests. Always 4-byte ints and float32; the byte order is the controller's own
(the FS100 is big-endian), so a `MotoCodec` is made per connection like `sm.Codec`.

Offsets follow MotoROS's SimpleMessage.h; joint arrays have 10 slots per group.
"""
import struct
from dataclasses import dataclass, field

from ..ros_industrial import message as sm

# message types
MOTO_MOTION_CTRL = 2001
MOTO_MOTION_REPLY = 2002
MOTO_READ_IO_BIT = 2003
MOTO_READ_IO_BIT_REPLY = 2004
MOTO_WRITE_IO_BIT = 2005
MOTO_WRITE_IO_BIT_REPLY = 2006
MOTO_READ_IO_GROUP = 2007
MOTO_READ_IO_GROUP_REPLY = 2008
MOTO_WRITE_IO_GROUP = 2009
MOTO_WRITE_IO_GROUP_REPLY = 2010
MOTO_IOCTRL_REPLY = 2011
MOTO_READ_MREGISTER = 2012
MOTO_WRITE_MREGISTER = 2013
JOINT_TRAJ_PT_FULL_EX = 2016
JOINT_FEEDBACK_EX = 2017
MOTO_SELECT_TOOL = 2018
MOTO_GET_DH_PARAMETERS = 2020

# MOTO_MOTION_CTRL commands
CHECK_MOTION_READY = 200101
CHECK_QUEUE_CNT = 200102
STOP_MOTION = 200111
START_SERVOS = 200112
STOP_SERVOS = 200113
RESET_ALARM = 200114
START_TRAJ_MODE = 200121
STOP_TRAJ_MODE = 200122
DISCONNECT = 200130
COMMANDS = {CHECK_MOTION_READY: "CHECK_MOTION_READY", CHECK_QUEUE_CNT: "CHECK_QUEUE_CNT",
            STOP_MOTION: "STOP_MOTION", START_SERVOS: "START_SERVOS", STOP_SERVOS: "STOP_SERVOS",
            RESET_ALARM: "RESET_ALARM", START_TRAJ_MODE: "START_TRAJ_MODE",
            STOP_TRAJ_MODE: "STOP_TRAJ_MODE", DISCONNECT: "DISCONNECT"}

# MOTO_MOTION_REPLY results
RESULT_SUCCESS = 0
RESULT_BUSY = 1
RESULT_FAILURE = 2
RESULT_INVALID = 3
RESULT_ALARM = 4
RESULT_NOT_READY = 5
RESULT_MP_FAILURE = 6
RESULTS = {0: "SUCCESS", 1: "BUSY", 2: "FAILURE", 3: "INVALID", 4: "ALARM", 5: "NOT_READY", 6: "MP_FAILURE"}

# subcodes
SUBCODES = {
    3000: "INVALID_UNSPECIFIED", 3001: "INVALID_MSGSIZE", 3002: "INVALID_MSGHEADER",
    3003: "INVALID_MSGTYPE", 3004: "INVALID_GROUPNO", 3005: "INVALID_SEQUENCE", 3006: "INVALID_COMMAND",
    3010: "INVALID_DATA", 3011: "INVALID_DATA_START_POS", 3012: "INVALID_DATA_POSITION",
    3013: "INVALID_DATA_SPEED", 3014: "INVALID_DATA_ACCEL", 3015: "INVALID_DATA_INSUFFICIENT",
    3016: "INVALID_DATA_TIME", 3017: "INVALID_DATA_TOOLNO",
    5000: "NOT_READY_UNSPECIFIED", 5001: "NOT_READY_ALARM", 5002: "NOT_READY_ERROR",
    5003: "NOT_READY_ESTOP", 5004: "NOT_READY_NOT_PLAY", 5005: "NOT_READY_NOT_REMOTE",
    5006: "NOT_READY_SERVO_OFF", 5007: "NOT_READY_HOLD", 5008: "NOT_READY_NOT_STARTED",
    5009: "NOT_READY_WAITING_ROS", 5010: "NOT_READY_SKILLSEND", 5011: "NOT_READY_PFL_ACTIVE",
    5012: "NOT_READY_INC_MOVE_ERROR",
}
SUBCODE_MSGSIZE, SUBCODE_MSGTYPE, SUBCODE_GROUPNO, SUBCODE_SEQUENCE = 3001, 3003, 3004, 3005
SUBCODE_START_POS, SUBCODE_SPEED, SUBCODE_INSUFFICIENT, SUBCODE_TIME, SUBCODE_TOOLNO = 3011, 3013, 3015, 3016, 3017
NOT_READY_ALARM, NOT_READY_ERROR, NOT_READY_ESTOP, NOT_READY_NOT_PLAY = 5001, 5002, 5003, 5004
NOT_READY_NOT_REMOTE, NOT_READY_SERVO_OFF, NOT_READY_HOLD, NOT_READY_NOT_STARTED = 5005, 5006, 5007, 5008
NOT_READY_WAITING_ROS, NOT_READY_UNSPECIFIED = 5009, 5000

MAX_GROUPS = 4
GROUP_BLOCK_BYTES = 132          # robot_id/valid_fields, time, pos[10], vel[10], acc[10]

# the motion server closes the connection (no reply) on these types: known sizes, no handler
CLOSES_CONNECTION = (sm.STATUS, sm.JOINT_FEEDBACK, MOTO_MOTION_REPLY, JOINT_FEEDBACK_EX)

MOTO_NAMES = {MOTO_MOTION_CTRL: "MOTO_MOTION_CTRL", MOTO_MOTION_REPLY: "MOTO_MOTION_REPLY",
              JOINT_TRAJ_PT_FULL_EX: "JOINT_TRAJ_PT_FULL_EX", JOINT_FEEDBACK_EX: "JOINT_FEEDBACK_EX",
              MOTO_SELECT_TOOL: "MOTO_SELECT_TOOL", MOTO_GET_DH_PARAMETERS: "MOTO_GET_DH_PARAMETERS",
              MOTO_READ_IO_BIT: "MOTO_READ_IO_BIT", MOTO_WRITE_IO_BIT: "MOTO_WRITE_IO_BIT",
              MOTO_READ_IO_GROUP: "MOTO_READ_IO_GROUP", MOTO_WRITE_IO_GROUP: "MOTO_WRITE_IO_GROUP",
              MOTO_READ_MREGISTER: "MOTO_READ_MREGISTER", MOTO_WRITE_MREGISTER: "MOTO_WRITE_MREGISTER"}
sm.MSG_NAMES.update(MOTO_NAMES)

# ports of MotoROS
MOTION_PORT, STATE_PORT, IO_PORT = 50240, 50241, 50242


def describe(result, subcode):
    """'INVALID (3) / 3011 INVALID_DATA_START_POS' for the log and error messages."""
    return f"{RESULTS.get(result, 'result')} ({result}) / {subcode} {SUBCODES.get(subcode, '')}".rstrip()


def _slots(values):
    vals = [float(v) for v in values]
    if len(vals) > sm.MAX_JOINTS:
        raise sm.SimpleMessageError(f"{len(vals)} joints; a group carries at most {sm.MAX_JOINTS}")
    return vals + [0.0] * (sm.MAX_JOINTS - len(vals))


def _zeros():
    return [0.0] * sm.MAX_JOINTS


@dataclass
class MotionCtrl:
    robot_id: int = 0
    sequence: int = 0
    command: int = CHECK_MOTION_READY
    data: list = field(default_factory=_zeros)
    MSG_TYPE = MOTO_MOTION_CTRL


@dataclass
class MotionReply:
    robot_id: int = 0
    sequence: int = 0
    command: int = 0
    result: int = RESULT_SUCCESS
    subcode: int = 0
    data: list = field(default_factory=_zeros)
    MSG_TYPE = MOTO_MOTION_REPLY

    @property
    def text(self):
        return describe(self.result, self.subcode)


@dataclass
class GroupBlock:
    """One group's part of JOINT_TRAJ_PT_FULL_EX / JOINT_FEEDBACK_EX."""
    robot_id: int = 0
    valid_fields: int = 0
    time: float = 0.0
    positions: list = field(default_factory=_zeros)
    velocities: list = field(default_factory=_zeros)
    accelerations: list = field(default_factory=_zeros)


@dataclass
class JointTrajPtFullEx:
    sequence: int = 0
    groups: list = field(default_factory=list)       # GroupBlock, 1..4
    MSG_TYPE = JOINT_TRAJ_PT_FULL_EX


@dataclass
class JointFeedbackEx:
    groups: list = field(default_factory=list)       # GroupBlock, num_groups of them (4 on the wire)
    MSG_TYPE = JOINT_FEEDBACK_EX


@dataclass
class SelectTool:
    group: int = 0
    tool: int = 0
    sequence: int = 0
    MSG_TYPE = MOTO_SELECT_TOOL


class MotoCodec(sm.Codec):
    """sm.Codec plus MotoROS's types; float32 always (MotoROS has no float64 build)."""

    def __init__(self, byte_order="little"):
        super().__init__(byte_order, 4)
        e = self._e
        self._block = struct.Struct(f"{e}ii{1 + 3 * sm.MAX_JOINTS}f")
        self._moto = {
            MOTO_MOTION_CTRL: struct.Struct(f"{e}3i{sm.MAX_JOINTS}f"),
            MOTO_MOTION_REPLY: struct.Struct(f"{e}5i{sm.MAX_JOINTS}f"),
            MOTO_SELECT_TOOL: struct.Struct(f"{e}3i"),
        }
        self._u32 = struct.Struct(f"{e}I")

    def payload_size(self, msg_type):
        if msg_type in self._moto:
            return self._moto[msg_type].size
        if msg_type == JOINT_FEEDBACK_EX:
            return 4 + MAX_GROUPS * GROUP_BLOCK_BYTES
        return super().payload_size(msg_type)

    def _pack_block(self, b):
        return self._block.pack(int(b.robot_id), int(b.valid_fields), float(b.time), *_slots(b.positions),
                                *_slots(b.velocities), *_slots(b.accelerations))

    def _unpack_block(self, data, offset):
        v = self._block.unpack_from(data, offset)
        n = sm.MAX_JOINTS
        return GroupBlock(v[0], v[1], v[2], list(v[3:3 + n]), list(v[3 + n:3 + 2 * n]), list(v[3 + 2 * n:]))

    def encode(self, m):
        t = m.MSG_TYPE
        if t == MOTO_MOTION_CTRL:
            return self._moto[t].pack(int(m.robot_id), int(m.sequence), int(m.command), *_slots(m.data))
        if t == MOTO_MOTION_REPLY:
            return self._moto[t].pack(int(m.robot_id), int(m.sequence), int(m.command), int(m.result),
                                      int(m.subcode), *_slots(m.data))
        if t == MOTO_SELECT_TOOL:
            return self._moto[t].pack(int(m.group), int(m.tool), int(m.sequence))
        if t == JOINT_TRAJ_PT_FULL_EX:
            if not 1 <= len(m.groups) <= MAX_GROUPS:
                raise sm.SimpleMessageError(f"{len(m.groups)} groups; 1..{MAX_GROUPS} allowed")
            return self._int.pack(len(m.groups)) + self._int.pack(int(m.sequence)) + \
                b"".join(self._pack_block(b) for b in m.groups)
        if t == JOINT_FEEDBACK_EX:
            if not 1 <= len(m.groups) <= MAX_GROUPS:
                raise sm.SimpleMessageError(f"{len(m.groups)} groups; 1..{MAX_GROUPS} allowed")
            blocks = list(m.groups) + [GroupBlock()] * (MAX_GROUPS - len(m.groups))
            return self._int.pack(len(m.groups)) + b"".join(self._pack_block(b) for b in blocks)
        return super().encode(m)

    def decode(self, frame):
        t, p = frame.msg_type, frame.payload
        if t in self._moto:
            lay = self._moto[t]
            if len(p) != lay.size:
                raise sm.SimpleMessageError(f"{frame.name} payload of {len(p)} bytes; {lay.size} expected")
            v = lay.unpack(p)
            if t == MOTO_MOTION_CTRL:
                return MotionCtrl(v[0], v[1], v[2], list(v[3:]))
            if t == MOTO_MOTION_REPLY:
                return MotionReply(v[0], v[1], v[2], v[3], v[4], list(v[5:]))
            return SelectTool(*v)
        if t == JOINT_TRAJ_PT_FULL_EX:
            if len(p) < 8:
                raise sm.SimpleMessageError(f"{frame.name} payload of {len(p)} bytes; at least 8 expected")
            (num,), (seq,) = self._int.unpack_from(p, 0), self._int.unpack_from(p, 4)
            if not 1 <= num <= MAX_GROUPS:
                raise sm.SimpleMessageError(f"{frame.name} with num_groups {num}; 1..{MAX_GROUPS} allowed")
            if len(p) not in (8 + GROUP_BLOCK_BYTES * num, 8 + GROUP_BLOCK_BYTES * MAX_GROUPS):
                raise sm.SimpleMessageError(f"{frame.name} payload of {len(p)} bytes for {num} groups; "
                                            f"{8 + GROUP_BLOCK_BYTES * num} expected")
            return JointTrajPtFullEx(seq, [self._unpack_block(p, 8 + GROUP_BLOCK_BYTES * k) for k in range(num)])
        if t == JOINT_FEEDBACK_EX:
            size = 4 + MAX_GROUPS * GROUP_BLOCK_BYTES
            if len(p) != size:
                raise sm.SimpleMessageError(f"{frame.name} payload of {len(p)} bytes; {size} expected")
            (num,) = self._int.unpack_from(p, 0)
            if not 1 <= num <= MAX_GROUPS:
                raise sm.SimpleMessageError(f"{frame.name} with num_groups {num}; 1..{MAX_GROUPS} allowed")
            return JointFeedbackEx([self._unpack_block(p, 4 + GROUP_BLOCK_BYTES * k) for k in range(num)])
        return super().decode(frame)

    # I/O payloads: u32 fields (address, value) and i32 result codes ------------------------
    def pack_u32(self, *values):
        return b"".join(self._u32.pack(int(v) & 0xFFFFFFFF) for v in values)

    def unpack_u32(self, data, count):
        if len(data) < 4 * count:
            raise sm.SimpleMessageError(f"{len(data)} bytes; {4 * count} expected")
        return [self._u32.unpack_from(data, 4 * k)[0] for k in range(count)]

    def pack_i32(self, value):
        return self._int.pack(int(value))

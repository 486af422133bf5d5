"""MotoROS's I/O server as the simulated controller (`motoros`) answers it: MotoPlus address
rules and YRC1000 ranges (MotoROS IoServer.h), result codes, and the request handlers (a
mixin of the controller, which supplies `codec`, `io_memory` and `_surplus`)."""
from dataclasses import dataclass

from ..motoros import message as mm
from ..ros_industrial import message as sm

PAYLOAD_MOTION_REPLY = 60

# I/O result codes
IO_OK, IO_READ_ADDRESS_INVALID, IO_WRITE_ADDRESS_INVALID, IO_WRITE_VALUE_INVALID = 0, 1001, 1002, 1003
BIT, GROUP, REGISTER = "bit", "group", "register"
REGISTER_MIN, REGISTER_MAX_READ, REGISTER_MAX_WRITE = 1000000, 1000999, 1000559
# YRC1000 ranges (IoServer.h): general in/out, external in, network in/out, external out,
# specific in/out, interface panel, auxiliary relay, control status, pseudo input
READABLE_RANGES = ((10, 5127), (10010, 15127), (20010, 25127), (27010, 29567), (37010, 39567),
                   (30010, 35127), (40010, 42567), (50010, 55127), (60010, 60647), (70010, 79997),
                   (80010, 85127), (87010, 87207), (REGISTER_MIN, REGISTER_MAX_READ))
WRITABLE_RANGES = ((10010, 15127), (27010, 29567), (60010, 60647), (REGISTER_MIN, REGISTER_MAX_WRITE))
WRITE_VALUE_MAX = {BIT: 1, GROUP: 0xFF, REGISTER: 0xFFFF}



def _in_ranges(address, ranges):
    return any(lo <= address <= hi for lo, hi in ranges)


def io_address_valid(address, kind, write=False):
    """MotoROS's address rules: group addresses are bit addresses / 10 (UINT32 arithmetic),
    bit and group addresses end in 0..7, and the address must be in a readable (writable) range."""
    if kind == GROUP:
        address = (address * 10) & 0xFFFFFFFF
    if kind != REGISTER and address % 10 > 7:
        return False
    return _in_ranges(address, WRITABLE_RANGES if write else READABLE_RANGES)



@dataclass
class _Out:
    """What handling one message produced."""
    data: bytes = None          # the reply frame (None: nothing to send)
    close: bool = False         # close the connection afterwards (no reply)
    result: tuple = None        # (result, subcode) for `received`
    sequence: int = None        # sequence field of a MOTO_MOTION_REPLY


class MotorosIo:
    """The I/O requests (ports 50242 and, for the legacy types, 50240)."""

    def _io_frame(self, session, frame):
        entry = self._io_handlers.get(frame.msg_type)
        if entry is None:
            self.log.warning("io port: unknown message type %d; INVALID / 3003", frame.msg_type)
            return self._io_invalid(mm.SUBCODE_MSGTYPE)
        need, handler = entry
        if len(frame.payload) < need:
            self.log.warning("io port: %s payload of %d bytes is too short; INVALID / 3001",
                             frame.name, len(frame.payload))
            return self._io_invalid(mm.SUBCODE_MSGSIZE)
        return handler(session, frame)

    def _io_invalid(self, subcode):
        payload = self._i32.pack(mm.RESULT_INVALID) + self._i32.pack(subcode)
        payload += bytes(PAYLOAD_MOTION_REPLY - len(payload))
        data = self.codec.pack_frame(mm.MOTO_MOTION_REPLY, sm.SERVICE_REPLY, sm.SUCCESS, payload)
        return _Out(data=data, result=(mm.RESULT_INVALID, subcode))

    def _io_out(self, reply_type, code, value=None):
        payload = (b"" if value is None else self.codec.pack_u32(value)) + self.codec.pack_i32(code)
        if code != IO_OK:
            self.log.warning("I/O request refused: result %d", code)
        reply_code = sm.SUCCESS if code == IO_OK else sm.FAILURE
        return _Out(data=self.codec.pack_frame(reply_type, sm.SERVICE_REPLY, reply_code, payload),
                    result=(code, 0))

    def _io_args(self, frame, count):
        return self.codec.unpack_u32(self._surplus(frame, 4 * count).payload, count)

    def _io_read(self, frame, kind, reply_type):
        (address,) = self._io_args(frame, 1)
        if kind == REGISTER and address < REGISTER_MIN:
            address += REGISTER_MIN
        if not io_address_valid(address, kind):
            return self._io_out(reply_type, IO_READ_ADDRESS_INVALID, 0)
        with self._lock:
            if kind == GROUP:
                value = sum((self.io_memory.get(address * 10 + i, 0) & 1) << i for i in range(8))
            else:
                value = self.io_memory.get(address, 0)
        return self._io_out(reply_type, IO_OK, value)

    def _io_write(self, frame, kind, reply_type):
        address, value = self._io_args(frame, 2)
        if kind == REGISTER and address < REGISTER_MIN:
            address += REGISTER_MIN
        if not io_address_valid(address, kind, write=True):
            return self._io_out(reply_type, IO_WRITE_ADDRESS_INVALID)
        if value > WRITE_VALUE_MAX[kind]:
            return self._io_out(reply_type, IO_WRITE_VALUE_INVALID)
        with self._lock:
            if kind == GROUP:
                for i in range(8):
                    self.io_memory[address * 10 + i] = (value >> i) & 1
            else:
                self.io_memory[address] = value
        return self._io_out(reply_type, IO_OK)

    def _io_read_bit(self, session, frame):
        return self._io_read(frame, BIT, mm.MOTO_READ_IO_BIT_REPLY)

    def _io_write_bit(self, session, frame):
        return self._io_write(frame, BIT, mm.MOTO_WRITE_IO_BIT_REPLY)

    def _io_read_group(self, session, frame):
        return self._io_read(frame, GROUP, mm.MOTO_READ_IO_GROUP_REPLY)

    def _io_write_group(self, session, frame):
        return self._io_write(frame, GROUP, mm.MOTO_WRITE_IO_GROUP_REPLY)

    def _io_read_register(self, session, frame):
        return self._io_read(frame, REGISTER, mm.MOTO_READ_MREGISTER)

    def _io_write_register(self, session, frame):
        return self._io_write(frame, REGISTER, mm.MOTO_WRITE_MREGISTER)

    # state port -----------------------------------------------------------------------------------

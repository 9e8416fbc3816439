"""Frame codec for the two RS485 protocols of the Inspire hands, shared by client and emulator.

Both protocols are expressed as operations on the hand's byte-addressed register memory:
``Request(op, hand_id, addr, nbytes, data)`` and ``Reply(op, hand_id, addr, data, ok)``.

* native ("custom protocol" of the RH56 manual)::

      request  EB 90 id len cmd addr_lo addr_hi payload... sum
      reply    90 EB id len cmd addr_lo addr_hi payload... sum

  ``len`` = 3 + len(payload) (cmd and the two address bytes), ``sum`` = low byte of the
  sum of the bytes from ``id`` to the last payload byte. cmd 0x11 reads (request
  payload: 1 byte, the number of bytes to read; reply payload: the bytes), 0x12 writes
  (request payload: the bytes; reply payload: 1 byte, 0x01 = accepted).
* modbus (Modbus RTU, function codes 0x03 / 0x06 / 0x10, CRC16 poly 0xA001 init 0xFFFF,
  sent low byte first). A Modbus register address is the byte address of the register's
  low byte; N registers cover 2N bytes of memory; register value = mem[a] | mem[a+1] << 8,
  sent big-endian as Modbus requires.

Streaming parsers (``*Parser.feed(data) -> list[frame]``) resynchronise after garbage:
a candidate frame whose checksum/CRC fails is dropped one byte at a time, and
``bad_frames``/``discarded_bytes`` count what was thrown away. They never raise anything
but :class:`ProtocolError`, and only from ``decode_one``-style helpers; ``feed`` itself
never raises.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_bridge.errors import ProtocolError

NATIVE_REQ_HEADER = b"\xeb\x90"
NATIVE_REPLY_HEADER = b"\x90\xeb"
CMD_READ = 0x11
CMD_WRITE = 0x12
WRITE_ACCEPTED = 0x01
WRITE_REJECTED = 0x00

FC_READ = 0x03
FC_WRITE_SINGLE = 0x06
FC_WRITE_MULTI = 0x10

MAX_NATIVE_PAYLOAD = 252  # len byte <= 255
MAX_MODBUS_REGISTERS_READ = 125
MAX_MODBUS_REGISTERS_WRITE = 123
MODBUS_MAX_SLAVE = 247


@dataclass(frozen=True, slots=True)
class Request:
    """Read ``nbytes`` from ``addr`` (op="read") or write ``data`` at ``addr`` (op="write")."""

    op: str
    hand_id: int
    addr: int
    nbytes: int
    data: bytes = b""

    @staticmethod
    def read(hand_id: int, addr: int, nbytes: int) -> Request:
        return Request("read", hand_id, addr, nbytes)

    @staticmethod
    def write(hand_id: int, addr: int, data: bytes) -> Request:
        return Request("write", hand_id, addr, len(data), bytes(data))


@dataclass(frozen=True, slots=True)
class Reply:
    """A decoded reply: read data (op="read") or write acknowledgement (ok)."""

    op: str
    hand_id: int
    addr: int | None  # None where the protocol does not echo it (Modbus 0x03)
    data: bytes
    ok: bool = True
    nbytes: int = 0  # byte count as framed (Modbus rounds reads up to whole registers)


def checksum8(data: bytes | bytearray | memoryview) -> int:
    return sum(data) & 0xFF


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return table


_CRC_TABLE = _crc_table()


def crc16_modbus(data: bytes | bytearray | memoryview) -> int:
    """Modbus RTU CRC16 (poly 0xA001 reflected, init 0xFFFF)."""
    crc = 0xFFFF
    table = _CRC_TABLE
    for b in data:
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc


def _check_common(hand_id: int, addr: int) -> None:
    if not 0 <= hand_id <= 255:
        raise ProtocolError(f"hand id {hand_id} is not a byte (0..255)")
    if not 0 <= addr <= 0xFFFF:
        raise ProtocolError(f"register address {addr} is not 16-bit")


# ----------------------------------------------------------------------------- native


class NativeCodec:
    """The Inspire RS485 "custom protocol"."""

    name = "native"

    @staticmethod
    def encode_request(req: Request) -> bytes:
        _check_common(req.hand_id, req.addr)
        if req.op == "read":
            if not 1 <= req.nbytes <= MAX_NATIVE_PAYLOAD:
                raise ProtocolError(f"native read of {req.nbytes} bytes (1..{MAX_NATIVE_PAYLOAD})")
            payload = bytes((req.nbytes,))
            cmd = CMD_READ
        elif req.op == "write":
            if not 1 <= len(req.data) <= MAX_NATIVE_PAYLOAD:
                raise ProtocolError(f"native write of {len(req.data)} bytes (1..{MAX_NATIVE_PAYLOAD})")
            payload = req.data
            cmd = CMD_WRITE
        else:
            raise ProtocolError(f"unknown request op {req.op!r}")
        return _native_frame(NATIVE_REQ_HEADER, req.hand_id, cmd, req.addr, payload)

    @staticmethod
    def encode_reply(req: Request, data: bytes | None = None, ok: bool = True) -> bytes:
        if req.op == "read":
            if data is None or len(data) != req.nbytes:
                raise ProtocolError("native read reply needs exactly the requested bytes")
            return _native_frame(NATIVE_REPLY_HEADER, req.hand_id, CMD_READ, req.addr, data)
        flag = WRITE_ACCEPTED if ok else WRITE_REJECTED
        return _native_frame(NATIVE_REPLY_HEADER, req.hand_id, CMD_WRITE, req.addr, bytes((flag,)))

    @staticmethod
    def request_size(req: Request) -> int:
        return 8 + (1 if req.op == "read" else req.nbytes)

    @staticmethod
    def reply_size(req: Request) -> int:
        return 8 + (req.nbytes if req.op == "read" else 1)

    @staticmethod
    def request_parser() -> NativeParser:
        return NativeParser(reply=False)

    @staticmethod
    def reply_parser() -> NativeParser:
        return NativeParser(reply=True)

    @staticmethod
    def matches(req: Request, rep: Reply) -> bool:
        """The reply belongs to ``req``: same id, command, address and length."""
        if rep.hand_id != req.hand_id or rep.op != req.op or rep.addr != req.addr:
            return False
        return len(rep.data) == req.nbytes if req.op == "read" else True


def _native_frame(header: bytes, hand_id: int, cmd: int, addr: int, payload: bytes) -> bytes:
    body = bytes((hand_id, 3 + len(payload), cmd, addr & 0xFF, addr >> 8)) + payload
    return header + body + bytes((checksum8(body),))


class _StreamParser:
    """Shared buffer management and counters of the streaming parsers."""

    max_buffer = 4096

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.bad_frames = 0  # candidate frames rejected by checksum/CRC or layout
        self.discarded_bytes = 0
        self.internal_errors = 0  # exceptions caught inside feed (a bug; the fuzzer counts them)

    @property
    def pending(self) -> int:
        return len(self._buf)

    def reset(self) -> int:
        """Drop buffered bytes (e.g. before a new request); returns how many were dropped."""
        n = len(self._buf)
        self._buf.clear()
        self.discarded_bytes += n
        return n

    def expire(self) -> None:
        """The line went idle with a partial frame pending: give up on it and resync."""
        if self._buf:
            del self._buf[0]
            self.discarded_bytes += 1
            self.bad_frames += 1

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.discarded_bytes += n

    def feed(self, data: bytes | bytearray | memoryview) -> list:
        self._buf += data
        out: list = []
        try:
            self._scan(out)
        except Exception:  # pragma: no cover - defensive: the parser must never raise
            self.internal_errors += 1
            self.reset()
        if len(self._buf) > self.max_buffer:
            self._drop(len(self._buf) - self.max_buffer)
        return out

    def _scan(self, out: list) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


class NativeParser(_StreamParser):
    """Streaming parser of native frames; ``reply=True`` parses 90 EB replies into
    :class:`Reply`, ``reply=False`` parses EB 90 requests into :class:`Request`."""

    def __init__(self, reply: bool) -> None:
        super().__init__()
        self.reply = reply
        self._header = NATIVE_REPLY_HEADER if reply else NATIVE_REQ_HEADER

    def _scan(self, out: list) -> None:
        buf = self._buf
        while True:
            i = buf.find(self._header)
            if i < 0:
                # keep a trailing first header byte; everything else is garbage
                keep = 1 if buf[-1:] == self._header[:1] else 0
                if len(buf) - keep:
                    self._drop(len(buf) - keep)
                return
            if i:
                self._drop(i)
            if len(buf) < 5:
                return
            length = buf[3]
            cmd = buf[4]
            if length < 4 or cmd not in (CMD_READ, CMD_WRITE):
                self.bad_frames += 1
                self._drop(1)
                continue
            total = length + 5
            if len(buf) < total:
                return
            body = buf[2 : total - 1]
            if checksum8(body) != buf[total - 1]:
                self.bad_frames += 1
                self._drop(1)
                continue
            frame = self._decode(bytes(body))
            if frame is None:
                self.bad_frames += 1
                self._drop(1)
                continue
            del buf[:total]
            self.frames += 1
            out.append(frame)

    def _decode(self, body: bytes) -> Request | Reply | None:
        hand_id, length, cmd = body[0], body[1], body[2]
        addr = body[3] | (body[4] << 8)
        payload = body[5:]
        if self.reply:
            if cmd == CMD_READ:
                return Reply("read", hand_id, addr, payload, True, len(payload))
            if length != 4:
                return None
            return Reply("write", hand_id, addr, b"", payload[0] == WRITE_ACCEPTED, 0)
        if cmd == CMD_READ:
            if length != 4 or payload[0] == 0:
                return None
            return Request("read", hand_id, addr, payload[0])
        return Request("write", hand_id, addr, len(payload), payload)


# ----------------------------------------------------------------------------- modbus


def _check_slave(hand_id: int) -> None:
    if not 1 <= hand_id <= MODBUS_MAX_SLAVE:
        raise ProtocolError(f"hand id {hand_id} is not a Modbus slave address (1..{MODBUS_MAX_SLAVE}; "
                            "248..255 are reserved, 0 is broadcast)")


def _mb_frame(body: bytes) -> bytes:
    crc = crc16_modbus(body)
    return body + bytes((crc & 0xFF, crc >> 8))


def mem_to_registers(data: bytes) -> bytes:
    """Byte memory (little-endian per register) -> Modbus wire order (big-endian)."""
    out = bytearray(len(data))
    out[0::2] = data[1::2]
    out[1::2] = data[0::2]
    return bytes(out)


registers_to_mem = mem_to_registers  # the swap is its own inverse


class ModbusCodec:
    """Modbus RTU on the same register memory."""

    name = "modbus"

    @staticmethod
    def encode_request(req: Request) -> bytes:
        _check_common(req.hand_id, req.addr)
        _check_slave(req.hand_id)
        a_hi, a_lo = req.addr >> 8, req.addr & 0xFF
        if req.op == "read":
            n_reg = (req.nbytes + 1) // 2
            if not 1 <= n_reg <= MAX_MODBUS_REGISTERS_READ:
                raise ProtocolError(f"modbus read of {req.nbytes} bytes is out of range")
            return _mb_frame(bytes((req.hand_id, FC_READ, a_hi, a_lo, 0, n_reg)))
        if req.op != "write":
            raise ProtocolError(f"unknown request op {req.op!r}")
        data = req.data if len(req.data) % 2 == 0 else req.data + b"\x00"
        n_reg = len(data) // 2
        if not 1 <= n_reg <= MAX_MODBUS_REGISTERS_WRITE:
            raise ProtocolError(f"modbus write of {len(req.data)} bytes is out of range")
        wire = mem_to_registers(data)
        if n_reg == 1:
            return _mb_frame(bytes((req.hand_id, FC_WRITE_SINGLE, a_hi, a_lo)) + wire)
        head = bytes((req.hand_id, FC_WRITE_MULTI, a_hi, a_lo, 0, n_reg, 2 * n_reg))
        return _mb_frame(head + wire)

    @staticmethod
    def encode_reply(req: Request, data: bytes | None = None, ok: bool = True) -> bytes:
        _check_slave(req.hand_id)
        a_hi, a_lo = req.addr >> 8, req.addr & 0xFF
        if req.op == "read":
            fc = FC_READ
        else:
            fc = FC_WRITE_SINGLE if req.nbytes <= 2 else FC_WRITE_MULTI
        if not ok:
            return _mb_frame(bytes((req.hand_id, fc | 0x80, 0x02)))  # illegal data address
        if req.op == "read":
            if data is None:
                raise ProtocolError("modbus read reply needs data")
            mem = data if len(data) % 2 == 0 else data + b"\x00"
            return _mb_frame(bytes((req.hand_id, FC_READ, len(mem))) + mem_to_registers(mem))
        n_reg = (req.nbytes + 1) // 2
        if fc == FC_WRITE_SINGLE:
            mem = req.data if len(req.data) == 2 else req.data + b"\x00"
            return _mb_frame(bytes((req.hand_id, fc, a_hi, a_lo)) + mem_to_registers(mem))
        return _mb_frame(bytes((req.hand_id, fc, a_hi, a_lo, 0, n_reg)))

    @staticmethod
    def request_size(req: Request) -> int:
        if req.op == "read":
            return 8
        n_reg = (req.nbytes + 1) // 2
        return 8 if n_reg == 1 else 9 + 2 * n_reg

    @staticmethod
    def reply_size(req: Request) -> int:
        if req.op == "read":
            return 5 + 2 * ((req.nbytes + 1) // 2)
        return 8

    @staticmethod
    def request_parser() -> ModbusParser:
        return ModbusParser(reply=False)

    @staticmethod
    def reply_parser() -> ModbusParser:
        return ModbusParser(reply=True)

    @staticmethod
    def matches(req: Request, rep: Reply) -> bool:
        """Same slave id and function; reads: same byte count; writes: echoed address."""
        if rep.hand_id != req.hand_id or rep.op != req.op:
            return False
        if req.op == "read":
            return not rep.ok or rep.nbytes == 2 * ((req.nbytes + 1) // 2)
        return not rep.ok or rep.addr == req.addr


class ModbusParser(_StreamParser):
    """Streaming Modbus RTU parser. Frame boundaries come from the function code and the
    CRC (a host cannot rely on the 3.5-character gap through a pty)."""

    def __init__(self, reply: bool) -> None:
        super().__init__()
        self.reply = reply

    def _expected_len(self, buf: bytearray) -> int | None:
        """Total frame length for the bytes at the head of ``buf``; 0 = not a frame start;
        None = need more bytes."""
        if len(buf) < 2:
            return None
        slave, fc = buf[0], buf[1]
        if not 1 <= slave <= 247:
            return 0
        if self.reply:
            if fc & 0x80 and (fc & 0x7F) in (FC_READ, FC_WRITE_SINGLE, FC_WRITE_MULTI):
                return 5
            if fc == FC_READ:
                if len(buf) < 3:
                    return None
                bc = buf[2]
                return 5 + bc if bc and bc % 2 == 0 else 0
            if fc in (FC_WRITE_SINGLE, FC_WRITE_MULTI):
                return 8
            return 0
        if fc in (FC_READ, FC_WRITE_SINGLE):
            return 8
        if fc == FC_WRITE_MULTI:
            if len(buf) < 7:
                return None
            bc = buf[6]
            return 9 + bc if bc and bc % 2 == 0 else 0
        return 0

    def _scan(self, out: list) -> None:
        buf = self._buf
        while buf:
            total = self._expected_len(buf)
            if total is None:
                return
            if total == 0:
                self._drop(1)
                continue
            if len(buf) < total:
                return
            frame_bytes = bytes(buf[:total])
            crc = crc16_modbus(frame_bytes[:-2])
            if frame_bytes[-2] != (crc & 0xFF) or frame_bytes[-1] != (crc >> 8):
                self.bad_frames += 1
                self._drop(1)
                continue
            frame = self._decode(frame_bytes[:-2])
            if frame is None:
                self.bad_frames += 1
                self._drop(1)
                continue
            del buf[:total]
            self.frames += 1
            out.append(frame)

    def _decode(self, f: bytes) -> Request | Reply | None:
        slave, fc = f[0], f[1]
        if self.reply:
            if fc & 0x80:
                op = "read" if (fc & 0x7F) == FC_READ else "write"
                return Reply(op, slave, None, b"", False, 0)
            if fc == FC_READ:
                mem = registers_to_mem(f[3:])
                return Reply("read", slave, None, mem, True, len(mem))
            addr = (f[2] << 8) | f[3]
            return Reply("write", slave, addr, b"", True, 0)
        addr = (f[2] << 8) | f[3]
        if fc == FC_READ:
            n_reg = (f[4] << 8) | f[5]
            if not 1 <= n_reg <= MAX_MODBUS_REGISTERS_READ:
                return None
            return Request("read", slave, addr, 2 * n_reg)
        if fc == FC_WRITE_SINGLE:
            return Request("write", slave, addr, 2, registers_to_mem(f[4:6]))
        n_reg = (f[4] << 8) | f[5]
        if f[6] != 2 * n_reg:
            return None
        return Request("write", slave, addr, 2 * n_reg, registers_to_mem(f[7:]))


Codec = NativeCodec | ModbusCodec


def get_codec(protocol: str) -> type[NativeCodec] | type[ModbusCodec]:
    if protocol == "native":
        return NativeCodec
    if protocol == "modbus":
        return ModbusCodec
    raise ProtocolError(f"unknown protocol {protocol!r} (native | modbus)")

"""The serial protocol of the Husky A200's MCU ("horizon", as Clearpath's ``husky_base`` speaks it).

A frame, little-endian throughout::

    0xAA  length  ~length  version  timestamp(u32)  flags  type(u16)  0x55  payload...  crc16(u16)

``length`` counts every byte after the first three (so a frame is ``length + 3`` bytes); the
CRC-16 (polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR) covers everything
before it. Message types below 0x4000 are commands (set-points), 0x4000-0x7FFF requests, 0x8000
and above data; the MCU acknowledges a command or request with a frame of the same type whose
payload starts with a u16 result code (0 = accepted). Speeds and accelerations travel as int16
scaled by 100 (m/s, m/s^2); encoder travel as int32 scaled by 1000 (m), encoder speed as int16
scaled by 1000 (m/s).

Scaling is Clearpath's ``ftob``: ``int64_t(src * scale)`` in double precision, truncated toward
zero (0.29 m/s -> 28 -> ``1C 00``), so the bytes equal the reference driver's. One deliberate
difference: the reference writes the low bytes of that integer, so a value beyond the field wraps
around (327.68 m/s becomes -327.68); here it saturates at the field's limit. Every decoder raises
only ``FrameError``, naming the message and what is wrong.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

SOH, STX = 0xAA, 0x55
HEADER_LEN, CRC_LEN = 12, 2
MIN_FRAME, MAX_FRAME = HEADER_LEN + CRC_LEN, 256

# message types (husky_base Message.h)
SET_DIFF_WHEEL_SPEEDS = 0x0200
SET_MAX_SPEED = 0x0210
SET_MAX_ACCEL = 0x0211
REQUEST_SYSTEM_STATUS = 0x4004
REQUEST_POWER_SYSTEM = 0x4005
REQUEST_SAFETY_SYSTEM = 0x4010
REQUEST_ENCODER = 0x4800
DATA_SYSTEM_STATUS = 0x8004
DATA_POWER_SYSTEM = 0x8005
DATA_SAFETY_SYSTEM = 0x8010
DATA_ENCODER = 0x8800

# safety-system flags (husky_base diagnostics)
SAFETY_TIMEOUT, SAFETY_LOCKOUT, SAFETY_ESTOP = 0x01, 0x02, 0x08
SAFETY_CCI, SAFETY_PSU, SAFETY_CURRENT = 0x10, 0x20, 0x40
SAFETY_NAMES = {SAFETY_TIMEOUT: "mcu command timeout", SAFETY_LOCKOUT: "lockout", SAFETY_ESTOP: "e-stop",
                SAFETY_CCI: "paused", SAFETY_PSU: "no battery", SAFETY_CURRENT: "current limit"}

ACK_RESULTS = {1: "bad checksum", 2: "bad message type", 4: "bad message format", 8: "range error",
               16: "requested frequency too high", 32: "too many subscriptions"}


def _table() -> list[int]:
    out = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
        out.append(c & 0xFFFF)
    return out


_CRC = _table()


def crc16(data: bytes | bytearray, init: int = 0xFFFF) -> int:
    crc = init
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC[((crc >> 8) ^ b) & 0xFF]
    return crc


class FrameError(ValueError):
    pass


@dataclass(frozen=True)
class Frame:
    type: int
    payload: bytes = b""
    timestamp: int = 0
    flags: int = 0
    version: int = 0

    def encode(self) -> bytes:
        n = HEADER_LEN + len(self.payload) + CRC_LEN
        if n > MAX_FRAME:
            raise FrameError(f"payload of {len(self.payload)} bytes does not fit a frame")
        length = n - 3
        head = struct.pack("<BBBBIBHB", SOH, length, (~length) & 0xFF, self.version, self.timestamp & 0xFFFFFFFF,
                           self.flags, self.type, STX)
        body = head + self.payload
        return body + struct.pack("<H", crc16(body))

    @property
    def is_data(self) -> bool:
        return 0x8000 <= self.type < 0xC000

    def ack_result(self) -> int:
        """The result code of an acknowledgement (0 accepted); 0xFFFF when the payload has none."""
        return struct.unpack_from("<H", self.payload)[0] if len(self.payload) >= 2 else 0xFFFF


def decode(raw: bytes) -> Frame:
    """One complete frame; FrameError naming what is wrong."""
    if len(raw) < MIN_FRAME:
        raise FrameError(f"{len(raw)} bytes: shorter than a frame")
    soh, length, comp, version, ts, flags, typ, stx = struct.unpack_from("<BBBBIBHB", raw)
    if soh != SOH or stx != STX:
        raise FrameError("no SOH/STX")
    if length ^ comp != 0xFF or length + 3 != len(raw):
        raise FrameError("length does not match its complement or the frame")
    if crc16(raw[:-2]) != struct.unpack_from("<H", raw, len(raw) - 2)[0]:
        raise FrameError(f"CRC is wrong (type 0x{typ:04x})")
    return Frame(typ, bytes(raw[HEADER_LEN:-2]), ts, flags, version)


@dataclass
class FrameReader:
    """Bytes in any chunks -> frames; resynchronises on SOH after garbage, counts what it drops."""

    buf: bytearray = field(default_factory=bytearray)
    garbled_bytes: int = 0
    bad_frames: int = 0

    def feed(self, data: bytes) -> list[Frame]:
        self.buf += data
        out: list[Frame] = []
        while True:
            i = self.buf.find(bytes([SOH]))
            if i < 0:
                self.garbled_bytes += len(self.buf)
                self.buf.clear()
                return out
            if i:
                self.garbled_bytes += i
                del self.buf[:i]
            if len(self.buf) < 3:
                return out
            length, comp = self.buf[1], self.buf[2]
            if length ^ comp != 0xFF or length + 3 < MIN_FRAME:
                self.garbled_bytes += 1
                del self.buf[:1]
                continue
            n = length + 3
            if len(self.buf) < n:
                return out
            raw = bytes(self.buf[:n])
            try:
                out.append(decode(raw))
                del self.buf[:n]
            except FrameError:
                self.bad_frames += 1
                del self.buf[:1]  # a corrupted frame: look for the next SOH inside it


# ------------------------------------------------------------------ messages


def _scaled(x: float, scale: float, lo: int, hi: int) -> int:
    """Clearpath's ftob: the double product truncated toward zero; saturated (not wrapped) to [lo, hi]."""
    v = x * scale
    if v != v:  # NaN: nothing sensible to send
        raise FrameError(f"cannot encode {x!r}")
    if v >= hi:
        return hi
    if v <= lo:
        return lo
    return int(v)  # toward zero, as C's conversion of a double to an integer


def _i16(x: float, scale: float) -> int:
    return _scaled(x, scale, -32768, 32767)


def _i32(x: float, scale: float) -> int:
    return _scaled(x, scale, -(2**31), 2**31 - 1)


def _unpack(fmt: str, f: Frame, what: str) -> tuple:
    """The payload as ``fmt``, exactly; FrameError naming the message otherwise."""
    if len(f.payload) != struct.calcsize(fmt):
        raise FrameError(f"{what}: {len(f.payload)} bytes, expected {struct.calcsize(fmt)}")
    return struct.unpack(fmt, f.payload)


def set_wheel_speeds(left_mps: float, right_mps: float, left_accel: float, right_accel: float) -> Frame:
    return Frame(SET_DIFF_WHEEL_SPEEDS, struct.pack("<hhhh", _i16(left_mps, 100), _i16(right_mps, 100),
                                                    _i16(left_accel, 100), _i16(right_accel, 100)))


def set_max_speed(forward_mps: float, reverse_mps: float) -> Frame:
    return Frame(SET_MAX_SPEED, struct.pack("<hh", _i16(forward_mps, 100), _i16(reverse_mps, 100)))


def set_max_accel(forward_mps2: float, reverse_mps2: float) -> Frame:
    return Frame(SET_MAX_ACCEL, struct.pack("<hh", _i16(forward_mps2, 100), _i16(reverse_mps2, 100)))


def request(kind: int, freq_hz: int = 0) -> Frame:
    """A request for data ``kind`` (a REQUEST_* type): once (0) or at ``freq_hz``."""
    return Frame(kind, struct.pack("<H", freq_hz))


def ack(of: Frame, result: int = 0) -> Frame:
    return Frame(of.type, struct.pack("<H", result))


def wheel_speeds(f: Frame) -> tuple[float, float, float, float]:
    """SET_DIFF_WHEEL_SPEEDS: left, right speed (m/s), left, right acceleration (m/s^2)."""
    l, r, la, ra = _unpack("<hhhh", f, "wheel speeds")
    return l / 100, r / 100, la / 100, ra / 100


def limits(f: Frame) -> tuple[float, float]:
    """SET_MAX_SPEED / SET_MAX_ACCEL: forward, reverse (m/s or m/s^2)."""
    a, b = _unpack("<hh", f, "max speed" if f.type == SET_MAX_SPEED else "max acceleration")
    return a / 100, b / 100


def request_frequency(f: Frame) -> int:
    """A request's frequency (Hz; 0 = once). An empty payload is a single request."""
    if not f.payload:
        return 0
    return _unpack("<H", f, "request")[0]


def encoders(f: Frame) -> tuple[list[float], list[float]]:
    """(travels m, speeds m/s) per encoder: count u8, int32 travels (x1000), int16 speeds (x1000)."""
    p = f.payload
    if not p:
        raise FrameError("encoder data without a count")
    n = p[0]
    if len(p) != 1 + 6 * n:
        raise FrameError(f"encoder data: {len(p)} bytes for {n} encoders")
    travels = [t / 1000 for t in struct.unpack_from(f"<{n}i", p, 1)]  # length checked above
    speeds = [s / 1000 for s in struct.unpack_from(f"<{n}h", p, 1 + 4 * n)]
    return travels, speeds


def encoder_data(travels: list[float], speeds: list[float]) -> Frame:
    n = len(travels)
    return Frame(DATA_ENCODER, struct.pack(f"<B{n}i{n}h", n, *[_i32(t, 1000) for t in travels],
                                           *[_i16(s, 1000) for s in speeds]))


@dataclass
class SystemStatus:
    uptime_ms: int
    voltages: list[float]
    currents: list[float]
    temperatures: list[float]


def system_status(f: Frame) -> SystemStatus:
    p = f.payload
    try:
        up = struct.unpack_from("<I", p)[0]
        off, lists = 4, []
        for _ in range(3):
            n = p[off]
            lists.append([v / 100 for v in struct.unpack_from(f"<{n}h", p, off + 1)])
            off += 1 + 2 * n
    except (struct.error, IndexError):
        raise FrameError(f"system status: {len(p)} bytes do not hold its lists") from None
    if off != len(p):
        raise FrameError(f"system status: {len(p) - off} bytes too many")
    return SystemStatus(up, *lists)


def system_status_data(s: SystemStatus) -> Frame:
    parts = [struct.pack("<I", s.uptime_ms)]
    for lst in (s.voltages, s.currents, s.temperatures):
        parts.append(struct.pack(f"<B{len(lst)}h", len(lst), *[_i16(v, 100) for v in lst]))
    return Frame(DATA_SYSTEM_STATUS, b"".join(parts))


def power_system(f: Frame) -> list[float]:
    """Charge estimate (0..1) per battery."""
    p = f.payload
    if not p or len(p) != 1 + 5 * p[0]:
        raise FrameError(f"power system: {len(p)} bytes")
    n = p[0]
    return [c / 100 for c in struct.unpack_from(f"<{n}h", p, 1)]


def power_system_data(charges: list[float], capacity_wh: int = 400) -> Frame:
    n = len(charges)
    return Frame(DATA_POWER_SYSTEM, struct.pack(f"<B{n}h{n}h{n}B", n, *[_i16(c, 100) for c in charges],
                                                *[capacity_wh] * n, *[0xC1] * n))


def safety_flags(f: Frame) -> int:
    return _unpack("<H", f, "safety system")[0]


def safety_data(flags: int) -> Frame:
    return Frame(DATA_SAFETY_SYSTEM, struct.pack("<H", flags))


def flag_names(flags: int) -> list[str]:
    return [name for bit, name in SAFETY_NAMES.items() if flags & bit]

"""NovAtel OEM7 ASCII logs -> ``gps/rtk``: ``#INSPVAA`` (position, velocity, attitude of the SPAN
INS), ``#BESTPOSA`` (the GNSS solution: type and standard deviations), ``#INSSTDEVA`` (the INS
standard deviations); short headers (``%INSPVASA``) too.

A log is ``#NAME,port,sequence,idle,time status,week,seconds,receiver status,reserved,version;
fields*crc32``. The CRC-32 (reflected polynomial 0xEDB88320, initial value 0, no final XOR, over
the bytes between ``#`` and ``*``) is checked before anything is read. ``NovatelDecoder`` emits
one ``RtkFix`` per INSPVA, with the newest standard deviations and solution type attached (or
per BESTPOS when the receiver has no INS).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

from ...schemas import RtkFix


class NovatelError(ValueError):
    """A line that is not a valid NovAtel ASCII log: bad CRC, wrong field count, garbage."""


def crc32(data: bytes) -> int:
    """NovAtel's CRC-32: zlib's with initial value 0 and no final XOR."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


@dataclass
class Log:
    name: str  # e.g. INSPVAA (ASCII, long header) or INSPVASA (short header)
    header: list[str]
    fields: list[str]
    week: int = 0
    seconds: float = 0.0


def parse(line: str) -> Log:
    text = line.strip()
    if not text or text[0] not in "#%":
        raise NovatelError(f"not a NovAtel ASCII log (no '#' or '%'): {text[:40]!r}")
    body, star, crc_text = text[1:].rpartition("*")
    if not star:
        raise NovatelError(f"no CRC (no '*'): {text[:60]!r}")
    try:
        want = int(crc_text, 16)
    except ValueError:
        raise NovatelError(f"CRC {crc_text[:12]!r} is not hexadecimal") from None
    if len(crc_text) > 8 or crc32(body.encode("ascii", "replace")) != want:
        raise NovatelError(f"CRC mismatch ({crc_text!r}): {text[:60]!r}")
    head, semi, rest = body.partition(";")
    if not semi:
        raise NovatelError(f"no ';' between header and fields: {text[:60]!r}")
    header = head.split(",")
    log = Log(header[0].upper(), header[1:], rest.split(","))
    try:
        if text[0] == "#":  # long header: port, seq, idle, time status, week, seconds, ...
            log.week, log.seconds = int(header[5]), float(header[6])
        else:  # short header: week, seconds
            log.week, log.seconds = int(header[1]), float(header[2])
    except (IndexError, ValueError):
        raise NovatelError(f"{log.name}: header has no GPS week and seconds") from None
    return log


def _floats(log: Log, idx: range | list[int], need: int) -> list[float]:
    if len(log.fields) < need:
        raise NovatelError(f"{log.name}: {len(log.fields)} fields, expected at least {need}")
    try:
        return [float(log.fields[i]) for i in idx]
    except ValueError as e:
        raise NovatelError(f"{log.name}: {e}") from None


@dataclass
class InsPva:
    week: int
    seconds: float
    lat_deg: float
    lon_deg: float
    height_m: float
    north_mps: float
    east_mps: float
    up_mps: float
    roll_deg: float
    pitch_deg: float
    azimuth_deg: float
    status: str


def inspva(log: Log) -> InsPva:
    """INSPVA(S): week, seconds, lat, lon, height, north/east/up velocity, roll, pitch, azimuth, status."""
    v = _floats(log, range(1, 11), 12)
    week = int(float(log.fields[0]))
    lat, lon = v[1], v[2]
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise NovatelError(f"{log.name}: position out of range: {lat}, {lon}")
    return InsPva(week, v[0], lat, lon, v[3], v[4], v[5], v[6], v[7], v[8], v[9] % 360.0, log.fields[11].strip())


@dataclass
class BestPos:
    solution_status: str
    position_type: str
    lat_deg: float
    lon_deg: float
    height_m: float  # ellipsoidal: height above mean sea level + undulation
    lat_std_m: float
    lon_std_m: float
    height_std_m: float


def bestpos(log: Log) -> BestPos:
    """BESTPOS: status, type, lat, lon, height (MSL), undulation, datum, lat/lon/height std."""
    v = _floats(log, [2, 3, 4, 5, 7, 8, 9], 10)
    if not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180):
        raise NovatelError(f"{log.name}: position out of range: {v[0]}, {v[1]}")
    return BestPos(log.fields[0], log.fields[1], v[0], v[1], v[2] + v[3], abs(v[4]), abs(v[5]), abs(v[6]))


@dataclass
class NovatelDecoder:
    """Lines in, ``RtkFix`` out; counts what it refused."""

    pos: BestPos | None = None
    att_std: tuple[float, float, float] | None = None  # roll, pitch, azimuth std (INSSTDEV)
    pos_std: tuple[float, float, float] | None = None  # lat, lon, height std (INSSTDEV)
    logs: int = 0
    bad: int = 0
    last_error: str = ""
    counts: dict = field(default_factory=dict)

    def feed(self, line: str, now_ns: int) -> RtkFix | None:
        try:
            log = parse(line)
            name = log.name[:-1] if log.name.endswith("A") else log.name  # INSPVAA -> INSPVA, INSPVASA -> INSPVAS
            name = name[:-1] if name.endswith("S") and name[:-1] in ("INSPVA", "INSSTDEV") else name
            self.logs += 1
            self.counts[name] = self.counts.get(name, 0) + 1
            if name == "BESTPOS":
                self.pos = bestpos(log)
                if self.counts.get("INSPVA", 0) == 0:
                    return self._from_bestpos(self.pos, log, now_ns)
            elif name == "INSSTDEV":
                v = _floats(log, range(0, 9), 9)
                self.pos_std, self.att_std = (v[0], v[1], v[2]), (v[6], v[7], v[8])
            elif name == "INSPVA":
                return self._from_inspva(inspva(log), now_ns)
        except NovatelError as e:
            self.bad += 1
            self.last_error = str(e)
        return None

    def _from_inspva(self, p: InsPva, now_ns: int) -> RtkFix:
        lat_s, lon_s, h_s = self.pos_std or ((self.pos.lat_std_m, self.pos.lon_std_m, self.pos.height_std_m)
                                              if self.pos else (0.0, 0.0, 0.0))
        r_s, p_s, a_s = self.att_std or (0.0, 0.0, 0.0)
        good = p.status in ("INS_SOLUTION_GOOD", "INS_ALIGNMENT_COMPLETE", "INS_SOLUTION_FREE")
        return RtkFix(stamp_ns=now_ns, frame_id="ins", lat_deg=p.lat_deg, lon_deg=p.lon_deg, height_m=p.height_m,
                      roll_deg=p.roll_deg, pitch_deg=p.pitch_deg, azimuth_deg=p.azimuth_deg, north_mps=p.north_mps,
                      east_mps=p.east_mps, up_mps=p.up_mps, lat_std_m=abs(lat_s), lon_std_m=abs(lon_s),
                      height_std_m=abs(h_s), roll_std_deg=abs(r_s), pitch_std_deg=abs(p_s), azimuth_std_deg=abs(a_s),
                      pos_type=self.pos.position_type if self.pos else "", ins_status=p.status, gps_week=p.week,
                      gps_seconds=p.seconds, valid=good)

    @staticmethod
    def _from_bestpos(b: BestPos, log: Log, now_ns: int) -> RtkFix:
        return RtkFix(stamp_ns=now_ns, frame_id="gnss", lat_deg=b.lat_deg, lon_deg=b.lon_deg, height_m=b.height_m,
                      lat_std_m=b.lat_std_m, lon_std_m=b.lon_std_m, height_std_m=b.height_std_m,
                      pos_type=b.position_type, ins_status="", gps_week=log.week, gps_seconds=log.seconds,
                      valid=b.solution_status == "SOL_COMPUTED")

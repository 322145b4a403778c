"""NovAtel OEM7 ASCII logs -> ``gps/rtk``: ``#INSPVAA`` and ``#INSPVAXA`` (position, velocity,
attitude of the SPAN INS; the X form with standard deviations), ``#BESTPOSA`` and
``#BESTGNSSPOSA`` (the GNSS solution: type and standard deviations), ``#INSSTDEVA`` (the INS
standard deviations); short headers (``%INSPVASA``) too.

A log is ``#NAME,port,sequence,idle,time status,week,seconds,receiver status,reserved,version;
fields*crc32``. The CRC-32 (reflected polynomial 0xEDB88320, initial value 0, no final XOR, over
the bytes between ``#`` and ``*``) is checked before anything is read. Each ``#`` or ``%`` in a line
starts a candidate log, so a command prompt (``[COM1]#INSPVAA...``) or noise before it is
skipped. ``NovatelDecoder.feed`` never raises: every candidate is counted by outcome
(``counts.OUTCOMES``), every number must be finite and in range, and a fix is valid only for the
solution and INS statuses in ``GOOD_INS_STATUS`` / ``GOOD_POS_TYPES`` / ``SOL_COMPUTED``.

It emits one ``RtkFix`` per INSPVA / INSPVAX, with the standard deviations and solution type of
the newest INSSTDEV / BESTPOS attached while they are at most ``FRESH_S`` old in GPS time (or per
BESTPOS / BESTGNSSPOS when the receiver logs no INS solution).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

from pydantic import ValidationError

from schemas import RtkFix
from vinenav.hardware.gnss.counts import FieldError, Outcomes, number

FRESH_S = 2.0  # standard deviations / solution type older than this (GPS time) are not attached
WEEK_SECONDS = 604800.0

#: INS statuses of INSPVA(X) whose position is used (OEM7 manual, "Inertial Solution Status")
GOOD_INS_STATUS = frozenset({"INS_SOLUTION_GOOD", "INS_SOLUTION_FREE", "INS_ALIGNMENT_COMPLETE"})
#: position types of BESTPOS / BESTGNSSPOS / INSPVAX that are a computed solution of the rover
GOOD_POS_TYPES = frozenset({
    "SINGLE", "PSRDIFF", "WAAS", "L1_FLOAT", "IONOFREE_FLOAT", "NARROW_FLOAT", "L1_INT", "WIDE_INT", "NARROW_INT",
    "RTK_DIRECT_INS", "INS_SBAS", "INS_PSRSP", "INS_PSRDIFF", "INS_RTKFLOAT", "INS_RTKFIXED", "PPP_CONVERGING", "PPP",
    "INS_PPP_CONVERGING", "INS_PPP", "PPP_BASIC_CONVERGING", "PPP_BASIC", "INS_PPP_BASIC_CONVERGING", "INS_PPP_BASIC",
})
#: logs a SPAN receiver commonly sends that this decoder knows and does not use
IGNORED = frozenset({
    "BESTXYZ", "BESTVEL", "BESTGNSSVEL", "HEADING", "HEADING2", "DUALANTENNAHEADING", "CORRIMUDATA", "CORRIMUS",
    "INSCOV", "INSATT", "INSPOS", "INSVEL", "INSSPD", "INSUPDATESTATUS", "INSCONFIG", "RAWIMU", "RAWIMUX", "RAWIMUSX",
    "TIME", "RXSTATUS", "RXCONFIG", "VERSION", "PSRPOS", "RTKPOS", "MATCHEDPOS", "GPGGA", "RANGE", "GPSEPHEM",
    "LOGLIST", "PASHR", "TILTDATA", "IMURATEPVA", "IMURATECORRIMUS", "SYNCHEADING", "PPPPOS", "BESTUTM",
})


class NovatelError(ValueError):
    """A line that is not a valid NovAtel ASCII log: bad CRC, wrong field count, garbage."""

    def __init__(self, message: str, outcome: str = "bad_field"):
        super().__init__(message)
        self.outcome = outcome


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

    @property
    def base(self) -> str:
        """INSPVAA -> INSPVA, INSPVASA -> INSPVA, INSSTDEVSA -> INSSTDEV, BESTGNSSPOSA -> BESTGNSSPOS."""
        n = self.name[:-1] if self.name.endswith("A") else self.name
        if n.endswith("S") and n[:-1] in ("INSPVA", "INSSTDEV", "INSCOV", "CORRIMUDATA", "RAWIMU", "INSATT"):
            n = n[:-1]
        return n


def parse(line: str) -> Log:
    """One log (from its ``#`` or ``%``), CRC checked; NovatelError naming what is wrong."""
    text = line.strip()
    if not text or text[0] not in "#%":
        raise NovatelError(f"not a NovAtel ASCII log (no '#' or '%'): {text[:40]!r}", "garbage")
    body, star, crc_text = text[1:].rpartition("*")
    if not star:
        raise NovatelError(f"no CRC (no '*'): {text[:60]!r}", "bad_checksum")
    crc_text = crc_text.strip()
    if len(crc_text) != 8 or any(c not in "0123456789abcdefABCDEF" for c in crc_text):
        raise NovatelError(f"CRC {crc_text[:12]!r} is not 8 hexadecimal digits", "bad_checksum")
    if crc32(body.encode("latin-1", "replace")) != int(crc_text, 16):
        raise NovatelError(f"CRC mismatch ({crc_text!r}): {text[:60]!r}", "bad_checksum")
    head, semi, rest = body.partition(";")
    if not semi:
        raise NovatelError(f"no ';' between header and fields: {text[:60]!r}")
    header = head.split(",")
    log = Log(header[0].upper(), header[1:], rest.split(","))
    try:
        week, secs = (header[5], header[6]) if text[0] == "#" else (header[1], header[2])
    except IndexError:
        raise NovatelError(f"{log.name}: header has no GPS week and seconds") from None
    try:
        log.week = int(number(week, "GPS week", 0, 9999))
        log.seconds = number(secs, "GPS seconds", 0, WEEK_SECONDS)
    except FieldError as e:
        raise NovatelError(f"{log.name}: header {e}", e.outcome) from None
    return log


def _floats(log: Log, idx, need: int) -> list[float]:
    if len(log.fields) < need:
        raise NovatelError(f"{log.name}: {len(log.fields)} fields, expected at least {need}")
    try:
        return [number(log.fields[i], f"field {i}") for i in idx]
    except FieldError as e:
        raise NovatelError(f"{log.name}: {e}", e.outcome) from None


def _position(log: Log, lat: float, lon: float, height: float, solved: bool = True) -> None:
    """Position and height within range; 0, 0 only where the log says it has no solution yet
    (``solved`` False: an INS aligning, a receiver with too few observations), which it reports so."""
    if not solved and lat == 0.0 and lon == 0.0:
        return
    if not (-90 <= lat <= 90 and -180 <= lon <= 180) or (lat == 0.0 and lon == 0.0):
        raise NovatelError(f"{log.name}: position out of range: {lat}, {lon}", "out_of_range")
    if not -1000.0 <= height <= 10000.0:
        raise NovatelError(f"{log.name}: height {height} m out of range", "out_of_range")


def _std(log: Log, values: list[float]) -> None:
    if any(not 0.0 <= v <= 1e4 for v in values):
        raise NovatelError(f"{log.name}: a standard deviation outside [0, 1e4]: {values}", "out_of_range")


@dataclass
class InsPva:
    week: int
    seconds: float
    lat_deg: float
    lon_deg: float
    height_m: float  # ellipsoidal
    north_mps: float
    east_mps: float
    up_mps: float
    roll_deg: float
    pitch_deg: float
    azimuth_deg: float
    status: str
    pos_type: str = ""
    std: tuple[float, ...] | None = None  # lat, lon, height (m), roll, pitch, azimuth (deg): INSPVAX only


def _attitude(log: Log, roll: float, pitch: float, azimuth: float, speeds: list[float]) -> None:
    if not (-180 <= roll <= 180 and -90 <= pitch <= 90 and -360 <= azimuth <= 360):
        raise NovatelError(f"{log.name}: attitude out of range: {roll}, {pitch}, {azimuth}", "out_of_range")
    if any(abs(v) > 1000.0 for v in speeds):
        raise NovatelError(f"{log.name}: velocity out of range: {speeds}", "out_of_range")


def inspva(log: Log) -> InsPva:
    """INSPVA(S): week, seconds, lat, lon, height, north/east/up velocity, roll, pitch, azimuth, status."""
    v = _floats(log, range(0, 11), 12)
    week, lat, lon = v[0], v[2], v[3]
    if week != int(week) or not 0 <= week <= 9999 or not 0 <= v[1] <= WEEK_SECONDS:
        raise NovatelError(f"{log.name}: GPS time {week} {v[1]} out of range", "out_of_range")
    _position(log, lat, lon, v[4], log.fields[11].strip() in GOOD_INS_STATUS)
    _attitude(log, v[8], v[9], v[10], v[5:8])
    return InsPva(int(week), v[1], lat, lon, v[4], v[5], v[6], v[7], v[8], v[9], v[10] % 360.0, log.fields[11].strip())


def inspvax(log: Log) -> InsPva:
    """INSPVAX: INS status, position type, lat, lon, height (MSL), undulation, north/east/up velocity,
    roll, pitch, azimuth, lat/lon/height std, north/east/up velocity std, roll/pitch/azimuth std, ..."""
    v = _floats(log, range(2, 21), 21)
    lat, lon, height = v[0], v[1], v[2] + v[3]  # MSL + undulation = ellipsoidal
    _position(log, lat, lon, height, log.fields[0].strip() in GOOD_INS_STATUS)
    _attitude(log, v[7], v[8], v[9], v[4:7])
    std = (v[10], v[11], v[12], v[16], v[17], v[18])
    _std(log, list(v[10:19]))
    return InsPva(log.week, log.seconds, lat, lon, height, v[4], v[5], v[6], v[7], v[8], v[9] % 360.0,
                  log.fields[0].strip(), log.fields[1].strip(), std)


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
    seconds: float = 0.0  # GPS seconds of the log

    @property
    def good(self) -> bool:
        return self.solution_status == "SOL_COMPUTED" and self.position_type in GOOD_POS_TYPES


def bestpos(log: Log) -> BestPos:
    """BESTPOS / BESTGNSSPOS: status, type, lat, lon, height (MSL), undulation, datum, lat/lon/height std."""
    v = _floats(log, [2, 3, 4, 5, 7, 8, 9], 10)
    _position(log, v[0], v[1], v[2] + v[3], log.fields[0].strip() == "SOL_COMPUTED")
    _std(log, v[4:7])
    return BestPos(log.fields[0].strip(), log.fields[1].strip(), v[0], v[1], v[2] + v[3], v[4], v[5], v[6],
                   log.seconds)


def _age(a_s: float, b_s: float) -> float:
    """How far apart two GPS times of week are, either way round, across the week's end."""
    d = (a_s - b_s) % WEEK_SECONDS
    return min(d, WEEK_SECONDS - d)


class NovatelDecoder(Outcomes):
    """Lines in, ``RtkFix`` out; every log counted by outcome."""

    def __init__(self):
        super().__init__()
        self.pos: BestPos | None = None  # newest BESTPOS (or BESTGNSSPOS where no BESTPOS comes)
        self.ins_std: tuple[float, ...] | None = None  # INSSTDEV: lat, lon, height, roll, pitch, azimuth
        self.ins_std_s = 0.0
        self.ins_logs = 0  # INSPVA / INSPVAX seen: BESTPOS no longer published on its own

    def feed(self, line: str, now_ns: int) -> list[RtkFix]:
        """Every log in ``line``; the fixes it gave. Never raises."""
        self.line_outcomes = []
        starts = [i for i, c in enumerate(line) if c in "#%"]
        if not starts:
            if "$" in line and "*" in line:
                self.count("ignored", "an NMEA sentence on the NovAtel port", kind="NMEA")
            else:
                self.count("garbage", f"not a NovAtel ASCII log (no '#' or '%'): {line[:40]!r}")
            return []
        fixes = []
        for a, b in zip(starts, starts[1:] + [len(line)]):
            try:
                fix = self._log(parse(line[a:b]), now_ns)
            except NovatelError as e:
                self.count(e.outcome, str(e))
                continue
            if fix is not None:
                fixes.append(fix)
        return fixes

    def _log(self, log: Log, now_ns: int) -> RtkFix | None:
        name = log.base
        if name in ("INSPVA", "INSPVAX"):
            p = inspva(log) if name == "INSPVA" else inspvax(log)
            self.ins_logs += 1
            return self._publish(self._from_ins(p, now_ns), name, p.status)
        if name in ("BESTPOS", "BESTGNSSPOS"):
            b = bestpos(log)
            if name == "BESTPOS" or self.pos is None or _age(log.seconds, self.pos.seconds) > FRESH_S:
                self.pos = b
            if self.ins_logs == 0 and (name == "BESTPOS" or self.pos is b):
                return self._publish(self._from_bestpos(b, log, now_ns), name, b.position_type)
            self.count("aux", kind=name)
        elif name == "INSSTDEV":
            v = _floats(log, range(0, 9), 9)
            _std(log, v)
            self.ins_std, self.ins_std_s = (v[0], v[1], v[2], v[6], v[7], v[8]), log.seconds
            self.count("aux", kind=name)
        elif name in IGNORED:
            self.count("ignored", kind=name)
        else:
            self.count("unknown", f"unknown log {log.name[:20]!r}", kind=log.name[:20])
        return None

    def _publish(self, fix: RtkFix | None, name: str, status: str) -> RtkFix | None:
        if fix is None:
            return None
        self.count("fix" if fix.valid else "no_fix", f"{name} {status}", kind=name)
        return fix

    def _from_ins(self, p: InsPva, now_ns: int) -> RtkFix | None:
        pos = self.pos if self.pos is not None and _age(p.seconds, self.pos.seconds) <= FRESH_S else None
        if p.std is not None:
            std = p.std
        elif self.ins_std is not None and _age(p.seconds, self.ins_std_s) <= FRESH_S:
            std = self.ins_std
        elif pos is not None:
            std = (pos.lat_std_m, pos.lon_std_m, pos.height_std_m, 0.0, 0.0, 0.0)
        else:
            std = (0.0,) * 6
        pos_type = p.pos_type or (pos.position_type if pos else "")
        good = p.status in GOOD_INS_STATUS and (pos_type == "" or pos_type in GOOD_POS_TYPES)
        try:
            return RtkFix(stamp_ns=now_ns, frame_id="ins", lat_deg=p.lat_deg, lon_deg=p.lon_deg, height_m=p.height_m,
                          roll_deg=p.roll_deg, pitch_deg=p.pitch_deg, azimuth_deg=p.azimuth_deg, north_mps=p.north_mps,
                          east_mps=p.east_mps, up_mps=p.up_mps, lat_std_m=std[0], lon_std_m=std[1], height_std_m=std[2],
                          roll_std_deg=std[3], pitch_std_deg=std[4], azimuth_std_deg=std[5], pos_type=pos_type,
                          ins_status=p.status, gps_week=p.week, gps_seconds=p.seconds, valid=good)
        except ValidationError as e:
            raise NovatelError(f"INSPVA fix refused: {e.errors()[0]['msg']}", "out_of_range") from None

    @staticmethod
    def _from_bestpos(b: BestPos, log: Log, now_ns: int) -> RtkFix:
        try:
            return RtkFix(stamp_ns=now_ns, frame_id="gnss", lat_deg=b.lat_deg, lon_deg=b.lon_deg, height_m=b.height_m,
                          lat_std_m=b.lat_std_m, lon_std_m=b.lon_std_m, height_std_m=b.height_std_m,
                          pos_type=b.position_type, ins_status="", gps_week=log.week, gps_seconds=log.seconds,
                          valid=b.good)
        except ValidationError as e:
            raise NovatelError(f"BESTPOS fix refused: {e.errors()[0]['msg']}", "out_of_range") from None

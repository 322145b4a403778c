"""NMEA 0183 from a Swift Duro (or any receiver that speaks GGA, RMC, VTG, HDT, THS) -> ``gps/dgps``.

``DuroDecoder.feed(line, now_ns)`` never raises. Each ``$`` in a line starts a candidate sentence
(whatever came before it, a prompt or line noise, is skipped), its checksum is required and
checked, and every candidate is counted by outcome (``counts.OUTCOMES``). Fields are read by
position and range-checked: ``ddmm.mmmm`` with decimals and minutes below 60, hemispheres
``N``/``S``/``E``/``W``, finite decimal numbers only. A GGA is a valid fix only for a real solution
(quality 1-5, at least one satellite when the count is given; ``QUALITY`` below); other
qualities are published as not valid. A GGA whose satellite count is ``00`` or empty takes the
count of satellites used from the GSAs of its epoch or the last (some receivers, the Furuno
GN-80 among them, count them there only). Proprietary sentences are ignored, those without a
checksum too (SiRF's ``$PSRFTXT`` text). Altitude and speed are None when the receiver leaves them
empty.

Speed and course (RMC, VTG in its NMEA 2.3 and 2.0 forms, knots or km/h) and true heading (HDT,
THS with mode A) are kept and attached to the next GGA only while fresh for the fix's time: on
the receiver's clock when both sentences carry a UTC time, else on arrival, within ``FRESH_S``.
An empty or not-valid course/heading clears the kept one.
"""

from __future__ import annotations

import re

import pynmea2
from pydantic import ValidationError

from schemas import GnssFix
from vinenav.hardware.gnss.counts import FieldError, Outcomes, number, optional

KNOT_MPS = 1852.0 / 3600.0
FRESH_S = 0.2  # a course or heading older than this (receiver time, else arrival) is not attached
GSA_FRESH_S = 1.5  # GSA's satellite count stands in for GGA's 00 within this (a 1 Hz receiver's last epoch)
MAX_SPEED_MPS = 150.0  # a ground robot's receiver: faster is a broken field
ALT_RANGE_M = (-1000.0, 10000.0)

#: GGA fix quality -> (meaning, a valid fix?)
QUALITY: dict[int, tuple[str, bool]] = {
    0: ("no fix", False),
    1: ("GPS (single point)", True),
    2: ("DGPS / SBAS", True),
    3: ("PPS", True),
    4: ("RTK fixed", True),
    5: ("RTK float", True),
    6: ("dead reckoning (estimated)", False),
    7: ("manual input", False),
    8: ("simulator", False),
    9: ("non-standard (SBAS on some receivers)", False),
}

_START = re.compile(r"\$")
_PROPRIETARY = re.compile(r"\$(P[A-Z0-9]{2,9})(?:,|\Z)(?!.*\*[0-9A-Fa-f]{2})")  # a proprietary sentence without a checksum
_SENTENCE = re.compile(r"\$([A-Z0-9]{2,}(?:,[^*]*)?)\*([0-9A-Fa-f]{2})")
_LAT = re.compile(r"(\d{2})(\d{2}\.\d+)\Z")
_LON = re.compile(r"(\d{3})(\d{2}\.\d+)\Z")
_TIME = re.compile(r"(\d{2})(\d{2})(\d{2}(?:\.\d+)?)\Z")
_KNOWN = set(pynmea2.TalkerSentence.sentence_types)  # sentences pynmea2 knows: known, not used here


class NmeaError(ValueError):
    """A line that is not a valid NMEA sentence: bad checksum, missing fields, garbage."""


def checksum_ok(body: str, text: str) -> bool:
    return pynmea2.NMEASentence.checksum(body) == int(text, 16)


def parse(line: str) -> pynmea2.NMEASentence:
    """One sentence with pynmea2, checksum required; NmeaError naming what is wrong (tests, tools)."""
    text = line.strip()
    if not text.startswith("$"):
        raise NmeaError(f"not an NMEA sentence (no '$'): {text[:40]!r}")
    try:
        return pynmea2.parse(text, check=True)
    except pynmea2.ChecksumError as e:
        raise NmeaError(f"checksum: {e.args[0]}: {text[:60]!r}") from None
    except (pynmea2.ParseError, ValueError, TypeError, AttributeError, IndexError) as e:
        raise NmeaError(f"cannot parse {text[:60]!r}: {e}") from None


def _coordinate(value: str, hemi: str, pattern: re.Pattern, name: str, form: str, hemis: str, limit: float) -> float:
    m = pattern.match(value)
    if not m:
        raise FieldError(f"{name} {value[:16]!r} is not {form}")
    if hemi not in (hemis[0], hemis[1]):
        raise FieldError(f"{name} hemisphere {hemi[:4]!r} is not {hemis[0]} or {hemis[1]}")
    minutes = float(m.group(2))
    v = int(m.group(1)) + minutes / 60.0
    if minutes >= 60.0 or v > limit:
        raise FieldError(f"{name} {value} out of range", "out_of_range")
    return -v if hemi == hemis[1] else v


def latitude(value: str, hemi: str) -> float:
    """``ddmm.mmmm`` and ``N``/``S`` -> degrees; FieldError naming what is wrong."""
    return _coordinate(value, hemi, _LAT, "latitude", "ddmm.mmmm", "NS", 90.0)


def longitude(value: str, hemi: str) -> float:
    """``dddmm.mmmm`` and ``E``/``W`` -> degrees; FieldError naming what is wrong."""
    return _coordinate(value, hemi, _LON, "longitude", "dddmm.mmmm", "EW", 180.0)


def utc_seconds(value: str) -> float | None:
    """hhmmss(.ss) -> seconds of the day; None when empty."""
    if value == "":
        return None
    m = _TIME.match(value)
    if not m:
        raise FieldError(f"UTC time {value[:16]!r} is not hhmmss.ss")
    h, mi, s = int(m.group(1)), int(m.group(2)), float(m.group(3))
    if h > 23 or mi > 59 or s >= 61.0:  # 60.x: a leap second
        raise FieldError(f"UTC time {value} out of range", "out_of_range")
    return h * 3600 + mi * 60 + s


def _field(f: list[str], i: int) -> str:
    return f[i].strip() if i < len(f) else ""


class _Aux:
    """A kept speed, course or heading with the receiver time and the arrival time it came at."""

    __slots__ = ("value", "utc_s", "arrival_ns")

    def __init__(self):
        self.value: float | None = None
        self.utc_s: float | None = None
        self.arrival_ns = -(10**19)

    def set(self, value: float | None, utc_s: float | None, now_ns: int) -> None:
        self.value, self.utc_s, self.arrival_ns = value, utc_s, now_ns

    def fresh(self, utc_s: float | None, now_ns: int) -> float | None:
        if self.value is None:
            return None
        if utc_s is not None and self.utc_s is not None:
            age = (utc_s - self.utc_s) % 86400.0
        else:
            age = (now_ns - self.arrival_ns) * 1e-9
        return self.value if 0.0 <= age <= FRESH_S else None


class DuroDecoder(Outcomes):
    """Lines in, ``GnssFix`` out (one per GGA); every sentence counted by outcome."""

    def __init__(self):
        super().__init__()
        self.speed, self.course, self.heading = _Aux(), _Aux(), _Aux()
        self._gsa_epoch = 0  # satellites used, summed over the GSAs since the last GGA (one per constellation)
        self.gsa_sats = _Aux()  # the count of the last epoch's GSAs, for a GGA that says 00

    def feed(self, line: str, now_ns: int) -> list[GnssFix]:
        """Every sentence in ``line``; the fixes (valid or not) its GGAs gave. Never raises."""
        self.line_outcomes = []
        fixes: list[GnssFix] = []
        starts = [m.start() for m in _START.finditer(line)]
        if not starts:
            self.count("garbage", f"not an NMEA sentence (no '$'): {line[:40]!r}")
            return fixes
        for a, b in zip(starts, starts[1:] + [len(line)]):
            fix = self._candidate(line[a:b], now_ns)
            if fix is not None:
                fixes.append(fix)
        return fixes

    def _candidate(self, text: str, now_ns: int) -> GnssFix | None:
        m = _SENTENCE.match(text)
        if not m and (p := _PROPRIETARY.match(text)):  # $PSRFTXT and the like: text with no checksum, not used
            self.count("ignored", kind=p.group(1))
            return None
        if not m:
            self.count("bad_checksum", f"no '*hh' checksum or no address: {text[:60]!r}")
            return None
        body, cs = m.group(1), m.group(2)
        if not checksum_ok(body, cs):
            self.count("bad_checksum", f"checksum {cs} wrong: {text[:60]!r}")
            return None
        address, *f = body.split(",")
        if address.startswith("P"):  # proprietary ($PUBX, $PMTK, $PASHR, $PSTM..., ...)
            self.count("ignored", kind=address)
            return None
        kind = address[2:] if len(address) == 5 else address
        try:
            if kind == "GGA":
                return self._gga(f, now_ns)
            if kind == "RMC":
                self._rmc(f, now_ns)
            elif kind == "VTG":
                self._vtg(f, now_ns)
            elif kind == "HDT":
                self._heading(f, now_ns, "HDT", valid=_field(f, 1) in ("T", ""))
            elif kind == "THS":
                self._heading(f, now_ns, "THS", valid=_field(f, 1) == "A")
            elif kind == "GSA":
                self._gsa(f, now_ns)
            elif len(address) == 5 and kind in _KNOWN:
                self.count("ignored", kind=kind)
            else:
                self.count("unknown", f"unknown sentence type {address[:10]!r}", kind=address[:10])
        except FieldError as e:
            self.count(e.outcome, f"{address}: {e}", kind=kind)
        return None

    def _gga(self, f: list[str], now_ns: int) -> GnssFix | None:
        if len(f) < 6:
            raise FieldError(f"{len(f)} fields, expected at least 6")
        q = _field(f, 5)
        if not (len(q) == 1 and q.isdigit()):
            raise FieldError(f"fix quality {q[:8]!r} is not a digit")
        quality = int(q)
        sats_text = _field(f, 6)
        sats = None if sats_text == "" else int(number(sats_text, "satellites", 0, 255))
        if not sats:  # some receivers (Furuno GN-80) count the satellites in GSA only
            sats = self._gsa_count(now_ns) or sats
        self._gsa_epoch = 0
        usable = QUALITY[quality][1] and sats != 0
        utc = utc_seconds(_field(f, 0))
        if not usable:
            self.count("no_fix", f"GGA quality {quality} ({QUALITY[quality][0]}), {sats} satellites", kind="GGA")
            return GnssFix(stamp_ns=now_ns, frame_id="gnss", lat_deg=0.0, lon_deg=0.0, alt_m=None, quality=quality,
                           num_sats=sats or 0, valid=False)
        lat = latitude(_field(f, 1), _field(f, 2))
        lon = longitude(_field(f, 3), _field(f, 4))
        if lat == 0.0 and lon == 0.0:
            raise FieldError("position 0, 0", "out_of_range")
        hdop = optional(_field(f, 7), "HDOP", 0.0, 99.99)
        alt = optional(_field(f, 8), "altitude", *ALT_RANGE_M)
        course, heading = self.course.fresh(utc, now_ns), self.heading.fresh(utc, now_ns)
        try:
            fix = GnssFix(stamp_ns=now_ns, frame_id="gnss", lat_deg=lat, lon_deg=lon, alt_m=alt, quality=quality,
                          num_sats=sats or 0, hdop=hdop or 0.0, speed_mps=self.speed.fresh(utc, now_ns),
                          course_deg=None if course is None else course % 360.0,
                          heading_deg=None if heading is None else heading % 360.0, valid=True)
        except ValidationError as e:  # a range this decoder does not check itself
            raise FieldError(f"fix refused: {e.errors()[0]['msg']}", "out_of_range") from None
        self.count("fix", kind="GGA")
        return fix

    def _rmc(self, f: list[str], now_ns: int) -> None:
        if len(f) < 8:
            raise FieldError(f"{len(f)} fields, expected at least 8")
        utc = utc_seconds(_field(f, 0))
        mode = _field(f, 11)  # NMEA 2.3+: A autonomous, D differential, E estimated, N not valid, ...
        if _field(f, 1) != "A" or mode in ("N", "E", "M", "S"):
            self.speed.set(None, utc, now_ns)
            self.course.set(None, utc, now_ns)
            self.count("no_fix", f"RMC status {_field(f, 1)!r} mode {mode!r}", kind="RMC")
            return
        knots = optional(_field(f, 6), "speed", 0.0, MAX_SPEED_MPS / KNOT_MPS)
        course = optional(_field(f, 7), "course", 0.0, 360.0)
        self.speed.set(None if knots is None else knots * KNOT_MPS, utc, now_ns)
        self.course.set(course, utc, now_ns)
        self.count("aux", kind="RMC")

    def _vtg(self, f: list[str], now_ns: int) -> None:
        # NMEA 2.3+: track,T,magnetic,M,knots,N,kmh,K[,mode]; NMEA 2.0 and older: track,magnetic,knots,kmh
        labelled = len(f) >= 8 and (_field(f, 1) == "T" or _field(f, 5) == "N" or _field(f, 7) == "K")
        if labelled:
            track, knots, kmh, mode = _field(f, 0), _field(f, 4), _field(f, 6), _field(f, 8)
        elif len(f) >= 4:
            track, knots, kmh, mode = _field(f, 0), _field(f, 2), _field(f, 3), ""
        else:
            raise FieldError(f"{len(f)} fields, expected 4 (NMEA 2.0) or 8 (2.3)")
        if mode in ("N", "E", "M", "S"):
            self.speed.set(None, None, now_ns)
            self.course.set(None, None, now_ns)
            self.count("no_fix", f"VTG mode {mode!r}", kind="VTG")
            return
        kn = optional(knots, "speed (knots)", 0.0, MAX_SPEED_MPS / KNOT_MPS)
        km = optional(kmh, "speed (km/h)", 0.0, MAX_SPEED_MPS * 3.6)
        speed = kn * KNOT_MPS if kn is not None else (None if km is None else km / 3.6)
        course = optional(track, "course", 0.0, 360.0)
        self.speed.set(speed, None, now_ns)
        self.course.set(course, None, now_ns)
        self.count("aux", kind="VTG")

    def _gsa(self, f: list[str], now_ns: int) -> None:
        # mode (M/A), fix (1 none, 2 2-D, 3 3-D), 12 satellite IDs, PDOP, HDOP, VDOP[, system]
        if len(f) < 14:
            raise FieldError(f"{len(f)} fields, expected at least 14")
        fix = _field(f, 1)
        used = sum(1 for i in range(2, 14) if _field(f, i)) if fix in ("2", "3") else 0
        self._gsa_epoch += used
        self.gsa_sats.set(self._gsa_epoch, None, now_ns)
        self.count("aux", kind="GSA")

    def _gsa_count(self, now_ns: int) -> int | None:
        """Satellites used by the GSAs of this epoch or the last (within ``GSA_FRESH_S``), or None."""
        if self.gsa_sats.value is None or (now_ns - self.gsa_sats.arrival_ns) * 1e-9 > GSA_FRESH_S:
            return None
        return int(self.gsa_sats.value)

    def _heading(self, f: list[str], now_ns: int, kind: str, valid: bool) -> None:
        if not f:
            raise FieldError("no heading field")
        heading = optional(_field(f, 0), "heading", 0.0, 360.0) if valid else None
        self.heading.set(heading, None, now_ns)
        if heading is None:
            self.count("no_fix", f"{kind} heading not valid ({','.join(f)[:20]!r})", kind=kind)
        else:
            self.count("aux", kind=kind)


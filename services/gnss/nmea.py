"""NMEA 0183 from a Swift Duro (or any receiver that speaks GGA, RMC, VTG, HDT) -> ``gps/dgps``.

Sentences are parsed by ``pynmea2`` with the checksum required and checked. ``DuroDecoder``
keeps the newest course and speed (RMC or VTG) and heading (HDT, filled by a dual-antenna
receiver only when its heading is RTK-fixed) and emits one ``GnssFix`` per GGA, stamped with the
arrival time the caller gives. Any talker (GP, GN, GL, ...) is accepted.
"""

from __future__ import annotations

from dataclasses import dataclass

import pynmea2

from ...schemas import GnssFix

KNOT_MPS = 1852.0 / 3600.0
STALE_NS = 2_000_000_000  # course / heading older than this are not attached to a fix


class NmeaError(ValueError):
    """A line that is not a valid NMEA sentence: bad checksum, missing fields, garbage."""


def parse(line: str) -> pynmea2.NMEASentence:
    """One sentence, checksum required; NmeaError naming what is wrong."""
    text = line.strip()
    if not text.startswith("$"):
        raise NmeaError(f"not an NMEA sentence (no '$'): {text[:40]!r}")
    try:
        return pynmea2.parse(text, check=True)
    except pynmea2.ChecksumError as e:
        raise NmeaError(f"checksum: {e.args[0]}: {text[:60]!r}") from None
    except (pynmea2.ParseError, ValueError, TypeError, AttributeError, IndexError) as e:
        raise NmeaError(f"cannot parse {text[:60]!r}: {e}") from None


@dataclass
class _Aux:
    value: float | None = None
    stamp_ns: int = -(10**19)


def _f(text) -> float | None:
    try:
        return float(text) if text not in (None, "") else None
    except (TypeError, ValueError):
        return None


class DuroDecoder:
    """Lines in, ``GnssFix`` out (one per GGA); counts what it refused."""

    def __init__(self):
        self.speed, self.course, self.heading = _Aux(), _Aux(), _Aux()
        self.sentences = 0
        self.bad = 0
        self.last_error = ""

    def _fresh(self, a: _Aux, now_ns: int) -> float | None:
        return a.value if now_ns - a.stamp_ns <= STALE_NS else None

    def feed(self, line: str, now_ns: int) -> GnssFix | None:
        try:
            msg = parse(line)
        except NmeaError as e:
            self.bad += 1
            self.last_error = str(e)
            return None
        self.sentences += 1
        kind = msg.sentence_type
        try:
            if kind == "GGA":
                return self._gga(msg, now_ns)
            if kind == "RMC":
                if msg.status == "A":
                    self._set(self.speed, _f(msg.spd_over_grnd), now_ns, KNOT_MPS)
                    self._set(self.course, _f(msg.true_course), now_ns)
            elif kind == "VTG":
                kmph = _f(msg.spd_over_grnd_kmph)
                self._set(self.speed, None if kmph is None else kmph / 3.6, now_ns)
                self._set(self.course, _f(msg.true_track), now_ns)
            elif kind == "HDT":
                self._set(self.heading, _f(msg.heading), now_ns)
        except (AttributeError, ValueError, TypeError) as e:
            self.bad += 1
            self.last_error = f"{kind}: {e}"
        return None

    @staticmethod
    def _set(a: _Aux, value: float | None, now_ns: int, scale: float = 1.0) -> None:
        if value is not None:
            a.value, a.stamp_ns = value * scale, now_ns

    def _gga(self, msg, now_ns: int) -> GnssFix | None:
        quality = int(msg.gps_qual) if str(msg.gps_qual).isdigit() else 0
        try:
            lat, lon = float(msg.latitude), float(msg.longitude)
        except (TypeError, ValueError):
            lat = lon = 0.0
        if quality == 0 or not msg.lat or not msg.lon:
            return GnssFix(stamp_ns=now_ns, frame_id="gnss", lat_deg=0.0, lon_deg=0.0, quality=0, valid=False)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            self.bad += 1
            self.last_error = f"GGA position out of range: {lat}, {lon}"
            return None
        course = self._fresh(self.course, now_ns)
        heading = self._fresh(self.heading, now_ns)
        return GnssFix(stamp_ns=now_ns, frame_id="gnss", lat_deg=lat, lon_deg=lon, alt_m=_f(msg.altitude) or 0.0,
                       quality=min(quality, 9), num_sats=int(_f(msg.num_sats) or 0),
                       hdop=max(0.0, _f(msg.horizontal_dil) or 0.0), speed_mps=self._fresh(self.speed, now_ns),
                       course_deg=None if course is None else course % 360.0,
                       heading_deg=None if heading is None else heading % 360.0, valid=True)

"""The GNSS decoders against real receiver logs (tests/data/gnss, see PROVENANCE.md there), the
line framing, the service over TCP, and fuzzing of every decoder."""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from schemas import DGPS
from vinenav.hardware.gnss import nmea, novatel
from vinenav.hardware.gnss.source import SourceError, parse_source
from vinenav.hardware.gnss.lines import LineSplitter
from vinenav.runtime import MemoryBus

DATA = Path(__file__).with_name("data") / "gnss"
NOVATEL = (DATA / "novatel-ascii-logs.txt").read_text().splitlines()


def chk_pairs(name: str) -> list[tuple[str, dict]]:
    """(the newest position sentence, GGA or RMC, before a gpsd TPV report; that report) from a
    gpsd .chk file (each input sentence echoed, then what gpsd reported)."""
    out, last = [], None
    for line in (DATA / name).read_text().splitlines():
        line = line.strip()
        if line.startswith("$") and line[3:6] in ("GGA", "RMC"):
            last = line
        elif line.startswith("{") and last is not None:
            rep = json.loads(line)
            if rep.get("class") == "TPV" and "lat" in rep:
                out.append((last, rep))
    return out


# ------------------------------------------------------------------ NovAtel OEM7 ASCII


def test_every_novatel_log_passes_its_crc_and_a_changed_byte_fails_it():
    logs = [ln for ln in NOVATEL if ln.startswith("#")]
    assert len(logs) == 12
    for ln in logs:
        novatel.parse(ln)
    bad = NOVATEL[10].replace("51.116827527", "51.116827528")
    assert bad != NOVATEL[10]
    with pytest.raises(novatel.NovatelError, match="CRC mismatch"):
        novatel.parse(bad)
    with pytest.raises(novatel.NovatelError, match="no CRC"):
        novatel.parse(NOVATEL[10].split("*")[0])


def test_inspva_and_bestpos_decode_to_the_values_the_receiver_logged():
    p = novatel.inspva(novatel.parse(NOVATEL[10]))
    assert (p.week, p.seconds) == (1264, 144088.002284950)
    assert (p.lat_deg, p.lon_deg, p.height_m) == (51.116827527, -114.037738908, 401.191547167)
    assert (p.north_mps, p.east_mps, p.up_mps) == (354.846489850, 108.429407241, -10.837482850)
    assert (p.roll_deg, p.pitch_deg, p.azimuth_deg) == (1.116219952, -3.476059035, 7.372686190)
    assert p.status == "INS_ALIGNMENT_COMPLETE"
    b = novatel.bestpos(novatel.parse(NOVATEL[0]))
    assert (b.solution_status, b.position_type) == ("SOL_COMPUTED", "SINGLE")
    assert (b.lat_deg, b.lon_deg) == (29.44391220792, -98.61476921244)
    assert b.height_m == pytest.approx(261.4344 - 26.0)  # MSL + undulation = ellipsoidal


def retimed(line: str, week: int, seconds: float) -> str:
    """A long-header log with its GPS week and seconds replaced and its CRC made again."""
    head, _, rest = line[1:].rpartition("*")[0].partition(";")
    h = head.split(",")
    h[5], h[6] = str(week), f"{seconds:.3f}"
    return novatel_log(",".join(h) + ";" + rest)


def novatel_log(body: str) -> str:
    """``#BODY*crc``: a log with a correct CRC whatever its contents."""
    return f"#{body}*{novatel.crc32(body.encode('latin-1')):08x}"


def nmea_sentence(body: str) -> str:
    """``$BODY*hh``: a sentence with a correct checksum whatever its contents."""
    cs = 0
    for c in body:
        cs ^= ord(c)
    return f"${body}*{cs:02X}"


def feed_all(dec, lines, step_ns: int = 1) -> list:
    return [f for k, ln in enumerate(lines) for f in dec.feed(ln, 1000 + k * step_ns)]


def test_the_decoder_turns_the_log_stream_into_rtk_fixes():
    dec = novatel.NovatelDecoder()
    fixes = feed_all(dec, NOVATEL)
    assert dec.bad == 0 and dec.counts["ignored"] == 5 + 7  # five NMEA lines, seven logs it does not use
    assert dec.types["BESTPOS"] == 3 and dec.types["INSPVA"] == 1 and dec.types["NMEA"] == 5
    ins = [f for f in fixes if f.frame_id == "ins"]
    assert len(ins) == 1 and len(fixes) == 4  # three BESTPOS before the first INSPVA, then INSPVA only
    f = ins[0]
    assert (f.lat_deg, f.lon_deg, f.azimuth_deg) == (51.116827527, -114.037738908, 7.372686190)
    assert f.stamp_ns == 1010 and f.gps_week == 1264  # stamped on arrival by the caller's clock
    # these example logs are years apart: nothing of the BESTPOS or INSSTDEV is attached to the INSPVA
    assert (f.pos_type, f.lat_std_m, f.roll_std_deg) == ("", 0.0, 0.0)
    # logged at the same time, the newest solution type and standard deviations are attached
    pva = NOVATEL[10]
    dec2 = novatel.NovatelDecoder()
    (f2,) = feed_all(dec2, [retimed(NOVATEL[2], 1264, 144087.5), retimed(pva, 1264, 144088.0)])[1:]
    assert (f2.pos_type, f2.lat_std_m, f2.lon_std_m) == ("NARROW_INT", 0.0135, 0.0084) and f2.valid
    (f3,) = feed_all(dec2, [retimed(NOVATEL[11], 1264, 144088.5), pva])
    assert (f3.lat_std_m, f3.roll_std_deg, f3.azimuth_std_deg) == (0.4372, 3.7503, 5.1857)


INSPVAX = ("INSPVAXA,COM1,0,73.5,FINESTEERING,1695,309428.000,00000040,4e77,43562;INS_SOLUTION_GOOD,INS_RTKFIXED,"
           "51.11637873403,-114.03825114994,1063.6093,-16.9000,-0.0134,-0.0112,0.0043,0.860937,-0.281123,"
           "31.602713,0.0104,0.0095,0.0144,0.0099,0.0089,0.0090,0.0217,0.0219,0.1122,00000003,0")
BESTGNSSPOS = ("BESTGNSSPOSA,COM1,0,78.0,FINESTEERING,1695,309428.000,00000040,6b2c,43562;SOL_COMPUTED,NARROW_INT,"
               "51.11637873403,-114.03825114994,1063.6093,-16.9000,WGS84,0.0104,0.0095,0.0144,\"AAAA\",1.000,0.000,"
               "22,20,20,19,00,01,3f,37")


def test_inspvax_and_bestgnsspos_are_decoded_with_their_standard_deviations():
    dec = novatel.NovatelDecoder()
    (g,) = dec.feed(novatel_log(BESTGNSSPOS), 1)  # a receiver with no INS log yet: the GNSS solution
    assert g.frame_id == "gnss" and g.valid and g.pos_type == "NARROW_INT"
    assert g.height_m == pytest.approx(1063.6093 - 16.9)
    (f,) = dec.feed("[COM1]" + novatel_log(INSPVAX), 2)  # behind a command prompt
    assert f.frame_id == "ins" and f.valid and (f.pos_type, f.ins_status) == ("INS_RTKFIXED", "INS_SOLUTION_GOOD")
    assert (f.lat_deg, f.lon_deg) == (51.11637873403, -114.03825114994)
    assert f.height_m == pytest.approx(1063.6093 - 16.9)  # MSL + undulation = ellipsoidal
    assert (f.lat_std_m, f.lon_std_m, f.height_std_m) == (0.0104, 0.0095, 0.0144)
    assert (f.roll_std_deg, f.pitch_std_deg, f.azimuth_std_deg) == (0.0217, 0.0219, 0.1122)
    assert (f.azimuth_deg, f.gps_week, f.gps_seconds) == (31.602713, 1695, 309428.0)
    assert dec.feed(novatel_log(BESTGNSSPOS), 3) == []  # with an INS, the GNSS solution is kept, not published
    assert dec.counts["fix"] == 2 and dec.counts["aux"] == 1 and dec.bad == 0


@pytest.mark.parametrize("status, pos_type, valid", [
    ("INS_SOLUTION_GOOD", "INS_RTKFIXED", True), ("INS_ALIGNING", "INS_RTKFIXED", False),
    ("INS_HIGH_VARIANCE", "INS_RTKFIXED", False), ("INS_SOLUTION_GOOD", "NONE", False),
    ("INS_SOLUTION_GOOD", "PROPAGATED", False), ("WAITING_AZIMUTH", "NONE", False)])
def test_a_fix_is_valid_only_for_a_real_solution(status, pos_type, valid):
    line = novatel_log(INSPVAX.replace("INS_SOLUTION_GOOD,INS_RTKFIXED", f"{status},{pos_type}"))
    (f,) = novatel.NovatelDecoder().feed(line, 1)
    assert f.valid is valid


@pytest.mark.parametrize("bent, outcome", [
    (NOVATEL[10].replace("FINESTEERING,1264,", "FINESTEERING,12x4,"), "bad_field"),  # non-numeric week
    (NOVATEL[10].replace("51.116827527", "nan"), "bad_field"),
    (NOVATEL[10].replace("401.191547167", "inf"), "bad_field"),
    (NOVATEL[10].replace("51.116827527", "91.5"), "out_of_range"),
    (NOVATEL[10].replace(",7.372686190,", ",1e400,"), "bad_field"),
    (NOVATEL[10].replace(";1264,", ";-3,"), "out_of_range"),
])
def test_crc_valid_logs_with_impossible_fields_are_counted_not_raised(bent, outcome):
    line = novatel_log(bent[1:].rpartition("*")[0])
    dec = novatel.NovatelDecoder()
    assert dec.feed(line, 1) == [] and dec.counts[outcome] == 1


def test_one_bad_insstdev_does_not_poison_the_fixes_after_it():
    dec = novatel.NovatelDecoder()
    std = NOVATEL[11][1:].rpartition("*")[0]
    for bad in (std.replace("0.4372", "nan"), std.replace("0.4372", "-0.4372"), std.replace("3.7503", "inf")):
        assert dec.feed(novatel_log(bad), 1) == []
    assert dec.counts["bad_field"] + dec.counts["out_of_range"] == 3 and dec.ins_std is None
    (f,) = dec.feed(NOVATEL[10], 2)
    assert f.valid and f.lat_std_m == 0.0


# ------------------------------------------------------------------ NMEA (Duro)


@pytest.mark.parametrize("log", ["gpsd-nmea-rtk.log.chk", "gpsd-nmea-fuzzy-cases.log.chk", "gpsd-hemi.log.chk"])
def test_nmea_positions_equal_gpsd_on_real_receiver_logs(log):
    pairs = chk_pairs(log)
    assert len(pairs) >= 10
    for sentence, tpv in pairs:
        f = sentence.split("*")[0].split(",")
        i = 1 if sentence[3:6] == "GGA" else 2  # GGA: time,lat,N,lon,W  RMC: time,status,lat,N,lon,W
        assert nmea.latitude(f[i + 1], f[i + 2]) == pytest.approx(tpv["lat"], abs=1e-9), sentence
        assert nmea.longitude(f[i + 3], f[i + 4]) == pytest.approx(tpv["lon"], abs=1e-9), sentence


def test_duro_fix_carries_quality_speed_course_and_heading():
    dec = nmea.DuroDecoder()
    lines = [ln for ln in (DATA / "gpsd-nmea-rtk.log").read_text().splitlines() if ln.startswith("$")]
    fixes = feed_all(dec, lines, 50_000_000)
    assert dec.bad == 0 and len(fixes) == sum(1 for ln in lines if ln[3:6] == "GGA")
    assert {f.quality for f in fixes} == {2, 4} and all(f.valid for f in fixes)  # DGPS, then RTK fixed
    # speed and course of the RMC of the epoch before the second GGA (10 Hz: 0.1 s, fresh)
    assert fixes[1].speed_mps == pytest.approx(0.148 * 1852 / 3600) and fixes[1].course_deg == 124.888
    assert fixes[0].speed_mps is None and fixes[0].alt_m == 278.161
    hemi = nmea.DuroDecoder()
    hl = [ln for ln in (DATA / "gpsd-hemi.log").read_text().splitlines() if ln.startswith("$")]
    hf = [f for f in feed_all(hemi, hl, 10_000_000) if f.valid]
    hdt = [float(ln.split(",")[1]) for ln in hl if ln.startswith("$GPHDT") and ln.split(",")[1]]
    assert hf and any(f.heading_deg is not None for f in hf)
    assert {f.heading_deg for f in hf if f.heading_deg is not None} <= set(hdt)
    # this receiver reports 00 satellites for most of its fixes: not valid (see docs/hardware.md)
    assert hemi.counts["no_fix"] > hemi.counts["fix"] > 0


def gga(lat="4807.038", ns="N", lon="01131.000", ew="E", q="1", sats="08", alt="545.4", t="123519.00"):
    return nmea_sentence(f"GPGGA,{t},{lat},{ns},{lon},{ew},{q},{sats},0.9,{alt},M,46.9,M,,")


@pytest.mark.parametrize("line, outcome", [
    (gga(lat="4807"), "bad_field"), (gga(lat="4807."), "bad_field"), (gga(lon="0"), "bad_field"),
    (gga(lat="0", lon="0"), "bad_field"), (gga(ns=""), "bad_field"), (gga(ns="n"), "bad_field"),
    (gga(ew="w"), "bad_field"), (gga(lat="4860.000"), "out_of_range"), (gga(lon="01175.5"), "out_of_range"),
    (gga(lat="9130.000"), "out_of_range"), (gga(lat="0000.000", lon="00000.000"), "out_of_range"),
    (gga(alt="nan"), "bad_field"), (gga(alt="1e9"), "bad_field"), (gga(alt="99999"), "out_of_range"),
    (gga(q="x"), "bad_field"), (gga(q=""), "bad_field"), (gga(t="25xx00"), "bad_field"),
    (gga(sats="-1"), "out_of_range"),
])
def test_malformed_ggas_are_never_valid_fixes(line, outcome):
    dec = nmea.DuroDecoder()
    assert dec.feed(line, 1) == [] and dec.counts[outcome] == 1 and dec.last_error


@pytest.mark.parametrize("q, sats, valid", [("1", "08", True), ("2", "08", True), ("4", "12", True),
                                            ("5", "12", True), ("0", "08", False), ("6", "08", False),
                                            ("7", "08", False), ("8", "08", False), ("4", "00", False),
                                            ("4", "", True)])
def test_gga_quality_and_satellites_decide_validity(q, sats, valid):
    (f,) = nmea.DuroDecoder().feed(gga(q=q, sats=sats), 1)
    assert f.valid is valid and f.quality == int(q)
    if valid:
        assert (f.lat_deg, f.lon_deg) == (pytest.approx(48 + 7.038 / 60), pytest.approx(11 + 31 / 60))
    else:
        assert (f.lat_deg, f.lon_deg) == (0.0, 0.0)


def test_empty_altitude_is_unknown_and_southern_western_fixes_are_negative():
    (f,) = nmea.DuroDecoder().feed(gga(alt="", ns="S", ew="W"), 1)
    assert f.valid and f.alt_m is None and f.lat_deg < 0 and f.lon_deg < 0


def test_proprietary_and_unknown_sentences_are_counted_and_fixes_go_on():
    lines = [nmea_sentence(b) for b in ("PUBX,00,081350.00,4717.113210,N,00833.915187,E,546.589,G3,2.1,2.0,0.007,77.52",
                                         "PMTK001,604,3", "PSTI,030,041450.000,A,2447.0870954,N,12100.5209058,E",
                                         "PASHR,085335.000,224.19,T,-01.26,+00.83,,0.101,0.113,0.267,1,0",
                                         "PSTMVER,GNSSLIB_8.4.9.24", "PFEC,GPatt,24.8,-1.2,2.0", "PDTINFO,UM982",
                                         "GPXYZ,1,2,3", "GNGSV,1,1,00", "GNZDA,123519.00,15,12,2026,00,00")]
    dec = nmea.DuroDecoder()
    out = feed_all(dec, lines + [gga()])
    assert len(out) == 1 and out[0].valid
    assert dec.counts["ignored"] == 9 and dec.counts["unknown"] == 1 and dec.bad == 0
    assert dec.types["PUBX"] == 1 and dec.types["GPXYZ"] == 1


def test_non_finite_speed_or_heading_is_refused_and_does_not_poison_later_fixes():
    dec = nmea.DuroDecoder()
    rmc = "GPRMC,123519.00,A,4807.038,N,01131.000,E,{spd},084.4,230394,003.1,W"
    assert dec.feed(nmea_sentence(rmc.format(spd="nan")), 1) == []
    assert dec.feed(nmea_sentence("GPHDT,inf,T"), 2) == []
    assert dec.counts["bad_field"] == 2
    (f,) = dec.feed(gga(), 3)
    assert f.valid and f.speed_mps is None and f.heading_deg is None


@pytest.mark.parametrize("vtg, kmh", [
    ("GPVTG,054.7,T,034.4,M,005.5,N,010.2,K,A", 5.5 * 1.852),  # NMEA 2.3: knots win
    ("GPVTG,054.7,T,034.4,M,005.5,N,,K,A", 5.5 * 1.852),  # knots only
    ("GPVTG,054.7,T,034.4,M,,N,010.2,K,A", 10.2),  # km/h only
    ("GPVTG,054.7,T,034.4,M,005.5,N,010.2,K", 5.5 * 1.852),  # NMEA 2.0 with labels, no mode
    ("GPVTG,054.7,034.4,005.5,010.2", 5.5 * 1.852),  # NMEA 2.0 without labels
])
def test_vtg_speed_from_every_form(vtg, kmh):
    dec = nmea.DuroDecoder()
    dec.feed(nmea_sentence(vtg), 1)
    (f,) = dec.feed(gga(), 2)
    assert f.speed_mps == pytest.approx(kmh / 3.6) and f.course_deg == 54.7


def test_ths_heading_is_used_only_when_autonomous():
    dec = nmea.DuroDecoder()
    dec.feed(nmea_sentence("GNTHS,77.52,A"), 1)
    (f,) = dec.feed(gga(), 2)
    assert f.heading_deg == 77.52 and dec.counts["aux"] == 1 and dec.counts["unknown"] == 0
    dec.feed(nmea_sentence("GNTHS,77.52,V"), 3)
    (g,) = dec.feed(gga(), 4)
    assert g.heading_deg is None


def test_course_is_attached_only_when_fresh_for_the_fix_time():
    rmc = "GPRMC,{t},A,4807.038,N,01131.000,E,010.0,084.4,230394,003.1,W"
    dec = nmea.DuroDecoder()
    dec.feed(nmea_sentence(rmc.format(t="123519.00")), 0)
    (same,) = dec.feed(gga(t="123519.00"), 1_000)
    (next_epoch_10hz,) = dec.feed(gga(t="123519.10"), 2_000)
    (one_s_later,) = dec.feed(gga(t="123520.00"), 3_000)  # arrived at once, but a second later on the receiver
    assert same.course_deg == 84.4 and next_epoch_10hz.course_deg == 84.4
    assert one_s_later.course_deg is None and one_s_later.speed_mps is None
    # untimed sentences (VTG, HDT) are fresh by arrival
    dec.feed(nmea_sentence("GPVTG,054.7,T,034.4,M,005.5,N,010.2,K,A"), 0)
    (soon,) = dec.feed(gga(t=""), 100_000_000)
    (late,) = dec.feed(gga(t=""), 900_000_000)
    assert soon.course_deg == 54.7 and late.course_deg is None


def test_a_line_resynchronises_on_every_dollar():
    dec = nmea.DuroDecoder()
    line = "\x00\xffnoise" + gga() + "junk" + gga(lat="4808.000")
    fixes = dec.feed(line, 1)
    assert [round(f.lat_deg, 4) for f in fixes] == [round(48 + 7.038 / 60, 4), round(48 + 8 / 60, 4)]
    assert dec.line_outcomes == ["fix", "fix"]


def test_nmea_errors_name_what_is_wrong():
    good = "$GPHDT,275.432,T*30"
    nmea.parse(good)
    with pytest.raises(nmea.NmeaError, match="checksum"):
        nmea.parse("$GPHDT,275.433,T*30")
    with pytest.raises(nmea.NmeaError, match="checksum"):
        nmea.parse("$GPHDT,275.432,T")
    with pytest.raises(nmea.NmeaError, match="no '\\$'"):
        nmea.parse("GPHDT,275.432,T*30")
    dec = nmea.DuroDecoder()
    dec.feed("$GPHDT,275.433,T*30", 1)
    assert dec.counts["bad_checksum"] == 1 and "checksum 30 wrong" in dec.first_error["bad_checksum"]


# ------------------------------------------------------------------ framing, sources, the service


def test_lines_split_across_chunks_and_garbage_is_counted():
    sp = LineSplitter(max_line=64)
    assert sp.feed(b"$GPHDT,275.4") == []
    assert sp.feed(b"32,T*30\r\n#BEST") == ["$GPHDT,275.432,T*30"]
    assert sp.feed(b"x" * 100) == [] and sp.dropped == 1
    assert sp.feed(b"x" * 100) == [] and sp.dropped == 1  # the same line, still too long
    assert sp.feed(b"\n\xff\xfe$A*00\n") == ["\ufffd\ufffd$A*00"]


def test_sources_parse_or_say_what_is_expected():
    assert str(parse_source("/dev/ttyUSB0")) == "/dev/ttyUSB0@115200"
    assert str(parse_source("serial:/dev/novatel@230400")) == "/dev/novatel@230400"
    assert str(parse_source("tcp:192.168.0.222:55555")) == "tcp:192.168.0.222:55555"
    for bad in ("ttyUSB0", "tcp:host", "tcp::80", "/dev/ttyUSB0@fast"):
        with pytest.raises(SourceError):
            parse_source(bad)


def test_gnss_service_reads_a_tcp_stream_and_survives_garbage_and_reconnects():
    """A receiver on TCP that sends real logs with garbage between, closes, and comes back."""
    from schemas import DGPS
    from vinenav.hardware.gnss.source import Source, read_source
    from vinenav.runtime import MemoryBus

    nmea_lines = [ln for ln in (DATA / "gpsd-nmea-rtk.log").read_text().splitlines() if ln.startswith("$")][:20]
    payload = ("\r\n".join(nmea_lines[:10]) + "\r\n\x00\xffgarbage,*ZZ\r\n$GPGGA,bad*00\r\n").encode("latin-1")
    payload2 = ("\r\n".join(nmea_lines[10:]) + "\r\n").encode()

    async def scenario():
        served = []

        async def handle(reader, writer):
            served.append(1)
            writer.write(payload if len(served) == 1 else payload2)
            await writer.drain()
            await asyncio.sleep(0.1)
            writer.close()

        server = await asyncio.start_server(handle, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        bus = MemoryBus()
        stop = asyncio.Event()
        dec = nmea.DuroDecoder()
        task = asyncio.create_task(read_source(bus, Source("tcp", "127.0.0.1", port), dec, DGPS, stop, 0.2))
        for _ in range(100):
            await asyncio.sleep(0.05)
            if len(bus.messages(DGPS)) >= 10:
                break
        stop.set()
        task.cancel()
        server.close()
        return bus.messages(DGPS), dec, len(served)

    fixes, dec, connections = asyncio.run(scenario())
    assert connections >= 2 and len(fixes) == 10  # every GGA of both connections
    assert dec.bad == 2  # the garbage line and the GGA with a wrong checksum


def test_gnss_service_with_every_kind_of_line_publishes_exactly_the_good_fixes_and_survives_a_dead_source():
    """The DGPS receiver sends every kind of line of the field; the RTK receiver is not there at all."""
    from schemas import DGPS, RTK
    from vinenav.hardware.gnss.source import Source, SourceHealth, read_source
    from vinenav.runtime import MemoryBus

    good = [gga(lat=f"48{m:02d}.500", t=f"1235{m:02d}.00") for m in range(10, 20)]
    bad = [gga(lat="4807"), gga(ns="n"), gga(lat="4860.0"), gga(q="6"), gga(q="8"), gga(sats="00"), gga(alt="nan"),
           nmea_sentence("PUBX,00,1,2,3"), nmea_sentence("PMTK001,604,3"), nmea_sentence("PSTMVER,8.4"),
           nmea_sentence("GPRMC,123519.00,A,4807.038,N,01131.000,E,nan,084.4,230394,003.1,W"),
           nmea_sentence("GPHDT,inf,T"), nmea_sentence("GPFOO,1,2"), "$GPGGA,123519,4807.038,N*00", "\x00\xff garbage",
           "x" * 3000, nmea_sentence("GNTHS,77.5,A"), nmea_sentence("GPVTG,054.7,034.4,005.5,010.2")]
    lines = [x for pair in zip(bad, good + good[:8]) for x in pair]
    lines[5] = "[COM2]" + lines[5]  # a prompt before a good GGA
    payload = ("\r\n".join(lines) + "\r\n").encode("latin-1")

    async def scenario():
        async def handle(reader, writer):
            writer.write(payload)
            await writer.drain()
            await asyncio.sleep(5)

        server = await asyncio.start_server(handle, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        dead = await asyncio.start_server(handle, "127.0.0.1", 0)
        dead_port = dead.sockets[0].getsockname()[1]
        dead.close()
        await dead.wait_closed()
        bus = MemoryBus()
        stop = asyncio.Event()
        dgps_dec, rtk_dec = nmea.DuroDecoder(), novatel.NovatelDecoder()
        rtk_src = Source("tcp", "127.0.0.1", dead_port)
        rtk_health = SourceHealth(rtk_src, RTK, rtk_dec)
        tasks = asyncio.gather(read_source(bus, Source("tcp", "127.0.0.1", port), dgps_dec, DGPS, stop, 0.2),
                               read_source(bus, rtk_src, rtk_dec, RTK, stop, 0.2, health=rtk_health))
        for _ in range(100):
            await asyncio.sleep(0.05)
            if len(bus.messages(DGPS)) >= 16:
                break
        await asyncio.sleep(0.3)
        alive = not tasks.done()
        stop.set()
        tasks.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await tasks
        server.close()
        return bus.messages(DGPS), dgps_dec, rtk_health, alive

    fixes, dec, rtk_health, alive = asyncio.run(scenario())
    valid = [f for f in fixes if f.valid]
    want = [f for ln in good + good[:8] for f in nmea.DuroDecoder().feed(ln, 0)]
    assert alive and len(valid) == len(want) == 18
    assert [round(f.lat_deg, 9) for f in valid] == [round(f.lat_deg, 9) for f in want]
    assert len(fixes) - len(valid) == 3  # quality 6, quality 8 and 0 satellites: published as not valid
    assert dec.counts["bad_field"] == 5 and dec.counts["out_of_range"] == 1 and dec.counts["ignored"] == 3
    assert dec.counts["unknown"] == 1 and dec.counts["bad_checksum"] == 1 and dec.counts["garbage"] == 1
    assert not rtk_health.up and "ConnectionRefused" in rtk_health.why_down and "DOWN" in rtk_health.line()


# ------------------------------------------------------------------ fuzzing


FUZZ = settings(max_examples=10_000, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
VALID = [ln for ln in NOVATEL] + [ln for ln in (DATA / "gpsd-hemi.log").read_text().splitlines() if ln.startswith("$")][:40]
NMEA_VALID = [ln for ln in (DATA / "gpsd-nmea-rtk.log").read_text().splitlines() if ln.startswith("$")][:40] + [
    ln for ln in (DATA / "gpsd-hemi.log").read_text().splitlines() if ln.startswith("$")][-40:]


def sane(fixes) -> None:
    """What no decoder may ever publish: a non-finite or impossible value, or a valid fix of no solution."""
    for f in fixes:
        d = f.model_dump(exclude={"pos_type", "ins_status", "frame_id"})
        for k, v in d.items():
            assert not isinstance(v, float) or math.isfinite(v), (k, v)
        assert -90 <= f.lat_deg <= 90 and -180 <= f.lon_deg <= 180
        if f.valid:
            assert (f.lat_deg, f.lon_deg) != (0.0, 0.0)
            if hasattr(f, "quality"):
                assert 1 <= f.quality <= 5 and f.num_sats != 0
                assert f.alt_m is None or -1000 <= f.alt_m <= 10000
                assert f.speed_mps is None or 0 <= f.speed_mps <= 150
                assert all(x is None or 0 <= x < 360 for x in (f.course_deg, f.heading_deg))
            else:
                assert f.ins_status in novatel.GOOD_INS_STATUS or f.pos_type in novatel.GOOD_POS_TYPES


def both(line: str) -> None:
    n, d = novatel.NovatelDecoder(), nmea.DuroDecoder()
    sane(n.feed(line, 1))
    sane(d.feed(line, 1))
    assert len(n.line_outcomes) >= 1 and len(d.line_outcomes) >= 1  # every line is counted
    assert sum(n.counts.values()) == len(n.line_outcomes) and sum(d.counts.values()) == len(d.line_outcomes)


@pytest.mark.slow
@FUZZ
@given(st.text(alphabet=st.characters(min_codepoint=1, max_codepoint=255), max_size=300))
def test_fuzz_decoders_never_raise_on_any_line(line):
    both(line)


TOKENS = st.one_of(
    st.sampled_from(["", "0", "00", "1", "4", "6", "9", "-1", "4807.038", "4807", "4807.", "01131.000", "9999.99",
                     "N", "S", "E", "W", "n", "s", "e", "w", "T", "M", "K", "A", "V", "D", "nan", "NaN", "inf", "-inf",
                     "1e5", "1e400", "123519.00", "246060", "0.0", "360.0", "720", "-0.0", " 12", "+5", ".5", "5.",
                     "SOL_COMPUTED", "NARROW_INT", "INS_SOLUTION_GOOD", "INS_RTKFIXED", "NONE", "\"AAAA\"", "1264",
                     "144088.0", "604800.5"]),
    st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126, exclude_characters="*$#%\r\n,;"), max_size=12),
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10**12, 10**12).map(str))
NMEA_TYPES = st.sampled_from(["GPGGA", "GNGGA", "GPRMC", "GNRMC", "GPVTG", "GPHDT", "GNTHS", "GPGSV", "GPGSA", "GPZDA",
                              "GPGLL", "GNGST", "GPTXT", "PUBX", "PMTK001", "PSTI", "PASHR", "PSTMVER", "PFEC",
                              "PDTINFO", "PGRME", "GPXYZ", "XXGGA", "GGA", "P"])


@pytest.mark.slow
@FUZZ
@given(NMEA_TYPES, st.lists(TOKENS, max_size=16))
def test_fuzz_checksum_valid_nmea_with_random_fields_never_raises_nor_publishes_nonsense(kind, fields):
    dec = nmea.DuroDecoder()
    line = nmea_sentence(",".join([kind, *fields]))
    fixes = dec.feed(line, 1) + dec.feed(gga(), 2)  # whatever came before, the next good GGA is a sane fix
    sane(fixes)
    assert fixes[-1].valid and dec.line_outcomes == ["fix"]
    assert sum(dec.counts.values()) == 2


NOVATEL_BODIES = [ln[1:].rpartition("*")[0] for ln in NOVATEL if ln.startswith("#")] + [INSPVAX, BESTGNSSPOS]


@pytest.mark.slow
@FUZZ
@given(st.sampled_from(NOVATEL_BODIES), st.lists(st.tuples(st.integers(0, 40), TOKENS), min_size=1, max_size=6))
def test_fuzz_crc_valid_novatel_logs_with_random_fields_never_raise_nor_publish_nonsense(body, changes):
    head, _, rest = body.partition(";")
    h, f = head.split(","), rest.split(",")
    for i, tok in changes:
        if i < len(h) - 1:
            h[i + 1] = tok
        else:
            f[(i - len(h)) % len(f)] = tok
    dec = novatel.NovatelDecoder()
    sane(dec.feed(novatel_log(",".join(h) + ";" + ",".join(f)), 1))
    assert sum(dec.counts.values()) == 1
    (fix,) = dec.feed(NOVATEL[10], 2)  # nothing kept from the bent log spoils the next good INSPVA
    sane([fix])
    assert fix.valid


@pytest.mark.slow
@FUZZ
@given(st.sampled_from(NMEA_VALID), st.lists(st.tuples(st.integers(0, 200), st.characters(min_codepoint=32,
       max_codepoint=126, exclude_characters="*$")), min_size=1, max_size=4))
def test_fuzz_mutated_real_sentences_with_their_checksum_made_again_stay_sane(line, edits):
    body = list(line[1:line.rindex("*")])
    for pos, ch in edits:
        body[pos % len(body)] = ch
    dec = nmea.DuroDecoder()
    sane(dec.feed(nmea_sentence("".join(body)), 1))
    assert sum(dec.counts.values()) == 1


@pytest.mark.slow
@FUZZ
@given(st.sampled_from(VALID), st.integers(0, 400), st.characters(min_codepoint=32, max_codepoint=126))
def test_fuzz_one_changed_character_is_caught_by_the_checksum(line, pos, ch):
    pos %= len(line)
    bent = line[:pos] + ch + line[pos + 1:]
    n, d = novatel.NovatelDecoder(), nmea.DuroDecoder()
    fix_n, fix_d = n.feed(bent, 1), d.feed(bent, 1)
    if bent != line and "*" in line[pos:] and re.search(r"\*[0-9a-fA-F]+$", bent) and line[pos] != "*" and ch not in "$#%":
        # a change in the covered bytes (not the checksum digits' case) must be refused
        if bent[:bent.rfind("*")] != line[:line.rfind("*")]:
            assert fix_n == [] and fix_d == []
            assert (n.bad if line[0] in "#%" else d.bad) == 1


@pytest.mark.slow
@FUZZ
@given(st.lists(st.binary(max_size=200), max_size=12))
def test_fuzz_byte_streams_frame_without_error(chunks):
    sp = LineSplitter(max_line=256)
    dec = nmea.DuroDecoder()
    for c in chunks:
        for line in sp.feed(c):
            assert "\n" not in line and len(line) <= 256
            sane(dec.feed(line, 0))


def test_a_tcp_stream_that_stalls_is_reported_down_and_opened_again(caplog):
    """A receiver's TCP stream that stays open but stops sending is a source gone quiet: reported
    DOWN as stalled and connected again, not waited on forever."""
    from vinenav.hardware.gnss.source import Source, SourceHealth, read_source

    connections = []

    async def scenario():
        async def handle(reader, writer):
            connections.append(1)
            writer.write((gga() + "\r\n").encode())
            await writer.drain()
            await asyncio.sleep(30)  # open, silent

        server = await asyncio.start_server(handle, "127.0.0.1", 0)
        src = Source("tcp", "127.0.0.1", server.sockets[0].getsockname()[1])
        bus, stop = MemoryBus(), asyncio.Event()
        health = SourceHealth(src, DGPS, nmea.DuroDecoder())
        task = asyncio.ensure_future(read_source(bus, src, health.decoder, DGPS, stop, 0.1, health=health,
                                                 stall_s=0.4))
        await asyncio.sleep(1.5)
        stop.set()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        server.close()
        return bus.messages(DGPS), health

    with caplog.at_level(logging.WARNING, logger="vinenav.gnss"):
        fixes, health = asyncio.run(scenario())
    assert len(connections) >= 2  # opened again after the stall
    assert "stalled, no data for 0.4 s" in caplog.text and "DOWN" in caplog.text
    assert len(fixes) >= 2 and health.fixes == len(fixes)  # each connection's fix still came through


def test_a_receiver_log_plays_as_a_source_in_a_loop(tmp_path):
    from vinenav.hardware.gnss.source import read_source

    log_file = tmp_path / "duro.log"
    log_file.write_text(gga() + "\r\n" + gga(lat="4807.100") + "\r\n")
    src = parse_source(f"file:{log_file}@50")
    assert (src.kind, src.rate) == ("file", 50)
    with pytest.raises(SourceError, match="file:LOG"):
        parse_source("file:x@fast")

    async def scenario():
        bus, stop = MemoryBus(), asyncio.Event()
        task = asyncio.ensure_future(read_source(bus, src, nmea.DuroDecoder(), DGPS, stop))
        await asyncio.sleep(0.5)
        stop.set()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        return bus.messages(DGPS)

    fixes = asyncio.run(scenario())
    assert len(fixes) >= 8  # about 25 lines in 0.5 s, both again and again
    assert len({round(f.lat_deg, 5) for f in fixes}) == 2


def test_a_gga_with_00_satellites_takes_the_count_from_its_epochs_gsa():
    """Furuno GN-80: GGA says 00 satellites, GSA lists those used; a DGPS fix is a fix. GSAs of
    several constellations add up; a GSA of no fix (mode 1) gives no count."""
    gsa_gp = nmea_sentence("GPGSA,A,3,02,05,12,15,25,29,,,,,,,1.8,1.0,1.5")
    gsa_gl = nmea_sentence("GLGSA,A,3,66,67,,,,,,,,,,,1.8,1.0,1.5")
    gga = nmea_sentence("GPGGA,123519.00,4807.038,N,01131.000,E,2,00,1.0,545.4,M,46.9,M,,")
    dec = nmea.DuroDecoder()
    fixes = feed_all(dec, [gsa_gp, gsa_gl, gga])
    assert len(fixes) == 1 and fixes[0].valid and fixes[0].num_sats == 8
    assert dec.counts["fix"] == 1 and dec.counts["aux"] == 2 and dec.bad == 0
    # GSA after GGA in the epoch: the next GGA takes the last epoch's count
    dec = nmea.DuroDecoder()
    fixes = feed_all(dec, [gga, gsa_gp, gga], step_ns=10**8)
    assert [f.valid for f in fixes] == [False, True] and fixes[1].num_sats == 6
    # a GSA of no fix: 00 stays 00, no fix
    dec = nmea.DuroDecoder()
    fixes = feed_all(dec, [nmea_sentence("GPGSA,A,1,,,,,,,,,,,,,99.9,99.9,99.9"), gga])
    assert not fixes[0].valid and dec.counts["no_fix"] == 1


def test_proprietary_text_sentences_without_a_checksum_are_ignored_not_bad():
    dec = nmea.DuroDecoder()
    feed_all(dec, ["$PSRFTXT,Version: GSW3.2.4_3.1.00.12-SDK003P1.00a", "$PSRFTXT,TOW:  258712",
                   "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"])  # the last: no checksum
    assert dec.counts["ignored"] == 2 and dec.counts["bad_checksum"] == 1 and dec.types["PSRFTXT"] == 2


def test_novatel_logs_without_a_solution_at_0_0_are_no_fix_not_out_of_range():
    """An INS aligning and a receiver without enough observations log 0, 0: no solution yet, not
    a broken field; a solved log at 0, 0 still is one."""
    ins = novatel_log("INSPVAA,COM1,0,90.0,FINESTEERING,2100,150000.000,02000000,54e2,16809;2100,150000.000,"
                      "0.00000000000,0.00000000000,0.0000,0.0000,0.0000,0.0000,0.000000000,0.000000000,0.000000000,"
                      "INS_ALIGNING")
    best = novatel_log("BESTPOSA,COM1,0,80.0,UNKNOWN,0,0.000,02000000,b1f6,16809;INSUFFICIENT_OBS,NONE,0.00000000000,"
                       "0.00000000000,0.0000,0.0000,WGS84,0.0000,0.0000,0.0000,\"\",0.000,0.000,0,0,0,0,0,00,00,00")
    solved = novatel_log("BESTPOSA,COM1,0,80.0,FINESTEERING,2100,150001.000,02000000,b1f6,16809;SOL_COMPUTED,SINGLE,"
                         "0.00000000000,0.00000000000,0.0000,0.0000,WGS84,1.0,1.0,1.0,\"\",0.000,0.000,8,8,8,8,0,06,00,03")
    dec = novatel.NovatelDecoder()
    fixes = feed_all(dec, [best, ins])
    assert dec.counts["no_fix"] == 2 and dec.bad == 0 and not any(f.valid for f in fixes)
    feed_all(dec, [solved])
    assert dec.counts["out_of_range"] == 1


def test_check_chooses_the_decoder_per_line_whatever_the_comments_and_binary_say(tmp_path):
    """gpsd's logs open with '#' comment lines; binary between lines holds '#' and '%' bytes. An
    NMEA capture goes to the NMEA decoder, a NovAtel log to the NovAtel one, line by line."""
    from vinenav.hardware.gnss.check import check_file

    gga = nmea_sentence("GPGGA,123519.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
    log = tmp_path / "furuno.log"
    log.write_bytes(b"# Name: a receiver\n# Description: # % ## %% #\n#\n" + b"\x00#%#%\xff##\n" * 20
                    + (gga + "\r\n").encode() * 3)
    r = check_file(log)
    assert r["decoder"] == "nmea" and r["published"] == 3 and r["valid"] == 3 and r["lines_by_decoder"] == {"nmea": 3}
    mixed = tmp_path / "mixed.log"
    nov = novatel_log("BESTPOSA,COM1,0,80.0,FINESTEERING,2100,150001.000,02000000,b1f6,16809;SOL_COMPUTED,SINGLE,"
                      "51.1,-114.0,1064.9,-16.3,WGS84,1.7,1.4,3.6,\"\",0.000,0.000,8,8,8,8,0,06,00,03")
    mixed.write_text("\n".join([nov, nov, gga]) + "\n")
    r = check_file(mixed)
    assert r["decoder"] == "nmea+novatel" and r["published"] == 3 and r["lines_by_decoder"] == {"nmea": 1, "novatel": 2}
    assert check_file(mixed, "novatel")["decoder"] == "novatel"

"""The GNSS decoders against real receiver logs (tests/data/gnss, see PROVENANCE.md there), the
line framing, the service over TCP, and fuzzing of every decoder."""

from __future__ import annotations

import asyncio
import json
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vinenav.services.gnss import nmea, novatel
from vinenav.services.gnss.main import LineSplitter, SourceError, parse_source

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


def test_the_decoder_turns_the_log_stream_into_rtk_fixes():
    dec = novatel.NovatelDecoder()
    fixes = [f for f in (dec.feed(ln, 1000 + k) for k, ln in enumerate(NOVATEL)) if f is not None]
    assert dec.bad == 5  # the five NMEA lines are not NovAtel logs
    assert dec.counts["BESTPOS"] == 3 and dec.counts["INSPVA"] == 1
    ins = [f for f in fixes if f.frame_id == "ins"]
    assert len(ins) == 1
    f = ins[0]
    assert (f.lat_deg, f.lon_deg, f.azimuth_deg, f.pos_type) == (51.116827527, -114.037738908, 7.372686190, "NARROW_INT")
    assert f.stamp_ns == 1010 and f.gps_week == 1264  # stamped on arrival by the caller's clock
    # standard deviations: from BESTPOS until an INSSTDEV arrives
    assert (f.lat_std_m, f.lon_std_m) == (0.0135, 0.0084)
    again = dec.feed(NOVATEL[10], 2000)
    assert (again.lat_std_m, again.roll_std_deg, again.azimuth_std_deg) == (0.4372, 3.7503, 5.1857)


# ------------------------------------------------------------------ NMEA (Duro)


@pytest.mark.parametrize("log", ["gpsd-nmea-rtk.log.chk", "gpsd-nmea-fuzzy-cases.log.chk", "gpsd-hemi.log.chk"])
def test_nmea_positions_equal_gpsd_on_real_receiver_logs(log):
    pairs = chk_pairs(log)
    assert len(pairs) >= 10
    checked = 0
    for sentence, tpv in pairs:
        msg = nmea.parse(sentence)
        if msg.sentence_type not in ("GGA", "RMC"):
            continue
        assert float(msg.latitude) == pytest.approx(tpv["lat"], abs=1e-9), sentence
        assert float(msg.longitude) == pytest.approx(tpv["lon"], abs=1e-9), sentence
        checked += 1
    assert checked >= 10


def test_duro_fix_carries_quality_speed_course_and_heading():
    dec = nmea.DuroDecoder()
    lines = [ln for ln in (DATA / "gpsd-nmea-rtk.log").read_text().splitlines() if ln.startswith("$")]
    fixes = [f for f in (dec.feed(ln, k * 50_000_000) for k, ln in enumerate(lines)) if f is not None]
    assert dec.bad == 0 and len(fixes) == sum(1 for ln in lines if ln[3:6] == "GGA")
    assert {f.quality for f in fixes} == {2, 4}  # the log is DGPS, then RTK fixed
    # speed and course of the RMC before the second GGA (0.148 kn, 124.888 deg)
    assert fixes[1].speed_mps == pytest.approx(0.148 * 1852 / 3600) and fixes[1].course_deg == 124.888
    hemi = nmea.DuroDecoder()
    hl = [ln for ln in (DATA / "gpsd-hemi.log").read_text().splitlines() if ln.startswith("$")]
    hf = [f for f in (hemi.feed(ln, k * 10_000_000) for k, ln in enumerate(hl)) if f is not None and f.valid]
    hdt = [float(ln.split(",")[1]) for ln in hl if ln.startswith("$GPHDT") and ln.split(",")[1]]
    assert hf and any(f.heading_deg is not None for f in hf)
    assert {f.heading_deg for f in hf if f.heading_deg is not None} <= set(hdt)


def test_nmea_errors_name_what_is_wrong():
    good = "$GPHDT,275.432,T*30"
    nmea.parse(good)
    with pytest.raises(nmea.NmeaError, match="checksum"):
        nmea.parse("$GPHDT,275.433,T*30")
    with pytest.raises(nmea.NmeaError, match="checksum"):
        nmea.parse("$GPHDT,275.432,T")
    with pytest.raises(nmea.NmeaError, match="no '\\$'"):
        nmea.parse("GPHDT,275.432,T*30")


# ------------------------------------------------------------------ framing, sources, the service


def test_lines_split_across_chunks_and_garbage_is_counted():
    sp = LineSplitter(max_line=64)
    assert sp.feed(b"$GPHDT,275.4") == []
    assert sp.feed(b"32,T*30\r\n#BEST") == ["$GPHDT,275.432,T*30"]
    assert sp.feed(b"x" * 100) == [] and sp.dropped == 1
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
    from vinenav.runtime import MemoryBus
    from vinenav.schemas import DGPS
    from vinenav.services.gnss.main import Source, read_source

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


# ------------------------------------------------------------------ fuzzing


FUZZ = settings(max_examples=10_000, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
VALID = [ln for ln in NOVATEL] + [ln for ln in (DATA / "gpsd-hemi.log").read_text().splitlines() if ln.startswith("$")][:40]


@FUZZ
@given(st.text(alphabet=st.characters(min_codepoint=1, max_codepoint=255), max_size=300))
def test_fuzz_decoders_never_raise_on_any_line(line):
    n, d = novatel.NovatelDecoder(), nmea.DuroDecoder()
    n.feed(line, 1)
    d.feed(line, 1)
    assert n.bad + n.logs == 1 and d.bad + d.sentences == 1  # every line is either decoded or counted


@FUZZ
@given(st.sampled_from(VALID), st.integers(0, 400), st.characters(min_codepoint=32, max_codepoint=126))
def test_fuzz_one_changed_character_is_caught_by_the_checksum(line, pos, ch):
    pos %= len(line)
    bent = line[:pos] + ch + line[pos + 1:]
    n, d = novatel.NovatelDecoder(), nmea.DuroDecoder()
    fix_n, fix_d = n.feed(bent, 1), d.feed(bent, 1)
    if bent != line and "*" in line[pos:] and re.search(r"\*[0-9a-fA-F]+$", bent) and line[pos] != "*":
        # a change in the covered bytes (not the checksum digits' case) must be refused
        if bent[:bent.rfind("*")] != line[:line.rfind("*")]:
            assert fix_n is None and fix_d is None
            assert (n.bad if line[0] in "#%" else d.bad) == 1


@FUZZ
@given(st.lists(st.binary(max_size=200), max_size=12))
def test_fuzz_byte_streams_frame_without_error(chunks):
    sp = LineSplitter(max_line=256)
    dec = nmea.DuroDecoder()
    for c in chunks:
        for line in sp.feed(c):
            assert "\n" not in line and len(line) <= 256
            dec.feed(line, 0)

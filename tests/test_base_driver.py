"""The Husky base driver against the MCU emulator on a pseudo-terminal: the protocol, a drive,
corrupted frames, missing acknowledgements, the watchdog, unplug / replug; fuzzed decoders."""

from __future__ import annotations

import math
import struct
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vinenav.hardware.husky import BaseParams, HuskyDriver, wheel_speeds
from vinenav.hardware import horizon as hz
from vinenav.hardware.husky_emulator import HuskyEmulator
from vinenav.runtime import MonotonicClock


def test_crc_is_ccitt_false_and_frames_round_trip():
    assert hz.crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE check value
    f = hz.set_wheel_speeds(0.5, -0.25, 1.0, 1.0)
    raw = f.encode()
    assert raw[0] == 0xAA and raw[11] == 0x55 and raw[1] == len(raw) - 3 and raw[1] ^ raw[2] == 0xFF
    assert struct.unpack_from("<hhhh", raw, 12) == (50, -25, 100, 100)  # x100, little-endian int16
    g = hz.decode(raw)
    assert g == f and hz.wheel_speeds(g) == (0.5, -0.25, 1.0, 1.0)
    bad = bytearray(raw)
    bad[13] ^= 1
    with pytest.raises(hz.FrameError, match="CRC"):
        hz.decode(bytes(bad))


def test_reader_resynchronises_after_garbage_and_corruption():
    a, b = hz.request(hz.REQUEST_ENCODER).encode(), hz.encoder_data([1.5, -2.0], [0.5, -0.5]).encode()
    broken = bytearray(a)
    broken[-1] ^= 0xFF
    stream = b"\x00\xaa\x13" + bytes(broken) + a[:5]
    r = hz.FrameReader()
    assert r.feed(stream) == []
    got = r.feed(a[5:] + b"junk" + b)
    assert [f.type for f in got] == [hz.REQUEST_ENCODER, hz.DATA_ENCODER]
    assert hz.encoders(got[1]) == ([1.5, -2.0], [0.5, -0.5])
    assert r.bad_frames == 1 and r.garbled_bytes > 0


def test_inverse_kinematics_keeps_the_turn_when_limiting():
    p = BaseParams(track_m=0.5, max_speed_mps=1.0)
    assert wheel_speeds(0.5, 1.0, p) == pytest.approx((0.25, 0.75))
    l, r = wheel_speeds(1.0, 2.0, p)  # 0.5 / 1.5 -> scaled to 1/3, 1
    assert (l, r) == pytest.approx((1 / 3, 1.0)) and r / l == pytest.approx(3.0)


class Recorder:
    def __init__(self):
        self.msgs = []

    def __call__(self, topic, msg):
        self.msgs.append((topic.key(), msg))

    def of(self, key):
        return [m for k, m in self.msgs if k == key]


def drive_for(drv, clock, seconds, v, w):
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        drv.command(v, w, clock.now_ns())
        time.sleep(0.02)


@pytest.fixture()
def link(tmp_path):
    return tmp_path / "husky"


def test_a_drive_through_the_emulator(link):
    """cmd_vel in, wheel speeds on the wire, encoders back as odometry, status at 1 Hz."""
    rec, clock = Recorder(), MonotonicClock()
    p = BaseParams(track_m=0.555, max_speed_mps=1.0, max_accel_mps2=2.0)
    with HuskyEmulator(link) as emu:
        drv = HuskyDriver(str(link), clock, rec, p).start()
        drive_for(drv, clock, 1.5, 0.4, 0.0)
        time.sleep(0.3)
        drv.stop()
    assert emu.max_speed == (1.0, 1.0) and emu.max_accel == (2.0, 2.0)  # set at start
    assert emu.travel[0] == pytest.approx(emu.travel[1], abs=0.01) and 0.4 < emu.travel[0] < 0.85
    odo = rec.of("odom")
    assert len(odo) > 40
    assert odo[-1].x_m == pytest.approx(emu.travel[0], abs=0.05) and abs(odo[-1].y_m) < 0.02
    st = rec.of("base/status")
    assert st and st[-1].connected and st[-1].battery_pct == pytest.approx(87.0) and st[-1].battery_v == 25.6
    assert any("rx SET_DIFF_WHEEL_SPEEDS +0.40/+0.40" in line for line in emu.log)


def test_missing_acks_are_retried_and_corrupt_frames_counted(link):
    rec, clock = Recorder(), MonotonicClock()
    with HuskyEmulator(link, corrupt_every=7, drop_ack_every=5) as emu:
        drv = HuskyDriver(str(link), clock, rec, BaseParams()).start()
        drive_for(drv, clock, 1.5, 0.3, 0.3)
        drv.stop()
    assert emu.counts["acks_dropped"] > 5 and emu.counts["frames_corrupted"] > 5
    assert drv.stats.retries >= emu.counts["acks_dropped"] // 2 and drv.stats.bad_frames > 0
    assert drv.stats.reconnects == 0  # retried, never gave up on the link
    assert emu.travel[1] > emu.travel[0] > 0.1  # it still drove, turning left
    last = rec.of("base/status")[-1]
    assert last.link_counters["bad_frames"] > 0 and last.link_counters["retries"] > 0


def test_watchdog_stops_the_base_without_fresh_commands(link):
    rec, clock = Recorder(), MonotonicClock()
    with HuskyEmulator(link, timeout_s=5.0) as emu:  # the MCU's own timeout out of the way
        drv = HuskyDriver(str(link), clock, rec, BaseParams(watchdog_s=0.5)).start()
        drive_for(drv, clock, 1.0, 0.5, 0.0)
        t_last = time.monotonic()
        while emu.target != [0.0, 0.0] and time.monotonic() - t_last < 3.0:
            time.sleep(0.005)
        stopped_after = time.monotonic() - t_last
        drv.stop()
    assert 0.45 <= stopped_after <= 0.9, stopped_after
    assert drv.stats.watchdog_stops == 1


def test_unplug_and_replug(link):
    rec, clock = Recorder(), MonotonicClock()
    p = BaseParams(reconnect_s=0.1, status_every_s=0.2)
    with HuskyEmulator(link) as emu:
        drv = HuskyDriver(str(link), clock, rec, p).start()
        drive_for(drv, clock, 0.5, 0.3, 0.0)
        emu.unplug()
        drive_for(drv, clock, 0.6, 0.3, 0.0)
        assert not drv.connected
        emu.replug()
        drive_for(drv, clock, 1.0, 0.3, 0.0)
        drv.stop()
    assert drv.stats.reconnects == 1 and drv.connected
    states = [s.connected for s in rec.of("base/status")]
    assert False in states and states[-1] is True
    assert any("no MCU" in f for s in rec.of("base/status") if not s.connected for f in s.faults)
    assert sum("rx SET_MAX_SPEED" in line for line in emu.log) == 2  # configured again after the replug


FUZZ = settings(max_examples=10_000, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)


@pytest.mark.slow
@FUZZ
@given(st.lists(st.binary(max_size=64), max_size=8))
def test_fuzz_frame_reader_never_raises(chunks):
    r = hz.FrameReader()
    for c in chunks:
        for f in r.feed(c):
            assert hz.decode(f.encode()) == f


DECODERS = {hz.DATA_ENCODER: hz.encoders, hz.DATA_SYSTEM_STATUS: hz.system_status,
            hz.DATA_POWER_SYSTEM: hz.power_system, hz.DATA_SAFETY_SYSTEM: hz.safety_flags,
            hz.SET_DIFF_WHEEL_SPEEDS: hz.wheel_speeds, hz.SET_MAX_SPEED: hz.limits, hz.SET_MAX_ACCEL: hz.limits,
            hz.REQUEST_ENCODER: hz.request_frequency, hz.REQUEST_SYSTEM_STATUS: hz.request_frequency}


@pytest.mark.slow
@FUZZ
@given(st.sampled_from(sorted(DECODERS)), st.binary(max_size=80))
def test_fuzz_every_decoder_raises_only_frame_errors(kind, payload):
    try:
        DECODERS[kind](hz.Frame(kind, payload))
    except hz.FrameError:
        pass


# ------------------------------------------------------------------ byte for byte, from the protocol's definition


def ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE bit by bit (poly 0x1021, init 0xFFFF): the frame's checksum by definition."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def reference_frame(kind: int, values: list[float], scale: float) -> bytes:
    """What Clearpath's husky_base sends: each value as ftob(2 bytes, value, scale), i.e. the double
    product converted to int64 (toward zero) and its low two bytes little-endian; the horizon header
    (SOH, length, ~length, version 0, timestamp 0, flags 0, type, STX) and the CRC-16 after it."""
    payload = b"".join((math.trunc(v * scale) & 0xFFFF).to_bytes(2, "little") for v in values)
    length = 12 + len(payload) + 2 - 3
    head = bytes([0xAA, length, 0xFF ^ length, 0]) + bytes(4) + bytes([0]) + kind.to_bytes(2, "little") + b"\x55"
    return head + payload + ccitt_false(head + payload).to_bytes(2, "little")


def test_wheel_speed_frames_equal_the_reference_bytes_on_a_fine_grid():
    assert hz.set_wheel_speeds(0.29, 0.29, 0.0, 0.0).encode()[12:14] == b"\x1c\x00"  # 0.29 * 100 = 28.999...
    assert hz.set_wheel_speeds(-0.29, 0.0, 0.0, 0.0).encode()[12:14] == (-28 & 0xFFFF).to_bytes(2, "little")
    grid = [k / 1000 for k in range(-3000, 3001)]  # -3..3 m/s in 1 mm/s steps, beyond the Husky's 1.0 m/s
    differ = 0
    for v in grid:
        want = reference_frame(hz.SET_DIFF_WHEEL_SPEEDS, [v, -v, 0.5, 3.0], 100)
        got = hz.set_wheel_speeds(v, -v, 0.5, 3.0).encode()
        differ += got != want
    assert differ == 0
    for v in [k / 100 for k in range(0, 501)]:
        assert hz.set_max_speed(v, v / 2).encode() == reference_frame(hz.SET_MAX_SPEED, [v, v / 2], 100)
        assert hz.set_max_accel(v, v).encode() == reference_frame(hz.SET_MAX_ACCEL, [v, v], 100)


def test_the_reference_wraps_beyond_the_field_and_we_saturate():
    """The one deliberate difference (docs/hardware.md): 400 m/s wraps to a negative int16 in the
    reference; here it is the largest speed the field holds."""
    ref = reference_frame(hz.SET_MAX_SPEED, [400.0, -400.0], 100)
    assert struct.unpack_from("<hh", ref, 12) == (40000 - 65536, 65536 - 40000)
    assert struct.unpack_from("<hh", hz.set_max_speed(400.0, -400.0).encode(), 12) == (32767, -32768)
    with pytest.raises(hz.FrameError):
        hz.set_max_speed(float("nan"), 0.0)


def test_the_emulator_nacks_bad_payloads_and_keeps_running(link):
    import os

    with HuskyEmulator(link) as emu:
        fd = os.open(str(link), os.O_RDWR | os.O_NOCTTY)
        try:
            reader = hz.FrameReader()

            def ask(frame: hz.Frame) -> hz.Frame:
                os.write(fd, frame.encode())
                t0 = time.monotonic()
                while time.monotonic() - t0 < 2.0:
                    for f in reader.feed(os.read(fd, 4096)):
                        if f.type == frame.type:
                            return f
                raise AssertionError("no answer")

            for short in (hz.Frame(hz.SET_DIFF_WHEEL_SPEEDS, b"\x01\x02\x03"), hz.Frame(hz.SET_MAX_SPEED, b"\x01"),
                          hz.Frame(hz.SET_MAX_ACCEL, b""), hz.Frame(hz.REQUEST_ENCODER, b"\x01\x02\x03")):
                assert ask(short).ack_result() == 4  # bad message format
            assert ask(hz.set_max_speed(1.0, 1.0)).ack_result() == 0  # and it still answers
            assert ask(hz.set_wheel_speeds(0.2, 0.2, 1.0, 1.0)).ack_result() == 0
            assert emu.counts["nacked"] == 4 and emu.is_alive()
        finally:
            os.close(fd)

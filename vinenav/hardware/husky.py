"""The Clearpath Husky A200's MCU driver: the serial link (acknowledgements, retries, CRC and
length checks, reconnects) and the drive state that turns (v, omega) into limited wheel speeds,
sends them every control tick, and reads odometry and the MCU's status back.

``services/base_driver`` runs it as a process (``vinenav base-driver``): the commands in, the
e-stop and the planner's liveliness around it; this module is the driver itself, importable and
testable without a bus (``tests/test_base_driver.py`` against ``husky_emulator.py``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field

from schemas import BASE_STATUS, ODOM, BaseStatus, Odometry
from vinenav.hardware import horizon as hz
from vinenav.hardware.robot import load_robot

log = logging.getLogger("vinenav.base_driver")


class NoAck(OSError):
    pass


class Refused(RuntimeError):
    pass


@dataclass
class LinkStats:
    sent: int = 0
    retries: int = 0
    no_ack: int = 0
    refused: int = 0
    bad_frames: int = 0
    garbled_bytes: int = 0
    reconnects: int = 0
    watchdog_stops: int = 0


@dataclass
class BaseParams:
    track_m: float = 0.555
    wheel_radius_m: float = 0.165
    max_speed_mps: float = 1.0
    max_accel_mps2: float = 1.0
    watchdog_s: float = 0.5
    rate_hz: float = 50.0
    ack_timeout_s: float = 0.05
    retries: int = 3
    reconnect_s: float = 0.5
    status_every_s: float = 1.0


class HuskyLink:
    """The serial link to the MCU: frames out with acknowledgement and retries, data in."""

    def __init__(self, port: str, baud: int = 115200, params: BaseParams | None = None, clock=None):
        import serial

        from vinenav.runtime import MonotonicClock

        self.clock = clock or MonotonicClock()
        self.p = params or BaseParams()
        self.ser = serial.Serial(port, baud, bytesize=8, parity="N", stopbits=1, timeout=0, write_timeout=0.5)
        self.reader = hz.FrameReader()
        self.stats = LinkStats()
        self.data: dict[int, hz.Frame] = {}
        self._acks: dict[int, hz.Frame] = {}

    def _now(self) -> float:
        return self.clock.now_ns() / 1e9

    def close(self) -> None:
        try:
            self.ser.close()
        except Exception:  # noqa: BLE001 - closing a port that is already gone
            pass

    def pump(self) -> None:
        """Read what arrived; keep the newest data frame of each type and the acks."""
        import serial

        try:
            chunk = self.ser.read(4096)
        except (serial.SerialException, OSError) as e:
            raise OSError(f"port failed: {e}") from None
        for f in self.reader.feed(chunk):
            if f.is_data:
                self.data[f.type] = f
            else:
                self._acks[f.type] = f
        self.stats.bad_frames, self.stats.garbled_bytes = self.reader.bad_frames, self.reader.garbled_bytes

    def send(self, f: hz.Frame) -> None:
        """Send and wait for the acknowledgement; resend when none comes; Refused / NoAck."""
        import serial

        raw = f.encode()
        for attempt in range(1 + self.p.retries):
            self._acks.pop(f.type, None)
            try:
                self.ser.write(raw)
            except (serial.SerialException, OSError) as e:
                raise OSError(f"port failed: {e}") from None
            self.stats.sent += 1
            if attempt:
                self.stats.retries += 1
            deadline = self._now() + self.p.ack_timeout_s
            while self._now() < deadline:
                self.pump()
                a = self._acks.pop(f.type, None)
                if a is not None:
                    res = a.ack_result()
                    if res == 0:
                        return
                    if res == 1:  # the MCU saw a bad checksum: send it again
                        break
                    self.stats.refused += 1
                    raise Refused(f"0x{f.type:04x} refused: {hz.ACK_RESULTS.get(res, f'result {res}')}")
                time.sleep(0.001)
        self.stats.no_ack += 1
        raise NoAck(f"no acknowledgement of 0x{f.type:04x} after {1 + self.p.retries} tries")

    def fetch(self, req: int, data: int, timeout_s: float = 0.05) -> hz.Frame | None:
        """Request a data frame once and wait for it (None if it does not come in time)."""
        self.data.pop(data, None)
        self.send(hz.request(req, 0))
        deadline = self._now() + timeout_s
        while self._now() < deadline:
            if data in self.data:
                return self.data.pop(data)
            self.pump()
            time.sleep(0.001)
        return self.data.pop(data, None)


@dataclass
class DriveState:
    """What the control loop shares with the asyncio side."""

    v: float = 0.0
    w: float = 0.0
    cmd_ns: int | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)


def wheel_speeds(v: float, w: float, p: BaseParams) -> tuple[float, float]:
    """Differential-drive inverse kinematics, both wheels scaled down together to the maximum."""
    left, right = v - w * p.track_m / 2, v + w * p.track_m / 2
    peak = max(abs(left), abs(right))
    if peak > p.max_speed_mps:
        left, right = left * p.max_speed_mps / peak, right * p.max_speed_mps / peak
    return left, right


class HuskyDriver:
    """The control loop (a thread): connect, configure, command at ``rate_hz``, read the encoders,
    publish through ``emit(topic, msg)``."""

    def __init__(self, port: str, clock, emit, params: BaseParams | None = None, baud: int = 115200):
        self.port, self.baud = port, baud
        self.clock, self.emit = clock, emit
        self.p = params or BaseParams()
        self.state = DriveState()
        self.link: HuskyLink | None = None
        self.stats = LinkStats()
        self.connected = False
        self.last_cmd = (0.0, 0.0)
        self.odom = [0.0, 0.0, 0.0]  # x, y, yaw
        self._travel0: tuple[float, float] | None = None
        self._last_travel: tuple[float, float] | None = None
        self._status = BaseStatus(connected=False)
        self._stop = threading.Event()
        self.thread: threading.Thread | None = None

    def command(self, v: float, w: float, now_ns: int) -> None:
        with self.state.lock:
            self.state.v, self.state.w, self.state.cmd_ns = v, w, now_ns

    def start(self) -> HuskyDriver:
        self.thread = threading.Thread(target=self.run, name="husky", daemon=True)
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self.thread is not None:
            self.thread.join(2.0)

    def _connect(self) -> None:
        self.link = HuskyLink(self.port, self.baud, self.p, self.clock)
        self.link.stats = self.stats
        self.link.send(hz.set_max_speed(self.p.max_speed_mps, self.p.max_speed_mps))
        self.link.send(hz.set_max_accel(self.p.max_accel_mps2, self.p.max_accel_mps2))
        self._last_travel = None
        self.connected = True
        log.info("connected to the Husky MCU on %s: max speed %.2f m/s, max accel %.2f m/s^2", self.port,
                 self.p.max_speed_mps, self.p.max_accel_mps2)

    def _disconnect(self, why: str) -> None:
        if self.connected:
            log.warning("lost the Husky MCU on %s (%s): reconnecting every %.1f s", self.port, why, self.p.reconnect_s)
            self.stats.reconnects += 1
        self.connected = False
        if self.link is not None:
            self.link.close()
            self.link = None
        self._publish_status(force=True)

    def run(self) -> None:
        period = 1.0 / self.p.rate_hz
        next_status = 0.0
        while not self._stop.is_set():
            t0 = self.clock.now_ns() / 1e9
            try:
                if self.link is None:
                    self._connect()
                self._tick()
                if t0 >= next_status:
                    next_status = t0 + self.p.status_every_s
                    self._read_status()
                    self._publish_status()
            except (OSError, NoAck) as e:
                self._disconnect(str(e))
                self._stop.wait(self.p.reconnect_s)
                continue
            except Refused as e:
                log.warning("%s", e)
            self._stop.wait(max(0.0, period - (self.clock.now_ns() / 1e9 - t0)))
        if self.link is not None:  # leave the base stopped
            try:
                self.link.send(hz.set_wheel_speeds(0.0, 0.0, self.p.max_accel_mps2, self.p.max_accel_mps2))
            except (OSError, NoAck, Refused):
                pass
            self.link.close()

    def _tick(self) -> None:
        now = self.clock.now_ns()
        with self.state.lock:
            v, w, at = self.state.v, self.state.w, self.state.cmd_ns
        fresh = at is not None and (now - at) / 1e9 <= self.p.watchdog_s
        if not fresh:
            if self.last_cmd != (0.0, 0.0) and at is not None:
                self.stats.watchdog_stops += 1
                log.warning("no cmd_vel for %.2f s: stopping the base", (now - at) / 1e9)
            v = w = 0.0
        self.last_cmd = (v, w)
        left, right = wheel_speeds(v, w, self.p)
        a = self.p.max_accel_mps2
        self.link.send(hz.set_wheel_speeds(left, right, a, a))
        enc = self.link.fetch(hz.REQUEST_ENCODER, hz.DATA_ENCODER)
        if enc is not None:
            try:
                travels, speeds = hz.encoders(enc)
            except hz.FrameError as e:
                self.stats.bad_frames += 1
                log.debug("%s", e)
                return
            if len(travels) >= 2:
                self._odometry(travels[0], travels[1], speeds[0], speeds[1], self.clock.now_ns())

    def _odometry(self, left_m: float, right_m: float, vl: float, vr: float, now: int) -> None:
        if self._travel0 is None:
            self._travel0 = (left_m, right_m)
        if self._last_travel is not None:
            dl, dr = left_m - self._last_travel[0], right_m - self._last_travel[1]
            d, dyaw = (dl + dr) / 2, (dr - dl) / self.p.track_m
            x, y, yaw = self.odom
            mid = yaw + dyaw / 2
            self.odom = [x + d * math.cos(mid), y + d * math.sin(mid), yaw + dyaw]
        self._last_travel = (left_m, right_m)
        x, y, yaw = self.odom
        self.emit(ODOM, Odometry(stamp_ns=now, frame_id="odom", linear_mps=(vl + vr) / 2,
                                 angular_radps=(vr - vl) / self.p.track_m, x_m=x, y_m=y,
                                 yaw_rad=math.atan2(math.sin(yaw), math.cos(yaw)), left_wheel_mps=vl, right_wheel_mps=vr,
                                 left_travel_m=left_m - self._travel0[0], right_travel_m=right_m - self._travel0[1]))

    def _read_status(self) -> None:
        link = self.link
        st = {}
        f = link.fetch(hz.REQUEST_SYSTEM_STATUS, hz.DATA_SYSTEM_STATUS)
        try:
            if f is not None:
                s = hz.system_status(f)
                st.update(battery_v=s.voltages[0] if s.voltages else 0.0, mcu_uptime_ms=s.uptime_ms,
                          left_current_a=s.currents[0] if s.currents else 0.0,
                          right_current_a=s.currents[1] if len(s.currents) > 1 else 0.0)
            f = link.fetch(hz.REQUEST_POWER_SYSTEM, hz.DATA_POWER_SYSTEM)
            if f is not None:
                charges = hz.power_system(f)
                st["battery_pct"] = max(0.0, min(100.0, 100 * charges[0])) if charges else 0.0
            f = link.fetch(hz.REQUEST_SAFETY_SYSTEM, hz.DATA_SAFETY_SYSTEM)
            if f is not None:
                flags = hz.safety_flags(f)
                st.update(mcu_flags=flags, estop=bool(flags & hz.SAFETY_ESTOP), faults=hz.flag_names(flags))
        except hz.FrameError as e:
            self.stats.bad_frames += 1
            log.debug("%s", e)
        self._status = self._status.model_copy(update=st)

    def _publish_status(self, force: bool = False) -> None:
        s = self.stats
        counters = {"bad_frames": s.bad_frames, "garbled_bytes": s.garbled_bytes, "retries": s.retries,
                    "no_ack": s.no_ack, "refused": s.refused, "reconnects": s.reconnects,
                    "watchdog_stops": s.watchdog_stops}
        faults = [f for f in self._status.faults if not f.startswith("link:")]
        if not self.connected:
            faults.append(f"link: no MCU on {self.port}")
        self._status = self._status.model_copy(update={"connected": self.connected, "faults": faults,
                                                       "link_counters": counters})
        self.emit(BASE_STATUS, self._status.model_copy(update={"stamp_ns": self.clock.now_ns(), "valid": True}))


def params_from_robot(robot_path: str | None = None, **over) -> BaseParams:
    rob = load_robot(robot_path)
    return BaseParams(track_m=rob.track_m, wheel_radius_m=rob.wheel_radius_m, max_speed_mps=rob.max_speed_mps,
                      max_accel_mps2=rob.max_accel_mps2, **over)

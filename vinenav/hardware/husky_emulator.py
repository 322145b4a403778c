"""A Husky A200 MCU on a pseudo-terminal, written from the horizon protocol (``horizon.py``), so
the base driver is tested, and tried out, without a robot.

It acknowledges commands and requests (result 0, a range error for a speed beyond its
maximum, a format error for a payload of the wrong size: it NACKs and keeps running), answers data requests once or at the requested rate, drives two wheels towards the
commanded speeds within the commanded acceleration, integrates their travel, and stops them
when no wheel-speed command came for ``timeout_s`` (the MCU's own timeout flag). Faults on
demand: corrupt every n-th frame it sends, leave every n-th acknowledgement out, and unplug /
replug (the pty goes away and a new one appears behind the same link path, as a udev symlink
does). Every frame in and out is written to ``log`` with its time.

    vinenav husky-emulator --link /tmp/husky        # then: vinenav base-driver --port /tmp/husky
"""

from __future__ import annotations

import argparse
import os
import select
import threading
import time
import tty
from pathlib import Path

from vinenav.hardware import horizon as hz

NAMES = {hz.SET_DIFF_WHEEL_SPEEDS: "SET_DIFF_WHEEL_SPEEDS", hz.SET_MAX_SPEED: "SET_MAX_SPEED",
         hz.SET_MAX_ACCEL: "SET_MAX_ACCEL", hz.REQUEST_ENCODER: "REQUEST_ENCODER",
         hz.REQUEST_SYSTEM_STATUS: "REQUEST_SYSTEM_STATUS", hz.REQUEST_POWER_SYSTEM: "REQUEST_POWER_SYSTEM",
         hz.REQUEST_SAFETY_SYSTEM: "REQUEST_SAFETY_SYSTEM", hz.DATA_ENCODER: "DATA_ENCODER",
         hz.DATA_SYSTEM_STATUS: "DATA_SYSTEM_STATUS", hz.DATA_POWER_SYSTEM: "DATA_POWER_SYSTEM",
         hz.DATA_SAFETY_SYSTEM: "DATA_SAFETY_SYSTEM"}
DATA_OF = {hz.REQUEST_ENCODER: hz.DATA_ENCODER, hz.REQUEST_SYSTEM_STATUS: hz.DATA_SYSTEM_STATUS,
           hz.REQUEST_POWER_SYSTEM: hz.DATA_POWER_SYSTEM, hz.REQUEST_SAFETY_SYSTEM: hz.DATA_SAFETY_SYSTEM}


class HuskyEmulator:
    def __init__(self, link: str | os.PathLike, timeout_s: float = 0.5, corrupt_every: int = 0,
                 drop_ack_every: int = 0, log_frames: bool = True):
        self.link = Path(link)
        self.timeout_s = timeout_s
        self.corrupt_every, self.drop_ack_every = corrupt_every, drop_ack_every
        self.log_frames = log_frames
        self.log: list[str] = []
        self.max_speed = (1.0, 1.0)
        self.max_accel = (1.0, 1.0)
        self.target = [0.0, 0.0]
        self.accel = [1.0, 1.0]
        self.speed = [0.0, 0.0]
        self.travel = [0.0, 0.0]
        self.estop = False
        self.battery = 0.87
        self.counts = {"rx": 0, "tx": 0, "acks_dropped": 0, "frames_corrupted": 0, "bad_rx": 0, "nacked": 0}
        self._last_cmd = time.monotonic()
        self._subs: dict[int, tuple[float, float]] = {}  # data type -> (period, next due)
        self._fd: int | None = None
        self._slave: int | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        self._sent = 0

    # ------------------------------------------------------------------ plumbing

    def _say(self, text: str) -> None:
        self.log.append(f"{time.monotonic() - self._t0:8.3f} {text}")

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        self._fd, self._slave = master, slave
        name = os.ttyname(slave)
        tmp = self.link.with_name(self.link.name + ".new")
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(name)
        os.replace(tmp, self.link)
        self._say(f"plugged in: {self.link} -> {name}")

    def start(self) -> HuskyEmulator:
        self._open_pty()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="husky-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self._close_pty()

    def _close_pty(self) -> None:
        with self._lock:
            for fd in (self._fd, self._slave):
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._fd = self._slave = None

    def is_alive(self) -> bool:
        """The emulator's thread is still answering."""
        return self._thread is not None and self._thread.is_alive()

    def unplug(self) -> None:
        """The cable is pulled: the pty goes away (the driver's port fails)."""
        self._close_pty()
        if self.link.is_symlink():
            self.link.unlink()
        self.speed = [0.0, 0.0]
        self.target = [0.0, 0.0]
        self._subs.clear()
        self._say("unplugged")

    def replug(self) -> None:
        """Plugged in again: a new pty behind the same link path; the MCU starts from its defaults."""
        self.max_speed, self.max_accel = (1.0, 1.0), (1.0, 1.0)
        with self._lock:
            self._open_pty()

    def __enter__(self) -> HuskyEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ the MCU

    def _send(self, f: hz.Frame) -> None:
        raw = bytearray(f.encode())
        self._sent += 1
        if self.corrupt_every and self._sent % self.corrupt_every == 0:
            raw[len(raw) // 2] ^= 0x5A  # a byte garbled on the wire
            self.counts["frames_corrupted"] += 1
            self._say(f"tx {NAMES.get(f.type, hex(f.type))} (corrupted on the wire)")
        elif self.log_frames and f.type != hz.DATA_ENCODER:
            what = "" if f.is_data else f"ack({f.ack_result()}) "
            self._say(f"tx {what}{NAMES.get(f.type, hex(f.type))}")
        fd = self._fd
        if fd is not None:
            try:
                os.write(fd, bytes(raw))
                self.counts["tx"] += 1
            except OSError:
                pass

    def _ack(self, f: hz.Frame, result: int = 0) -> None:
        if self.drop_ack_every and (self.counts["rx"] % self.drop_ack_every == 0):
            self.counts["acks_dropped"] += 1
            self._say(f"   (ack of {NAMES.get(f.type, hex(f.type))} left out)")
            return
        self._send(hz.ack(f, result))

    def _data(self, kind: int) -> hz.Frame:
        if kind == hz.DATA_ENCODER:
            return hz.encoder_data(list(self.travel), list(self.speed))
        if kind == hz.DATA_SYSTEM_STATUS:
            up = int((time.monotonic() - self._t0) * 1000)
            return hz.system_status_data(hz.SystemStatus(up, [25.6, 12.1, 5.0], [abs(self.speed[0]) * 8 + 0.5,
                                                                               abs(self.speed[1]) * 8 + 0.5],
                                                         [31.0, 30.5, 28.0, 28.5]))
        if kind == hz.DATA_POWER_SYSTEM:
            return hz.power_system_data([self.battery])
        flags = (hz.SAFETY_ESTOP if self.estop else 0) | (
            hz.SAFETY_TIMEOUT if time.monotonic() - self._last_cmd > self.timeout_s else 0)
        return hz.safety_data(flags)

    def _handle(self, f: hz.Frame) -> None:
        self.counts["rx"] += 1
        name = NAMES.get(f.type, hex(f.type))
        try:
            self._command(f, name)
        except hz.FrameError as e:  # a payload of the wrong size or contents: NACK, as the MCU does
            self.counts["nacked"] += 1
            self._say(f"rx {name}: {e}: bad message format")
            self._ack(f, 4)

    def _command(self, f: hz.Frame, name: str) -> None:
        if f.type == hz.SET_DIFF_WHEEL_SPEEDS:
            l, r, la, ra = hz.wheel_speeds(f)
            if max(abs(l), abs(r)) > max(self.max_speed) + 1e-9:
                self._say(f"rx {name} {l:+.2f}/{r:+.2f} m/s: beyond the maximum, refused")
                self._ack(f, 8)
                return
            self.target, self.accel = [l, r], [max(la, 0.01), max(ra, 0.01)]
            self._last_cmd = time.monotonic()
            if self.log_frames:
                self._say(f"rx {name} {l:+.2f}/{r:+.2f} m/s, accel {la:.2f}/{ra:.2f}")
            self._ack(f)
        elif f.type in (hz.SET_MAX_SPEED, hz.SET_MAX_ACCEL):
            a, b = hz.limits(f)
            if f.type == hz.SET_MAX_SPEED:
                self.max_speed = (a, b)
            else:
                self.max_accel = (a, b)
            self._say(f"rx {name} {a:.2f}/{b:.2f}")
            self._ack(f)
        elif f.type in DATA_OF:
            freq = hz.request_frequency(f)
            if self.log_frames and f.type != hz.REQUEST_ENCODER:
                self._say(f"rx {name} at {freq} Hz")
            self._ack(f)
            kind = DATA_OF[f.type]
            if freq:
                self._subs[kind] = (1.0 / freq, time.monotonic())
            else:
                self._subs.pop(kind, None)
                self._send(self._data(kind))
        else:
            self._say(f"rx unknown type 0x{f.type:04x}: bad message type")
            self._ack(f, 2)

    def _physics(self, dt: float) -> None:
        if time.monotonic() - self._last_cmd > self.timeout_s:
            self.target = [0.0, 0.0]  # the MCU's own command timeout
        for i in (0, 1):
            lim = min(self.accel[i], self.max_accel[0]) * dt
            d = self.target[i] - self.speed[i]
            self.speed[i] += max(-lim, min(lim, d))
            self.travel[i] += self.speed[i] * dt

    def _run(self) -> None:
        reader = hz.FrameReader()
        last = time.monotonic()
        while not self._stop.is_set():
            fd = self._fd
            if fd is None:
                time.sleep(0.01)
                last = time.monotonic()
                continue
            try:
                ready, _, _ = select.select([fd], [], [], 0.005)
                data = os.read(fd, 4096) if ready else b""
            except OSError:
                data = b""
            bad0 = reader.bad_frames
            for f in reader.feed(data):
                self._handle(f)
            if reader.bad_frames > bad0:
                self.counts["bad_rx"] += reader.bad_frames - bad0
                self._say("rx a corrupted frame: dropped, no ack")
            now = time.monotonic()
            self._physics(now - last)
            last = now
            for kind, (period, due) in list(self._subs.items()):
                if now >= due:
                    self._send(self._data(kind))
                    self._subs[kind] = (period, due + period)


def main(link: str, corrupt_every: int = 0, drop_ack_every: int = 0) -> int:
    emu = HuskyEmulator(link, corrupt_every=corrupt_every, drop_ack_every=drop_ack_every).start()
    print(f"Husky MCU emulator on {link} (Ctrl-C stops it)", flush=True)
    shown = 0
    try:
        while True:
            time.sleep(0.5)
            for line in emu.log[shown:]:
                print(line, flush=True)
            shown = len(emu.log)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
        if Path(link).is_symlink():
            Path(link).unlink()
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_husky_emulator(s: argparse.ArgumentParser) -> None:
    s.add_argument("--link", required=True, help="path of the symlink to the pty, e.g. /tmp/husky")
    s.add_argument("--corrupt-every", type=int, default=0, help="garble every N-th frame sent")
    s.add_argument("--drop-ack-every", type=int, default=0, help="leave out every N-th acknowledgement")


def run_husky_emulator(args: argparse.Namespace) -> int:
    return main(args.link, args.corrupt_every, args.drop_ack_every)

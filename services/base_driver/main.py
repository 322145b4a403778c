"""``vinenav base-driver --port /dev/husky``: the Clearpath Husky A200 on its MCU's serial port.

Inputs: ``cmd_vel``. Outputs: ``odom`` (from the wheel encoders, 50 Hz), ``base/status`` (1 Hz:
battery, e-stop and MCU safety flags, currents, the link's counters, connected or not).

- **Commands**: (v, omega) -> left/right wheel speeds with the robot description's track
  (``v -+ omega * track / 2``), each wheel limited to the maximum speed and the speed change to
  the maximum acceleration; sent as SET_DIFF_WHEEL_SPEEDS every control tick (50 Hz). The
  maximum speed and acceleration are set on the MCU at start and after every reconnect.
- **Acknowledgements**: every command and request waits ``ack_timeout_s`` for its ack and is
  sent again up to ``retries`` times; a refusal (range error, bad format...) is logged with its
  reason and counted. Frames with a bad CRC or length are dropped and counted.
- **Watchdog**: no fresh ``cmd_vel`` for ``watchdog_s`` (0.5 s), and the base is commanded to
  zero speed (and the MCU's own timeout stops it if the driver dies). The planner's liveliness
  token going away (a killed planner) stops it at once.
- **E-stop**: an ``estop`` engaged by any source holds the wheels at zero, whatever ``cmd_vel``
  says, until the same source releases it (``runtime/estop.py``); ``--deadman S`` also stops the
  base when the base station's heartbeat is missing for S seconds. Checked every 20 ms.
- **Reconnect**: when the port fails or goes away the driver says so in ``base/status``
  (``connected: false``) and opens it again every ``reconnect_s`` until it is back.
"""

from __future__ import annotations

import argparse
import asyncio

from schemas import BASE_STATUS, CMD_VEL, ODOM
from services.base_driver.node import INPUTS, OUTPUTS
from vinenav.hardware.husky import BaseParams, HuskyDriver, params_from_robot
from vinenav.runtime import Bus, run_service
from vinenav.runtime.estop import StopGuard


async def drive(bus: Bus, port: str, params: BaseParams, baud: int = 115200, deadman_s: float | None = None) -> None:
    loop = asyncio.get_running_loop()
    pubs = {t.key(): bus.publisher(t) for t in (ODOM, BASE_STATUS)}

    def emit(topic, msg) -> None:
        loop.call_soon_threadsafe(pubs[topic.key()].publish, msg)

    drv = HuskyDriver(port, bus.clock, emit, params, baud).start()
    cmds = bus.subscribe(CMD_VEL)
    services = bus.watch_services()
    guard = StopGuard(bus, deadman_s, "base_driver")
    try:
        while True:
            try:
                c = await asyncio.wait_for(cmds.recv(), 0.02)
            except TimeoutError:
                c = None
            if guard.check():  # an e-stop holds: zero, whatever cmd_vel says
                drv.command(0.0, 0.0, bus.clock.now_ns())
            elif services.lost("planner"):  # the planner died: stop now, not when its last command goes stale
                drv.command(0.0, 0.0, bus.clock.now_ns())
            elif c is not None and c.valid:
                drv.command(c.linear_mps, c.angular_radps, bus.clock.now_ns())
    finally:
        drv.stop()


def main(port: str, baud: int = 115200, robot: str | None = None, deadman_s: float | None = None) -> int:
    try:
        params = params_from_robot(robot)
        if deadman_s is not None and not deadman_s > 0:
            raise ValueError(f"--deadman {deadman_s:g}: the seconds without a heartbeat must be > 0")
    except Exception as e:  # noqa: BLE001 - a bad robot description: say so and stop
        print(f"vinenav base-driver: {e}")
        return 2

    async def run(bus: Bus) -> None:
        await drive(bus, port, params, baud, deadman_s)

    return run_service("base_driver", run, node=(INPUTS, OUTPUTS))


# ---------------------------------------------------------------------------- the command line


def run_base_driver(args: argparse.Namespace) -> int:
    return main(args.port, args.baud, args.robot, args.deadman)

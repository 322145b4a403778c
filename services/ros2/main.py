"""``vinenav ros2``: the stack beside a ROS 2 robot, through ``zenoh-bridge-ros2dds``.

A ROS 2 robot joins a Zenoh network by running ``zenoh-bridge-ros2dds``: every ROS 2 topic it
routes appears on the Zenoh key of its name without the leading slash (``/a200_0000/cmd_vel`` ->
``a200_0000/cmd_vel``), the payload the DDS sample as it is: CDR with its 4-byte encapsulation
header. This gateway carries the topics a camera-only navigator needs both ways, serialized and
read by the ``rosbags`` type system (no ROS install):

- out: vinenav ``cmd_vel`` -> ``geometry_msgs/msg/Twist`` on ``--cmd-vel KEY``;
- in: ``nav_msgs/msg/Odometry`` on ``--odom KEY`` -> ``odom`` (the wheels' travel integrated from
  the twist with the robot's track, as ``vinenav import`` does); ``sensor_msgs/msg/NavSatFix`` on
  ``--fix KEY`` -> ``gps/dgps``; a camera's ``sensor_msgs/msg/Image`` colour, aligned 16UC1 depth
  and ``CameraInfo`` (``--camera CAM=COLOR_KEY,DEPTH_KEY,INFO_KEY``) -> ``cams/<cam>/rgbd``.

The keys come from the compose file (``compose/ros2.yaml``). A malformed sample is counted,
logged and dropped; the service goes on. No command from the planner for ``stale_s`` and the
gateway sends zero twists (one every ``stale_s``), so the ROS base stops even if its own timeout
is long. An ``estop`` (and with ``--deadman S`` the base station's heartbeat missing for S s)
holds the robot at zero twists until the same source releases it.
"""

from __future__ import annotations

import argparse
import logging

from services.ros2.node import INPUTS, OUTPUTS
from vinenav.recording.ros2 import GatewayMap, bridge
from vinenav.runtime import Bus, run_service

log = logging.getLogger("vinenav.ros2")


# ---------------------------------------------------------------------------- the command line


def run_ros2(args: argparse.Namespace) -> int:
    from vinenav.hardware.robot import load_robot

    m = GatewayMap(args.cmd_vel, args.odom, args.fix, dict(args.camera or []), args.stale, args.deadman)
    if m.deadman_s is not None and not m.deadman_s > 0:
        args.parser.error(f"--deadman {m.deadman_s:g}: the seconds without a heartbeat must be > 0")
    if not (m.cmd_vel or m.odom or m.fix or m.cameras):
        args.parser.error("nothing to carry: give --cmd-vel, --odom, --fix or --camera")
    track = load_robot(args.robot).track_m

    async def run(bus: Bus) -> None:
        await bridge(bus, m, track)

    return run_service("ros2", run, node=(INPUTS, OUTPUTS))

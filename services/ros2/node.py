"""The ros2 process's contract: the topics it takes and gives (the planner's commands to the ROS 2
robot, its odometry, fix and cameras back; the stops).

Light on purpose (schemas only): ``vinenav topics --graph`` reads it without the process's
libraries, and the runtime hands the process only these publishers and subscriptions
(``vinenav/runtime/bus.py`` ``Contract``), refusing any other at start. The command line's options
are here too: the graph parses a compose file's commands with them.
"""

import argparse

from schemas import CMD_VEL, DGPS, ESTOP, HEARTBEAT, ODOM, RGBD_TOPIC
from vinenav.recording.ros2 import parse_camera, ros_key
from vinenav.runtime.estop import deadman_argument

INPUTS = (CMD_VEL, ESTOP, HEARTBEAT)
OUTPUTS = (ODOM, DGPS, RGBD_TOPIC, ESTOP)


def arguments_ros2(s: argparse.ArgumentParser) -> None:
    s.add_argument("--cmd-vel", metavar="KEY", type=ros_key, help="the robot's geometry_msgs/Twist command topic "
                   "(its ROS name, /a200_0000/cmd_vel, or its Zenoh key, a200_0000/cmd_vel)")
    s.add_argument("--odom", metavar="KEY", type=ros_key, help="its nav_msgs/Odometry topic")
    s.add_argument("--fix", metavar="KEY", type=ros_key, help="its sensor_msgs/NavSatFix topic (-> gps/dgps)")
    s.add_argument("--camera", action="append", type=parse_camera, metavar="CAM=COLOR,DEPTH,INFO",
                   help="a camera's colour Image, aligned 16UC1 depth Image and CameraInfo keys; repeatable")
    s.add_argument("--robot", help="robot description YAML (its track integrates the wheel travel)")
    s.add_argument("--stale", type=float, default=0.5, help="no cmd_vel this long: zero twists (default 0.5 s)")
    deadman_argument(s)

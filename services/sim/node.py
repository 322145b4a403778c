"""The sim process's contract: the topics it takes and gives (the base's commands and the active
cameras in; clock, cameras, receivers, odometry, truth out; the stops).

Light on purpose (schemas only): ``vinenav topics --graph`` reads it without the process's
libraries, and the runtime hands the process only these publishers and subscriptions
(``vinenav/runtime/bus.py`` ``Contract``), refusing any other at start.
"""

from schemas import (
    BASE_STATUS,
    CLOCK,
    CMD_VEL,
    DGPS,
    ESTOP,
    HEARTBEAT,
    NAV_STATE,
    ODOM,
    RGBD_TOPIC,
    RTK,
    SIM_EVENT,
    SIM_TRUTH,
)

INPUTS = (CMD_VEL, NAV_STATE, ESTOP, HEARTBEAT)
OUTPUTS = (CLOCK, RGBD_TOPIC, RTK, DGPS, ODOM, BASE_STATUS, SIM_TRUTH, SIM_EVENT)

"""The one topic registry: key expression -> message model, nominal rate, QoS, recording.

No key literal appears anywhere else in vinenav: services name a ``Topic`` from here and
build the concrete key with ``Topic.key(cam="front")``.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from enum import Enum

from schemas.messages import (
    CAMERAS,
    RGBD,
    BaseStatus,
    CmdVel,
    DetectedPath,
    EStop,
    GnssFix,
    Heartbeat,
    HelpRequest,
    JobCommand,
    Message,
    NavState,
    Odometry,
    RtkFix,
    SimClock,
    SimEvent,
    SimTruth,
)

#: Bumped when a topic is added or its QoS changes; written into every recording.
REGISTRY_VERSION = "4"

#: Zenoh encoding string used on the wire and as the MCAP message encoding.
WIRE_ENCODING = "msgpack"


class Reliability(str, Enum):
    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Congestion(str, Enum):
    DROP = "drop"  # a full transmit queue drops the sample (sensors: a late frame is worthless)
    BLOCK = "block"  # a full transmit queue blocks the publisher (commands, events)


class Priority(str, Enum):  # names mirror zenoh.Priority
    REAL_TIME = "real_time"
    INTERACTIVE_HIGH = "interactive_high"
    INTERACTIVE_LOW = "interactive_low"
    DATA_HIGH = "data_high"
    DATA = "data"
    DATA_LOW = "data_low"
    BACKGROUND = "background"


class QueuePolicy(str, Enum):
    KEEP_NEWEST = "keep_newest"  # one slot, always the newest sample: consumers never see stale frames
    DROP_OLDEST = "drop_oldest"  # FIFO of ``depth``; when full the oldest sample is dropped


_PARAM = re.compile(r"\{(\w+)\}")


@dataclass(frozen=True)
class Topic:
    pattern: str
    model: type[Message]
    rate_hz: float | None  # nominal rate; None for on-demand topics
    reliability: Reliability = Reliability.RELIABLE
    congestion: Congestion = Congestion.DROP
    priority: Priority = Priority.DATA
    express: bool = False
    record: bool = True
    queue: QueuePolicy = QueuePolicy.KEEP_NEWEST
    depth: int = 1
    params: dict[str, tuple[str, ...]] = field(default_factory=dict)
    doc: str = ""

    def __post_init__(self) -> None:
        names = _PARAM.findall(self.pattern)
        if set(names) != set(self.params):
            raise ValueError(f"topic {self.pattern}: parameters {names} need allowed values")
        if self.queue is QueuePolicy.KEEP_NEWEST and self.depth != 1:
            raise ValueError(f"topic {self.pattern}: keep_newest has depth 1")

    @property
    def name(self) -> str:
        return self.pattern

    def key(self, **values: str) -> str:
        """Concrete key, e.g. ``RGBD_TOPIC.key(cam="front") == "cams/front/rgbd"``."""
        if set(values) != set(self.params):
            raise ValueError(f"topic {self.pattern} needs {sorted(self.params)}, got {sorted(values)}")
        for k, v in values.items():
            if v not in self.params[k]:
                raise ValueError(f"topic {self.pattern}: {k}={v!r} is not one of {self.params[k]}")
        return self.pattern.format(**values)

    def keys(self) -> list[str]:
        """Every concrete key of this topic."""
        if not self.params:
            return [self.pattern]
        out = [""]
        parts = _PARAM.split(self.pattern)
        # parts alternates literal, param, literal, ...
        for i, part in enumerate(parts):
            if i % 2 == 0:
                out = [o + part for o in out]
            else:
                out = [o + v for o in out for v in self.params[part]]
        return out

    @property
    def keyexpr(self) -> str:
        """Zenoh key expression matching every concrete key, e.g. ``cams/*/rgbd``."""
        return _PARAM.sub("*", self.pattern)

    @property
    def max_age_s(self) -> float:
        """Age after which a sample of this topic counts as stale: three nominal periods."""
        if not self.rate_hz:
            return float("inf")
        return max(3.0 / self.rate_hz, 0.05)


CAM = {"cam": CAMERAS}

RGBD_TOPIC = Topic("cams/{cam}/rgbd", RGBD, 15.0, Reliability.BEST_EFFORT, Congestion.DROP, Priority.DATA,
                   params=CAM, doc="colour + aligned depth of one camera")
RTK = Topic("gps/rtk", RtkFix, 10.0, priority=Priority.DATA_HIGH, queue=QueuePolicy.DROP_OLDEST, depth=20,
            doc="RTK GNSS-INS solution")
DGPS = Topic("gps/dgps", GnssFix, 10.0, priority=Priority.DATA_HIGH, queue=QueuePolicy.DROP_OLDEST, depth=20,
             doc="low-cost GNSS fix")
ODOM = Topic("odom", Odometry, 50.0, priority=Priority.DATA_HIGH, queue=QueuePolicy.DROP_OLDEST, depth=50,
             doc="wheel odometry")
BASE_STATUS = Topic("base/status", BaseStatus, 1.0, queue=QueuePolicy.DROP_OLDEST, depth=10, doc="base health")
PATH = Topic("path/{cam}", DetectedPath, 15.0, priority=Priority.DATA_HIGH, params=CAM,
             doc="lane path detected in one camera")
NAV_STATE = Topic("nav/state", NavState, 1.0, congestion=Congestion.BLOCK, priority=Priority.INTERACTIVE_LOW,
                  queue=QueuePolicy.DROP_OLDEST, depth=10, doc="supervisor state")
CMD_VEL = Topic("cmd_vel", CmdVel, 15.0, congestion=Congestion.BLOCK, priority=Priority.REAL_TIME, express=True,
                doc="velocity command")
ESTOP = Topic("estop", EStop, None, congestion=Congestion.BLOCK, priority=Priority.REAL_TIME, express=True,
              queue=QueuePolicy.DROP_OLDEST, depth=32, doc="stop request")
HEARTBEAT = Topic("basestation/heartbeat", Heartbeat, 2.0, congestion=Congestion.BLOCK, priority=Priority.REAL_TIME,
                  express=True, queue=QueuePolicy.DROP_OLDEST, depth=4, doc="the base station is there (dead-man)")
JOB = Topic("job/command", JobCommand, None, congestion=Congestion.BLOCK, priority=Priority.INTERACTIVE_HIGH,
            queue=QueuePolicy.DROP_OLDEST, depth=16, doc="the base station's job: start, pause, resume, abort")
HELP = Topic("nav/help", HelpRequest, None, congestion=Congestion.BLOCK, priority=Priority.INTERACTIVE_LOW,
             queue=QueuePolicy.DROP_OLDEST, depth=8, doc="the robot asks for help: why, where, the frame")
TELEOP = Topic("teleop/cmd_vel", CmdVel, 15.0, congestion=Congestion.BLOCK, priority=Priority.REAL_TIME, express=True,
               doc="the base station's driving, taken only while the robot asks for help")
# same priority as the sensor streams and no express: Zenoh keeps one session's messages of one
# priority in order, so in lockstep a controller that sees tick k has seen every sample before it
CLOCK = Topic("clock", SimClock, 15.0, congestion=Congestion.BLOCK, priority=Priority.DATA_HIGH,
              doc="simulation time")
SIM_TRUTH = Topic("sim/truth", SimTruth, 15.0, queue=QueuePolicy.DROP_OLDEST, depth=50, doc="true pose (evaluation only)")
SIM_EVENT = Topic("sim/event", SimEvent, None, congestion=Congestion.BLOCK, queue=QueuePolicy.DROP_OLDEST, depth=64,
                  doc="collisions and interventions (evaluation only)")

TOPICS: tuple[Topic, ...] = (RGBD_TOPIC, RTK, DGPS, ODOM, BASE_STATUS, PATH, NAV_STATE, CMD_VEL, ESTOP, HEARTBEAT,
                             JOB, HELP, TELEOP, CLOCK, SIM_TRUTH, SIM_EVENT)

#: Liveliness tokens, one per running service (not a message topic).
HEALTH_PATTERN = "health/{service}"
HEALTH_KEYEXPR = "health/*"


def health_key(service: str) -> str:
    if not service or "/" in service or "*" in service:
        raise ValueError(f"bad service name {service!r}")
    return HEALTH_PATTERN.format(service=service)


class UnknownTopic(KeyError):
    def __str__(self) -> str:
        return f"no topic in the registry matches key {self.args[0]!r}"


def topic_of(key: str) -> Topic | None:
    """The topic a concrete key belongs to, or None for a key outside the registry."""
    return _BY_KEY.get(key)


def lookup(key: str) -> Topic:
    """The topic a concrete key belongs to."""
    topic = _BY_KEY.get(key)
    if topic is None:
        raise UnknownTopic(key)
    return topic


_BY_KEY: dict[str, Topic] = {k: t for t in TOPICS for k in t.keys()}


def recorded_keyexprs() -> list[str]:
    return [t.keyexpr for t in TOPICS if t.record]


def schema_fingerprint() -> str:
    """Hash of every topic's pattern and JSON schema: changes whenever a message changes."""
    blob = json.dumps({t.pattern: t.model.model_json_schema() for t in TOPICS}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]

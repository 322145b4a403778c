"""Message models for every topic of the registry.

Rules (docs/backbone.md, "Messages"; ``tests/golden/v*_payloads.json`` hold older payloads):
- every message starts with the common header: ``stamp_ns``, ``seq``, ``frame_id``, ``valid``;
- units are SI or named in the field (``_m``, ``_mps``, ``_rad``, ``_deg``, ``_mm``);
- fields are only ever added, always with a default, so payloads from older versions decode;
- unknown fields are an error: a payload is never silently half-understood.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PlainSerializer, PlainValidator, WithJsonSchema, model_validator

CAMERAS: tuple[str, ...] = ("front", "back", "left", "right")
Camera = Literal["front", "back", "left", "right"]


class Message(BaseModel):
    """Base of every message: the common header."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=False)

    stamp_ns: int = Field(0, ge=0, description="time of the data, from the producer's injected clock")
    seq: int = Field(0, ge=0, description="per-publisher sequence number, set on publish")
    frame_id: str = Field("", description="coordinate frame of the data (base_link, enu, <cam>_optical)")
    valid: bool = Field(True, description="false when any input this message was made from was stale or invalid")


# ---------------------------------------------------------------- images


def _as_buffer(v: Any) -> bytes | memoryview:
    if isinstance(v, bytes):
        return v
    if isinstance(v, (bytearray, memoryview)):
        mv = memoryview(v)
        if not mv.c_contiguous:
            raise ValueError("buffer must be contiguous")
        return mv.cast("B") if mv.format != "B" or mv.ndim != 1 else mv
    raise ValueError(f"expected bytes, got {type(v).__name__}")


#: Raw bytes that may be a zero-copy view into a received payload (see codec.decode).
Buffer = Annotated[
    Any,
    PlainValidator(_as_buffer),
    PlainSerializer(lambda v: v, return_type=Any),
    WithJsonSchema({"type": "string", "format": "binary", "contentEncoding": "msgpack-bin"}),
]

#: encoding -> (numpy dtype, channels)
ENCODINGS: dict[str, tuple[str, int]] = {
    "rgb8": ("uint8", 3),
    "bgr8": ("uint8", 3),
    "mono8": ("uint8", 1),
    "16UC1": ("<u2", 1),  # depth in millimetres, 0 = invalid
    "32FC1": ("<f4", 1),
}
#: encoding -> bytes per pixel (checked on every received frame, so not recomputed each time)
_PIXEL_BYTES: dict[str, int] = {e: ch * np.dtype(dt).itemsize for e, (dt, ch) in ENCODINGS.items()}


class Image(BaseModel):
    """Raw image bytes with their shape; ``array()`` is a zero-copy, read-only numpy view."""

    model_config = ConfigDict(extra="forbid")

    width: int = Field(..., gt=0, le=16384)
    height: int = Field(..., gt=0, le=16384)
    encoding: str
    data: Buffer

    @model_validator(mode="after")
    def _check_size(self) -> Image:
        pixel = _PIXEL_BYTES.get(self.encoding)
        if pixel is None:
            raise ValueError(f"unknown image encoding {self.encoding!r}; expected one of {sorted(ENCODINGS)}")
        expected = self.width * self.height * pixel
        n = len(self.data) if type(self.data) is bytes else memoryview(self.data).nbytes
        if n != expected:
            raise ValueError(f"image data is {n} bytes but {self.width}x{self.height} {self.encoding} needs {expected}")
        return self

    def array(self) -> np.ndarray:
        dtype, ch = ENCODINGS[self.encoding]
        shape = (self.height, self.width, ch) if ch > 1 else (self.height, self.width)
        return np.frombuffer(self.data, dtype=dtype).reshape(shape)

    @classmethod
    def from_array(cls, arr: np.ndarray, encoding: str, copy: bool = True) -> Image:
        """An image of ``arr``. ``copy=False`` shares the array's memory (no copy of the pixels):
        the caller must not write to the array while the message is in use."""
        if encoding not in ENCODINGS:
            raise ValueError(f"unknown image encoding {encoding!r}")
        dtype, ch = ENCODINGS[encoding]
        arr = np.ascontiguousarray(arr, dtype=dtype)
        if (ch == 1 and arr.ndim != 2) or (ch > 1 and (arr.ndim != 3 or arr.shape[2] != ch)):
            raise ValueError(f"array of shape {arr.shape} does not fit encoding {encoding}")
        data = arr.tobytes() if copy else memoryview(arr).cast("B")
        return cls(width=arr.shape[1], height=arr.shape[0], encoding=encoding, data=data)


class Intrinsics(BaseModel):
    """Pinhole intrinsics of the colour stream (depth is aligned to it)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    fx: float = Field(605.4, gt=0)
    fy: float = Field(605.6, gt=0)
    cx: float = 324.6
    cy: float = 241.3
    distortion_model: str = "none"
    distortion: list[float] = Field(default_factory=list)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


class RGBD(Message):
    """``cams/<cam>/rgbd``: colour (rgb8) and depth (16UC1, millimetres) aligned to colour."""

    camera: Camera
    rgb: Image
    depth: Image
    intrinsics: Intrinsics
    depth_scale_m: float = Field(0.001, gt=0, description="metres per depth unit")
    exposure_us: float = Field(0.0, ge=0, description="colour exposure time, 0 if unknown")

    @model_validator(mode="after")
    def _check_streams(self) -> RGBD:
        if self.rgb.encoding not in ("rgb8", "bgr8"):
            raise ValueError(f"rgb.encoding must be rgb8 or bgr8, got {self.rgb.encoding!r}")
        if self.depth.encoding != "16UC1":
            raise ValueError(f"depth.encoding must be 16UC1 (millimetres), got {self.depth.encoding!r}")
        if (self.rgb.width, self.rgb.height) != (self.depth.width, self.depth.height):
            raise ValueError(
                f"depth {self.depth.width}x{self.depth.height} is not aligned to rgb {self.rgb.width}x{self.rgb.height}"
            )
        if (self.intrinsics.width, self.intrinsics.height) != (self.rgb.width, self.rgb.height):
            raise ValueError(
                f"intrinsics are for {self.intrinsics.width}x{self.intrinsics.height}, image is {self.rgb.width}x{self.rgb.height}"
            )
        return self


# ---------------------------------------------------------------- GNSS


class RtkFix(Message):
    """``gps/rtk``: RTK GNSS-INS solution (NovAtel INSPVA/BESTPOS-like). Azimuth clockwise from north."""

    lat_deg: float = Field(..., ge=-90, le=90)
    lon_deg: float = Field(..., ge=-180, le=180)
    height_m: float = Field(0.0, description="ellipsoidal height")
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    azimuth_deg: float = Field(0.0, description="heading, clockwise from true north")
    north_mps: float = 0.0
    east_mps: float = 0.0
    up_mps: float = 0.0
    lat_std_m: float = Field(0.0, ge=0)
    lon_std_m: float = Field(0.0, ge=0)
    height_std_m: float = Field(0.0, ge=0)
    roll_std_deg: float = Field(0.0, ge=0)
    pitch_std_deg: float = Field(0.0, ge=0)
    azimuth_std_deg: float = Field(0.0, ge=0)
    pos_type: str = Field("", description="solution type, e.g. NARROW_INT, INS_RTKFIXED")
    ins_status: str = Field("", description="e.g. INS_SOLUTION_GOOD")
    gps_week: int = 0
    gps_seconds: float = 0.0


class GnssFix(Message):
    """``gps/dgps``: low-cost fix (NMEA GGA/RMC/VTG/HDT), metres-level error."""

    lat_deg: float = Field(..., ge=-90, le=90)
    lon_deg: float = Field(..., ge=-180, le=180)
    alt_m: float | None = Field(None, description="GGA altitude above mean sea level; None when the receiver leaves it empty")
    quality: int = Field(0, ge=0, le=9, description="GGA fix quality: 0 none, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float")
    num_sats: int = Field(0, ge=0)
    hdop: float = Field(0.0, ge=0)
    speed_mps: float | None = None
    course_deg: float | None = None
    heading_deg: float | None = None


# ---------------------------------------------------------------- base


class Odometry(Message):
    """``odom``: wheel odometry; pose integrated in the odom frame (x forward at start, y left)."""

    linear_mps: float = 0.0
    angular_radps: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    left_wheel_mps: float = 0.0
    right_wheel_mps: float = 0.0
    left_travel_m: float = 0.0
    right_travel_m: float = 0.0


class BaseStatus(Message):
    """``base/status``: battery, e-stop and MCU flags."""

    battery_v: float = 0.0
    battery_pct: float = Field(0.0, ge=0, le=100)
    estop: bool = False
    faults: list[str] = Field(default_factory=list)
    mcu_flags: int = Field(0, ge=0, description="raw safety/status bits as reported by the MCU")
    left_current_a: float = 0.0
    right_current_a: float = 0.0
    mcu_uptime_ms: int = Field(0, ge=0)
    connected: bool = True
    link_counters: dict[str, int] = Field(default_factory=dict, description="the driver's serial link: bad frames, "
                                          "garbled bytes, retries, missing acks, refusals, reconnects, watchdog stops")


# ---------------------------------------------------------------- perception / planning


class DetectedPath(Message):
    """``path/<cam>``: lane path found in one camera frame."""

    camera: Camera
    ref_stamp_ns: int = Field(0, ge=0, description="stamp_ns of the frame this path was computed from")
    u_px: list[float] = Field(default_factory=list, description="per heatmap row: column of the peak")
    v_px: list[float] = Field(default_factory=list, description="per heatmap row: the row")
    score: list[float] = Field(default_factory=list, description="per heatmap row: peak value 0..1")
    bev_x_m: list[float] = Field(default_factory=list, description="path in base_link, forward")
    bev_y_m: list[float] = Field(default_factory=list, description="path in base_link, left")
    heading_rad: float = 0.0
    offset_m: float = 0.0
    confidence: float = Field(0.0, ge=0, le=1)
    found: bool = False
    curvature_1pm: float = Field(0.0, description="curvature of the BEV path, 1/m, left positive")
    near_fraction: float = Field(0.0, ge=0, le=1, description="share of the upper 60 % of the depth image nearer "
                                 "than 2.5 m: beside a vine line it is high, past its end it drops (the turning point)")
    structure_fraction: float | None = Field(None, ge=0, le=1, description="side cameras: share of the central "
                                             "columns standing 0.6-2.5 m above the ground within 6 m (the vine "
                                             "lines beyond the near one); past the line ends it drops to 0 too. "
                                             "None: not measured")
    p_right: float | None = Field(None, ge=0, le=1, description="calibrated probability that the path is right "
                                  "(heading within 3 deg, offset within 0.15 m); None: weights without a calibration")
    floor: float = Field(0.0, ge=0, le=1, description="the calibration's acceptance floor: a path with p_right "
                         "below it is refused (no path)")
    slow_below: float = Field(0.0, ge=0, le=1, description="the calibration's slow-down: below it the base goes slower")
    reason: str = Field("", max_length=400, description="why there is no path to drive: none found ('flat heatmap: "
                        "too few confident rows', ...) or refused ('refused: the frame is unlike any the calibration "
                        "judged ...'); empty for a path accepted")

    @model_validator(mode="after")
    def _check_lengths(self) -> DetectedPath:
        if not (len(self.u_px) == len(self.v_px) == len(self.score)):
            raise ValueError("u_px, v_px and score must have the same length")
        if len(self.bev_x_m) != len(self.bev_y_m):
            raise ValueError("bev_x_m and bev_y_m must have the same length")
        return self


class LaneState(IntEnum):
    """The paper's states; DONE and HELP are terminal."""

    TRACK_FRONT = 0
    TRACK_BACK = 1
    TURN_OUT = 2
    TRANSIT = 3
    TURN_IN = 4
    DONE = 5
    HELP = 6


class NavState(Message):
    """``nav/state``: supervisor state, on change and at 1 Hz."""

    state: LaneState = LaneState.TRACK_FRONT
    lane_index: int = Field(0, ge=0)
    lane_id: str = ""
    active_cameras: list[Camera] = Field(default_factory=lambda: ["front"])
    reason: str = ""
    lane_forward: bool | None = Field(None, description="the lane is driven from its surveyed start to its end "
                                                        "(False: the other way; None: not said)")
    estop: list[str] = Field(default_factory=list, description="the sources whose e-stop holds the robot (none: "
                                                               "not stopped)")


class CmdVel(Message):
    """``cmd_vel``: velocity command; ``ref_stamp_ns`` is the newest frame it used (lockstep)."""

    linear_mps: float = Field(0.0, ge=-5.0, le=5.0)
    angular_radps: float = Field(0.0, ge=-10.0, le=10.0)
    ref_stamp_ns: int = Field(0, ge=0)


class EStop(Message):
    """``estop``: stop request. ``engaged=False`` releases a stop from the same source."""

    engaged: bool = True
    source: str = ""
    reason: str = ""


class Heartbeat(Message):
    """``basestation/heartbeat``: the base station is there (a robot run with ``--deadman S`` stops
    when none comes for S seconds)."""

    source: str = ""


class JobCommand(Message):
    """``job/command``: the base station starts, pauses, resumes or aborts the robot's job, with
    no service restarted. ``start`` takes the lane sequence (``lanes``: ``A-B`` in driving order or
    ``all``; ``skip``: lanes left out at each switch) and, where given, other weights for the path
    network (a file on the robot); ``resume`` also answers a help request: a person has looked."""

    action: Literal["start", "pause", "resume", "abort"] = "pause"
    lanes: str = ""
    skip: int = Field(0, ge=0)
    weights: str = ""
    source: str = ""


class HelpRequest(Message):
    """``nav/help``: the robot stands and asks for help: why, where, and the frame of the camera
    that caused it (JPEG; empty when none came)."""

    state: LaneState = LaneState.HELP
    lane_id: str = ""
    reason: str = ""
    camera: Camera = "front"
    frame_stamp_ns: int = Field(0, ge=0)
    jpeg: Buffer = b""


class SimClock(Message):
    """``clock``: simulation time is the header ``stamp_ns``.

    ``inputs_ns`` lists, per key, the stamp of the newest sample the simulator published before
    this tick: a lockstep controller waits until it has those, since samples of different keys
    may reach it in any order."""

    tick: int = Field(0, ge=0)
    step_ns: int = Field(0, ge=0)
    lockstep: bool = False
    inputs_ns: dict[str, int] = Field(default_factory=dict)


class SimTruth(Message):
    """``sim/truth``: true robot pose in ENU (evaluation only)."""

    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    linear_mps: float = 0.0
    angular_radps: float = 0.0


class SimEvent(Message):
    """``sim/event``: collisions, interventions, resets (evaluation only)."""

    kind: Literal["collision", "intervention", "reset", "note"]
    detail: str = ""
    x_m: float = 0.0
    y_m: float = 0.0


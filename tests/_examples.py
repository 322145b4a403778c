"""One example of every message, with non-default values, for round-trip and golden tests."""

from __future__ import annotations

import numpy as np

from schemas import (
    RGBD,
    TOPICS,
    BaseStatus,
    CmdVel,
    DetectedPath,
    EStop,
    GnssFix,
    Heartbeat,
    HelpRequest,
    Image,
    Intrinsics,
    JobCommand,
    LaneState,
    Message,
    NavState,
    Odometry,
    RtkFix,
    SimClock,
    SimEvent,
    SimTruth,
)


def small_rgbd(cam: str = "front", w: int = 8, h: int = 6, seed: int = 0) -> RGBD:
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    depth = rng.integers(0, 9000, (h, w), dtype=np.uint16)
    return RGBD(stamp_ns=123_456_789, seq=7, frame_id=f"{cam}_optical", camera=cam,
                rgb=Image.from_array(rgb, "rgb8"), depth=Image.from_array(depth, "16UC1"),
                intrinsics=Intrinsics(width=w, height=h, fx=7.5, fy=7.6, cx=4.1, cy=3.2))


def examples() -> dict[type[Message], Message]:
    ex: list[Message] = [
        small_rgbd(),
        RtkFix(stamp_ns=5, seq=1, frame_id="enu", lat_deg=42.8712, lon_deg=-77.0301, height_m=210.5, roll_deg=1.5,
               pitch_deg=-9.8, azimuth_deg=271.25, north_mps=0.1, east_mps=-0.9, lat_std_m=0.012, lon_std_m=0.011,
               pos_type="INS_RTKFIXED", ins_status="INS_SOLUTION_GOOD", gps_week=2345, gps_seconds=123456.5),
        GnssFix(stamp_ns=6, lat_deg=42.87121, lon_deg=-77.03011, alt_m=211.0, quality=2, num_sats=14, hdop=0.8,
                speed_mps=0.95, course_deg=270.0, heading_deg=269.5),
        Odometry(stamp_ns=7, frame_id="odom", linear_mps=0.8, angular_radps=-0.1, x_m=12.5, y_m=-0.3, yaw_rad=0.05,
                 left_wheel_mps=0.83, right_wheel_mps=0.77, left_travel_m=12.6, right_travel_m=12.4),
        BaseStatus(stamp_ns=8, battery_v=26.1, battery_pct=80.0, estop=True, faults=["left motor overcurrent"],
                   mcu_flags=0x12, left_current_a=3.2, right_current_a=3.1, mcu_uptime_ms=99000, connected=True),
        DetectedPath(stamp_ns=9, frame_id="base_link", camera="back", ref_stamp_ns=8, u_px=[320.0, 318.5],
                     v_px=[400.0, 380.0], score=[0.9, 0.8], bev_x_m=[1.0, 2.0], bev_y_m=[0.05, 0.02],
                     heading_rad=0.01, offset_m=-0.04, confidence=0.85, found=True),
        NavState(stamp_ns=10, state=LaneState.TRANSIT, lane_index=2, lane_id="L3", active_cameras=["left", "front"],
                 reason="side camera sees the next lane"),
        CmdVel(stamp_ns=11, linear_mps=0.6, angular_radps=0.2, ref_stamp_ns=9),
        EStop(stamp_ns=12, engaged=True, source="operator", reason="person in lane"),
        Heartbeat(stamp_ns=12, source="basestation"),
        JobCommand(stamp_ns=12, action="start", lanes="3-8", skip=1, weights="adapted.pt", source="basestation"),
        HelpRequest(stamp_ns=12, lane_id="L3", reason="front camera: no path for 3 s", frame_stamp_ns=11,
                    jpeg=b"\xff\xd8\xff\xe0jpeg"),
        SimClock(stamp_ns=13, tick=200, step_ns=66_666_667, lockstep=True),
        SimTruth(stamp_ns=14, frame_id="enu", x_m=1.0, y_m=2.0, z_m=0.3, roll_rad=0.01, pitch_rad=0.17, yaw_rad=1.2,
                 linear_mps=0.5, angular_radps=0.0),
        SimEvent(stamp_ns=15, kind="intervention", detail="robot left the lane", x_m=3.0, y_m=4.0),
    ]
    out = {type(m): m for m in ex}
    missing = {t.model for t in TOPICS} - set(out)
    assert not missing, f"no example for {missing}"
    return out

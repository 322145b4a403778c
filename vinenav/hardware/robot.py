"""The robot description: body size, limits, camera mounts and intrinsics (one YAML file)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from schemas import CAMERAS, Intrinsics
from schemas.validation import field_problems

DEFAULT = Path(__file__).resolve().parents[1] / "data" / "husky_d435.yaml"


class CameraMount(BaseModel):
    model_config = ConfigDict(extra="forbid")
    x_m: float
    y_m: float
    z_m: float = Field(..., gt=0)
    yaw_deg: float
    pitch_deg: float = Field(0.0, ge=-60, le=60, description="down positive")
    roll_deg: float = Field(0.0, ge=-30, le=30, description="about the optical axis, clockwise as the camera sees")

    def rotation(self) -> np.ndarray:
        """R (3x3) taking optical-frame vectors (x right, y down, z forward) into base_link."""
        yaw, pitch = math.radians(self.yaw_deg), math.radians(self.pitch_deg)
        fwd = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])
        right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        down = np.cross(fwd, right)
        if self.roll_deg:
            c, s = math.cos(math.radians(self.roll_deg)), math.sin(math.radians(self.roll_deg))
            right, down = c * right + s * down, -s * right + c * down
        return np.column_stack([right, down, fwd])

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m])


class Point(BaseModel):
    model_config = ConfigDict(extra="forbid")
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m])


class RobotDescription(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    length_m: float = Field(..., gt=0)
    width_m: float = Field(..., gt=0)
    track_m: float = Field(..., gt=0)
    wheel_radius_m: float = Field(..., gt=0)
    wheelbase_m: float = Field(..., gt=0)
    max_speed_mps: float = Field(..., gt=0)
    max_accel_mps2: float = Field(..., gt=0)
    max_yaw_rate_radps: float = Field(..., gt=0)
    max_yaw_accel_radps2: float = Field(..., gt=0)
    cameras: dict[str, CameraMount]
    intrinsics: Intrinsics
    depth_max_m: float = Field(10.0, gt=0)
    ins: Point = Field(default_factory=Point,
                       description="the point whose position gps/rtk reports (INS output point), in base_link")

    def model_post_init(self, _ctx) -> None:
        bad = set(self.cameras) - set(CAMERAS)
        if bad:
            raise ValueError(f"unknown camera {sorted(bad)}; cameras are {CAMERAS}")


def load_robot(path: str | Path | None = None) -> RobotDescription:
    p = Path(path) if path else DEFAULT
    try:
        return RobotDescription.model_validate(yaml.safe_load(p.read_text()))
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"{p}: cannot be read: {e}") from None
    except ValidationError as e:
        raise ValueError("\n".join(f"{p}: {line}" for line in field_problems(e))) from None


def robot_lever(robot: str | None = None):
    """The INS output point in base_link (x, y, z metres, an array), from the robot description
    ``robot`` (default: the packaged Husky)."""
    import numpy as np

    ins = load_robot(robot).ins
    return np.array([ins.x_m, ins.y_m, ins.z_m])

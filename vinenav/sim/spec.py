"""Vineyard specs: every parameter the simulator builds a vineyard from, validated.

A spec is YAML or JSON (or a preset name: ``crt``, ``vg3``, ``rn``, or ``random:N``: vineyard N
drawn at random, ``randomize.py``). A wrong field fails with
its name: ``vineyard.yaml: field 'lane_width_m': Input should be less than or equal to 3.5``.

Field frame: x along the lanes (from their surveyed start), y across them (to the left looking
from the start), origin at the start of the first vine line. It is turned into ENU by
``lane_heading_deg`` (compass azimuth of start -> end) around the datum.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from schemas.validation import field_problems
from vinenav.sim.palette import Colors
from vinenav.sim.randomize import random_fields


class SpecError(ValueError):
    pass


class Ditch(BaseModel):
    """A trench across the lanes (a tractor ditch) at ``at_m`` along them."""

    model_config = ConfigDict(extra="forbid")
    at_m: float = Field(..., ge=0, description="distance from the lanes' start")
    width_m: float = Field(1.2, gt=0, le=5)
    depth_m: float = Field(0.15, ge=0, le=0.5)


class Sun(BaseModel):
    model_config = ConfigDict(extra="forbid")
    azimuth_deg: float = Field(180.0, ge=0, lt=360, description="compass direction the light comes from")
    elevation_deg: float = Field(35.0, ge=5, le=90)
    strength: float = Field(0.8, ge=0.1, le=1.5)


class Look(BaseModel):
    """What the renderer adds beyond the vineyard's shapes. Each option costs frames: measured by
    ``vinenav bench sim`` (table in docs/sim.md); all off in the presets."""

    model_config = ConfigDict(extra="forbid")
    textures: bool = Field(False, description="procedural textures on posts, trunks, canes, leaves and weeds")
    shadows: bool = Field(False, description="the sun casts shadows (a shadow map)")
    background: bool = Field(False, description="treelines, buildings, hills and other blocks beyond the headlands")
    objects: int = Field(0, ge=0, le=40, description="people, vehicles and bins in the headlands and beside the vine lines")
    borders: bool = Field(False, description="a wall, raised bed, barn, trees or track bounding the strip beside each outer vine line")
    fog_m: float = Field(0.0, ge=0, le=400, description="haze: distance at which the view fades into the sky (0: none)")


class CameraEffects(BaseModel):
    """The colour camera's image as a real one gives it outdoors (applied after rendering)."""

    model_config = ConfigDict(extra="forbid")
    exposure_ev: float = Field(0.0, ge=-2, le=2, description="exposure offset, stops")
    auto_exposure_s: float = Field(0.0, ge=0, le=10, description="slow auto-exposure: its time constant (0: fixed exposure)")
    white_balance: tuple[float, float, float] = Field((1.0, 1.0, 1.0), description="per-channel gains")
    noise_std: float = Field(0.0, ge=0, le=20, description="sensor noise, std in 8-bit levels")
    motion_blur_ms: float = Field(0.0, ge=0, le=30, description="exposure time that blurs with the camera's motion")
    vignetting: float = Field(0.0, ge=0, le=0.8, description="light lost in the image corners")
    jpeg_quality: int = Field(0, ge=0, le=100, description="JPEG compression (0: none)")

    @property
    def active(self) -> bool:
        return (self.exposure_ev != 0 or self.auto_exposure_s > 0 or self.white_balance != (1.0, 1.0, 1.0)
                or self.noise_std > 0 or self.motion_blur_ms > 0 or self.vignetting > 0 or self.jpeg_quality > 0)


class DepthEffects(BaseModel):
    """Depth as a D435 gives it outdoors (beyond its range noise and grazing-angle holes)."""

    model_config = ConfigDict(extra="forbid")
    edge_holes_px: int = Field(0, ge=0, le=6, description="holes this wide around depth edges: thin posts, wires and foliage edges vanish")
    sun_dropout: float = Field(0.0, ge=0, le=1, description="share of the brightly lit surfaces whose depth is lost in patches")
    flying_pixels: float = Field(0.0, ge=0, le=1, description="share of edge pixels given a depth between foreground and background")
    noise_k: float = Field(0.0025, ge=0, le=0.02, description="range noise: std = noise_k * z^2 (m)")

    @property
    def active(self) -> bool:
        return self.edge_holes_px > 0 or self.sun_dropout > 0 or self.flying_pixels > 0


class VineyardSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = "custom"
    seed: int = Field(0, ge=0)
    datum_lat_deg: float = Field(42.8735, ge=-90, le=90)
    datum_lon_deg: float = Field(-77.0286, ge=-180, le=180)
    datum_height_m: float = 200.0
    lane_heading_deg: float = Field(90.0, ge=0, lt=360, description="compass azimuth of the lanes, start -> end")

    vine_lines: int = Field(6, ge=2, le=40, description="lines of posts and vines; lanes = vine_lines - 1")
    lane_width_m: float = Field(2.8, ge=2.4, le=3.5, description="distance between neighbouring vine lines")
    line_length_m: float = Field(100.0, ge=30, le=150)
    post_spacing_m: float = Field(6.0, ge=3, le=12)
    vine_spacing_m: float = Field(1.2, ge=0.6, le=3.0)
    trellis_height_m: float = Field(1.0, ge=0.6, le=1.6, description="height of the cordon wire")
    headland_m: float = Field(8.0, ge=4, le=25, description="open ground beyond the line ends and the outer lines")

    slope_along_deg: float = Field(0.0, ge=-10, le=10)
    slope_across_deg: float = Field(0.0, ge=-10, le=10)
    roughness_m: float = Field(0.02, ge=0, le=0.1, description="amplitude of small terrain bumps")
    ruts_depth_m: float = Field(0.03, ge=0, le=0.15, description="wheel ruts along each lane")
    ditches: list[Ditch] = Field(default_factory=list)

    vine_age: Literal["young", "mature"] = "mature"
    canopy: Literal["winter", "budbreak", "leafy"] = "leafy"
    canopy_density: float = Field(0.8, ge=0, le=1)
    dead_vine_rate: float = Field(0.03, ge=0, le=0.5, description="chance that a vine is missing")
    weed_density_per_m2: float = Field(0.2, ge=0, le=3)
    grass_height_m: float = Field(0.08, ge=0, le=0.6)

    soil: Literal["loam", "sand", "clay"] = "loam"
    ground_texture: bool = Field(False, description="noise texture on the ground (about 20 % slower to render)")
    colors: Colors = Field(default_factory=Colors)
    sun: Sun = Field(default_factory=Sun)
    look: Look = Field(default_factory=Look)
    camera_effects: CameraEffects = Field(default_factory=CameraEffects)
    depth_effects: DepthEffects = Field(default_factory=DepthEffects)
    survey_noise_m: float = Field(0.0, ge=0, le=1.0, description="std of the surveyed lane end points")

    @model_validator(mode="after")
    def _check(self) -> VineyardSpec:
        for d in self.ditches:
            if d.at_m > self.line_length_m:
                raise ValueError(f"ditch at {d.at_m} m lies beyond the {self.line_length_m} m lines")
        return self

    @property
    def lanes(self) -> int:
        return self.vine_lines - 1


PRESETS: dict[str, dict] = {
    # mature vines, 120 m lanes on a 10 deg slope with a tractor ditch, lanes east-west
    "crt": dict(name="crt", seed=1, vine_lines=7, lane_width_m=2.9, line_length_m=120, post_spacing_m=6.0,
                vine_spacing_m=1.2, slope_across_deg=10.0, slope_along_deg=1.5, roughness_m=0.03, ruts_depth_m=0.05,
                ditches=[dict(at_m=70.0, width_m=1.4, depth_m=0.18)], vine_age="mature", canopy="leafy",
                canopy_density=0.85, dead_vine_rate=0.04, weed_density_per_m2=0.25, grass_height_m=0.10,
                lane_heading_deg=90.0, sun=dict(azimuth_deg=200.0, elevation_deg=30.0, strength=0.85)),
    # newly planted: thin trunks, sparse canopy, 90 m on a slope, next to crt
    "vg3": dict(name="vg3", seed=2, vine_lines=5, lane_width_m=2.7, line_length_m=90, post_spacing_m=7.0,
                vine_spacing_m=1.5, slope_across_deg=8.0, slope_along_deg=-2.0, roughness_m=0.025, ruts_depth_m=0.03,
                vine_age="young", canopy="budbreak", canopy_density=0.35, dead_vine_rate=0.08,
                weed_density_per_m2=0.4, grass_height_m=0.15, lane_heading_deg=92.0,
                datum_lat_deg=42.8741, datum_lon_deg=-77.0312,
                sun=dict(azimuth_deg=160.0, elevation_deg=40.0, strength=0.9)),
    # flat and sandy, 70 m, lanes north-south: driving south the front camera faces the sun
    "rn": dict(name="rn", seed=3, vine_lines=5, lane_width_m=3.0, line_length_m=70, post_spacing_m=6.0,
               vine_spacing_m=1.2, slope_across_deg=0.0, slope_along_deg=0.0, roughness_m=0.015, ruts_depth_m=0.02,
               vine_age="mature", canopy="winter", canopy_density=0.6, dead_vine_rate=0.03, weed_density_per_m2=0.1,
               grass_height_m=0.05, soil="sand", lane_heading_deg=180.0,
               colors=dict(soil=(0.62, 0.55, 0.42), grass=(0.45, 0.47, 0.30)),
               datum_lat_deg=42.8857, datum_lon_deg=-77.0205,
               sun=dict(azimuth_deg=180.0, elevation_deg=25.0, strength=1.1)),
}


def parse_spec(data: dict, where: str = "<spec>") -> VineyardSpec:
    if not isinstance(data, dict):
        raise SpecError(f"{where}: a vineyard spec is a mapping of fields")
    base = {}
    if "random" in data:  # a vineyard drawn at random (randomize.py), the other fields override it
        seed = data["random"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SpecError(f"{where}: field 'random': {seed!r} is not a seed (an integer >= 0)")
        base = random_fields(seed)
        data = {k: v for k, v in data.items() if k != "random"}
    preset = data.get("preset")
    if preset is not None:
        if not isinstance(preset, str) or preset not in PRESETS:
            raise SpecError(f"{where}: field 'preset': {preset!r} is not one of {', '.join(PRESETS)}")
        base = dict(PRESETS[preset])
        data = {k: v for k, v in data.items() if k != "preset"}
    try:
        return VineyardSpec.model_validate({**base, **data})
    except ValidationError as e:
        raise SpecError("\n".join(f"{where}: {p}" for p in field_problems(e))) from None


def load_spec(spec: str | Path) -> VineyardSpec:
    """A preset name, ``random:N`` (vineyard N drawn at random), or a YAML/JSON file (which may
    say ``preset: crt`` or ``random: N`` and override fields)."""
    text = str(spec)
    if text in PRESETS:
        return VineyardSpec.model_validate(PRESETS[text])
    if text.startswith("random:"):
        seed = text[7:]
        if not seed.isdigit():
            raise SpecError(f"{text}: random:N needs a seed N (an integer >= 0)")
        return parse_spec({"random": int(seed)}, text)
    path = Path(text)
    if not path.is_file():
        raise SpecError(f"{text}: neither a preset ({', '.join(PRESETS)}) nor a spec file")
    try:
        data = json.loads(path.read_text()) if path.suffix == ".json" else yaml.safe_load(path.read_text())
    except (yaml.YAMLError, json.JSONDecodeError) as e:
        raise SpecError(f"{path}: cannot be read: {e}") from None
    return parse_spec(data, str(path))


def random_spec(seed: int, **override) -> VineyardSpec:
    """Vineyard ``seed`` drawn at random (``randomize.py``); ``override`` fields replace what was drawn."""
    return VineyardSpec.model_validate({**random_fields(seed), **override})

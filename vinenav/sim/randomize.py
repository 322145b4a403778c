"""Vineyards drawn at random: ``vinenav sim random-vineyard --seed N -o DIR``, or ``random: N`` in a
spec (its other fields override what was drawn).

Every spec field that a real vineyard varies is drawn from a distribution wider than the three
presets span (table in docs/sim.md, ``DISTRIBUTIONS`` below). One seed gives one vineyard, the
same on every machine (numpy's PCG64 from the seed).

**Seeds reserved for evaluation.** ``EVAL_SEEDS`` (900000-900999) are never used for training;
``vinenav sim random-vineyard`` says so when one is built. ``CALIBRATION_SEEDS`` (800000-899999)
are the held-out vineyards ``vinenav calibrate`` fits the path confidence on: not for training
either. Training data comes from ``TRAIN_SEEDS`` (1-799999).
"""

from __future__ import annotations

import colorsys

import numpy as np

from vinenav.sim.palette import Colors

EVAL_SEEDS = range(900_000, 901_000)
CALIBRATION_SEEDS = range(800_000, 900_000)
TRAIN_SEEDS = range(1, 800_000)

#: field -> how it is drawn (documented in docs/sim.md); the presets span less than each of these
DISTRIBUTIONS: dict[str, str] = {
    "vine_lines": "integer 4..9 (3 to 8 lanes)",
    "lane_width_m": "uniform 2.4..3.5 m",
    "line_length_m": "uniform 40..150 m",
    "post_spacing_m": "uniform 4..9 m",
    "vine_spacing_m": "uniform 0.8..2.2 m",
    "trellis_height_m": "uniform 0.7..1.4 m",
    "headland_m": "uniform 5..14 m",
    "slope_along_deg": "uniform -6..6 deg",
    "slope_across_deg": "uniform -10.5..10.5 deg, clipped to the spec's -10..10",
    "roughness_m": "uniform 0..0.06 m",
    "ruts_depth_m": "none in 40 %, else uniform 0.01..0.12 m",
    "ditches": "0 (60 %), 1 (30 %) or 2 across the lanes, 0.8..2.0 m wide, 0.05..0.3 m deep",
    "vine_age": "young 35 %, mature 65 %",
    "canopy": "winter, budbreak or leafy, one third each",
    "canopy_density": "uniform 0.1..1.0",
    "dead_vine_rate": "0..0.05 in 60 %, else up to 0.25 (gaps of several vines)",
    "weed_density_per_m2": "uniform 0..2.5",
    "grass_height_m": "bare soil 20 %, else uniform 0.02..0.5 m",
    "soil": "loam, sand or clay",
    "ground_texture": "on in 50 %",
    "colors": "each base colour's hue +-0.06, saturation x0.6..1.4, value x0.6..1.4",
    "sun": "azimuth 0..360 deg, elevation 8..75 deg, strength 0.5..1.3",
    "lane_heading_deg": "uniform 0..360 deg",
    "datum": "latitude 30..52 deg north or south, longitude -180..180 deg",
    "look.textures": "on in 60 % (bark, posts, leaves, weeds)",
    "look.shadows": "on in 25 %",
    "look.background": "on in 85 %: per side a treeline, buildings, hills, a neighbouring block or open ground",
    "look.objects": "none in 30 %, else 2..16 people, tractors and bins",
    "look.fog_m": "none in 50 %, else uniform 60..300 m",
    "camera_effects.exposure_ev": "uniform -0.8..0.8",
    "camera_effects.auto_exposure_s": "fixed exposure in 30 %, else a time constant uniform 0.5..4 s",
    "camera_effects.white_balance": "red and blue gains uniform 0.85..1.15",
    "camera_effects.noise_std": "uniform 0..6 levels",
    "camera_effects.motion_blur_ms": "none in 40 %, else uniform 2..20 ms",
    "camera_effects.vignetting": "uniform 0..0.45",
    "camera_effects.jpeg_quality": "none in 50 %, else 35..95",
    "depth_effects.edge_holes_px": "integer 0..3",
    "depth_effects.sun_dropout": "none in 40 %, else uniform 0.1..0.6",
    "depth_effects.flying_pixels": "uniform 0..0.3",
    "depth_effects.noise_k": "uniform 0.001..0.006",
}


def _jitter(rgb: tuple[float, float, float], rng: np.random.Generator) -> tuple[float, float, float]:
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    h = (h + rng.uniform(-0.06, 0.06)) % 1.0
    s = float(np.clip(s * rng.uniform(0.6, 1.4), 0.0, 1.0))
    v = float(np.clip(v * rng.uniform(0.6, 1.4), 0.02, 1.0))
    return tuple(round(c, 4) for c in colorsys.hsv_to_rgb(h, s, v))


def random_fields(seed: int) -> dict:
    """The drawn fields of vineyard ``seed`` (a dict a spec validates)."""
    if seed < 0:
        raise ValueError(f"random vineyard seed {seed}: must be >= 0")
    rng = np.random.default_rng([seed, 0x56494E45])  # "VINE": a stream of its own
    u = rng.uniform
    length = round(float(u(40, 150)), 1)
    ditches = []
    for _ in range(int(rng.choice([0, 1, 2], p=[0.6, 0.3, 0.1]))):
        ditches.append({"at_m": round(float(u(8, length - 8)), 1), "width_m": round(float(u(0.8, 2.0)), 2),
                        "depth_m": round(float(u(0.05, 0.3)), 2)})
    base = Colors()
    lat = float(u(30, 52)) * (1 if rng.random() < 0.7 else -1)
    return {
        "name": f"random-{seed}",
        "seed": int(seed),
        "datum_lat_deg": round(lat, 5),
        "datum_lon_deg": round(float(u(-180, 180)), 5),
        "datum_height_m": round(float(u(0, 900)), 1),
        "lane_heading_deg": round(float(u(0, 360)) % 359.99, 2),
        "vine_lines": int(rng.integers(4, 10)),
        "lane_width_m": round(float(u(2.4, 3.5)), 3),
        "line_length_m": length,
        "post_spacing_m": round(float(u(4, 9)), 2),
        "vine_spacing_m": round(float(u(0.8, 2.2)), 2),
        "trellis_height_m": round(float(u(0.7, 1.4)), 2),
        "headland_m": round(float(u(5, 14)), 1),
        "slope_along_deg": round(float(u(-6, 6)), 2),
        "slope_across_deg": round(float(np.clip(u(-10.5, 10.5), -10, 10)), 2),  # the spec's limit, reached
        "roughness_m": round(float(u(0, 0.06)), 3),
        "ruts_depth_m": 0.0 if rng.random() < 0.4 else round(float(u(0.01, 0.12)), 3),
        "ditches": ditches,
        "vine_age": "young" if rng.random() < 0.35 else "mature",
        "canopy": str(rng.choice(["winter", "budbreak", "leafy"])),
        "canopy_density": round(float(u(0.1, 1.0)), 2),
        "dead_vine_rate": round(float(u(0, 0.05) if rng.random() < 0.6 else u(0.05, 0.25)), 3),
        "weed_density_per_m2": round(float(u(0, 2.5)), 2),
        "grass_height_m": 0.0 if rng.random() < 0.2 else round(float(u(0.02, 0.5)), 3),
        "soil": str(rng.choice(["loam", "sand", "clay"])),
        "ground_texture": bool(rng.random() < 0.5),
        "colors": {k: _jitter(getattr(base, k), rng) for k in ("soil", "grass", "wood", "post", "leaf", "sky")},
        "sun": {"azimuth_deg": round(float(u(0, 360)) % 359.99, 1), "elevation_deg": round(float(u(8, 75)), 1),
                "strength": round(float(u(0.5, 1.3)), 2)},
        **_appearance(np.random.default_rng([seed, 0x4C4F4F4B])),  # "LOOK": drawn apart, so the shapes above stay
    }


def _appearance(rng: np.random.Generator) -> dict:
    """The renderer's look, the camera's and the depth's effects of one random vineyard."""
    u = rng.uniform
    return {
        "look": {"textures": bool(rng.random() < 0.6), "shadows": bool(rng.random() < 0.25),
                 "background": bool(rng.random() < 0.85),
                 "objects": 0 if rng.random() < 0.3 else int(rng.integers(2, 17)),
                 "fog_m": 0.0 if rng.random() < 0.5 else round(float(u(60, 300)), 1)},
        "camera_effects": {"exposure_ev": round(float(u(-0.8, 0.8)), 2),
                           "auto_exposure_s": 0.0 if rng.random() < 0.3 else round(float(u(0.5, 4)), 2),
                           "white_balance": (round(float(u(0.85, 1.15)), 3), 1.0, round(float(u(0.85, 1.15)), 3)),
                           "noise_std": round(float(u(0, 6)), 2),
                           "motion_blur_ms": 0.0 if rng.random() < 0.4 else round(float(u(2, 20)), 1),
                           "vignetting": round(float(u(0, 0.45)), 2),
                           "jpeg_quality": 0 if rng.random() < 0.5 else int(rng.integers(35, 96))},
        "depth_effects": {"edge_holes_px": int(rng.integers(0, 4)),
                          "sun_dropout": 0.0 if rng.random() < 0.4 else round(float(u(0.1, 0.6)), 2),
                          "flying_pixels": round(float(u(0, 0.3)), 2), "noise_k": round(float(u(0.001, 0.006)), 4)},
    }


# A sward over the whole floor, lanes, strips and headlands alike (mown grass, a cover crop):
# many real vineyards are grassed between their rows, where every random vineyard's floor is
# soil with weeds. Not drawn by ``random_fields`` (the vineyards drawn before stay as they were):
# the collectors give it to a share of their vineyards (``--sward SHARE``).
SWARD_GREEN = (0.24, 0.40, 0.12)
SWARD_STREAM = 0x53574152  # "SWAR": the sward's draws, apart from the vineyard's own


def has_sward(seed: int, share: float) -> bool:
    """Does vineyard ``seed`` get a sward when ``share`` of the vineyards do (the same draw each time)?"""
    return share > 0 and float(np.random.default_rng([seed, SWARD_STREAM]).random()) < share


# another robot's front camera (the collectors' ``--mounts SHARE``): a vineyard's views taken from a
# camera at another height and pitch, drawn per seed. Robots in vineyards carry their cameras from
# knee to head height, level or tilted well down; ours is at 1.0 m, 12 deg down.
MOUNT_HEIGHT_M = (0.5, 1.8)
MOUNT_PITCH_DEG = (-2.0, 25.0)
MOUNT_STREAM = 0x4D4F554E  # "MOUN": the mount's draws, apart from the vineyard's own


def has_other_mount(seed: int, share: float) -> bool:
    """Does vineyard ``seed`` get another front camera mount when ``share`` of the vineyards do?"""
    return share > 0 and float(np.random.default_rng([seed, MOUNT_STREAM]).random()) < share


def with_other_mount(robot, seed: int):
    """``robot`` (a RobotDescription) with its front camera at a height and pitch drawn for ``seed``
    (``MOUNT_HEIGHT_M``, ``MOUNT_PITCH_DEG``); the other cameras as they were."""
    rng = np.random.default_rng([seed, MOUNT_STREAM, 1])
    front = robot.cameras["front"].model_copy(update={"z_m": round(float(rng.uniform(*MOUNT_HEIGHT_M)), 3),
                                                      "pitch_deg": round(float(rng.uniform(*MOUNT_PITCH_DEG)), 2)})
    return robot.model_copy(update={"cameras": {**robot.cameras, "front": front}})


def with_sward(spec):
    """``spec`` with its floor a sward: the soil's colour a green drawn around ``SWARD_GREEN`` per seed."""
    rng = np.random.default_rng([spec.seed, SWARD_STREAM, 1])
    return spec.model_copy(update={"colors": spec.colors.model_copy(update={"soil": _jitter(SWARD_GREEN, rng)})})


# What bounds the strip beside each outer vine line (``look.borders``: a wall, a raised bed, a barn,
# trees or a farm track, ``scenery.borders``). Not drawn by ``random_fields`` either; the collectors
# give it to a share of their vineyards (``--borders SHARE``), its draw apart from the sward's.
BORDERS_STREAM = 0x42524452  # "BRDR"


def has_borders(seed: int, share: float) -> bool:
    """Does vineyard ``seed`` get borders beside its outer lines when ``share`` of the vineyards do?"""
    return share > 0 and float(np.random.default_rng([seed, BORDERS_STREAM]).random()) < share


def with_borders(spec):
    """``spec`` with the strips beside its outer vine lines bounded (``look.borders``)."""
    return spec.model_copy(update={"look": spec.look.model_copy(update={"borders": True})})

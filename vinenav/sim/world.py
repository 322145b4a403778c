"""Vineyard spec -> MuJoCo world (MJCF), procedurally and deterministically from the seed.

The world frame is ENU around the datum. Static vineyard parts are visual only (no contacts:
collisions with posts and trunks are computed exactly from the plant list, see robot.py) and
merged into one mesh per material and 12 m chunk of each vine line. The robot is a mocap body
carrying the four cameras of the robot description.
"""

from __future__ import annotations

import math

import numpy as np

from schemas import Intrinsics
from vinenav.hardware.robot import RobotDescription
from vinenav.sim.field import GRID_M, Field
from vinenav.sim.mesh import MeshBuilder
from vinenav.sim.scenery import BORDER_SHAPES_STREAM, background, borders, objects

CHUNK_M = 12.0
SHADOW_MAP = 2048  # texels of the sun's shadow map (look.shadows)
SHADOW_M = 30.0  # ... covering this far around the robot
TILE_M = 12.0  # terrain tiles, square
COARSE_STRIDE = 4  # far tiles: every 4th sample (1 m)


def _rgb(c) -> str:
    return " ".join(f"{float(np.clip(v, 0, 1)):.3f}" for v in c)


def _jitter(rng, c, amount=0.08):
    return np.clip(np.asarray(c) * rng.uniform(1 - amount, 1 + amount, 3), 0, 1)


#: textured materials (``look.textures``): texels per metre over a part's surface, the share of
#: marked texels and how their colour differs from the base (bark furrows, lichen on posts,
#: light and dark leaves, dry grass)
TEXTURES = {"wood": (12.0, 0.45, (0.55, 0.5, 0.45)), "post": (6.0, 0.35, (0.7, 0.72, 0.6)),
            "leaf": (3.0, 0.5, (1.35, 1.3, 0.8)), "weed": (4.0, 0.4, (1.4, 1.25, 0.7))}


def _texture(kind: str, c, rng) -> list[str]:
    per_m, share, mark = TEXTURES[kind]
    second = np.clip(np.asarray(c) * rng.uniform(0.75, 0.95), 0, 1)
    markc = np.clip(np.asarray(c) * np.asarray(mark) * rng.uniform(0.85, 1.15, 3), 0, 1)
    return [f'<texture name="{kind}" type="2d" builtin="gradient" width="32" height="32" rgb1="{_rgb(c)}" '
            f'rgb2="{_rgb(second)}" mark="random" random="{share * rng.uniform(0.8, 1.2):.3f}" markrgb="{_rgb(markc)}"/>',
            f'<material name="{kind}" texture="{kind}" texrepeat="{per_m / 32 * 32:.2f} {per_m:.2f}" '
            f'specular="0.05" shininess="0.1"/>']


def camera_xyaxes(mount) -> str:
    """MuJoCo camera axes (x right, y up; it looks along -z) in base_link."""
    R = mount.rotation()  # columns: right, down, forward (optical frame)
    right, down = R[:, 0], R[:, 1]
    up = -down
    return " ".join(f"{v:.6f}" for v in (*right, *up))


def sim_intrinsics(robot: RobotDescription, width: int, height: int) -> Intrinsics:
    """What the simulated cameras really are: the robot's vertical focal length (scaled to the
    resolution), square pixels, principal point at the image centre (pixel centres at integers).
    MuJoCo renders exactly this pinhole (tests/test_sim.py projects a marker to check)."""
    fy = robot.intrinsics.fy * height / robot.intrinsics.height
    return Intrinsics(width=width, height=height, fx=fy, fy=fy, cx=(width - 1) / 2, cy=(height - 1) / 2)


def _terrain(field: Field, rng, soil, grass, assets: list[str], geoms: list[str]) -> None:
    """The terrain as height-field tiles (two levels of detail, culled per camera) and the soil."""
    spec = field.spec
    # ---------------------------------------------------------------- terrain, in tiles (culled per camera)
    t = field.terrain
    qz = " ".join(f"{q:.6f}" for q in (math.cos(field.yaw / 2), 0, 0, math.sin(field.yaw / 2)))
    step = int(TILE_M / GRID_M)
    for ti, i0 in enumerate(range(0, t.nx - 1, step)):
        i1 = min(i0 + step, t.nx - 1)
        for tj, j0 in enumerate(range(0, t.ny - 1, step)):
            j1 = min(j0 + step, t.ny - 1)
            # two levels of detail: the renderer shows the fine one near the camera
            for lod, stride in (("fine", 1), ("coarse", COARSE_STRIDE)):
                cols = list(range(i0, i1, stride)) + [i1]
                rows = list(range(j0, j1, stride)) + [j1]
                z = t.z[np.ix_(rows, cols)]
                zmin, zmax = float(z.min()), float(z.max())
                span = max(zmax - zmin, 1e-3)
                rx, ry = (i1 - i0) * GRID_M / 2, (j1 - j0) * GRID_M / 2
                cx, cy = t.x0 + i0 * GRID_M + rx, t.y0 + j0 * GRID_M + ry
                ce, cn = field.to_enu(cx, cy)
                name = f"terrain_{lod}_{ti}_{tj}"
                elev = " ".join(f"{v:.4f}" for v in np.flipud((z - zmin) / span).ravel())  # MuJoCo rows run +y to -y
                assets.append(f'<hfield name="{name}" nrow="{len(rows)}" ncol="{len(cols)}" size="{rx:.3f} {ry:.3f} {span:.4f} 0.3" '
                              f'elevation="{elev}"/>')
                geoms.append(f'<geom name="{name}" type="hfield" hfield="{name}" material="soil" '
                             f'pos="{float(ce):.3f} {float(cn):.3f} {zmin:.4f}" quat="{qz}" contype="0" conaffinity="0" '
                             f'group="{0 if lod == "fine" else 2}"/>')
    speck = {"loam": 0.3, "sand": 0.15, "clay": 0.25}[spec.soil] * (0.5 + rng.random())
    if spec.ground_texture:
        # soil with grass specks, random per seed; 64x64 texels repeated every 3 m. It costs
        # llvmpipe about a fifth of a frame, hence off by default
        assets.append(f'<texture name="soil" type="2d" builtin="flat" width="64" height="64" rgb1="{_rgb(soil)}" '
                      f'rgb2="{_rgb(soil)}" mark="random" random="{min(speck, 0.6):.3f}" markrgb="{_rgb(_jitter(rng, grass, 0.2))}"/>')
        assets.append(f'<material name="soil" texture="soil" texrepeat="{TILE_M / 3:.1f} {TILE_M / 3:.1f}" '
                      f'specular="0.02" shininess="0.02"/>')
    else:
        # untextured: the ground's look comes from the shaded relief (ruts, bumps, ditches),
        # weeds, light and colours per seed
        assets.append(f'<material name="soil" rgba="{_rgb(soil)} 1" specular="0.02" shininess="0.02"/>')



def _vine(p, field: Field, part, enu, prng) -> None:
    """One vine: trunk (and its far version), cordon arms, and canes (winter) or canopy."""
    spec, t = field.spec, field.terrain
    mature = spec.vine_age == "mature"
    trunk_r = 0.045 if mature else 0.015
    th = spec.trellis_height_m
    if not p.alive:
        return
    z = float(t.height(p.x, p.y))
    top = (p.x + math.sin(p.lean_rad) * th, p.y + math.cos(p.lean_rad) * 0.02)
    wood_mesh = part(p.line, p.x, "wood")
    wood_mesh.rod(enu(p.x, p.y, z), enu(top[0], top[1], z + th), trunk_r * p.scale, sides=5)
    # far level of detail: a 3-sided trunk and one block of canopy per vine
    part(p.line, p.x, "wood_coarse").rod(enu(p.x, p.y, z), enu(top[0], top[1], z + th), trunk_r * p.scale * 1.2, sides=3)
    # cordon arms along the wire
    arm = spec.vine_spacing_m * 0.45
    for sgn in (-1, 1):
        wood_mesh.rod(enu(top[0], top[1], z + th), enu(top[0] + sgn * arm, top[1], z + th + 0.02),
                      trunk_r * 0.6, sides=4)
    if spec.canopy == "winter":
        # bare canes standing up from the cordon
        n_canes = int(2 + 6 * spec.canopy_density * p.scale) if mature else 2
        for _ in range(n_canes):
            cx_ = top[0] + prng.uniform(-arm, arm)
            h = prng.uniform(0.3, 0.8) * p.scale
            wood_mesh.rod(enu(cx_, top[1], z + th), enu(cx_ + prng.normal(0, 0.08), top[1] + prng.normal(0, 0.08),
                                                         z + th + h), 0.008, sides=3)
    else:
        leafy = spec.canopy == "leafy"
        n = int((2 + (5 if leafy else 2) * spec.canopy_density) * (1.0 if mature else 0.5) * p.scale)
        leaves = part(p.line, p.x, "leaf")
        hz = (0.45 if leafy else 0.22) * p.scale * (1.0 if mature else 0.6)
        part(p.line, p.x, "leaf_coarse").box(enu(top[0], top[1], z + th + hz * 0.8),
                                             (spec.vine_spacing_m * 0.5, 0.3 * (1.0 if mature else 0.6), hz), field.yaw)
        # a trained (vertically shoot-positioned) vine: a wall of foliage above the cordon,
        # ragged with a few clusters sticking out
        thick = (0.34 if leafy else 0.18) * (1.0 if mature else 0.6) * spec.canopy_density ** 0.5
        if thick > 0.03:
            wall_h = hz * 2 * prng.uniform(0.85, 1.1)
            leaves.box(enu(top[0] + prng.normal(0, 0.05), top[1] + prng.normal(0, 0.04), z + th + 0.05 + wall_h / 2),
                       (spec.vine_spacing_m * prng.uniform(0.42, 0.52), thick / 2, wall_h / 2),
                       field.yaw + prng.normal(0, 0.04))
        for _ in range(max(n // 2, 1)):
            lx = top[0] + prng.uniform(-arm, arm)
            lz = z + th + prng.uniform(-0.05, 0.75 if leafy else 0.35) * p.scale
            r = (0.28 if leafy else 0.14) * prng.uniform(0.6, 1.2) * (1.0 if mature else 0.6)
            leaves.blob(enu(lx, top[1] + prng.normal(0, 0.16), lz), (r, r * 0.8, r * 0.7), prng)


def _vine_chunks(field: Field) -> dict[tuple[int, int, str], MeshBuilder]:
    """Posts, wires, vines and weeds, merged into one mesh per line, chunk and kind of part."""
    spec = field.spec
    t = field.terrain

    def enu(x, y, z):
        e, n = field.to_enu(x, y)
        return float(e), float(n), float(z)

    th = spec.trellis_height_m
    chunks: dict[tuple[int, int, str], MeshBuilder] = {}

    def part(line: int, x: float, kind: str) -> MeshBuilder:
        key = (line, int(x // CHUNK_M), kind)
        return chunks.setdefault(key, MeshBuilder())

    for (x, y, line) in field.posts:
        z = float(t.height(x, y))
        end = x < 0.1 or x > spec.line_length_m - 0.1
        half = 0.06 if end else 0.04
        part(line, x, "post").box(enu(x, y, z + (th + 0.35) / 2), (half, half, (th + 0.35) / 2), field.yaw)
    for line, y in enumerate(field.line_y):
        # cordon wire and a top wire along each line, per chunk
        for x0 in np.arange(0, spec.line_length_m, CHUNK_M):
            x1 = min(x0 + CHUNK_M, spec.line_length_m)
            z0, z1 = float(t.height(x0, y)), float(t.height(x1, y))
            part(line, x0, "wire").rod(enu(x0, y, z0 + th), enu(x1, y, z1 + th), 0.004, sides=3)
            part(line, x0, "wire").rod(enu(x0, y, z0 + th + 0.35), enu(x1, y, z1 + th + 0.35), 0.003, sides=3)
    prng = np.random.default_rng(spec.seed + 5000)
    for p in field.plants:
        _vine(p, field, part, enu, prng)
    # weeds and grass tufts: under the vine lines and, sparser, in the lanes
    wrng = np.random.default_rng(spec.seed + 6000)
    area = spec.line_length_m * (field.line_y[-1] + 1.0)
    for _ in range(int(spec.weed_density_per_m2 * area)):
        line = int(wrng.integers(0, spec.vine_lines))
        x = float(wrng.uniform(0, spec.line_length_m))
        y = float(field.line_y[line] + wrng.normal(0, 0.35 if wrng.random() < 0.7 else spec.lane_width_m / 3))
        h = spec.grass_height_m * wrng.uniform(0.5, 1.6)
        if h < 0.01:
            continue
        z = float(t.height(x, y))
        part(line, x, "weed").blob(enu(x, y, z + h * 0.4), (h * 0.9, h * 0.9, h * 0.6), wrng)

    return chunks


def _meshes(field: Field, chunks: dict, rng, colours: tuple, assets: list[str], geoms: list[str]) -> None:
    """The parts' materials (textured where the look says so), their meshes, and the scenery."""
    spec = field.spec
    post, wood, leaf, grass = colours
    materials = {
        "post": (post, 0.05), "wire": ((0.55, 0.55, 0.55), 0.3), "wood": (wood, 0.05),
        "leaf": (leaf, 0.1), "weed": (_jitter(rng, grass, 0.15), 0.05),
    }
    look = spec.look
    trng = np.random.default_rng(spec.seed + 9000)
    for kind, (c, spec_) in materials.items():
        if look.textures and kind in TEXTURES:
            assets += _texture(kind, c, trng)
        else:
            assets.append(f'<material name="{kind}" rgba="{_rgb(c)} 1" specular="{spec_}" shininess="0.1"/>')
    lod_kinds = {"leaf", "wood", "weed"}  # these have a far version (weeds: none, they vanish)
    for (line, ci, kind), mb in sorted(chunks.items()):
        if mb.empty:
            continue
        base, _, coarse = kind.partition("_")
        lod = "_coarse" if coarse else ("_fine" if base in lod_kinds else "")
        name = f"{base}{lod}_{line}_{ci}"
        assets.append(mb.mjcf(name, texcoord=look.textures and base in TEXTURES))
        geoms.append(f'<geom name="{name}" type="mesh" mesh="{name}" material="{base}" contype="0" conaffinity="0" group="1"/>')
    # what surrounds the vineyard and what stands in it (scenery.py)
    extra = {}
    if look.background:
        extra.update(background(field, grass, np.random.default_rng(spec.seed + 9100)))
    if look.objects:
        extra.update(objects(field, look.objects, np.random.default_rng(spec.seed + 9200)))
    if look.borders:
        extra.update(borders(field, leaf, np.random.default_rng([spec.seed, BORDER_SHAPES_STREAM])))
    for name, (c, mb) in sorted(extra.items()):
        if mb.empty:
            continue
        assets.append(f'<material name="{name}" rgba="{_rgb(c)} 1" specular="0.05" shininess="0.1"/>')
        assets.append(mb.mjcf(name))
        geoms.append(f'<geom name="{name}" type="mesh" mesh="{name}" material="{name}" contype="0" conaffinity="0" group="1"/>')



def _sun(spec, shadows: bool) -> tuple[str, float, np.ndarray]:
    """(the sun's light element, its strength, the direction to it in ENU): the spec's, varied per seed."""
    look = spec.look
    # ---------------------------------------------------------------- light and sky
    # the spec's sun, varied per seed (a model must not learn one light)
    lrng = np.random.default_rng(spec.seed + 8000)
    az = math.radians(spec.sun.azimuth_deg + lrng.uniform(-15, 15))
    el = math.radians(float(np.clip(spec.sun.elevation_deg + lrng.uniform(-5, 5), 5, 90)))
    to_sun = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])  # ENU
    s = spec.sun.strength * lrng.uniform(0.9, 1.1)

    # the sun; with shadows it rides with the robot (its direction fixed in the world: mode
    # "track") so that the shadow map covers the ground around the cameras wherever they are
    track = ' mode="track" pos="0 0 30"' if look.shadows else ""
    sun = (f'<light name="sun" directional="true" castshadow="{"true" if look.shadows else "false"}" '
           f'dir="{-to_sun[0]:.4f} {-to_sun[1]:.4f} {-to_sun[2]:.4f}" diffuse="{0.75 * s:.3f} {0.72 * s:.3f} {0.66 * s:.3f}" '
           f'specular="0.1 0.1 0.1"{track}/>')

    return sun, s, to_sun


def _robot_xml(robot: RobotDescription, width: int, height: int, sun: str, shadows: bool) -> str:
    """The robot: a mocap body with its cameras (and with shadows, the sun riding along)."""
    # ---------------------------------------------------------------- robot
    L, W = robot.length_m, robot.width_m
    intr = sim_intrinsics(robot, width, height)
    fovy = math.degrees(2 * math.atan((height / 2) / intr.fy))
    cams = [f'<camera name="{name}" pos="{m.x_m} {m.y_m} {m.z_m}" xyaxes="{camera_xyaxes(m)}" fovy="{fovy:.6f}"/>'
            for name, m in robot.cameras.items()]
    wr = robot.wheel_radius_m
    robot_xml = f"""
    <body name="robot" mocap="true" pos="0 0 0">
      <geom name="chassis" type="box" size="{L / 2:.3f} {W / 2 - 0.08:.3f} 0.12" pos="0 0 {wr + 0.08:.3f}" rgba="0.85 0.7 0.1 1" contype="0" conaffinity="0" group="3"/>
      <geom name="mast" type="cylinder" size="0.03 0.45" pos="0 0 0.55" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0" group="3"/>
      {"".join(f'<geom type="cylinder" size="{wr} 0.06" pos="{sx * robot.wheelbase_m / 2:.3f} {sy * robot.track_m / 2:.3f} {wr}" euler="90 0 0" rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0" group="3"/>' for sx in (-1, 1) for sy in (-1, 1))}
      {"".join(cams)}
      {sun if shadows else ""}
    </body>"""

    return robot_xml


def build_mjcf(field: Field, robot: RobotDescription, width: int = 640, height: int = 480) -> str:
    spec = field.spec
    rng = np.random.default_rng(spec.seed + 4000)
    col = spec.colors
    soil, grass, wood, post, leaf = (_jitter(rng, c) for c in (col.soil, col.grass, col.wood, col.post, col.leaf))


    assets: list[str] = []
    geoms: list[str] = []
    _terrain(field, rng, soil, grass, assets, geoms)
    chunks = _vine_chunks(field)
    _meshes(field, chunks, rng, (post, wood, leaf, grass), assets, geoms)
    look = spec.look
    sun, s, _ = _sun(spec, look.shadows)
    sky = _jitter(rng, col.sky, 0.05)
    robot_xml = _robot_xml(robot, width, height, sun, look.shadows)

    extent = max(field.extent[1] - field.extent[0], field.extent[3] - field.extent[2])
    fog = ""
    if look.shadows:  # the shadow map covers SHADOW_M around the sun's light, which rides with the robot
        fog += f' shadowclip="{SHADOW_M / extent:.4f}" shadowscale="1"'
    if look.fog_m > 0:  # fog from a tenth of its distance, full at it (the renderer turns it on)
        fog += f' fogstart="{0.1 * look.fog_m / extent:.4f}" fogend="{look.fog_m / extent:.4f}"'
    return f"""<mujoco model="vineyard_{spec.name}_{spec.seed}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 -9.81"/>
  <statistic extent="{extent:.1f}" center="0 0 0"/>
  <visual>
    <quality shadowsize="{SHADOW_MAP if look.shadows else 0}" offsamples="0" numslices="6" numstacks="3" numquads="1"/>
    <global offwidth="{max(width, 640)}" offheight="{max(height, 480)}" fovy="42"/>
    <map znear="{0.08 / extent:.6f}" zfar="{60.0 / extent:.4f}" haze="0.2"{fog}/>
    <headlight ambient="{0.35 * s:.3f} {0.35 * s:.3f} {0.35 * s:.3f}" diffuse="0.1 0.1 0.1" specular="0 0 0"/>
    <rgba haze="{_rgb(sky)} 1" fog="{_rgb(sky)} 1"/>
  </visual>
  {'<custom><numeric name="fog" data="1"/></custom>' if look.fog_m > 0 else ""}
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="{_rgb(sky)}" rgb2="{_rgb(sky * 0.8)}" width="16" height="16"/>
    {chr(10).join("    " + a for a in assets)}
  </asset>
  <worldbody>
    {"" if look.shadows else sun}
    {chr(10).join("    " + g for g in geoms)}
    {robot_xml}
  </worldbody>
</mujoco>
"""

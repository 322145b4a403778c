"""What surrounds a vineyard and what stands in it (``look.background``, ``look.objects``):

- beyond the headlands, on each of the four sides, one of: a treeline, farm buildings, hills, a
  neighbouring block of vines (its lines parallel or across ours), or open ground; the ground
  itself carries on past the headlands on the field's slope;
- people (standing, a picker's pose beside a vine line), tractors with trailers, harvest bins
  and crates, in the headlands (away from where the robot turns) and beside the vine lines
  (never on a lane's centre);
- what bounds the strip beside each outer vine line (``look.borders``): a wall, a raised bed, a
  barn, a row of trees or a farm track, a few metres out, as many real blocks have, so that the
  strip beside the outer line is a corridor with vines on one side only.

Visual only, like the rest of the vineyard (no contacts); one merged mesh per colour, so it
costs a few draw calls. Deterministic from the spec's seed.
"""

from __future__ import annotations

import math

import numpy as np

from vinenav.sim.field import Field
from vinenav.sim.mesh import MeshBuilder

Parts = dict[str, tuple[tuple[float, float, float], MeshBuilder]]

CLOTHES = [(0.85, 0.35, 0.08), (0.15, 0.25, 0.6), (0.9, 0.9, 0.85), (0.75, 0.1, 0.1), (0.2, 0.2, 0.22),
           (0.95, 0.8, 0.1), (0.3, 0.45, 0.25)]
VEHICLES = [(0.7, 0.12, 0.08), (0.15, 0.45, 0.15), (0.15, 0.3, 0.65), (0.85, 0.55, 0.1)]
BINS = [(0.85, 0.2, 0.1), (0.1, 0.35, 0.75), (0.3, 0.3, 0.3), (0.9, 0.75, 0.15), (0.25, 0.55, 0.3)]


class _Scene:
    def __init__(self, field: Field):
        self.f = field
        self.parts: Parts = {}

    def mesh(self, name: str, colour) -> MeshBuilder:
        c = tuple(float(np.clip(v, 0, 1)) for v in colour)
        return self.parts.setdefault(name, (c, MeshBuilder()))[1]

    def ground_z(self, x: float, y: float) -> float:
        """Height of the field's plane (slopes only) at field-frame (x, y), inside or outside it."""
        s = self.f.spec
        return x * math.tan(math.radians(s.slope_along_deg)) + y * math.tan(math.radians(s.slope_across_deg))

    def z(self, x: float, y: float) -> float:
        x0, x1, y0, y1 = self.f.extent
        if x0 < x < x1 and y0 < y < y1:
            return float(self.f.terrain.height(x, y))
        return self.ground_z(x, y) - 0.05

    def enu(self, x: float, y: float, z: float):
        e, n = self.f.to_enu(x, y)
        return float(e), float(n), float(z)


def background(field: Field, grass, rng: np.random.Generator) -> Parts:
    sc = _Scene(field)
    x0, x1, y0, y1 = field.extent
    R = 70.0  # the ground runs on this far past the headlands (beyond the renderer's 60 m far plane)
    g = sc.mesh("bg_ground", np.asarray(grass) * rng.uniform(0.75, 1.1, 3))
    corners_in = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    corners_out = [(x0 - R, y0 - R), (x1 + R, y0 - R), (x1 + R, y1 + R), (x0 - R, y1 + R)]
    for k in range(4):
        a, b = corners_in[k], corners_in[(k + 1) % 4]
        c, d = corners_out[(k + 1) % 4], corners_out[k]
        g.quad(*(sc.enu(x, y, sc.ground_z(x, y) - 0.05) for x, y in (a, b, c, d)))
    # the four sides: (start, end, outward normal) in the field frame
    sides = [((x0, y0), (x1, y0), (0.0, -1.0)), ((x1, y0), (x1, y1), (1.0, 0.0)),
             ((x1, y1), (x0, y1), (0.0, 1.0)), ((x0, y1), (x0, y0), (-1.0, 0.0))]
    tree_c = np.array([0.16, 0.27, 0.12]) * rng.uniform(0.7, 1.3, 3)
    for (a, b, nrm) in sides:
        kind = rng.choice(["trees", "buildings", "hills", "vines", "open"], p=[0.35, 0.15, 0.2, 0.2, 0.1])
        a, b, nrm = np.asarray(a), np.asarray(b), np.asarray(nrm)
        along = (b - a) / np.linalg.norm(b - a)
        length = float(np.linalg.norm(b - a))
        if kind == "trees":
            off = rng.uniform(4, 25)
            t = sc.mesh("bg_trees", tree_c * rng.uniform(0.85, 1.15, 3))
            trunks = sc.mesh("bg_trunks", (0.25, 0.2, 0.15))
            s_ = -15.0
            while s_ < length + 15:
                p = a + along * s_ + nrm * (off + rng.uniform(0, 6))
                h = rng.uniform(5, 14)
                zb = sc.z(*p)
                trunks.rod(sc.enu(*p, zb), sc.enu(*p, zb + h * 0.4), 0.25, sides=4)
                r = rng.uniform(2.5, 5.0)
                t.blob(sc.enu(*p, zb + h - r * 0.9), (r, r, r * 1.1), rng)
                s_ += rng.uniform(3, 7)
        elif kind == "buildings":
            for _ in range(int(rng.integers(1, 4))):
                p = a + along * rng.uniform(0, length) + nrm * rng.uniform(8, 35)
                w_, d_, h = rng.uniform(5, 20), rng.uniform(5, 14), rng.uniform(3, 9)
                yaw = field.yaw + math.atan2(along[1], along[0]) + rng.normal(0, 0.1)
                zb = sc.z(*p)
                wall = sc.mesh(f"bg_walls_{int(rng.integers(3))}", rng.choice([(0.75, 0.72, 0.66), (0.6, 0.35, 0.25),
                                                                             (0.55, 0.57, 0.6)]))
                wall.box(sc.enu(*p, zb + h / 2), (w_ / 2, d_ / 2, h / 2), yaw)
                roof = sc.mesh("bg_roofs", (0.35, 0.2, 0.15) if rng.random() < 0.5 else (0.4, 0.42, 0.45))
                roof.box(sc.enu(*p, zb + h + 0.3), (w_ / 2 + 0.4, d_ / 2 + 0.4, 0.3), yaw)
        elif kind == "hills":
            hill = sc.mesh("bg_hills", np.asarray(grass) * rng.uniform(0.5, 0.9, 3))
            for _ in range(int(rng.integers(2, 5))):
                p = a + along * rng.uniform(-20, length + 20) + nrm * rng.uniform(30, 55)
                r = rng.uniform(15, 40)
                hill.blob(sc.enu(*p, sc.z(*p) - r * 0.5), (r, r, rng.uniform(6, 18)), rng)
        elif kind == "vines":
            leaf = sc.mesh("bg_block", np.array([0.22, 0.40, 0.12]) * rng.uniform(0.7, 1.3, 3))
            post = sc.mesh("bg_posts", (0.5, 0.46, 0.4))
            off = rng.uniform(4, 10)
            across = rng.random() < 0.5  # the neighbour's lines run across ours, or along them
            spacing = rng.uniform(2.4, 3.4)
            hgt = rng.uniform(1.2, 2.0)
            if across:  # lines that end at this side: short lines going outward
                s_ = 0.0
                while s_ < length:
                    p0 = a + along * s_ + nrm * off
                    p1 = p0 + nrm * 40
                    mid = (p0 + p1) / 2
                    yaw = field.yaw + math.atan2(nrm[1], nrm[0])
                    leaf.box(sc.enu(*mid, sc.z(*mid) + hgt / 2 + 0.5), (20, 0.25, hgt / 2), yaw)
                    post.rod(sc.enu(*p0, sc.z(*p0)), sc.enu(*p0, sc.z(*p0) + hgt + 0.5), 0.05, sides=4)
                    s_ += spacing
            else:
                for k in range(int(rng.integers(3, 8))):
                    p0 = a + nrm * (off + k * spacing)
                    mid = p0 + along * length / 2
                    yaw = field.yaw + math.atan2(along[1], along[0])
                    leaf.box(sc.enu(*mid, sc.z(*mid) + hgt / 2 + 0.5), (length / 2, 0.25, hgt / 2), yaw)
    return sc.parts


def _person(sc: _Scene, x: float, y: float, yaw: float, rng: np.random.Generator) -> None:
    """A person at field-frame (x, y) facing ``yaw`` (field frame)."""
    z = sc.z(x, y)
    h = rng.uniform(1.55, 1.9)
    bend = rng.random() < 0.4  # picking or pruning, bent over
    shirt = sc.mesh(f"obj_shirt_{int(rng.integers(len(CLOTHES)))}", CLOTHES[int(rng.integers(len(CLOTHES)))])
    trousers = sc.mesh("obj_trousers", (0.18, 0.2, 0.3) if rng.random() < 0.6 else (0.35, 0.3, 0.2))
    skin = sc.mesh("obj_skin", np.array([0.75, 0.55, 0.42]) * rng.uniform(0.6, 1.1))
    c, s = math.cos(yaw), math.sin(yaw)
    hip = 0.5 * h
    for side in (-0.1, 0.1):
        fx, fy = x - s * side, y + c * side
        trousers.rod(sc.enu(fx, fy, z), sc.enu(fx, fy, z + hip), 0.07, sides=4)
    lean = 0.35 * h if bend else 0.0
    sx, sy = x + c * lean, y + s * lean
    top = z + (0.62 * h if bend else 0.83 * h)
    shirt.rod(sc.enu(x, y, z + hip), sc.enu(sx, sy, top), 0.17, sides=5)
    for side in (-0.22, 0.22):
        ax, ay = sx - s * side, sy + c * side
        shirt.rod(sc.enu(ax, ay, top - 0.05), sc.enu(ax + c * 0.25, ay + s * 0.25, top - 0.5), 0.05, sides=4)
    skin.blob(sc.enu(sx + c * 0.08, sy + s * 0.08, top + 0.13), (0.1, 0.1, 0.12))


def _tractor(sc: _Scene, x: float, y: float, yaw: float, rng: np.random.Generator) -> None:
    z = sc.z(x, y)
    body = sc.mesh(f"obj_vehicle_{int(rng.integers(len(VEHICLES)))}", VEHICLES[int(rng.integers(len(VEHICLES)))])
    tyre = sc.mesh("obj_tyres", (0.06, 0.06, 0.06))
    glass = sc.mesh("obj_cab", (0.25, 0.3, 0.32))
    c, s = math.cos(yaw), math.sin(yaw)
    body.box(sc.enu(x, y, z + 1.0), (1.4, 0.55, 0.45), sc.f.yaw + yaw)
    glass.box(sc.enu(x - c * 0.6, y - s * 0.6, z + 2.0), (0.6, 0.6, 0.6), sc.f.yaw + yaw)
    for ox, r in ((0.9, 0.45), (-0.8, 0.8)):
        for side in (-0.75, 0.75):
            px, py = x + c * ox - s * side, y + s * ox + c * side
            tyre.rod(sc.enu(px - s * 0.15, py + c * 0.15, z + r), sc.enu(px + s * 0.15, py - c * 0.15, z + r), r, sides=8)
    if rng.random() < 0.6:  # a trailer of bins behind it
        tx, ty = x - c * 4.0, y - s * 4.0
        bed = sc.mesh("obj_trailer", (0.4, 0.38, 0.35))
        bed.box(sc.enu(tx, ty, sc.z(tx, ty) + 0.8), (1.8, 0.9, 0.12), sc.f.yaw + yaw)
        for k in (-1, 1):
            _bin(sc, tx + c * 0.8 * k, ty + s * 0.8 * k, yaw, rng, z0=sc.z(tx, ty) + 0.92)


def _bin(sc: _Scene, x: float, y: float, yaw: float, rng: np.random.Generator, z0: float | None = None,
         crates: bool = False) -> None:
    z = sc.z(x, y) if z0 is None else z0
    big = not crates and rng.random() < 0.6  # a harvest bin, or a stack of picking crates
    b = sc.mesh(f"obj_bin_{int(rng.integers(len(BINS)))}", BINS[int(rng.integers(len(BINS)))])
    if big:
        b.box(sc.enu(x, y, z + 0.38), (0.6, 0.5, 0.38), sc.f.yaw + yaw)
    else:
        for k in range(int(rng.integers(1, 5))):
            b.box(sc.enu(x, y, z + 0.15 + 0.3 * k), (0.3, 0.2, 0.14), sc.f.yaw + yaw + rng.normal(0, 0.1))


def objects(field: Field, count: int, rng: np.random.Generator) -> Parts:
    """``count`` people, vehicles and bins: in the headlands, at least 60 % of the headland out
    from the line ends (the robot turns nearer), or beside a vine line (0.35-0.55 m from it, on
    the lane's edge, never on its centre)."""
    sc = _Scene(field)
    s = field.spec
    h = s.headland_m
    for _ in range(count):
        kind = rng.choice(["person", "tractor", "bin"], p=[0.45, 0.2, 0.35])
        in_lane = kind != "tractor" and rng.random() < 0.5
        if in_lane:
            line = int(rng.integers(0, s.vine_lines))
            side = rng.choice([-1.0, 1.0])
            if (line == 0 and side < 0) or (line == s.vine_lines - 1 and side > 0):
                side = -side
            x = float(rng.uniform(3, s.line_length_m - 3))
            # a picker facing the vines, or a stack of crates, on the lane's edge
            y = float(field.line_y[line] + side * (rng.uniform(0.45, 0.6) if kind == "person" else rng.uniform(0.35, 0.5)))
        else:
            end = rng.random() < 0.5
            depth = rng.uniform(0.8, 1.0 if kind == "tractor" else 0.95) * h if kind == "tractor" else rng.uniform(0.6, 0.95) * h
            x = float(-depth if end else s.line_length_m + depth)
            y = float(rng.uniform(-h * 0.8, field.line_y[-1] + h * 0.8))
        if kind == "tractor":  # along the headland
            yaw = math.pi / 2 + float(rng.normal(0, 0.2))
        elif in_lane:  # facing the vine line, or the crates square to it
            yaw = -side * math.pi / 2 + float(rng.normal(0, 0.15)) if kind == "person" else float(rng.normal(0, 0.1))
        else:
            yaw = float(rng.uniform(-math.pi, math.pi))  # the field frame's
        if kind == "bin":
            _bin(sc, x, y, yaw, rng, crates=in_lane)
        else:
            {"person": _person, "tractor": _tractor}[kind](sc, x, y, yaw, rng)
    return sc.parts


# ``look.borders``: what bounds the strip beside an outer vine line. Its near edge lies a lane width
# out (as far as the collectors put the robot down, ``negatives.BEYOND_LANES``) plus this much
BORDER_GAP_M = (0.6, 1.8)  # more than a shrub or a roof leans over its near edge
BORDER_SHAPES_STREAM = 0x424F5244  # "BORD": the borders' shapes drawn apart from the vineyard's own draws
BORDER_KINDS = ("wall", "bed", "barn", "trees", "track")
BORDER_P = (0.3, 0.2, 0.15, 0.15, 0.2)
MASONRY = [(0.62, 0.62, 0.6), (0.72, 0.66, 0.55), (0.6, 0.33, 0.25), (0.45, 0.45, 0.47), (0.8, 0.78, 0.72)]
TRACKS = [(0.55, 0.52, 0.47), (0.3, 0.3, 0.32), (0.5, 0.4, 0.3)]  # gravel, asphalt, dirt


def borders(field: Field, leaf, rng: np.random.Generator, share: float = 0.9) -> Parts:
    """Beside each outer vine line, in ``share`` of the sides, one of ``BORDER_KINDS`` along the
    whole line and a way into the headlands; built in pieces of a few metres, each on the ground
    beneath it."""
    sc = _Scene(field)
    s = field.spec
    for line, out in ((float(field.line_y[0]), -1.0), (float(field.line_y[-1]), 1.0)):
        if rng.random() >= share:
            continue
        kind = str(rng.choice(BORDER_KINDS, p=BORDER_P))
        near = min(s.lane_width_m, s.headland_m - 1.0) + rng.uniform(*BORDER_GAP_M)
        x_a, x_b = -rng.uniform(0, 0.8) * s.headland_m, s.line_length_m + rng.uniform(0, 0.8) * s.headland_m
        _BORDER[kind](sc, line + out * near, out, x_a, x_b, leaf, rng)
    return sc.parts


def _masonry(sc: _Scene, rng: np.random.Generator) -> MeshBuilder:
    return sc.mesh(f"sb_masonry_{int(rng.integers(99))}", np.asarray(MASONRY[int(rng.integers(len(MASONRY)))])
                   * rng.uniform(0.85, 1.1, 3))


def _pieces(x_a: float, x_b: float, step: float):
    x = x_a
    while x < x_b:
        yield x, min(x + step, x_b)
        x += step


def _wall(sc: _Scene, y: float, out: float, x_a: float, x_b: float, leaf, rng: np.random.Generator,
          width=(0.2, 0.5), height=(0.5, 1.5), plants: float = 0.4) -> None:
    """A wall (or, wider and lower, a raised bed), with shrubs on top in ``plants`` of them."""
    wall, w, h = _masonry(sc, rng), rng.uniform(*width), rng.uniform(*height)
    green = sc.mesh("sb_shrubs", np.asarray(leaf) * rng.uniform(0.8, 1.3, 3)) if rng.random() < plants else None
    for a, b in _pieces(x_a, x_b, 4.0):
        xm, ym = (a + b) / 2, y + out * w / 2
        z = sc.z(xm, ym)
        wall.box(sc.enu(xm, ym, z + h / 2), ((b - a) / 2, w / 2, h / 2), sc.f.yaw)
        if green is not None:
            for _ in range(int(rng.integers(1, 4))):
                r = rng.uniform(0.2, 0.45)
                green.blob(sc.enu(rng.uniform(a, b), ym + out * rng.uniform(0, w / 3), z + h + r * 0.6), (r, r, r * 0.8), rng)


def _bed(sc, y, out, x_a, x_b, leaf, rng) -> None:
    _wall(sc, y, out, x_a, x_b, leaf, rng, width=(1.0, 2.5), height=(0.35, 0.9), plants=0.8)


def _barn(sc: _Scene, y: float, out: float, x_a: float, x_b: float, leaf, rng: np.random.Generator) -> None:
    """Farm buildings end to end along the strip, with gaps between them."""
    x = x_a
    roof = sc.mesh("sb_roofs", (0.35, 0.2, 0.15) if rng.random() < 0.5 else (0.4, 0.42, 0.45))
    while x < x_b:
        length, depth, h = rng.uniform(8, 30), rng.uniform(5, 12), rng.uniform(2.5, 6.0)
        xm, ym = x + length / 2, y + out * depth / 2
        z = sc.z(xm, ym)
        _masonry(sc, rng).box(sc.enu(xm, ym, z + h / 2), (length / 2, depth / 2, h / 2), sc.f.yaw)
        roof.box(sc.enu(xm, ym, z + h + 0.2), (length / 2 + 0.3, depth / 2 + 0.3, 0.2), sc.f.yaw)
        x += length + rng.uniform(2, 15)


def _trees(sc: _Scene, y: float, out: float, x_a: float, x_b: float, leaf, rng: np.random.Generator) -> None:
    crowns = sc.mesh("sb_trees", np.array([0.16, 0.27, 0.12]) * rng.uniform(0.7, 1.3, 3))
    trunks = sc.mesh("sb_trunks", (0.25, 0.2, 0.15))
    x = x_a
    while x < x_b:
        h, r = rng.uniform(4, 10), rng.uniform(1.5, 3.5)
        yt = y + out * (1.25 * r + rng.uniform(0, 1.5))  # the crown (up to 1.2 r) short of the near edge
        z = sc.z(x, yt)
        trunks.rod(sc.enu(x, yt, z), sc.enu(x, yt, z + h - r), rng.uniform(0.12, 0.3), sides=5)
        crowns.blob(sc.enu(x, yt, z + h - r * 0.8), (r, r, r * 1.1), rng)
        x += rng.uniform(2.5, 7)


def _track(sc: _Scene, y: float, out: float, x_a: float, x_b: float, leaf, rng: np.random.Generator) -> None:
    """A farm track on the ground: gravel, asphalt or dirt, a few metres wide."""
    c = np.asarray(TRACKS[int(rng.integers(len(TRACKS)))]) * rng.uniform(0.85, 1.15, 3)
    m, w = sc.mesh("sb_track", c), rng.uniform(2.0, 5.0)
    for a, b in _pieces(x_a, x_b, 4.0):
        y0, y1 = y, y + out * w
        m.quad(*(sc.enu(x_, y_, sc.z(x_, y_) + 0.03) for x_, y_ in ((a, y0), (b, y0), (b, y1), (a, y1))))


_BORDER = {"wall": _wall, "bed": _bed, "barn": _barn, "trees": _trees, "track": _track}

"""Field maps: the surveyed lanes of a vineyard (GeoJSON, WGS84), in local ENU.

Each lane is a LineString from its start point to its end point with ``id`` and ``order``
properties. Features of another ``kind`` (``vine_line``, written by ``vinenav field``, or any a
GIS adds) are kept out of the lanes. The ENU datum is the collection's ``properties.datum`` ([lon, lat, height]) when
present, else the first point of the first lane.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vinenav.mapping.geo import EnuFrame


class FieldMapError(ValueError):
    pass


@dataclass(frozen=True)
class Lane:
    id: str
    order: int
    start: np.ndarray  # ENU (e, n)
    end: np.ndarray
    width_m: float | None = None

    @property
    def direction(self) -> np.ndarray:
        d = self.end - self.start
        return d / np.linalg.norm(d)

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.end - self.start))


@dataclass
class FieldMap:
    enu: EnuFrame
    lanes: list[Lane]

    def lane(self, lane_id: str) -> Lane:
        for ln in self.lanes:
            if ln.id == lane_id:
                return ln
        raise KeyError(f"no lane {lane_id!r} in the field map")

    def lane_index(self, lane_id: str) -> int:
        return [ln.id for ln in self.lanes].index(self.lane(lane_id).id)


def parse_field_map(doc: dict, where: str = "<field map>") -> FieldMap:
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise FieldMapError(f"{where}: not a GeoJSON FeatureCollection")
    feats = doc.get("features")
    if not isinstance(feats, list) or not feats:
        raise FieldMapError(f"{where}: no lanes (features)")
    raw = []
    for i, f in enumerate(feats):
        geom = (f or {}).get("geometry") or {}
        props = (f or {}).get("properties") or {}
        if props.get("kind", "lane") != "lane":
            continue
        coords = geom.get("coordinates")
        if geom.get("type") != "LineString" or not isinstance(coords, list) or len(coords) < 2:
            raise FieldMapError(f"{where}: feature {i}: geometry must be a LineString with a start and an end point")
        try:
            pts = [(float(c[0]), float(c[1]), float(c[2]) if len(c) > 2 else 0.0) for c in (coords[0], coords[-1])]
        except (TypeError, ValueError, IndexError):
            raise FieldMapError(f"{where}: feature {i}: coordinates must be [lon, lat(, height)]") from None
        for lon, lat, _ in pts:
            if not (-180 <= lon <= 180 and -90 <= lat <= 90):
                raise FieldMapError(f"{where}: feature {i}: ({lon}, {lat}) is not a longitude/latitude")
        if "id" not in props or "order" not in props:
            raise FieldMapError(f"{where}: feature {i}: properties 'id' and 'order' are required")
        try:
            order = int(props["order"])
        except (TypeError, ValueError):
            raise FieldMapError(f"{where}: feature {i}: property 'order' must be an integer") from None
        raw.append((str(props["id"]), order, pts, props.get("width_m")))
    if not raw:
        raise FieldMapError(f"{where}: no lanes (features of kind 'lane')")
    datum = (doc.get("properties") or {}).get("datum")
    if datum is not None:
        lon0, lat0, h0 = (list(datum) + [0.0])[:3]
    else:
        lon0, lat0, h0 = raw[0][2][0]
    enu = EnuFrame(float(lat0), float(lon0), float(h0))
    lanes = []
    for lane_id, order, pts, width in raw:
        (lo0, la0, h_0), (lo1, la1, h_1) = pts
        e0, n0, _ = enu.to_enu(la0, lo0, h_0)
        e1, n1, _ = enu.to_enu(la1, lo1, h_1)
        lanes.append(Lane(lane_id, order, np.array([e0, n0]), np.array([e1, n1]),
                          float(width) if width is not None else None))
    if len({ln.id for ln in lanes}) != len(lanes):
        raise FieldMapError(f"{where}: lane ids are not unique")
    lanes.sort(key=lambda ln: ln.order)
    return FieldMap(enu, lanes)


def load_field_map(path: str | Path) -> FieldMap:
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except OSError as e:
        raise FieldMapError(f"{p}: cannot be read: {e}") from None
    except json.JSONDecodeError as e:
        raise FieldMapError(f"{p}: not JSON: {e}") from None
    return parse_field_map(doc, str(p))

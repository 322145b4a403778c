"""WGS84 <-> local ENU (east, north, up) metres around a datum, through pyproj.

The world frame of vinenav is the ENU frame of the field map's datum (vinenav/geometry/frames.py).
"""

from __future__ import annotations

import math

import numpy as np
from pyproj import Transformer


class EnuFrame:
    def __init__(self, lat_deg: float, lon_deg: float, height_m: float = 0.0):
        if not (-90 <= lat_deg <= 90 and -180 <= lon_deg <= 180):
            raise ValueError(f"datum {lat_deg}, {lon_deg} is not a latitude/longitude in degrees")
        self.lat_deg, self.lon_deg, self.height_m = lat_deg, lon_deg, height_m
        self._t = Transformer.from_pipeline(
            "+proj=pipeline +step +proj=axisswap +order=2,1,3 +step +proj=unitconvert +xy_in=deg +xy_out=rad "
            f"+step +proj=cart +ellps=WGS84 +step +proj=topocentric +ellps=WGS84 "
            f"+lat_0={lat_deg!r} +lon_0={lon_deg!r} +h_0={height_m!r}")

    def to_enu(self, lat_deg, lon_deg, height_m=None):
        """(east, north, up) in metres; scalars or arrays."""
        h = self.height_m if height_m is None else height_m
        if np.ndim(lat_deg) and not np.ndim(h):
            h = np.full(np.shape(lat_deg), float(h))
        return self._t.transform(lat_deg, lon_deg, h)

    def to_geodetic(self, east_m, north_m, up_m=0.0):
        """(lat_deg, lon_deg, height_m)."""
        return self._t.transform(east_m, north_m, up_m, direction="INVERSE")


def heading_to_yaw(azimuth_deg: float) -> float:
    """Compass azimuth (clockwise from north, degrees) -> ENU yaw (counter-clockwise from east, radians)."""
    return math.radians(90.0 - azimuth_deg)


def yaw_to_heading(yaw_rad: float) -> float:
    return (90.0 - math.degrees(yaw_rad)) % 360.0


def wrap_angle(a):
    """To [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi

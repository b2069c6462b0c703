"""Flat-earth conversion between the mission frame (NED metres about the origin) and WGS84.

``lat = lat0 + n / R``, ``lon = lon0 + e / (R cos lat0)`` (radians), ``alt = alt0 - d`` with the
mean Earth radius R. Over a few kilometres the error against a geodesic is far below a metre;
the mock uses it both ways, so its LOCAL_POSITION_NED and GLOBAL_POSITION_INT always agree.
"""

from __future__ import annotations

import math

import numpy as np

from gcs_alliance.core.dynamics import FloatArray

EARTH_RADIUS_M = 6_371_000.0


class FlatEarth:
    """Conversions about one origin (lat_deg, lon_deg, alt_m AMSL)."""

    def __init__(self, origin: tuple[float, float, float]) -> None:
        self.lat0, self.lon0, self.alt0 = origin
        self._m_per_deg_lat = EARTH_RADIUS_M * math.pi / 180.0
        self._m_per_deg_lon = self._m_per_deg_lat * math.cos(math.radians(self.lat0))

    def to_global(self, ned: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(N, 3) NED -> lat_deg, lon_deg, alt_m AMSL, each (N,)."""
        lat = self.lat0 + ned[:, 0] / self._m_per_deg_lat
        lon = self.lon0 + ned[:, 1] / self._m_per_deg_lon
        return lat, lon, self.alt0 - ned[:, 2]

    def to_ned(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float
    ) -> tuple[float, float, float]:
        n = (lat_deg - self.lat0) * self._m_per_deg_lat
        e = (lon_deg - self.lon0) * self._m_per_deg_lon
        return n, e, self.alt0 - alt_amsl_m

    def point_to_global(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        lat, lon, alt = self.to_global(np.array([[n, e, d]], dtype=np.float64))
        return float(lat[0]), float(lon[0]), float(alt[0])

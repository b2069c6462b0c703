"""Geodesy: geodetic (WGS-84) positions to and from the mission's local NED frame about its
origin. The only conversion in the project: the ground station, the mission tools and sitl_mock
all use it.

The conversion is the proper one: geodetic -> ECEF -> NED rotation at the origin, so it has no
flat-earth error (which grows as d^2 / R: about 2 m at 5 km for the equirectangular
approximation). Heights are whatever the inputs are (GLOBAL_POSITION_INT's ``alt`` is AMSL, and
so is the mission origin's ``alt_m``); using AMSL for both keeps the geoid separation out of the
difference to well under a millimetre over a mission area.
Works elementwise on floats or numpy arrays.

:func:`flat_earth_to_ned` is the equirectangular approximation some simulators and autopilots
use internally (``n = dlat R``, ``e = dlon R cos(lat0)``, ``d = alt0 - alt``): ArduPilot's
``Location`` uses R = 6378100 m (its LOCATION_SCALING_FACTOR), sitl_mock the mean radius
:data:`EARTH_RADIUS_M`; :class:`FlatEarth` is that approximation about one origin, both ways.
Against such a vehicle, the same approximation reproduces its own LOCAL_POSITION_NED exactly,
where WGS-84 differs by up to ~0.3 % of the distance (the east scale: the prime-vertical radius
at 47 deg is 6388.8 km, not 6371 km).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt

#: The sphere of the flat-earth approximation: the mean Earth radius (m). sitl_mock converts
#: with it; give ArduPilot's 6378100 m where a vehicle converts with that.
EARTH_RADIUS_M = 6_371_000.0

Geodesy = Literal["wgs84", "flat"]

_A = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)

NedArrays = tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]


def _ecef(
    lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, h: npt.ArrayLike
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    hh = np.asarray(h, dtype=np.float64)
    s, c = np.sin(lat), np.cos(lat)
    n = _A / np.sqrt(1.0 - _E2 * s * s)
    return (n + hh) * c * np.cos(lon), (n + hh) * c * np.sin(lon), (n * (1.0 - _E2) + hh) * s


def geodetic_to_ned(
    lat_deg: npt.ArrayLike,
    lon_deg: npt.ArrayLike,
    alt_m: npt.ArrayLike,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_alt_m: float,
) -> NedArrays:
    """(north, east, down) in metres of points (degrees, degrees, metres) about the origin.

    Inputs broadcast as numpy arrays; outputs have their shape (0-d for scalars).
    """
    x, y, z = _ecef(lat_deg, lon_deg, alt_m)
    x0, y0, z0 = _ecef(origin_lat_deg, origin_lon_deg, origin_alt_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    lat0, lon0 = np.radians(origin_lat_deg), np.radians(origin_lon_deg)
    sl, cl, so, co = np.sin(lat0), np.cos(lat0), np.sin(lon0), np.cos(lon0)
    north = -sl * co * dx - sl * so * dy + cl * dz
    east = -so * dx + co * dy
    up = cl * co * dx + cl * so * dy + sl * dz
    return north, east, -up


def flat_earth_to_ned(
    lat_deg: npt.ArrayLike,
    lon_deg: npt.ArrayLike,
    alt_m: npt.ArrayLike,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_alt_m: float,
    radius_m: float,
) -> NedArrays:
    """(north, east, down) by the equirectangular approximation on a sphere of ``radius_m``."""
    k = np.radians(1.0) * radius_m
    north = (np.asarray(lat_deg, dtype=np.float64) - origin_lat_deg) * k
    east = (
        (np.asarray(lon_deg, dtype=np.float64) - origin_lon_deg)
        * k
        * np.cos(np.radians(origin_lat_deg))
    )
    down = origin_alt_m - np.asarray(alt_m, dtype=np.float64)
    return north, east, down


def ned_to_geodetic(
    north: float,
    east: float,
    down: float,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_alt_m: float,
) -> tuple[float, float, float]:
    """Inverse of :func:`geodetic_to_ned` for one point (iterative; test helper and tools)."""
    lat, lon, alt = origin_lat_deg, origin_lon_deg, origin_alt_m - down
    for _ in range(6):  # fixed-point on the small residual; converges to < 1e-9 m in 3-4
        n, e, d = geodetic_to_ned(lat, lon, alt, origin_lat_deg, origin_lon_deg, origin_alt_m)
        r_n = _A * (1 - _E2) / (1 - _E2 * np.sin(np.radians(lat)) ** 2) ** 1.5
        r_e = _A / np.sqrt(1 - _E2 * np.sin(np.radians(lat)) ** 2) * np.cos(np.radians(lat))
        lat += float(np.degrees((north - float(n)) / r_n))
        lon += float(np.degrees((east - float(e)) / r_e))
        alt += float(d) - down
    return lat, lon, alt


def ned_to_flat_earth(
    north: npt.ArrayLike,
    east: npt.ArrayLike,
    down: npt.ArrayLike,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_alt_m: float,
    radius_m: float = EARTH_RADIUS_M,
) -> NedArrays:
    """Inverse of :func:`flat_earth_to_ned`: (lat deg, lon deg, alt m) of NED points."""
    k = np.radians(1.0) * radius_m
    lat = origin_lat_deg + np.asarray(north, dtype=np.float64) / k
    lon = origin_lon_deg + np.asarray(east, dtype=np.float64) / (
        k * np.cos(np.radians(origin_lat_deg))
    )
    return lat, lon, origin_alt_m - np.asarray(down, dtype=np.float64)


def to_ned(
    lat_deg: npt.ArrayLike,
    lon_deg: npt.ArrayLike,
    alt_m: npt.ArrayLike,
    origin: tuple[float, float, float],
    geodesy: Geodesy = "wgs84",
    radius_m: float = EARTH_RADIUS_M,
) -> NedArrays:
    """Geodetic -> NED about ``origin`` (lat, lon, alt AMSL) by ``geodesy``."""
    if geodesy == "flat":
        return flat_earth_to_ned(lat_deg, lon_deg, alt_m, *origin, radius_m)
    return geodetic_to_ned(lat_deg, lon_deg, alt_m, *origin)


def ned_to_latlon_e7(
    north: float,
    east: float,
    origin: tuple[float, float, float],
    geodesy: Geodesy = "wgs84",
    radius_m: float = EARTH_RADIUS_M,
) -> tuple[int, int]:
    """(lat, lon) in degE7 of one NED point about ``origin`` by ``geodesy``."""
    if geodesy == "flat":
        lat, lon, _ = ned_to_flat_earth(north, east, 0.0, *origin, radius_m)
        return round(float(lat) * 1e7), round(float(lon) * 1e7)
    la, lo, _ = ned_to_geodetic(north, east, 0.0, *origin)
    return round(la * 1e7), round(lo * 1e7)


class FlatEarth:
    """The flat-earth approximation about one origin (lat_deg, lon_deg, alt_m AMSL) on the
    sphere of ``radius_m``, both ways: what sitl_mock converts its positions with, so that its
    LOCAL_POSITION_NED and GLOBAL_POSITION_INT always agree."""

    def __init__(
        self, origin: tuple[float, float, float], radius_m: float = EARTH_RADIUS_M
    ) -> None:
        self.lat0, self.lon0, self.alt0 = origin
        self.radius_m = radius_m
        self._m_per_deg_lat = radius_m * math.pi / 180.0
        self._m_per_deg_lon = self._m_per_deg_lat * math.cos(math.radians(self.lat0))

    def to_global(
        self, ned: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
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

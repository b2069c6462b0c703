"""WGS-84 NED conversion about the mission origin."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_alliance.core.geodesy import geodetic_to_ned, ned_to_geodetic

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0


def test_origin_is_zero() -> None:
    n, e, d = geodetic_to_ned(LAT0, LON0, ALT0, LAT0, LON0, ALT0)
    assert abs(float(n)) < 1e-6 and abs(float(e)) < 1e-6 and abs(float(d)) < 1e-6


def test_one_arc_second_north_and_east() -> None:
    # meridian and prime-vertical radii of curvature at LAT0 (WGS-84), at height ALT0
    a, e2 = 6378137.0, 6.69437999014e-3
    s = math.sin(math.radians(LAT0))
    r_n = a * (1 - e2) / (1 - e2 * s * s) ** 1.5
    r_e = a / math.sqrt(1 - e2 * s * s) * math.cos(math.radians(LAT0))
    arcsec = math.radians(1 / 3600)
    n, e, _ = geodetic_to_ned(LAT0 + 1 / 3600, LON0, ALT0, LAT0, LON0, ALT0)
    assert abs(float(n) - (r_n + ALT0) * arcsec) < 1e-4 and abs(float(e)) < 1e-6
    n, e, _ = geodetic_to_ned(LAT0, LON0 + 1 / 3600, ALT0, LAT0, LON0, ALT0)
    assert (
        abs(float(e) - (r_e + ALT0 * math.cos(math.radians(LAT0))) * arcsec) < 1e-4
        and abs(float(n)) < 1e-4
    )  # curvature: d^2 tan(lat) / 2R


def test_up_is_minus_down_and_arrays_broadcast() -> None:
    n, _e, d = geodetic_to_ned(
        np.array([LAT0, LAT0]),
        np.array([LON0, LON0]),
        np.array([ALT0 + 100, ALT0 - 5]),
        LAT0,
        LON0,
        ALT0,
    )
    np.testing.assert_allclose(d, [-100.0, 5.0], atol=1e-6)
    assert n.shape == (2,)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(st.floats(-5000, 5000), st.floats(-5000, 5000), st.floats(-300, 300))
def test_round_trip(north: float, east: float, down: float) -> None:
    lat, lon, alt = ned_to_geodetic(north, east, down, LAT0, LON0, ALT0)
    n, e, d = geodetic_to_ned(lat, lon, alt, LAT0, LON0, ALT0)
    assert (
        abs(float(n) - north) < 1e-3 and abs(float(e) - east) < 1e-3 and abs(float(d) - down) < 1e-3
    )


def test_flat_earth_matches_a_spherical_simulator() -> None:
    from gcs_alliance.core.geodesy import flat_earth_to_ned

    r = 6_371_000.0
    k = math.radians(1.0) * r
    lat = LAT0 + 1000.0 / k
    lon = LON0 + 500.0 / (k * math.cos(math.radians(LAT0)))
    n, e, d = flat_earth_to_ned(lat, lon, ALT0 + 20.0, LAT0, LON0, ALT0, r)
    assert abs(float(n) - 1000.0) < 1e-6 and abs(float(e) - 500.0) < 1e-6 and float(d) == -20.0
    # and WGS-84 puts the same point ~0.3 % further east (prime-vertical vs mean radius)
    _n, e84, _d = geodetic_to_ned(lat, lon, ALT0 + 20.0, LAT0, LON0, ALT0)
    assert 1.002 < float(e84) / 500.0 < 1.004

"""Vehicle clocks that cannot be poisoned and telemetry sanity (issue 11 items 2, 3): the
fleet's :class:`VehicleGuard` and the columns' checks, as pure code on the receive time."""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.fleet import Fleet
from gcs_alliance.fleet.guard import VehicleGuard
from gcs_alliance.fleet.state import FleetConfig, GeoOrigin


def _feed(
    g: VehicleGuard, rate: float, t0: float, n: int, hz: float = 10.0, vt0: float = 0.0
) -> tuple[float, float]:
    """n frames at ``hz`` (receive time) of a clock at ``rate`` from (vt0, t0)."""
    for i in range(n):
        assert g.check(vt0 + rate * i / hz, t0 + i / hz)
    return vt0 + rate * (n - 1) / hz, t0 + (n - 1) / hz


def test_a_forward_jump_is_one_outlier_and_the_clock_goes_on() -> None:
    for rate in (1.0, 10.0):
        g = VehicleGuard()
        vt, rx = _feed(g, rate, 100.0, 50)
        assert math.isclose(g.rate, rate, rel_tol=1e-6)
        assert not g.check(4e6, rx + 0.1)  # time_boot_ms 4e9
        assert g.clock_outliers == 1 and g.reboots == 0
        assert g.check(vt + 2 * rate * 0.1, rx + 0.2)  # the next frame: on the track
        assert not g.check(vt - 50.0, rx + 0.3)  # one far back (not near 0): an outlier
        assert g.check(vt + 4 * rate * 0.1, rx + 0.4)
        assert (g.clock_outliers, g.reboots) == (2, 0)


def test_frames_queued_while_descheduled_are_not_outliers() -> None:
    g = VehicleGuard()
    vt, rx = _feed(g, 10.0, 0.0, 40)
    # 1.5 s without reading; then the queued frames all at once, and the live ones
    for i in range(1, 16):
        assert g.check(vt + i * 1.0, rx + 1.5)
    assert g.check(vt + 16.0, rx + 1.6)
    assert g.clock_outliers == 0


def test_a_reboot_back_to_zero_or_back_then_consistent_is_rebased() -> None:
    g = VehicleGuard()
    _, rx = _feed(g, 1.0, 0.0, 100, vt0=500.0)
    assert g.check(0.05, rx + 0.1)  # back to near 0: a reboot at once
    assert g.reboots == 1 and g.reboot_vehicle_time == 0.05 and g.reboot_rx == rx + 0.1
    assert g.check(0.15, rx + 0.2)
    # a fresh clock at 30 s (a jump): dropped once, then consistent: re-based
    _, rx = _feed(g, 1.0, rx + 0.3, 100, vt0=0.25)
    assert not g.check(30.0, rx + 0.1)
    assert g.check(30.1, rx + 0.2)
    assert g.reboots == 2 and g.clock_outliers == 1 and g.reboot_vehicle_time == 30.1
    assert g.check(30.2, rx + 0.3)
    # back, not near 0, then consistent: a reboot too
    _, rx = _feed(g, 1.0, rx + 0.4, 100, vt0=30.3)
    assert not g.check(20.0, rx + 0.1)
    assert g.check(20.1, rx + 0.2)
    assert g.reboots == 3 and g.clock_outliers == 2


def _lpn(t_ms: int, x: float, vx: float = 0.0) -> Any:
    return mavlink.MAVLink_local_position_ned_message(t_ms, x, 0.0, -10.0, vx, 0.0, 0.0)


def test_non_finite_or_impossible_positions_are_dropped_and_counted() -> None:
    fleet = Fleet(FleetConfig())
    v = fleet.add(0, 3, 1, "peer", 0.0)
    assert v.record("LOCAL_POSITION_NED", _lpn(1000, 5.0), 1.0)
    bad = [math.inf, -math.inf, math.nan, 3.4e38, 2e5]
    for i, x in enumerate(bad):
        assert not v.record("LOCAL_POSITION_NED", _lpn(1100 + 100 * i, x), 1.1 + 0.1 * i)
    assert not v.record("LOCAL_POSITION_NED", _lpn(1700, 5.0, vx=400.0), 1.7)  # > 300 m/s
    assert not v.record("LOCAL_POSITION_NED", _lpn(1800, 5.0, vx=math.nan), 1.8)
    assert v.guard.bad_data == 7
    snap = fleet.snapshot([3], 1.9)
    assert snap.positions[0, 0] == 5.0 and snap.receive_time[0] == 1.0  # the last good one
    assert v.rx["LOCAL_POSITION_NED"] == 1.0  # so a vehicle sending only bad frames goes stale
    assert not v.record("ATTITUDE", mavlink.MAVLink_attitude_message(0, 0, 0, math.nan, 0, 0, 0), 2)
    assert v.guard.bad_data == 8 and v.yaw is None


def test_global_positions_out_of_range_are_dropped() -> None:
    cfg = FleetConfig(origin=GeoOrigin(47.0, 8.0, 400.0), max_range_m=10_000.0)
    fleet = Fleet(cfg)
    v = fleet.add(0, 1, 1, "peer", 0.0)

    def gpi(t_ms: int, lat: float, lon: float, alt_m: float = 450.0, vx: int = 0) -> Any:
        return mavlink.MAVLink_global_position_int_message(
            t_ms, int(lat * 1e7), int(lon * 1e7), int(alt_m * 1e3), 50_000, vx, 0, 0, 0
        )

    assert v.record("GLOBAL_POSITION_INT", gpi(1000, 47.001, 8.001), 1.0)
    assert not v.record("GLOBAL_POSITION_INT", gpi(1100, 47.2, 8.0), 1.1)  # 22 km away
    assert not v.record("GLOBAL_POSITION_INT", gpi(1200, 47.0, 8.0, alt_m=1e6), 1.2)
    assert not v.record("GLOBAL_POSITION_INT", gpi(1300, 47.0, 8.0, vx=32000), 1.3)  # 320 m/s
    bogus = gpi(1400, 47.0, 8.0)
    bogus.lat = 2_000_000_000  # beyond 90 deg
    assert not v.record("GLOBAL_POSITION_INT", bogus, 1.4)
    assert v.guard.bad_data == 4
    assert v.guard.counts() == {"bad_data": 4, "clock_outliers": 0, "reboots": 0}

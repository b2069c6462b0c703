"""Fleet state: last message per type with vehicle and receive time, decoded on demand, arrays."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.geodesy import ned_to_geodetic
from gcs_alliance.core.health import HealthPolicy, LinkHealth
from gcs_alliance.errors import FleetError
from gcs_alliance.fleet import Fleet, FleetConfig, GeoOrigin, VehicleKey

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)


def hb(base_mode: int = 1, custom_mode: int = 4, autopilot: int = 3) -> object:
    return mavlink.MAVLink_heartbeat_message(2, autopilot, base_mode, custom_mode, 4, 3)


def lpn(
    t_ms: int, x: float, y: float, z: float, vx: float = 0, vy: float = 0, vz: float = 0
) -> object:
    return mavlink.MAVLink_local_position_ned_message(t_ms, x, y, z, vx, vy, vz)


def test_record_keeps_last_per_type_with_both_times() -> None:
    f = Fleet()
    v = f.add(0, 1, 1, "peer", now=10.0)
    v.record("HEARTBEAT", hb(), 10.0)
    v.record("LOCAL_POSITION_NED", lpn(5000, 1, 2, -3), 10.5)
    v.record("LOCAL_POSITION_NED", lpn(5100, 2, 2, -3), 10.6)
    assert v.message("LOCAL_POSITION_NED").x == 2
    assert v.vehicle_time() == pytest.approx(5.1)
    assert v.vehicle_time("HEARTBEAT") is None
    assert v.age("LOCAL_POSITION_NED", 11.0) == pytest.approx(0.4)
    assert v.age("ATTITUDE", 11.0) == math.inf
    assert (v.mode, v.armed, v.autopilot_name, v.mav_type) == ("GUIDED", False, "ArduPilot", 2)
    v.record("HEARTBEAT", hb(base_mode=129, custom_mode=6), 11.0)
    assert (v.mode, v.armed) == ("RTL", True)


def test_battery_prefers_battery_status() -> None:
    v = Fleet().add(0, 1, 1, None, 0.0)
    assert v.battery == (None, None)
    v.record(
        "SYS_STATUS",
        mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 12600, 0, 87, 0, 0, 0, 0, 0, 0),
        0.0,
    )
    assert v.battery == (12.6, 87.0)
    cells = [4100, 4100, 4100] + [0xFFFF] * 7
    v.record(
        "BATTERY_STATUS",
        mavlink.MAVLink_battery_status_message(0, 0, 0, 0, cells, 0, 0, 0, 55),
        0.0,
    )
    assert v.battery == (pytest.approx(12.3), 55.0)


def test_health_is_a_query_on_receive_times() -> None:
    f = Fleet(FleetConfig(health=HealthPolicy(stale_after_s=3.0, lost_after_s=5.0)))
    v = f.add(0, 1, 1, None, 0.0)
    v.record("HEARTBEAT", hb(), 100.0)
    assert v.health(100.0) is LinkHealth.STALE  # no position yet
    v.record("LOCAL_POSITION_NED", lpn(0, 0, 0, 0), 100.0)
    assert v.health(102.9) is LinkHealth.OK
    assert v.health(103.1) is LinkHealth.STALE
    assert v.health(105.1) is LinkHealth.LOST
    assert dict(f.healths(100.0)) == {VehicleKey(0, 1): LinkHealth.OK}


def test_the_sweep_over_the_columns_equals_each_vehicles_health() -> None:
    """``healths`` / ``health_of`` (one pass over the columns, the health watch's and the
    map's) say what ``Vehicle.health`` says, vehicle by vehicle, OK, STALE and LOST mixed."""
    f = Fleet(FleetConfig(health=HealthPolicy(stale_after_s=3.0, lost_after_s=5.0)))
    rng = np.random.default_rng(7)
    for i in range(60):
        v = f.add(i % 3, 1 + i, 1, None, 0.0)
        if i % 7:  # some never send a heartbeat
            v.record("HEARTBEAT", hb(), 100.0 - float(rng.uniform(0.0, 8.0)))
        if i % 5:  # some never send a position
            v.record("LOCAL_POSITION_NED", lpn(i, 0, 0, 0), 100.0 - float(rng.uniform(0.0, 6.0)))
    now = 100.0
    each = {v.key: v.health(now) for v in f}
    assert dict(f.healths(now)) == each
    assert set(each.values()) == set(LinkHealth)
    refs = [*reversed(f.keys()), VehicleKey(9, 99)]  # any order; an unknown vehicle is LOST
    assert f.health_of(refs, now) == [*(each[k] for k in reversed(f.keys())), LinkHealth.LOST]


def test_snapshot_local() -> None:
    f = Fleet()
    for sysid, (x, y) in {1: (0.0, 0.0), 2: (10.0, -5.0)}.items():
        v = f.add(0, sysid, 1, None, 0.0)
        v.record("HEARTBEAT", hb(base_mode=129 if sysid == 2 else 1), 1.0)
        v.record("LOCAL_POSITION_NED", lpn(2000 * sysid, x, y, -100.0, 12.5, 0.5, -1.0), 1.0)
        v.record("ATTITUDE", mavlink.MAVLink_attitude_message(0, 0, 0, 0.1 * sysid, 0, 0, 0), 1.0)
    a = f.snapshot([2, 1, 7, VehicleKey(0, 1)], now=2.0)
    assert a.keys == (VehicleKey(0, 2), VehicleKey(0, 1), None, VehicleKey(0, 1))
    np.testing.assert_allclose(a.positions[[0, 1, 3]], [[10, -5], [0, 0], [0, 0]])
    assert np.isnan(a.positions[2]).all()
    np.testing.assert_allclose(a.velocities[0], [12.5, 0.5])
    np.testing.assert_allclose(-a.down[[0, 1]], [100.0, 100.0])
    np.testing.assert_allclose(-a.down_rate[0], 1.0)
    np.testing.assert_allclose(a.yaw[[0, 1]], [0.2, 0.1])
    np.testing.assert_allclose(a.vehicle_time[[0, 1]], [4.0, 2.0])
    np.testing.assert_allclose(a.receive_time[[0, 1]], [1.0, 1.0])
    assert a.fresh.tolist() == [True, True, False, True]
    assert a.alive.tolist() == [True, True, False, True]
    assert a.armed.tolist() == [True, False, False, False]
    assert a.positions.shape == (4, 2) and a.down.shape == (4,)
    later = f.snapshot([1, 2], now=4.5)
    assert later.fresh.tolist() == [False, False] and later.alive.tolist() == [True, True]


def test_snapshot_global_about_the_origin() -> None:
    f = Fleet(FleetConfig(origin=ORIGIN))
    assert f.config.source == "global"
    v = f.add(0, 4, 1, None, 0.0)
    v.record("HEARTBEAT", hb(), 0.0)
    lat, lon, alt = ned_to_geodetic(
        1200.0, -800.0, -100.0, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m
    )
    gpi = mavlink.MAVLink_global_position_int_message(
        7000, round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 100000, 1250, -50, 20, 0
    )
    v.record("GLOBAL_POSITION_INT", gpi, 0.0)
    a = f.snapshot([4], now=0.0)
    # degE7 quantisation is ~1.1 cm in latitude
    np.testing.assert_allclose(a.positions[0], [1200.0, -800.0], atol=0.02)
    np.testing.assert_allclose(-a.down[0], 100.0, atol=0.002)
    np.testing.assert_allclose(a.velocities[0], [12.5, -0.5])
    np.testing.assert_allclose(-a.down_rate[0], -0.2)
    assert a.vehicle_time[0] == 7.0
    n, e, d, vn, ve, vd = v.state_ned()  # type: ignore[misc]
    assert abs(n - 1200.0) < 0.02 and abs(e + 800.0) < 0.02 and abs(d + 100.0) < 0.002
    assert (vn, ve, vd) == (12.5, -0.5, 0.2)


def test_local_source_ignores_global_and_vice_versa() -> None:
    f = Fleet(FleetConfig(origin=ORIGIN, position_source="local"))
    v = f.add(0, 1, 1, None, 0.0)
    v.record("HEARTBEAT", hb(), 0.0)
    v.record(
        "GLOBAL_POSITION_INT",
        mavlink.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0),
        0.0,
    )
    assert v.state_ned() is None and v.health(0.0) is LinkHealth.STALE
    v.record("LOCAL_POSITION_NED", lpn(0, 3, 4, -5), 0.0)
    assert v.state_ned() == (3, 4, -5, 0, 0, 0)
    with pytest.raises(ValueError, match="needs an origin"):
        FleetConfig(position_source="global")


def test_keys_and_refs() -> None:
    f = Fleet()
    f.add(0, 1, 1, None, 0.0)
    f.add(1, 1, 1, None, 0.0)
    f.add(1, 2, 1, None, 0.0)
    assert len(f) == 3 and VehicleKey(1, 2) in f and 2 in f and 9 not in f
    assert f.get(2).key == VehicleKey(1, 2)
    assert f.get(VehicleKey(0, 1)).link == 0
    with pytest.raises(FleetError, match="sysid 1 is on links 0, 1"):
        f.get(1)
    with pytest.raises(FleetError, match="vehicle 9 has not been discovered"):
        f.get(9)
    assert f.find(9) is None
    assert f.add(1, 2, 1, None, 5.0) is f.get(VehicleKey(1, 2))  # adding again keeps it
    assert sorted(f.keys()) == [VehicleKey(0, 1), VehicleKey(1, 1), VehicleKey(1, 2)]


def test_flat_geodesy_option() -> None:
    cfg = FleetConfig(origin=ORIGIN, geodesy="flat", earth_radius_m=6_378_100.0)
    k = math.radians(1.0) * 6_378_100.0
    n, e, d = cfg.to_mission_frame(ORIGIN.lat_deg + 100.0 / k, ORIGIN.lon_deg, ORIGIN.alt_m + 5)
    assert abs(float(n) - 100.0) < 1e-9 and float(e) == 0.0 and float(d) == -5.0
    with pytest.raises(ValueError, match="no origin"):
        FleetConfig().to_mission_frame(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="geodesy must be"):
        FleetConfig(geodesy="round")  # type: ignore[arg-type]


def test_link_quality_from_sequence_numbers() -> None:
    v = Fleet().add(0, 1, 1, None, 0.0)
    for seq in [250, 251, 253, 254, 254, 0, 3, 2, 10]:  # 252 lost; 254 repeated; 1, 2 lost...
        v.count_seq(seq)
    # gaps: 252 (1), 255 (1), 1-2 (2), then 2 is a jump back (not lost), 3..9 (7)
    assert v.rx_count == 9 and v.rx_lost == 1 + 1 + 2 + 7
    assert v.loss == pytest.approx(11 / 20)
    assert Fleet().add(0, 2, 1, None, 0.0).loss == 0.0


def _decoded(f: Fleet, refs: Sequence[VehicleKey], now: float) -> dict[str, Any]:
    """The snapshot as the per-vehicle decoding gives it (the reference for the columns)."""
    cols: dict[str, list[object]] = {k: [] for k in ("state", "yaw", "vt", "rt", "h", "armed")}
    for ref in refs:
        v = f.find(ref)  # type: ignore[arg-type]
        pos = None if v is None else v.state_ned()
        cols["state"].append([math.nan] * 6 if pos is None else list(pos))
        cols["yaw"].append(math.nan if v is None or v.yaw is None else v.yaw)
        vt = None if v is None else v.vehicle_time()
        cols["vt"].append(math.nan if vt is None else vt)
        rt = None if v is None else v.rx.get(f.config.position_message)
        cols["rt"].append(math.nan if rt is None else rt)
        cols["h"].append(LinkHealth.LOST if v is None else v.health(now))
        cols["armed"].append(v is not None and "HEARTBEAT" in v.last and v.armed)
    return {k: c if k == "h" else np.asarray(c) for k, c in cols.items()}


@pytest.mark.parametrize("source", ["local", "global"])
def test_snapshot_columns_equal_decoding_each_vehicle(source: str) -> None:
    """300 vehicles (past the columns' first capacity, so they grow), on 3 links, with random
    messages, some never sending a position, heartbeat, attitude: the array snapshot has the
    values of decoding each vehicle's last messages, bit for bit, and the health of classify."""
    rng = np.random.default_rng(7)
    origin = ORIGIN if source == "global" else None
    f = Fleet(FleetConfig(origin=origin, position_source=source))  # type: ignore[arg-type]
    keys = [VehicleKey(int(rng.integers(3)), s) for s in range(1, 301)]
    for k in keys:
        v = f.add(k.link, k.sysid, 1, None, 0.0)
        for _ in range(3):
            t = float(rng.uniform(0.0, 10.0))
            kind = rng.integers(4)
            if kind == 0 and rng.random() < 0.9:
                v.record("HEARTBEAT", hb(base_mode=int(rng.choice([1, 129]))), t)
            elif kind == 1 and rng.random() < 0.8:
                x, y, z, vx, vy, vz = rng.normal(0, 100, 6)
                v.record("LOCAL_POSITION_NED", lpn(int(t * 1000), x, y, z, vx, vy, vz), t)
            elif kind == 2:
                lat, lon = (
                    ORIGIN.lat_deg + rng.normal(0, 0.01),
                    ORIGIN.lon_deg + rng.normal(0, 0.01),
                )
                gpi = mavlink.MAVLink_global_position_int_message(
                    int(t * 1000), round(lat * 1e7), round(lon * 1e7),
                    int(rng.integers(400_000, 600_000)), 0,
                    *(int(c) for c in rng.integers(-2000, 2000, 3)), 0,
                )  # fmt: skip
                v.record("GLOBAL_POSITION_INT", gpi, t)
            else:
                yaw = float(rng.uniform(-3, 3))
                v.record("ATTITUDE", mavlink.MAVLink_attitude_message(0, 0, 0, yaw, 0, 0, 0), t)
    picked: list[tuple[int, int]] = rng.permutation(keys)[:250].tolist()
    refs = [*(VehicleKey(*r) for r in picked), VehicleKey(5, 1)]
    for now in (5.0, 11.0, 14.0):
        a = f.snapshot(refs, now)
        ref = _decoded(f, refs, now)
        st = ref["state"]
        np.testing.assert_array_equal(a.positions, st[:, :2])
        np.testing.assert_array_equal(a.down, st[:, 2])
        np.testing.assert_array_equal(a.velocities, st[:, 3:5])
        np.testing.assert_array_equal(a.down_rate, st[:, 5])
        for name, col in (("yaw", "yaw"), ("vehicle_time", "vt"), ("receive_time", "rt")):
            np.testing.assert_array_equal(getattr(a, name), ref[col])
        assert a.fresh.tolist() == [h is LinkHealth.OK for h in ref["h"]]
        assert a.alive.tolist() == [h is not LinkHealth.LOST for h in ref["h"]]
        assert a.armed.tolist() == ref["armed"].tolist()
        assert a.keys == tuple(None if f.find(r) is None else r for r in refs)  # type: ignore[arg-type]
    assert f.table.capacity >= 301 and np.isnan(f.table.pos[0]).all()


def test_snapshot_rows_follow_discovery() -> None:
    """A bare sysid snapshot before and after its vehicle is discovered, and once it is on two
    links (the cached rows are dropped when a vehicle is added)."""
    f = Fleet()
    assert f.snapshot([3], 0.0).keys == (None,)
    v = f.add(0, 3, 1, None, 0.0)
    v.record("HEARTBEAT", hb(), 0.0)
    v.record("LOCAL_POSITION_NED", lpn(0, 1, 2, -3), 0.0)
    a = f.snapshot([3], 0.0)
    assert a.keys == (VehicleKey(0, 3),) and a.positions.tolist() == [[1.0, 2.0]]
    f.add(1, 3, 1, None, 0.0)
    with pytest.raises(FleetError, match="sysid 3 is on links 0, 1"):
        f.snapshot([3], 0.0)

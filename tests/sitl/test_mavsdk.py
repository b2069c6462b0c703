"""MAVSDK 4.x (the real client, its C library in-process) against vehicle 2 of a 3-vehicle mock.

MAVSDK's own timers are wall-clock (3 s heartbeat timeout, 20 Hz offboard stream, 0.5 s
retries), so these tests run the mock at speedup 5. The setpoint timeout (PX4 COM_OF_LOSS_T
0.5 sim s = 0.1 wall s, ArduCopter GUID_TIMEOUT 3 s) is raised through MAVSDK's param plugin
before offboard: on a loaded machine MAVSDK's wall-clock stream stalls for longer than 0.1 s
while the sim clock runs on, and the vehicle would leave OFFBOARD mid-measurement.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from typing import Any

import numpy as np
import pytest

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.streams import STREAMS

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import (  # noqa: E402
    MissionItem,
    MissionRawAsync,
    MissionRawError,
)
from mavsdk.asyncio.plugins.offboard import (  # noqa: E402
    AccelerationNed,
    OffboardAsync,
    VelocityNedYaw,
)
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

pytestmark = [pytest.mark.network, pytest.mark.mavsdk, pytest.mark.slow]
SPEEDUP = 5.0
#: ArduCopter streams nothing until asked and MAVSDK asks for little: these tests give the
#: ArduPilot vehicles default rates, as a user who sets the MAVn_* (SRn_*) stream-rate
#: parameters does (the mock's PX4 defaults, so both personalities stream the same).
STREAM_RATES = {s.name: s.default_hz for s in STREAMS}


async def first(gen: AsyncIterator[Any], pred: Any = lambda x: True, timeout: float = 20.0) -> Any:
    async with asyncio.timeout(timeout):
        async for x in gen:
            if pred(x):
                return x
    raise AssertionError("stream ended")


GCS = Configuration.create_with_component_type(ComponentType.GROUND_STATION)


async def vehicle_2(m: Mavsdk, swarm: Swarm) -> Any:
    """MAVSDK's System for the swarm's vehicle 2."""
    async with asyncio.timeout(20):
        await m.add_any_connection(swarm.urls(2)["mavsdk"])
        system = await m.first_autopilot(timeout_s=15.0)
    assert system is not None and await system.get_system_id() == 2
    return system


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_mavsdk_flight(autopilot: str) -> None:
    cfg = SwarmConfig(count=3, speedup=SPEEDUP, autopilot=autopilot, stream_rates=STREAM_RATES)  # type: ignore[arg-type]
    async with Swarm(cfg) as swarm, Mavsdk(GCS) as m:
        system = await vehicle_2(m, swarm)
        tel, act = TelemetryAsync(system), ActionAsync(system)
        off, mr = OffboardAsync(system), MissionRawAsync(system)

        pos = await first(tel.subscribe_position())
        assert pos.latitude_deg == pytest.approx(swarm.cfg.origin[0], abs=1e-6)
        east = (
            (pos.longitude_deg - swarm.cfg.origin[1])
            * math.pi
            / 180
            * 6_371_000
            * math.cos(math.radians(swarm.cfg.origin[0]))
        )
        assert east == pytest.approx(20.0, abs=0.1)  # vehicle 2 starts 20 m east
        vel = await first(tel.subscribe_velocity_ned())
        assert (vel.north_m_s, vel.east_m_s) == (0.0, 0.0)
        att = await first(tel.subscribe_attitude_euler())
        assert abs(att.roll_deg) < 1e-6
        bat = await first(tel.subscribe_battery())
        assert bat.remaining_percent == pytest.approx(100.0, abs=1.0)
        mode = await first(tel.subscribe_flight_mode())
        assert mode.name == ("STABILIZED" if autopilot == "ardupilot" else "HOLD")
        assert await first(tel.subscribe_armed()) is False

        await swarm.wait_sim_time(swarm.cfg.ready_after_s + 0.5, timeout=10)
        async with asyncio.timeout(30):
            await act.set_takeoff_altitude(10.0)
            await act.arm()
        assert await first(tel.subscribe_armed(), lambda a: a) is True
        async with asyncio.timeout(10):
            await act.takeoff()
        await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 9.4, 30)

        timeout_param = "COM_OF_LOSS_T" if autopilot == "px4" else "GUID_TIMEOUT"
        async with asyncio.timeout(30):
            await ParamAsync(system).set_param_float(timeout_param, 5.0)  # sim s
        assert swarm.vehicle(2).params.values["setpoint_timeout"] == 5.0
        async with asyncio.timeout(10):
            await off.set_velocity_ned(VelocityNedYaw(2.0, 1.0, 0.0, 0.0))
            await off.start()
        # MAVSDK names ArduCopter's GUIDED "OFFBOARD" too
        await first(tel.subscribe_flight_mode(), lambda md: md.name == "OFFBOARD", 10)
        assert swarm.true_state().modes[1] == ("OFFBOARD" if autopilot == "px4" else "GUIDED")
        t0 = swarm.sim_time
        await swarm.wait_sim_time(t0 + 8.0, timeout=30)
        st = swarm.true_state()
        np.testing.assert_allclose(st.velocities[1, :2], [2.0, 1.0], atol=0.1)
        p0 = st.positions[1].copy()
        await swarm.wait_sim_time(swarm.sim_time + 2.0, timeout=30)
        step = swarm.true_state().positions[1, :2] - p0[:2]
        np.testing.assert_allclose(step, [4.0, 2.0], atol=0.3)  # direction and speed

        async with asyncio.timeout(10):
            await off.set_acceleration_ned(AccelerationNed(0.0, 1.0, 0.0))
        v0 = swarm.true_state().velocities[1].copy()
        await swarm.wait_sim_time(swarm.sim_time + 2.0, timeout=30)
        dv = swarm.true_state().velocities[1] - v0
        assert dv[1] == pytest.approx(2.0, abs=0.4) and abs(dv[0]) < 0.2
        async with asyncio.timeout(10):
            await off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
            await off.stop()

        items = [_waypoint(i, 473977420 + 1000 * i, 85455940 + 700 * i, 20.0 + i) for i in range(6)]
        async with asyncio.timeout(30):
            await mr.upload_mission(items)
            back = await mr.download_mission()
        assert [vars(a) for a in back] == _held(swarm, items)

        async with asyncio.timeout(10):
            await act.land()
        assert await first(tel.subscribe_armed(), lambda a: not a, 60) is False
        assert swarm.true_state().positions[1, 2] == 0.0


def _waypoint(i: int, lat_e7: int, lon_e7: int, alt_m: float) -> MissionItem:
    """A MAV_CMD_NAV_WAYPOINT (16) in frame 6 (global, relative altitude), item 0 current."""
    return MissionItem(i, 6, 16, int(i == 0), 1, 0.0, 2.0, 0.0, 0.0, lat_e7, lon_e7, alt_m, 0)


async def test_mavsdk_mission_round_trip_under_loss() -> None:
    """MAVSDK's own reference: 5 % of mission messages lost, a 20-item mission back identical.
    The vehicle re-requests lost items (0.5 s); MAVSDK retries the download."""
    async with (
        Swarm(SwarmConfig(count=3, speedup=SPEEDUP, seed=7, stream_rates=STREAM_RATES)) as swarm,
        Mavsdk(GCS) as m,
    ):
        system = await vehicle_2(m, swarm)
        mr = MissionRawAsync(system)
        swarm.faults(2).set(loss=0.05)
        items = [_waypoint(i, 473977420 + 500 * i, 85455940, 15.0) for i in range(20)]
        async with asyncio.timeout(90):
            # MAVSDK's retry budget runs on the wall clock; on a loaded machine one upload
            # may exhaust it. A client tries again then; the mission must still be whole.
            for attempt in range(3):
                try:
                    await mr.upload_mission(items)
                    break
                except MissionRawError:
                    if attempt == 2:
                        raise
            back = await mr.download_mission()
        assert [vars(a) for a in back] == _held(swarm, items)
        assert swarm.counters(2)["dropped_by_fault"] > 0


def _held(swarm: Swarm, items: list[MissionItem]) -> list[dict[str, object]]:
    """What vehicle 2 keeps of an uploaded mission, as ArduCopter (home as item 0, items
    normalised) or PX4 (as sent) keep it."""
    import dataclasses

    from gcs_alliance.mission.items import Item
    from tests.missionproto.conftest import held_by

    kept = held_by(swarm, 2, 0, [Item(**vars(it)) for it in items])
    return [dataclasses.asdict(it) for it in kept]


async def test_mavsdk_flies_the_arduplane_mock() -> None:
    """MAVSDK against the ArduPlane personality: it decodes Plane's modes, arms it, gets
    ArduPlane's refusal of a take-off command, follows a TAKEOFF-mode climb and flies a
    goto_location (DO_REPOSITION), which the plane flies to and circles."""
    from mavsdk.asyncio.plugins.action import ActionError
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from sitl_mock.config import VehicleInit

    from .conftest import connect

    cfg = SwarmConfig(
        vehicles=[VehicleInit(k, (0.0, 20.0 * k, 0.0), "fixed_wing") for k in (1, 2, 3)],
        speedup=SPEEDUP, fixed_wing="plane", stream_rates=STREAM_RATES,
    )  # fmt: skip
    async with Swarm(cfg) as swarm, Mavsdk(GCS) as m:
        system = await vehicle_2(m, swarm)
        tel, act = TelemetryAsync(system), ActionAsync(system)
        mode = await first(tel.subscribe_flight_mode())
        assert mode.name == "MANUAL"
        await swarm.wait_sim_time(swarm.cfg.ready_after_s + 0.5, timeout=10)
        async with asyncio.timeout(30):
            await act.arm()
        assert await first(tel.subscribe_armed(), lambda a: a) is True
        with pytest.raises(ActionError):  # ArduPlane: NAV_TAKEOFF is FAILED
            async with asyncio.timeout(30):
                await act.takeoff()
        assert not swarm.vehicle(2).airborne
        raw = await connect(swarm, 2)  # TAKEOFF mode, as a GCS takes a plane off
        try:
            assert await raw.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 13, target=2) == 0
        finally:
            raw.close()
        await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 45.0, 60)
        lat0, lon0, alt0 = swarm.cfg.origin
        east = 600.0 / (6_371_000 * math.cos(math.radians(lat0))) * 180 / math.pi
        async with asyncio.timeout(30):
            await act.goto_location(lat0, lon0 + east, alt0 + 60.0, float("nan"))
        await first(tel.subscribe_flight_mode(), lambda md: md.name != "MANUAL", 10)
        assert swarm.vehicle(2).mode.name == "GUIDED"
        await swarm.wait_sim_time(swarm.sim_time + 70.0, timeout=60)
        pos = swarm.true_state().positions[1]
        d = math.hypot(pos[0] - 0.0, pos[1] - 600.0)
        assert d < 130.0 and abs(-pos[2] - 60.0) < 2.0, (pos, d)  # circling the point

"""The fence and failsafe parameters: exactly what the mission file asks (ArduPilot FENCE_TYPE 5,
never the circle about home; PX4 GF_MAX_HOR_DIST 0), FENCE_ENABLE last, and every one read back
with PARAM_REQUEST_READ and checked against the mock's two personalities."""

from __future__ import annotations

import asyncio

import pytest

from gcs_alliance.errors import MissionProtocolError
from gcs_alliance.fleet.modes import MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4
from gcs_alliance.missionproto.protocol import (
    ParamSetting,
    failsafe_params,
    prepare_failsafe,
    read_back,
    read_param,
    set_param,
)

from .conftest import connected, mock_swarm, small_mission

pytestmark = pytest.mark.network


def _names(mission: object, autopilot: int) -> dict[str, float]:
    return {s.name: s.value for s in failsafe_params(mission, autopilot)}  # type: ignore[arg-type]


def test_ardupilot_fence_type_is_what_the_file_asks_and_enable_comes_last() -> None:
    m = small_mission()
    assert m.geofence is not None
    settings = failsafe_params(m, MAV_AUTOPILOT_ARDUPILOTMEGA)
    names = [s.name for s in settings]
    assert names[-1] == "FENCE_ENABLE"
    assert names.index("FENCE_TYPE") < names.index("FENCE_ENABLE")
    got = _names(m, MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert got["FENCE_TYPE"] == 5 and got["FENCE_ACTION"] == 1
    assert got["FENCE_ALT_MAX"] == m.geofence.max_altitude_m
    zones_only = m.model_copy(
        update={"geofence": None, "obstacles": (object(),)}  # only its truth value matters
    )
    got = _names(zones_only, MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert got["FENCE_TYPE"] == 4 and got["FENCE_ENABLE"] == 1 and "FENCE_ALT_MAX" not in got
    none = m.model_copy(update={"geofence": None, "obstacles": ()})
    assert not {"FENCE_TYPE", "FENCE_ENABLE"} & set(_names(none, MAV_AUTOPILOT_ARDUPILOTMEGA))


def test_px4_geofence_has_no_circle() -> None:
    m = small_mission()
    assert m.geofence is not None
    got = _names(m, MAV_AUTOPILOT_PX4)
    assert got["GF_ACTION"] == 3 and got["GF_MAX_HOR_DIST"] == 0
    assert got["GF_MAX_VER_DIST"] == m.geofence.max_altitude_m


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_parameters_read_back_equal_what_was_set(autopilot: str) -> None:
    m = small_mission()
    async with (
        mock_swarm(m, autopilot=autopilot) as swarm,
        asyncio.timeout(60),
        connected(swarm) as net,
    ):
        reports = await prepare_failsafe(net, list(swarm.keys), m, geodesy="flat")
        for s, r in reports.items():
            assert r.ok, r.error
            wanted = _names(m, net.fleet.get(s).autopilot)
            assert r.params == pytest.approx(wanted)
            for name, value in wanted.items():
                integer = name in {"FENCE_TYPE", "FENCE_ENABLE", "FENCE_ACTION", "GF_ACTION",
                                   "FS_GCS_ENABLE", "NAV_DLL_ACT", "COM_DL_LOSS_T"}  # fmt: skip
                assert await read_param(net, s, name, integer=integer) == pytest.approx(value)
        if autopilot == "ardupilot":
            for s in swarm.keys:
                assert reports[s].params["FENCE_TYPE"] == 5
                assert swarm.vehicle(s).params.values["fence_type"] == 5


async def test_a_parameter_that_reads_back_different_fails_the_vehicle() -> None:
    m = small_mission()
    async with mock_swarm(m) as swarm, asyncio.timeout(30), connected(swarm) as net:
        setting = ParamSetting("FENCE_TYPE", 5, True)
        assert await set_param(net, 1, setting) == 5
        swarm.vehicle(1).params.values["fence_type"] = 7  # something else changed it
        with pytest.raises(MissionProtocolError, match="FENCE_TYPE reads back 7 after it was set"):
            await read_back(net, 1, setting)

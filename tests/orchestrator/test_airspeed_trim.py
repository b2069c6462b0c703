"""PX4 fixed wings' FW_AIRSPD_TRIM read before the run and put back at its end
(orchestrator/airspeed_trim.py) against fake PX4 vehicles over loopback UDP: which are read,
a lost echo retried, one never answered reported (not raised), and an unreadable value
refusing the flight."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import Network
from gcs_alliance.orchestrator.airspeed_trim import read_trims, restore_trims
from gcs_alliance.orchestrator.preflight import PreflightError
from tests.link.fake_vehicle import FakeVehicle
from tests.link.test_loopback import QUIET, connect

NAME = "FW_AIRSPD_TRIM"


def _px4(values: dict[int, float], echoes_lost: dict[int, int], reads_lost: set[int]) -> Any:
    """A hook pair for a fake holding ``values`` (sysid -> FW_AIRSPD_TRIM): a PARAM_SET is
    applied always, its echo dropped ``echoes_lost[sysid]`` times first; a read of a sysid in
    ``reads_lost`` is never answered."""

    def value(f: FakeVehicle, s: int) -> None:
        f.send(s, mavlink.MAVLink_param_value_message(NAME.encode(), values[s], 9, 900, 7))

    def param_set(f: FakeVehicle, m: Any) -> None:
        s = int(m.target_system)
        values[s] = float(m.param_value)
        if echoes_lost.get(s, 0) > 0:
            echoes_lost[s] -= 1
            return
        value(f, s)

    def param_read(f: FakeVehicle, m: Any) -> None:
        if int(m.target_system) not in reads_lost and m.param_id == NAME:
            value(f, int(m.target_system))

    return param_set, param_read


async def _fleet(values: dict[int, float], lost: dict[int, int], reads_lost: set[int]) -> Any:
    fake = await FakeVehicle.start(2, 3, 4, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    for s in (2, 3):
        fake.systems[s].mav_type = mavlink.MAV_TYPE_FIXED_WING  # 4 stays a multicopter
    fake.hooks["PARAM_SET"], fake.hooks["PARAM_REQUEST_READ"] = _px4(values, lost, reads_lost)
    return fake


async def test_trims_read_then_put_back_a_lost_echo_retried_a_silent_one_reported() -> None:
    values = {2: 15.0, 3: 13.5, 4: 99.0}
    # vehicle 2 loses its first two echoes (the streamed copy's and the first PARAM_SET's: the
    # retry gets it), vehicle 3 every one
    lost = {2: 2, 3: 1000}
    fake = await _fleet(values, lost, set())
    said: list[str] = []
    async with asyncio.timeout(30), Network(QUIET) as net:
        await connect(net, fake, 2, 3, 4)
        keys = [net.fleet.get(s).key for s in (2, 3, 4)]
        trims = await read_trims(net, keys, say=said.append)
        assert {k.sysid: v for k, v in trims.items()} == {2: 15.0, 3: 13.5}  # not the copter
        assert said == [f"{NAME} before the run: vehicle 2 15 m/s, vehicle 3 13.5 m/s "
                        "(put back at the end)"]  # fmt: skip
        values[2], values[3] = 16.4, 11.2  # what the flight left
        report = await restore_trims(net, trims, timeout_s=0.2, attempts=3, budget_s=10.0)
    fake.close()
    assert values == {2: 15.0, 3: 13.5, 4: 99.0}  # written back, the copter never touched
    assert report.restored == {2: 15.0}
    assert list(report.failed) == [3]
    assert "no PARAM_VALUE echo for FW_AIRSPD_TRIM after 3 x 0.2 s" in report.failed[3]
    sets = [(int(m.target_system), m.param_value) for m in fake.of_type("PARAM_SET")]
    # the streamed copy, then PARAM_SET until echoed: 2 for vehicle 2, all 3 for vehicle 3
    assert sorted(sets) == [(2, 15.0)] * 3 + [(3, 13.5)] * 4
    lines = report.lines()
    assert lines[0] == f"{NAME} put back: vehicle 2 15 m/s"
    assert lines[1].startswith(f"{NAME} NOT put back on vehicle 3 (no PARAM_VALUE echo")
    assert lines[1].endswith(f"set it to 13.5 (QGC, or MAVProxy 'param set {NAME} 13.5')")
    assert report.as_dict() == {
        "param": NAME,
        "original": {"2": 15.0, "3": 13.5},
        "restored": {"2": 15.0},
        "failed": {"3": report.failed[3]},
    }


async def test_restore_bounded_by_its_budget() -> None:
    """A vehicle that never answers costs at most the budget, not attempts x timeout."""
    values = {2: 15.0, 3: 13.5, 4: 99.0}
    fake = await _fleet(values, {3: 1000}, set())
    async with asyncio.timeout(30), Network(QUIET) as net:
        await connect(net, fake, 2, 3, 4)
        keys = [net.fleet.get(s).key for s in (2, 3)]
        trims = await read_trims(net, keys)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        report = await restore_trims(net, trims, timeout_s=5.0, attempts=10, budget_s=0.5)
        took = loop.time() - t0
    fake.close()
    assert report.restored == {2: 15.0}
    assert report.failed == {3: "no answer within 0.5 s"}
    assert 0.5 <= took < 5.0, took


async def test_unreadable_trim_refuses_the_flight() -> None:
    fake = await _fleet({2: 15.0, 3: 13.5, 4: 99.0}, {}, {3})
    async with asyncio.timeout(30), Network(QUIET) as net:
        await connect(net, fake, 2, 3, 4)
        keys = [net.fleet.get(s).key for s in (2, 3, 4)]
        with pytest.raises(PreflightError) as info:
            await read_trims(net, keys)
    fake.close()
    text = str(info.value)
    assert text.startswith("vehicle 3: no PARAM_VALUE for FW_AIRSPD_TRIM after")
    assert "no vehicle was armed" in text and "vehicle 2" not in text
    assert not fake.of_type("PARAM_SET")  # nothing written

"""Preflight of a fixed wing (orchestrator/preflight.py) against a fake ArduPlane and a fake
PX4 fixed wing over loopback UDP: the failsafe set first, then take-off as each autopilot
does it (ArduPlane: TAKEOFF mode, never NAV_TAKEOFF), then GUIDED."""

from __future__ import annotations

import asyncio
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import Network
from gcs_alliance.orchestrator.preflight import PREARM_CHECK, preflight
from tests.link.fake_vehicle import FakeVehicle
from tests.link.test_loopback import QUIET, connect


def _plane(fake: FakeVehicle, sysid: int, takeoff_mode: int | None) -> None:
    """Echo every PARAM_SET; climb to 100 m when the take-off mode (or NAV_TAKEOFF) comes."""
    fake.systems[sysid].mav_type = mavlink.MAV_TYPE_FIXED_WING

    def param_set(f: FakeVehicle, m: Any) -> None:
        f.send(sysid, mavlink.MAVLink_param_value_message(
            m.param_id.encode(), m.param_value, m.param_type, 900, 1))  # fmt: skip

    def command(f: FakeVehicle, m: Any) -> None:
        f._on_command(m)
        takeoff = (m.command == mavlink.MAV_CMD_DO_SET_MODE and m.param2 == takeoff_mode) or (
            takeoff_mode is None and m.command == mavlink.MAV_CMD_NAV_TAKEOFF
        )
        if takeoff:
            f.local_position(sysid, 1200, 0.0, 0.0, -98.0, 20.0, 0.0, -5.0)

    fake.hooks["PARAM_SET"] = param_set
    fake.hooks["COMMAND_LONG"] = command


def _ready(fake: FakeVehicle, sysid: int) -> None:
    fake.send(sysid, mavlink.MAVLink_sys_status_message(
        PREARM_CHECK, PREARM_CHECK, PREARM_CHECK, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0))  # fmt: skip
    fake.local_position(sysid, 1000, 0.0, 0.0, 0.0)


def _commands(fake: FakeVehicle) -> list[tuple[int, float]]:
    return [(int(m.command), float(m.param2)) for m in fake.of_type("COMMAND_LONG")]


async def test_arduplane_takes_off_in_takeoff_mode_with_its_failsafe_set() -> None:
    fake = await FakeVehicle.start(4)
    _plane(fake, 4, takeoff_mode=13)
    said: list[str] = []
    async with asyncio.timeout(30), Network(QUIET) as net:
        await connect(net, fake, 4)
        got = net.expecting("SYS_STATUS", ref=4)
        _ready(fake, 4)
        await got.wait(5.0)
        key = net.fleet.get(4).key
        await preflight(net, [key], 100.0, say=said.append, climb_timeout_s=10.0,
                        gcs_loss=("rtl", 6.0))  # fmt: skip
        assert net.fleet.get(4).mode == "GUIDED"
    fake.close()
    params = [(m.param_id, m.param_value) for m in fake.of_type("PARAM_SET")]
    assert params == [("FS_GCS_ENABL", 1.0), ("FS_LONG_ACTN", 1.0), ("FS_LONG_TIMEOUT", 6.0),
                      ("TKOFF_ALT", 100.0)]  # fmt: skip
    cmds = _commands(fake)
    set_mode, arm = mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    assert [c for c in cmds if c[0] in (set_mode, arm)] == [
        (set_mode, 15.0),
        (arm, 0.0),
        (set_mode, 13.0),
        (set_mode, 15.0),
    ]  # GUIDED, arm, TAKEOFF, GUIDED after the climb
    assert all(c != mavlink.MAV_CMD_NAV_TAKEOFF for c, _ in cmds)  # ArduPlane refuses it
    assert any("GCS-loss failsafe rtl after 6 s" in s for s in said)


async def test_px4_fixed_wing_gets_its_data_link_failsafe_and_takes_off() -> None:
    fake = await FakeVehicle.start(5, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    _plane(fake, 5, takeoff_mode=None)
    async with asyncio.timeout(30), Network(QUIET) as net:
        await connect(net, fake, 5)
        got = net.expecting("SYS_STATUS", ref=5)
        _ready(fake, 5)
        await got.wait(5.0)
        await preflight(net, [net.fleet.get(5).key], 100.0, say=lambda _: None,
                        climb_timeout_s=10.0)  # fmt: skip
    fake.close()
    params = [m.param_id for m in fake.of_type("PARAM_SET")]
    assert params == ["NAV_DLL_ACT", "COM_DL_LOSS_T"]
    assert [c for c, _ in _commands(fake)] == [
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
        mavlink.MAV_CMD_NAV_TAKEOFF,
    ]


async def test_arduplane_prepared_again_takes_off_in_takeoff_mode_then_guided() -> None:
    """A plane back on the ground (a reboot): GUIDED, arm, TAKEOFF mode, GUIDED after the climb
    (prepare_again, as preflight; never NAV_TAKEOFF, which ArduPlane refuses)."""
    from gcs_alliance.orchestrator.preflight import prepare_again

    fake = await FakeVehicle.start(4)
    _plane(fake, 4, takeoff_mode=13)
    async with asyncio.timeout(30), Network(QUIET) as net:
        await connect(net, fake, 4)
        got = net.expecting("SYS_STATUS", ref=4)
        _ready(fake, 4)
        await got.wait(5.0)
        asyncio.get_running_loop().call_later(0.2, fake.heartbeat, 4)  # a HEARTBEAT of now
        steps = await prepare_again(net, net.fleet.get(4).key, 100.0, climb_timeout_s=10.0)
        assert net.fleet.get(4).mode == "GUIDED"
    fake.close()
    set_mode, arm = mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    cmds = _commands(fake)
    assert [c for c in cmds if c[0] in (set_mode, arm)] == [
        (set_mode, 15.0),
        (arm, 0.0),
        (set_mode, 13.0),
        (set_mode, 15.0),
    ]
    assert all(c != mavlink.MAV_CMD_NAV_TAKEOFF for c, _ in cmds)
    assert steps[-1] == "TAKEOFF -> GUIDED"

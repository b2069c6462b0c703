"""Fixed-wing guidance out (link/fixed_wing.py) over loopback UDP to a fake ArduPlane / PX4
fixed wing: which commands go out, with which params, and when (vehicle time)."""

from __future__ import annotations

import asyncio
import dataclasses
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.fixedwing import FixedWingLimits, fixed_wing_command
from gcs_alliance.fleet.state import GeoOrigin
from gcs_alliance.link import Network
from gcs_alliance.link.fixed_wing import FixedWingOutput
from gcs_alliance.link.messages import TYPE_MASK_POSITION
from tests.link.fake_vehicle import FakeVehicle
from tests.link.test_loopback import QUIET, connect

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
CONFIG = dataclasses.replace(QUIET, origin=ORIGIN)
LIMITS = FixedWingLimits(40 / 3.6, 60 / 3.6, max_bank_deg=30.0)
H, S, A = 43002, 43000, 43001


def _command(course_deg: float, speed: float, alt: float) -> Any:
    rad = np.radians(course_deg)
    v = np.array([[speed * np.cos(rad), speed * np.sin(rad)]])
    return fixed_wing_command(np.zeros((1, 2)), v, np.zeros((1, 2)), np.array([alt]), LIMITS)


def _guided(fake: FakeVehicle) -> list[tuple[int, Any]]:
    out = []
    for m in fake.received:
        if m.get_type() in ("COMMAND_LONG", "COMMAND_INT") and m.command in (H, S, A):
            out.append((m.command, m))
    return out


async def _settle(fake: FakeVehicle, count: int) -> list[tuple[int, Any]]:
    async with asyncio.timeout(10.0):
        while len(_guided(fake)) < count:
            fake.got.clear()
            await fake.got.wait()
    return _guided(fake)


async def test_ardupilot_commands_on_change_beyond_deadband_and_refresh() -> None:
    fake = await FakeVehicle.start(7)
    fake.systems[7].mav_type = mavlink.MAV_TYPE_FIXED_WING

    def deny_int(f: FakeVehicle, m: Any) -> None:  # COMMAND_INT: refused (counted as such)
        f.send(7, mavlink.MAVLink_command_ack_message(m.command, 2, 0, 0, 255, 190))

    fake.hooks["COMMAND_INT"] = deny_int
    async with asyncio.timeout(20), Network(CONFIG) as net:
        await connect(net, fake, 7)
        out = FixedWingOutput(net, [net.fleet.get(7).key])
        rows = np.array([0])
        assert out.send_ardupilot(rows, 0.0, _command(45.0, 13.0, 100.0)) == 3
        got = await _settle(fake, 3)
        by = {c: m for c, m in got}
        assert by[H].get_type() == "COMMAND_LONG"
        assert (by[H].param1, by[H].param2) == (0.0, pytest.approx(45.0, abs=1e-4))
        assert by[H].param3 == pytest.approx(0.05 / 0.7)  # the floor, over ArduPlane's response
        assert (by[S].param1, by[S].param2) == (0.0, pytest.approx(13.0, abs=1e-5))
        assert by[A].get_type() == "COMMAND_INT"
        assert by[A].frame == mavlink.MAV_FRAME_GLOBAL
        assert by[A].z == pytest.approx(588.0)  # origin 488 m AMSL + 100 m
        # 0.2 s later, a big change: under the 0.5 s gap, nothing
        assert out.send_ardupilot(rows, 0.2, _command(90.0, 16.0, 150.0)) == 0
        # 1 s: course +1.5 deg, speed +0.3, altitude +1: all inside the deadbands
        assert out.send_ardupilot(rows, 1.0, _command(46.5, 13.3, 101.0)) == 0
        # 2 s: course +5 degrees, speed +0.6: those two; the altitude is inside its deadband
        assert out.send_ardupilot(rows, 2.0, _command(50.0, 13.6, 101.0)) == 2
        got = await _settle(fake, 5)
        assert sorted(c for c, _ in got[3:]) == [S, H]
        # 5 s after the altitude was sent, unchanged: refreshed (a lost one is repaired)
        assert out.send_ardupilot(rows, 5.0, _command(50.0, 13.6, 101.0)) == 1
        got = await _settle(fake, 6)
        assert got[-1][0] == A
        async with asyncio.timeout(5.0):
            while out.acks["altitude_refused"] < 2 or out.acks["heading_accepted"] < 2:
                await asyncio.sleep(0.01)
        c = out.counters()
        assert c["heading_sent"] == 2 and c["speed_sent"] == 2 and c["altitude_sent"] == 2
        assert c["speed_accepted"] == 2 and c["altitude_refused"] == 2
        out.close()
    fake.close()


async def test_px4_gets_the_lookahead_target_in_its_local_frame() -> None:
    fake = await FakeVehicle.start(3, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    fake.systems[3].mav_type = mavlink.MAV_TYPE_FIXED_WING
    async with asyncio.timeout(20), Network(CONFIG) as net:
        await connect(net, fake, 3)
        got = net.expecting("LOCAL_POSITION_NED", ref=3)
        fake.local_position(3, 1000, 10.0, 20.0, -80.0, 12.5, 0.0, 0.0)
        await got.wait(5.0)
        out = FixedWingOutput(net, [net.fleet.get(3).key])
        # mission frame: the vehicle at (110, -30), 85 m up; local frame offset (-100, +50)
        pos = np.array([[110.0, -30.0]])
        v = np.array([[12.5, 0.0]])
        cmd = fixed_wing_command(pos, v, np.zeros((1, 2)), np.array([100.0]), LIMITS)
        assert out.send_px4(np.array([0]), 0.0, cmd, pos, np.array([85.0])) == 1
        (sp,) = await fake.wait_for("SET_POSITION_TARGET_LOCAL_NED", timeout=10.0)
        # the airspeed: FW_AIRSPD_TRIM (PX4 flies no DO_CHANGE_SPEED in offboard)
        (trim,) = await fake.wait_for("PARAM_SET", timeout=10.0)
        assert (trim.target_system, trim.param_id, trim.param_value) == (
            3, "FW_AIRSPD_TRIM", pytest.approx(12.5)
        )  # fmt: skip
        assert not fake.of_type("COMMAND_LONG")
        # 0.1 s later: the position again (a stream), the speed not (unchanged, under the gap)
        assert out.send_px4(np.array([0]), 0.1, cmd, pos, np.array([85.0])) == 1
        await fake.wait_for("SET_POSITION_TARGET_LOCAL_NED", count=2, timeout=10.0)
        # the echo is counted, and only of that parameter from that vehicle
        fake.send(3, mavlink.MAVLink_param_value_message(b"FW_AIRSPD_TRIM", 12.5, 9, 100, 7))
        fake.send(3, mavlink.MAVLink_param_value_message(b"FW_AIRSPD_MIN", 10.0, 9, 100, 6))
        async with asyncio.timeout(10.0):
            while out.trim_echoed < 1:
                await asyncio.sleep(0.01)
        # 0.15 m/s faster (past the 0.1 m/s deadband): not within the 1 s gap, then the trim
        faster = fixed_wing_command(pos, v * 1.012, np.zeros((1, 2)), np.array([100.0]), LIMITS)
        assert out.send_px4(np.array([0]), 0.7, faster, pos, np.array([85.0])) == 1
        assert out.trim_sent == 1
        assert out.send_px4(np.array([0]), 1.0, faster, pos, np.array([85.0])) == 1
        trims = await fake.wait_for("PARAM_SET", count=2, timeout=10.0)
        assert trims[-1].param_value == pytest.approx(12.65, abs=1e-3)
        c = out.counters()
        assert (c["airspeed_trim_sent"], c["airspeed_trim_echoed"]) == (2, 1)
        assert len(fake.of_type("PARAM_SET")) == 2
        assert sp.type_mask == TYPE_MASK_POSITION and sp.coordinate_frame == 1
        # 125 m ahead north in the mission frame -> local (10 + 125, 20); 15 m higher
        assert (sp.x, sp.y, sp.z) == (
            pytest.approx(135.0, abs=1e-3),
            pytest.approx(20.0, abs=1e-3),
            pytest.approx(-95.0, abs=1e-3),
        )
        out.close()
    fake.close()

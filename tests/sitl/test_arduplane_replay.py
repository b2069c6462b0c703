"""Replays of the recorded ArduPlane 4.7 SITL sessions (tests/data/ardupilot/plane_*.tlog)
against the mock's ArduPlane (issue 15).

The ground station's frames of a recording are sent to the mock byte for byte, each at the
vehicle time it was sent in the recording (the vehicle's own clock, time_boot_ms, as last
seen before it), so the mock is in the state ArduPlane was in (on the ground, taking off, in
the air, in GUIDED) when a request arrives. For every command and guided goto the mock must
answer what ArduPlane answered: COMMAND_ACK command and result, MISSION_ACK type; for every
parameter read of a parameter the mock serves, the value ArduPlane gave; a request ArduPlane
did not answer (a SET_MODE message, a velocity setpoint) gets no answer from the mock either.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.config import VehicleInit

from .conftest import connect
from .tlog import Frame, read_tlog

pytestmark = pytest.mark.network

HOME = (-35.363261, 149.1652299, 584.09)
RECORDED_SPEEDUP = 4.0  # the recordings ran ArduPlane SITL at speedup 4
ANSWERS = ("COMMAND_ACK", "MISSION_ACK")
REQUESTS = ("COMMAND_LONG", "COMMAND_INT", "MISSION_ITEM_INT", "SET_MODE",
            "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT")  # fmt: skip
WALL = 120.0


def answer_key(m: Any) -> tuple[Any, ...]:
    if m.get_type() == "COMMAND_ACK":
        return ("COMMAND_ACK", m.command, m.result, m.target_system, m.target_component)
    return ("MISSION_ACK", m.type, m.mission_type, m.target_system, m.target_component)


def send_times(frames: list[Frame]) -> list[tuple[float, Frame]]:
    """Each ground-station frame with the vehicle time it went out at: the last vehicle clock
    (time_boot_ms) seen before it, plus the wall time since then times the speedup."""
    out: list[tuple[float, Frame]] = []
    clock, clock_usec = 0.0, frames[0].usec
    for f in frames:
        if f.from_gcs:
            out.append((clock + (f.usec - clock_usec) * 1e-6 * RECORDED_SPEEDUP, f))
        elif getattr(f.msg, "time_boot_ms", None):
            clock, clock_usec = f.msg.time_boot_ms * 1e-3, f.usec
    return out


def recorded_exchanges(frames: list[Frame]) -> list[tuple[Frame, list[tuple[Any, ...]]]]:
    """Each request with the command/mission answers ArduPlane sent before the next request."""
    out: list[tuple[Frame, list[tuple[Any, ...]]]] = []
    for f in frames:
        t = f.msg.get_type()
        if f.from_gcs and t in REQUESTS:
            out.append((f, []))
        elif not f.from_gcs and t in ANSWERS and out:
            out[-1][1].append(answer_key(f.msg))
    return out


def recorded_params(frames: list[Frame]) -> dict[str, float | None]:
    """Each parameter read and the value ArduPlane answered (None: no answer)."""
    asked = [
        f.msg.param_id for f in frames if f.from_gcs and f.msg.get_type() == "PARAM_REQUEST_READ"
    ]
    got = {f.msg.param_id: f.msg.param_value for f in frames
           if not f.from_gcs and f.msg.get_type() == "PARAM_VALUE"}  # fmt: skip
    return {name: got.get(name) for name in asked}


@pytest.mark.parametrize("name", ["plane_takeoff_guided", "plane_guided_control", "plane_hold_rtl"])
async def test_mock_answers_what_arduplane_answered(name: str) -> None:
    frames = read_tlog(name)
    cfg = SwarmConfig(
        vehicles=[VehicleInit(1, kind="fixed_wing")], speedup=math.inf, origin=HOME,
        fixed_wing="plane", sim_rate_hz=20.0, ready_after_s=20.0,
    )  # fmt: skip
    async with Swarm(cfg) as swarm:
        c = await connect(swarm, 1, ask_streams=False)  # the recording asks for its own
        try:
            for t, f in send_times(frames):
                await swarm.wait_sim_time(t)
                c.send_raw(f.raw)
            await swarm.wait_sim_time(swarm.sim_time + 2.0)
            await c.flush(swarm, WALL)
        finally:
            c.close()
    got = [answer_key(m) for m in c.received if m.get_type() in ANSWERS]
    want = [a for _, answers in recorded_exchanges(frames) for a in answers]
    assert len(want) >= 10  # every recording has its mode changes, arming, commands
    assert got == want
    values = {m.param_id: m.param_value for m in c.received if m.get_type() == "PARAM_VALUE"}
    served = swarm.vehicle(1).params
    checked = 0
    for param, value in recorded_params(frames).items():
        if served.index_of(param) is None:
            assert value is None or param not in values, param
            continue
        assert values.get(param) == value, param
        checked += 1
    assert checked >= 1 or not recorded_params(frames)

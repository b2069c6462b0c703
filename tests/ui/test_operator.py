"""The operator's commands on a flight over UDP on the mock swarm (issue 12, item 2): pause
holds every vehicle and stops the mission clock, resume goes on, an objective added live is
partitioned through the core, abort sends every vehicle home; every command is an event of
the run record."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from gcs_alliance.orchestrator.operator import (
    CommandRefused,
    Operator,
    parse_command,
)
from tests.e2e.conftest import paper
from tests.ui.helpers import Seat, fly_seated

pytestmark = [pytest.mark.network, pytest.mark.slow]


def test_commands_are_validated_at_the_edge() -> None:
    assert parse_command({"kind": "abort"}).action == "rtl"  # type: ignore[union-attr]
    with pytest.raises(CommandRefused, match="action"):
        parse_command({"kind": "abort", "action": "explode"})
    with pytest.raises(CommandRefused):
        parse_command({"kind": "vehicle", "sysid": 0, "action": "land"})
    with pytest.raises(CommandRefused):
        parse_command({"kind": "pause", "extra": 1})
    with pytest.raises(CommandRefused):
        parse_command({"kind": "launch_missiles"})


async def test_no_command_before_the_mission_starts() -> None:
    op = Operator(paper())
    with pytest.raises(CommandRefused, match="not started"):
        await op.execute(parse_command({"kind": "pause"}))
    assert op.view() == {"running": False, "finished": False}


async def test_pause_resume_and_a_live_objective(tmp_path: Path) -> None:
    mission = paper()
    seat = Seat(mission)
    op = seat.operator
    flight = asyncio.create_task(fly_seated(seat, mission, tmp_path))
    try:
        await seat.wait_for(lambda: seat.count("alliance_formed") >= 2)
        out = await op.execute(parse_command({"kind": "pause"}))
        assert out.ok, out
        # the hold role: GUIDED with a position-hold target (never LOITER, which descends)
        assert set(seat.modes().values()) == {"GUIDED"}
        held = [seat.swarm.vehicle(k).last_setpoint for k in seat.swarm.keys]
        assert all(sp is not None and sp.type_mask == 0x0DF8 for sp in held)
        paused_t = op.loop.mission_time
        sim_t = seat.swarm.sim_time
        await seat.swarm.wait_sim_time(sim_t + 5.0, timeout=60.0)
        assert op.loop.mission_time == paused_t  # the mission clock stopped
        assert op.view()["paused"] is True
        with pytest.raises(CommandRefused, match="already paused"):
            await op.execute(parse_command({"kind": "pause"}))
        assert (await op.execute(parse_command({"kind": "resume"}))).ok
        assert set(seat.modes().values()) == {"GUIDED"}
        with pytest.raises(CommandRefused):  # inside the file's rules: required UAVs >= 1
            await op.execute(parse_command({"kind": "add_objective", "position_m": [0, 0]}))
        bad = {"kind": "add_objective", "position_m": [1e6, 0], "required_uavs": 2}
        bad["task"] = {"kind": "orbit", "orbit_radius_m": 500, "duration_s": 10}
        with pytest.raises(CommandRefused, match="orbit_radius_m"):
            await op.execute(parse_command(bad))
        add = {"kind": "add_objective", "position_m": [2500, 500], "required_uavs": 1}
        add["name"] = "C"
        assert (await op.execute(parse_command(add))).ok
        await seat.wait_for(
            lambda: any(e.kind == "alliance_formed" and "for C" in e.message for e in seat.events)
        )
        out = await op.execute(parse_command({"kind": "abort", "action": "rtl"}))
        assert out.ok, out
        assert set(seat.modes().values()) == {"RTL"}
        async with asyncio.timeout(60):
            result = await flight
    finally:
        flight.cancel()
    assert not result.completed
    assert op.finished and op.loop is None
    with pytest.raises(CommandRefused, match="over"):
        await op.execute(parse_command({"kind": "resume"}))
    recorded = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    ops = [r for r in recorded if r["kind"] == "operator_command"]
    kinds = [r["command"]["kind"] for r in ops]
    assert kinds == ["pause", "resume", "add_objective", "abort"]
    assert all(r["ok"] for r in ops)
    assert ops[0]["acks"] == {str(s): "OK" for s in mission.sysids}
    # paused for >= 5 s of vehicle time, yet the mission's clock went on from where it stopped
    t = [r["time_s"] for r in recorded]
    assert t == sorted(t)

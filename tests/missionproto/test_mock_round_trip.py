"""The mission-protocol client against sitl_mock over loopback UDP: round trips for the whole
fleet, packet loss, and every mission-protocol fault the mock can produce. Loss and faults run
on the PX4 personality, whose server stores a mission only once it is complete; ArduPilot writes
items as they arrive (tests/sitl/test_ardupilot_missions.py)."""

from __future__ import annotations

import asyncio
import dataclasses
from typing import Any

import pytest

from gcs_alliance.errors import MissionProtocolError
from gcs_alliance.mission.fallback import FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_WAYPOINT
from gcs_alliance.mission.items import Item, same_items
from gcs_alliance.missionproto.protocol import (
    UPLOAD_ATTEMPTS,
    clear,
    download,
    fallback_plans,
    upload,
    upload_fleet,
)
from gcs_alliance.missionproto.transaction import Policy

from .conftest import connected, held_by, mock_swarm, small_mission

pytestmark = pytest.mark.network

FAST = Policy(timeout_s=0.2, retries=2)


def waypoints(n: int, mission_type: int = 0) -> tuple[Item, ...]:
    return tuple(
        Item(
            k,
            FRAME_GLOBAL_RELATIVE_ALT_INT,
            NAV_WAYPOINT,
            int(k == 0),
            1,
            0.0,
            2.0,
            0.0,
            0.0,
            473977420 + 100 * k,
            85455940 + 70 * k,
            20.0 + k % 7,
            mission_type,
        )
        for k in range(n)
    )


def stored(swarm: object, sysid: int, mission_type: int) -> tuple[Item, ...]:
    """What the mock vehicle holds, as our Items."""
    items = swarm.vehicle(sysid).mission.missions[mission_type]  # type: ignore[attr-defined]
    return tuple(Item(**dataclasses.asdict(it)) for it in items)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_fleet_round_trip_field_for_field(autopilot: str) -> None:
    m = small_mission()
    async with mock_swarm(m, autopilot=autopilot) as swarm, connected(swarm) as net:
        plans = fallback_plans(net, m.sysids, m, geodesy="flat")
        seen: dict[Any, tuple[int, int]] = {}
        async with asyncio.timeout(20):
            reports = await upload_fleet(
                net, plans, on_progress=lambda s, t, d, n: seen.__setitem__(s, (d, n))
            )
        assert all(r.ok for r in reports.values()), reports
        assert sorted(reports) == list(m.sysids)
        assert {s: r.items for s, r in reports.items()} == {
            s: {"MISSION": 6 if autopilot == "ardupilot" else 5, "FENCE": 4, "RALLY": 2}
            for s in m.sysids
        }
        assert all(d == n for d, n in seen.values()) and sorted(seen) == list(m.sysids)

        async def download_all(s: int) -> dict[int, tuple[Item, ...]]:
            return {mtype: await download(net, s, mtype) for mtype in plans[s]}

        async with asyncio.timeout(20), asyncio.TaskGroup() as tg:  # 5 vehicles at once
            tasks = {s: tg.create_task(download_all(s)) for s in m.sysids}
        for s in m.sysids:
            for mtype, items in plans[s].items():
                want = held_by(swarm, s, mtype, items)
                assert same_items(tasks[s].result()[mtype], want), (s, mtype)
                assert same_items(stored(swarm, s, mtype), want)
        # ArduPilot keeps item 0 for home; the route starts with the take-off after it
        first = plans[1][0][1 if autopilot == "ardupilot" else 0]
        assert first.command == 22 and first.frame == FRAME_GLOBAL_RELATIVE_ALT_INT


async def test_clear_then_download_is_empty() -> None:
    async with mock_swarm() as swarm, connected(swarm) as net:
        async with asyncio.timeout(20):
            await upload(net, 2, waypoints(5))
            await upload(net, 2, waypoints(3, 1), mission_type=1)
            await clear(net, 2)
            assert await download(net, 2, 0) == ()
            assert await download(net, 2, 1) == ()
        assert stored(swarm, 2, 0) == () and stored(swarm, 2, 1) == ()


async def test_lossy_link_100_items_identical_or_clear_failure() -> None:
    """20 % loss each way: the 100-item mission arrives identical, or the upload fails after
    its retry budget with a clear error; the vehicle never holds a half-written mission."""
    items = waypoints(100)
    async with mock_swarm(speedup=5.0, autopilot="px4") as swarm, connected(swarm) as net:
        swarm.faults(3).set(loss=0.2)
        policy = Policy(timeout_s=0.15, retries=5)
        outcome: str
        async with asyncio.timeout(60):
            try:
                tx = await upload(net, 3, items, policy=policy)
                outcome = f"ok after {tx.resends} resends"
            except MissionProtocolError as exc:
                outcome = str(exc)
        held = stored(swarm, 3, 0)
        if outcome.startswith("ok"):
            assert same_items(held, items)
            assert tx.resends > 0  # the loss was real and retried
        else:
            assert "no answer from the vehicle" in outcome and "6 x 0.15 s" in outcome
            assert held == ()  # the old (empty) mission is kept, not a part of the new one
        assert swarm.counters(3)["dropped_by_fault"] > 20
        swarm.faults(3).clear()
        async with asyncio.timeout(20):
            back = await download(net, 3, 0)
        assert same_items(back, held)
        print(f"20% loss, 100 items: {outcome}")


async def test_budget_too_small_under_loss_fails_clearly_never_half_written() -> None:
    items = waypoints(100)
    async with mock_swarm(speedup=5.0, autopilot="px4") as swarm, connected(swarm) as net:
        swarm.faults(4).set(loss=0.5)
        with pytest.raises(MissionProtocolError) as info:
            async with asyncio.timeout(30):
                await upload(net, 4, items, policy=Policy(timeout_s=0.1, retries=0))
        assert "no answer from the vehicle" in str(info.value)
        assert "1 x 0.1 s" in str(info.value)
        assert stored(swarm, 4, 0) == ()


FAULTS = [
    # (fault, seq, times it fires (-1 always), expected error substring or None for success)
    ("no_response", 0, -1, "no answer from the vehicle: waited for the first MISSION_REQUEST"),
    ("wrong_seq", 2, 1, None),
    ("wrong_seq", 2, -1, "vehicle keeps asking for items out of order"),
    ("out_of_range_seq", 2, -1, "vehicle requested item 10 of a 5-item MISSION (out of range)"),
    ("nack_item", 2, -1, "vehicle refused item 2: MAV_MISSION_ERROR"),
    (
        "cancel_item",
        2,
        -1,
        "vehicle cancelled the upload at item 2: MAV_MISSION_OPERATION_CANCELLED",
    ),
    ("early_ack", 2, -1, "vehicle acknowledged after 3 of 5 items"),
    ("duplicate_ack", 0, -1, None),
    ("wrong_mission_type", 0, -1, "with mission_type FENCE (expected mission_type MISSION)"),
]
IDS = [f"{f[0]}{'' if f[2] < 0 else '_once'}" for f in FAULTS]


@pytest.mark.parametrize(("fault", "seq", "count", "expected"), FAULTS, ids=IDS)
async def test_mission_fault_has_a_clear_outcome(
    fault: str, seq: int, count: int, expected: str | None
) -> None:
    items = waypoints(5)
    async with mock_swarm(autopilot="px4") as swarm, connected(swarm) as net:
        swarm.faults(2).set(mission_fault=fault, mission_fault_seq=seq, mission_fault_count=count)
        async with asyncio.timeout(20):
            if expected is None:
                tx = await upload(net, 2, items, policy=FAST)
                assert tx.ok and same_items(stored(swarm, 2, 0), items)
                if fault == "wrong_seq":
                    assert tx.out_of_order == 2  # asked 3 after 1, then 2 after 3: both answered
            else:
                with pytest.raises(MissionProtocolError) as info:
                    await upload(net, 2, items, policy=FAST)
                assert expected in str(info.value)
                assert str(info.value).startswith("vehicle 2: mission upload (MISSION) failed: ")
        assert swarm.counters(2)["mission_faults_fired"] >= 1
        swarm.faults(2).clear()
        # whatever happened, the next transaction with that vehicle works
        async with asyncio.timeout(20):
            await upload(net, 2, items, policy=FAST)
            assert same_items(await download(net, 2, 0, policy=FAST), items)


async def test_fleet_report_names_the_failed_vehicle_only() -> None:
    m = small_mission()
    async with mock_swarm(m) as swarm, connected(swarm) as net:
        swarm.faults(4).set(mission_fault="nack_item", mission_fault_seq=1)
        plans = fallback_plans(net, m.sysids, m, geodesy="flat")
        async with asyncio.timeout(20):
            reports = await upload_fleet(net, plans, FAST)
        assert [s for s, r in reports.items() if not r.ok] == [4]
        assert (
            "MISSION upload failed: vehicle refused item 1: MAV_MISSION_ERROR" in reports[4].error
        )
        assert reports[4].items == {}


GAVE_UP = {
    "cancel_item": "vehicle cancelled the upload at item 1: MAV_MISSION_OPERATION_CANCELLED",
    "silent_item": "no answer from the vehicle: waited for a MISSION_REQUEST or MISSION_ACK "
    "after item 1 of",
}


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
@pytest.mark.parametrize("times", [2, -1])
@pytest.mark.parametrize("fault", sorted(GAVE_UP))
async def test_a_fleet_upload_the_vehicle_gave_up_is_sent_again(
    autopilot: str, times: int, fault: str
) -> None:
    """A vehicle that gives up an upload (ArduPilot's timeout: 8 s without the next item, on a
    lossy link), saying so or with its cancel lost (silent after it had asked for items), gets
    the whole upload again, UPLOAD_ATTEMPTS in all: twice, the third arrives; every time, the
    report says so after the third."""
    m = small_mission()
    async with mock_swarm(m, autopilot=autopilot) as swarm, connected(swarm) as net:
        swarm.faults(4).set(mission_fault=fault, mission_fault_seq=1, mission_fault_count=times)
        plans = fallback_plans(net, m.sysids, m, geodesy="flat")
        async with asyncio.timeout(30):
            reports = await upload_fleet(net, plans, FAST)
        assert UPLOAD_ATTEMPTS == 3
        fired = swarm.counters(4)["mission_faults_fired"]
        if times > 0:
            assert all(r.ok for r in reports.values()), reports[4].error
            assert fired == 2
            for mtype, items in plans[4].items():
                assert same_items(stored(swarm, 4, mtype), held_by(swarm, 4, mtype, items))
        else:
            assert [s for s, r in reports.items() if not r.ok] == [4]
            assert fired == UPLOAD_ATTEMPTS
            assert f"MISSION upload failed: {GAVE_UP[fault]}" in reports[4].error


@pytest.mark.parametrize("keep_partial", [False, True])
async def test_after_a_refused_upload_the_report_says_what_the_vehicle_holds(
    keep_partial: bool,
) -> None:
    """sitl_mock keeps the old mission on a failed upload (as PX4); ArduPilot would hold the
    items before the refused one. Either way the report says how many it holds and, unless
    keep_partial, the ground station clears them."""
    m = small_mission()
    async with mock_swarm(m) as swarm, connected(swarm) as net, asyncio.timeout(30):
        old = waypoints(4)
        await upload(net, 4, old, policy=FAST)
        swarm.faults(4).set(mission_fault="nack_item", mission_fault_seq=1)
        plans = fallback_plans(net, m.sysids, m, geodesy="flat")
        reports = await upload_fleet(net, plans, FAST, keep_partial=keep_partial)
        r = reports[4]
        assert not r.ok and r.held == 4 and r.cleared is not keep_partial
        said = "kept (--keep-partial)" if keep_partial else "cleared"
        assert r.error.endswith(f"it holds 4 MISSION item(s); {said}")
        swarm.faults(4).clear()
        assert len(stored(swarm, 4, 0)) == (4 if keep_partial else 0)
        assert all(reports[s].ok and reports[s].held is None for s in m.sysids if s != 4)

"""The control loop's clocks (orchestrator/clocks.py) without sockets: the clock gate wakes the
loop when half the live vehicles have reported the tick's time, a sample is due a setpoint 0.75
period after the one its last setpoint used, one bogus time never carries the clocks away, and
a clock that stood still moves the bases on by the vehicle time that went by."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from gcs_alliance.fleet.state import Fleet, FleetConfig
from gcs_alliance.orchestrator.clocks import CLOCK_HORIZON_PERIODS, LoopClocks

DT = 0.1
LINK = SimpleNamespace(id=0)


def _clocks(n: int = 4, on_arrival: bool = True) -> LoopClocks:
    """``n`` vehicles (sysids 1..n) on link 0, their clocks at 100 s at mission time 0."""
    fleet = Fleet(FleetConfig(position_source="local"))
    for s in range(1, n + 1):
        fleet.add(0, s, 1, ("127.0.0.1", 5760 + s), 0.0)
    net = SimpleNamespace(fleet=fleet)
    keys = [fleet.get(s).key for s in range(1, n + 1)]
    clocks = LoopClocks(
        net,  # type: ignore[arg-type]
        keys,
        DT,
        on_arrival=on_arrival,
        gate_timeout_s=30.0,
        outage_quiet_s=1.5,
    )
    clocks.start(np.full(n, 100.0))
    return clocks


def _position(clocks: LoopClocks, sysid: int, mission_t: float) -> None:
    """A position message of ``sysid`` at ``mission_t`` (its clock: 100 s + mission_t)."""
    msg: Any = SimpleNamespace(
        time_boot_ms=round((100.0 + mission_t) * 1000), get_srcSystem=lambda: sysid
    )
    clocks.poke(msg, LINK)


async def test_the_gate_opens_when_half_the_live_vehicles_reach_the_tick() -> None:
    clocks = _clocks(4)
    gate = asyncio.create_task(clocks.wait_for(1.0, live=4))
    await asyncio.sleep(0)  # the gate is set for mission time 1.0, 2 of 4 vehicles
    _position(clocks, 1, 0.9)
    _position(clocks, 2, 0.95)
    _position(clocks, 1, 0.99)
    assert not clocks.telemetry.is_set() and not gate.done()
    _position(clocks, 3, 1.0)
    _position(clocks, 3, 1.1)  # the same vehicle twice counts once
    assert not clocks.telemetry.is_set()
    _position(clocks, 4, 1.05)
    assert clocks.telemetry.is_set()
    async with asyncio.timeout(10.0):
        await gate


def test_a_sample_is_due_a_setpoint_three_quarters_of_a_period_after_the_last() -> None:
    clocks = _clocks(2)
    clocks.served_t[0] = 1.0
    _position(clocks, 1, 1.0 + 0.7 * DT)
    assert clocks.pending == set() and not clocks.arrived.is_set()
    _position(clocks, 1, 1.0 + 0.75 * DT)
    _position(clocks, 2, 0.5)  # never served: due
    assert clocks.pending == {0, 1} and clocks.arrived.is_set()
    rows, t = clocks.take_due()
    assert sorted(rows.tolist()) == [0, 1] and clocks.pending == set()
    # the newest due sample's time, but never more than two periods past the last tick
    assert t == pytest.approx(2 * DT)
    clocks.last_tick_t = 1.0
    _position(clocks, 1, 1.1)
    assert clocks.take_due()[1] == pytest.approx(1.1)
    _position(clocks, 1, 1.5)
    assert clocks.take_due()[1] == pytest.approx(1.2)  # two periods past the last tick
    assert clocks.take_due()[1] == pytest.approx(1.0)  # the newest time is used once
    _position(clocks, 2, 0.5)  # due, but older than the last tick: the tick's time
    assert clocks.take_due()[1] == pytest.approx(1.0)


def test_one_bogus_time_never_carries_the_clocks_away() -> None:
    clocks = _clocks(1)
    clocks.last_tick_t = 10.0
    far = 10.0 + (CLOCK_HORIZON_PERIODS + 1) * DT
    _position(clocks, 1, far)  # far past the last tick: not due, the refresh clock untouched
    assert clocks.pending == set()
    clocks.served_t[0] = far + 1.0  # as if a setpoint had used a bogus time
    _position(clocks, 1, 10.1)  # a served time far in this sample's future is forgotten
    assert clocks.served_t[0] == -np.inf and clocks.pending == {0}


def test_send_at_tick_queues_nothing_for_the_refresher() -> None:
    clocks = _clocks(2, on_arrival=False)
    _position(clocks, 1, 0.5)
    assert clocks.pending == set() and not clocks.arrived.is_set()


def test_the_tick_sends_to_the_overdue_and_forgets_sent_times_ahead_of_it() -> None:
    alive = np.array([True, True, True, False])
    none = np.zeros(4, dtype=bool)
    clocks = _clocks(4)
    clocks.sent_at[:] = [0.95, 0.8, 5.0, 0.0]
    assert clocks.due_at_tick(1.0, alive, none).tolist() == [False, True, False, False]
    assert clocks.sent_at.tolist() == [0.95, 0.8, 1.0, 0.0]
    assert clocks.due_at_tick(1.15, alive, none).tolist() == [True, True, True, False]
    # never one an outage covers (overdue as it is: it gets no refresh), in either mode
    covered = np.array([False, True, False, False])
    assert clocks.due_at_tick(1.3, alive, covered).tolist() == [True, False, True, False]
    at_tick = _clocks(4, on_arrival=False)
    assert at_tick.due_at_tick(1.0, alive, covered).tolist() == [True, False, True, False]


def test_a_clock_that_stood_still_moves_the_bases_on() -> None:
    clocks = _clocks(3)
    # paused at mission time 2.0; the vehicles' clocks went on to 7.0 and 7.2 (median 7.1;
    # the third not seen): the mission resumes one period after the pause
    clocks.stood_still(np.array([7.0, 7.2, np.nan]), since=2.0)
    np.testing.assert_allclose(clocks.base, 100.0 + 7.1 - 2.0 - DT)
    clocks.last_tick_t = 2.0
    _position(clocks, 1, 7.1)  # the per-message path reads the moved base too
    assert clocks.take_due()[1] == pytest.approx(2.0 + DT)


def test_after_an_outage_of_all_the_clock_moves_on_once_positions_come_back() -> None:
    clocks = _clocks(2)
    clocks.outage_from = 3.0
    vehicle_time = np.array([103.5, np.nan])
    same = clocks.after_outage(vehicle_time, vehicle_time - clocks.base)
    assert clocks.outage_from == 3.0 and same[0] == pytest.approx(3.5)  # within quiet / 2
    vehicle_time = np.array([110.0, np.nan])
    mission_t = clocks.after_outage(vehicle_time, vehicle_time - clocks.base)
    assert clocks.outage_from is None
    assert mission_t[0] == pytest.approx(3.0 + DT)  # resumes where it stood, one period on


def test_the_refresh_gap_follows_the_vehicle_clock_rate() -> None:
    clocks = _clocks(1)
    first = clocks.gap_wall_s
    for i in range(5):  # vehicle time runs 20 times faster than wall time
        clocks.ticked(i * DT, 50.0 + i * DT / 20)
    assert clocks.last_tick_t == pytest.approx(4 * DT)
    assert clocks.gap_wall_s == pytest.approx(first / 20)

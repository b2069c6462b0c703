"""GCS loss end to end: fly the mock fleet with a Network, prepare the failsafe (fallback
routes + parameters), stop the Network (the ground station dies) and watch each vehicle switch
to the configured action within the timeout; for continue_mission, fly its fallback route to
its objective and then to the regroup point. Waits are on the mock's sim clock."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator

import numpy as np
import pytest

from gcs_alliance.link import Network
from gcs_alliance.mission import Mission
from gcs_alliance.mission.fallback import fallback_routes
from gcs_alliance.missionproto.protocol import ParamSetting, prepare_failsafe, set_param
from sitl_mock import Swarm

from .conftest import connected, mock_swarm, small_mission

pytestmark = [pytest.mark.network, pytest.mark.slow]

SPEEDUP = 20.0
ALT = 30.0
EXPECTED_MODE = {
    ("ardupilot", "continue_mission"): "AUTO",
    ("ardupilot", "rtl"): "RTL",
    ("ardupilot", "land"): "LAND",
    ("ardupilot", "hold"): "BRAKE",
    ("px4", "continue_mission"): "MISSION",
    ("px4", "rtl"): "RTL",
    ("px4", "land"): "LAND",
    ("px4", "hold"): "HOLD",
}


def with_failsafe(m: Mission, action: str) -> Mission:
    assert m.failsafe is not None
    return m.model_copy(update={"failsafe": m.failsafe.model_copy(update={"on_gcs_loss": action})})


async def wait_until(swarm: Swarm, cond: object, *, sim_s: float, step: float = 0.25) -> float:
    """Advance in sim-time steps until ``cond()`` holds; the sim time it did, or fail."""
    t_end = swarm.sim_time + sim_s
    while swarm.sim_time < t_end:
        if cond():  # type: ignore[operator]
            return swarm.sim_time
        await swarm.wait_sim_time(swarm.sim_time + step, timeout=10)
    raise AssertionError(f"condition not met within {sim_s} sim s")


@contextlib.asynccontextmanager
async def setpoint_stream(net: Network, sysids: list[int]) -> AsyncIterator[None]:
    """PX4 leaves OFFBOARD without a steady stream: 50 Hz wall (2.5 Hz sim at speedup 20)."""

    async def stream() -> None:
        while True:
            for s in sysids:
                net.setpoints.send(s, velocity=(1.0, 0.0, 0.0))
            await asyncio.sleep(0.02)

    task = asyncio.get_running_loop().create_task(stream())
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def fly(net: Network, swarm: Swarm, sysids: list[int], autopilot: str) -> None:
    """Guided flight: GUIDED (ArduPilot), arm, take off, a few velocity setpoints."""
    await swarm.wait_sim_time(swarm.cfg.ready_after_s + 0.5, timeout=10)

    async def one(s: int) -> None:
        if autopilot == "ardupilot":
            await net.commands.set_mode(s, "GUIDED")
        await net.commands.arm(s)
        await net.commands.takeoff(s, ALT)

    async with asyncio.TaskGroup() as tg:
        for s in sysids:
            tg.create_task(one(s))
    rows = [swarm.keys.index(s) for s in sysids]
    await wait_until(swarm, lambda: bool(np.all(-swarm.true_state().positions[rows, 2] > ALT - 2)),
                     sim_s=60)  # fmt: skip
    for s in sysids:
        net.setpoints.send(s, velocity=(1.0, 0.5, 0.0))


@pytest.mark.parametrize(("autopilot", "action"), sorted(EXPECTED_MODE))
async def test_gcs_loss_switches_to_the_configured_action(autopilot: str, action: str) -> None:
    m = with_failsafe(small_mission(), action)
    sysids = [1, 2]
    assert m.failsafe is not None
    async with mock_swarm(m, autopilot=autopilot, speedup=SPEEDUP) as swarm:
        async with asyncio.timeout(60):
            async with connected(swarm) as net:
                await fly(net, swarm, sysids, autopilot)
                async with setpoint_stream(net, sysids):
                    if autopilot == "px4":
                        # the stream is wall-clock, PX4's offboard timeout sim time: widen it
                        for s in sysids:
                            await set_param(net, s, ParamSetting("COM_OF_LOSS_T", 2.0))
                        await swarm.wait_sim_time(swarm.sim_time + 1.5, timeout=10)
                        for s in sysids:
                            await net.commands.set_mode(s, "OFFBOARD")
                    reports = await prepare_failsafe(net, sysids, m, geodesy="flat")
                    assert swarm.true_state().modes[0] in ("GUIDED", "OFFBOARD")
                assert all(r.ok for r in reports.values()), reports
                want = ("NAV_DLL_ACT", "COM_DL_LOSS_T") if autopilot == "px4" else (
                    "FS_GCS_ENABLE", "FS_GCS_TIMEOUT")  # fmt: skip
                assert tuple(reports[1].params)[:2] == want
                assert reports[1].params[want[1]] == m.failsafe.timeout_s
            t_dead = swarm.sim_time  # the Network is gone: no more GCS messages
            rows = [swarm.keys.index(s) for s in sysids]
            expected = EXPECTED_MODE[(autopilot, action)]

            def switched() -> bool:
                modes = swarm.true_state().modes
                return all(modes[r] == expected for r in rows) and all(
                    swarm.counters(s)["gcs_failsafes"] == 1 for s in sysids
                )

            t = await wait_until(swarm, switched, sim_s=m.failsafe.timeout_s + 5, step=0.1)
        assert t - t_dead <= m.failsafe.timeout_s + 1.0
        print(f"{autopilot} {action}: {expected} {t - t_dead:.1f} sim s after the GCS stopped")


async def test_gcs_loss_continue_mission_flies_objective_then_regroup() -> None:
    m = small_mission()
    assert m.failsafe is not None and m.failsafe.on_gcs_loss == "continue_mission"
    sysids = list(m.sysids)
    routes = fallback_routes(m)
    async with mock_swarm(m, autopilot="ardupilot", speedup=SPEEDUP) as swarm:
        async with asyncio.timeout(90):
            async with connected(swarm) as net:
                await fly(net, swarm, sysids, "ardupilot")
                reports = await prepare_failsafe(net, sysids, m, geodesy="flat")
                assert all(r.ok for r in reports.values()), reports
            t_dead = swarm.sim_time
            rows = {s: swarm.keys.index(s) for s in sysids}
            objective = {
                s: next((w.north, w.east) for w in r.waypoints if w.kind == "loiter_time")
                for s, r in routes.items()
            }
            regroup = {s: (r.waypoints[-2].north, r.waypoints[-2].east) for s, r in routes.items()}
            reached_objective: dict[int, float] = {}
            reached_regroup: dict[int, float] = {}
            switched: dict[int, float] = {}

            def progress() -> bool:
                st = swarm.true_state()
                for s, i in rows.items():
                    if st.modes[i] == "AUTO":
                        switched.setdefault(s, swarm.sim_time)
                    p = st.positions[i, :2]
                    if math.dist(p, objective[s]) < 10.0:
                        reached_objective.setdefault(s, swarm.sim_time)
                    if s in reached_objective and math.dist(p, regroup[s]) < 10.0:
                        reached_regroup.setdefault(s, swarm.sim_time)
                return len(reached_regroup) == len(sysids)

            await wait_until(swarm, progress, sim_s=200, step=0.2)
        assert all(t - t_dead <= m.failsafe.timeout_s + 1.0 for t in switched.values()), switched
        assert all(reached_regroup[s] > reached_objective[s] + 7.9 for s in sysids)  # loiter 8 s
        assert swarm.counters(1)["fence_breaches"] == 0
        worst = max(reached_regroup.values()) - t_dead
        print(f"continue_mission: every vehicle at its regroup slot {worst:.0f} sim s after loss")

"""End-to-end: the ground station against sitl_mock over real UDP on 127.0.0.1."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.cli.demo import fly_on_mock
from gcs_alliance.core.phases import Event
from gcs_alliance.mission import Mission, load_mission
from gcs_alliance.orchestrator.options import FlightOptions, FlightResult
from gcs_alliance.record.run import RunData, read_run
from gcs_alliance.sim.engine import simulate

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper_drones2022.yaml"
SPEEDUP = 20.0
#: wall; the paper mission takes ~30-45 s at 20x on a quiet machine. 240 s was too short once:
#: a suite run with the cores shared three ways (40 min instead of 14) took longer for the
#: faults and the signing flights. The e2e and UI tests get a 900 s pytest timeout to match
#: (tests/conftest.py), unless they set their own.
FLIGHT_TIMEOUT_S = 480.0


def paper() -> Mission:
    return load_mission(PAPER)


async def fly_on_swarm(
    mission: Mission,
    out: Path,
    *,
    autopilot: str = "ardupilot",
    fixed_wing: str = "copter",
    speedup: float = SPEEDUP,
    setup: Callable[[Any], None] | None = None,
    on_event: Callable[[Any, Event], None] | None = None,
    timeout_s: float = FLIGHT_TIMEOUT_S,
    **option_overrides: Any,
) -> tuple[FlightResult, Any]:
    """`demo`'s :func:`fly_on_mock` under a wall-clock bound (``timeout_s``), with
    test-friendly timeouts; ``on_event(swarm, event)`` sees the swarm so that it can inject
    faults mid-flight."""
    swarms: list[Any] = []

    def keep(swarm: Any) -> None:
        swarms.append(swarm)
        if setup is not None:
            setup(swarm)

    handler = None if on_event is None else (lambda e: on_event(swarms[0], e))
    options = FlightOptions(
        urls=(), out_dir=out, discover_timeout_s=20.0, climb_timeout_s=60.0, **option_overrides
    )
    async with asyncio.timeout(timeout_s):
        return await fly_on_mock(
            mission,
            out,
            speedup=speedup,
            autopilot=autopilot,
            fixed_wing=fixed_wing,
            options=options,
            setup=keep,
            on_event=handler,
        )


DECISIONS = ("alliance_formed", "task_started", "task_done", "regrouped")


def _decisions(run: RunData) -> list[tuple[str, Any, float]]:
    return [
        (e["kind"], e.get("objective"), e["time_s"]) for e in run.events if e["kind"] in DECISIONS
    ]


def _same_decisions(
    a: list[tuple[str, Any, float]], b: list[tuple[str, Any, float]], tolerance_s: float
) -> None:
    """The same decisions (kind, objective), the k-th of each in one run paired with the k-th
    in the other, at times within ``tolerance_s``, in the same order but for ties: two
    decisions may come in either order only if they are within ``tolerance_s`` of each other
    (two alliances reaching their zones in the same second)."""
    assert sorted(x[:2] for x in a) == sorted(x[:2] for x in b)
    seen: dict[tuple[str, Any], int] = {}
    times_b: dict[tuple[str, Any, int], float] = {}
    for kind, subject, t in b:
        k = seen[(kind, subject)] = seen.get((kind, subject), -1) + 1
        times_b[(kind, subject, k)] = t
    seen.clear()
    pairs = []
    for kind, subject, t in a:
        k = seen[(kind, subject)] = seen.get((kind, subject), -1) + 1
        pairs.append((t, times_b[(kind, subject, k)], (kind, subject)))
    for ta, tb, what in pairs:
        assert abs(ta - tb) <= tolerance_s, (what, ta, tb)
    for i, (ta, tb, what) in enumerate(pairs):
        for ta2, tb2, what2 in pairs[i + 1 :]:
            if tb2 < tb:  # the other run has them the other way round: only a tie may
                assert ta2 - ta <= tolerance_s, (what, what2, ta, ta2, tb, tb2)


def _alliances(run: RunData) -> list[tuple[str, list[int], int]]:
    return [
        (e["objective"], e["members"], e["leader"])
        for e in run.events
        if e["kind"] == "alliance_formed"
    ]


def assert_agrees_with_simulate(
    mission: Mission,
    run_dir: Path,
    out: Path,
    *,
    event_time_tolerance_s: float,
    median_deviation_m: float,
    max_deviation_m: float,
) -> None:
    """A flight over MAVLink (its run directory ``run_dir``) against ``simulate`` of the same
    mission replayed into ``out`` from the state the ground station started the mission in
    (the first recorded snapshot), as docs/ground-station.md ("Agreement with simulate")
    describes: the same decisions (events, alliances, leaders) in the same order at vehicle
    times within ``event_time_tolerance_s``; horizontal positions at equal mission times (the
    simulation has a row every control period, the ground station may have skipped some) up
    to the end of the shorter run, with a median and a maximum deviation in metres below the
    given bounds."""
    gcs = read_run(run_dir)
    pos0 = np.stack([gcs.vcol("north_m")[0], gcs.vcol("east_m")[0]], axis=1)
    vel0 = np.stack([gcs.vcol("vn_mps")[0], gcs.vcol("ve_mps")[0]], axis=1)
    simulate(mission, out, initial=(pos0, vel0))
    sim = read_run(out)
    _same_decisions(_decisions(gcs), _decisions(sim), event_time_tolerance_s)
    assert sorted(_alliances(gcs)) == sorted(_alliances(sim))
    rows = np.rint(gcs.time * mission.control.rate_hz).astype(int)
    both = rows < sim.time.size
    g_rows, s_rows = np.flatnonzero(both), rows[both]
    np.testing.assert_allclose(gcs.time[g_rows], sim.time[s_rows], atol=1e-6)
    dev = np.hypot(
        gcs.vcol("north_m")[g_rows] - sim.vcol("north_m")[s_rows],
        gcs.vcol("east_m")[g_rows] - sim.vcol("east_m")[s_rows],
    )
    assert float(np.median(dev)) < median_deviation_m, float(np.median(dev))
    assert float(dev.max()) < max_deviation_m, float(dev.max())


class _Discard(asyncio.DatagramProtocol):
    """The heartbeat socket's inbound side: the vehicles stream to it too; dropped."""


@contextlib.asynccontextmanager
async def gcs_heartbeats(swarm: Any) -> AsyncIterator[None]:
    """A ground station left running (an operator's GCS, `status`): a GCS HEARTBEAT (sysid 255,
    type 6) to every vehicle once per second of vehicle time, from its own socket, while the
    block runs. With it a GCS-loss failsafe does not fire once `run` has exited, as it would
    not on a real field where the operator's ground station stays up."""
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(_Discard, local_addr=("127.0.0.1", 0))
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)

    async def beat() -> None:
        while True:
            frame = bytes(hb.pack(mav))
            mav.seq = (mav.seq + 1) % 256
            for port in set(swarm.ports.values()):
                transport.sendto(frame, ("127.0.0.1", port))
            await swarm.wait_sim_time(swarm.sim_time + 1.0, timeout=60.0)

    task = asyncio.create_task(beat())  # awaited (cancelled) below, never left behind
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        transport.close()

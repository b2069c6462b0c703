"""Fly a mission on the point-mass model of docs/algorithm.md §3, in process.

The loop is the ground station's loop without the radio: snapshot -> :func:`control_tick`
(phase machine + control law) -> :func:`step_point_mass` -> record; :func:`fly` is the loop,
:func:`simulate` records it. With link faults (docs/algorithm.md §11.1) the control law runs on
each vehicle's delayed view of its neighbours and the commands are applied late. Time is the
simulation's own clock (docs/algorithm.md §2), stepped at the mission's control period.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs_alliance.core import kernels
from gcs_alliance.core.comms import LinkFaults, link_start, link_step
from gcs_alliance.core.dynamics import step_point_mass
from gcs_alliance.core.phases import FleetSnapshot
from gcs_alliance.core.tick import Tick, TickMetrics, control_tick, tick_metrics
from gcs_alliance.mission.model import Mission
from gcs_alliance.mission.plan import control_gains, mission_plan, speed_floor
from gcs_alliance.record.run import RunWriter, mission_meta, read_run
from gcs_alliance.record.summary import summarize, write_summary

StepCallback = Callable[[float, Tick], None]


def initial_state(mission: Mission) -> tuple[np.ndarray, np.ndarray]:
    """Start positions (n, 2) and velocities (n, 2): cruise speed along the cruise heading."""
    pos = np.array([v.start_m for v in mission.fleet], dtype=float)
    h = math.radians(mission.cruise.heading_deg)
    vel = (
        np.tile([math.cos(h), math.sin(h)], (pos.shape[0], 1)) * mission.parameters.cruise_speed_mps
    )
    return pos, vel


@dataclass(frozen=True)
class SimStep:
    """One control period of a flight: the snapshot the tick saw, the tick, its metrics."""

    snap: FleetSnapshot
    tick: Tick
    metrics: TickMetrics


def fly(
    mission: Mission,
    *,
    dead: dict[int, float] | None = None,
    initial: tuple[np.ndarray, np.ndarray] | None = None,
    faults: LinkFaults | None = None,
    rng: np.random.Generator | None = None,
) -> Iterator[SimStep]:
    """Fly ``mission`` step by step, yielding every control period until it is done or failed.

    ``dead`` and ``initial`` as in :func:`simulate`. ``faults``: the link faults of
    docs/algorithm.md §11.1 (:mod:`gcs_alliance.core.comms`): each vehicle's control law sees
    its neighbours' states late or not at all and its command is applied late; ``rng`` draws
    them (default ``default_rng(mission.seed)``). The phase machine and the metrics see the
    true fleet. Without ``faults`` the flight is exactly :func:`simulate`'s.
    """
    kernels.warm_up()
    plan, gains = mission_plan(mission), control_gains(mission)
    dt = 1.0 / mission.control.rate_hz
    v_min = np.array(speed_floor(mission))
    sysids = np.array(mission.sysids, dtype=np.int64)
    pos, vel = initial_state(mission) if initial is None else (initial[0].copy(), initial[1].copy())
    alive = np.ones(len(sysids), dtype=bool)
    dead = dead or {}
    link = None if faults is None else link_start(pos, vel, faults, dt)
    if faults is not None and rng is None:
        rng = np.random.default_rng(mission.seed)
    state = None
    t = 0.0
    rows = 0
    while True:
        for s, at in dead.items():
            if t >= at:
                alive[mission.sysids.index(s)] = False
        snap = FleetSnapshot(t, sysids, pos, vel, alive.copy())
        tick = control_tick(plan, gains, state, snap, dt, v_min)
        state = tick.state
        metrics = tick_metrics(snap, tick.decision, gains, tick.pairs)
        rows += 1
        yield SimStep(snap, tick, metrics)
        if tick.decision.finished:
            return
        command = tick.accelerations
        if link is not None:
            assert faults is not None and rng is not None
            guidance = tick.decision.guidance
            link, command = link_step(link, pos, vel, guidance, gains, v_min, faults, dt, rng)
        accel = np.where(alive[:, None], command, 0.0)
        pos, vel = step_point_mass(pos, vel, accel, dt, v_min, gains.v_max, gains.u_max)
        # Step count times dt, not a running sum, so the clock does not drift.
        t = round(rows * dt, 9)


def simulate(
    mission: Mission,
    out_dir: Path,
    *,
    on_step: StepCallback | None = None,
    dead: dict[int, float] | None = None,
    initial: tuple[np.ndarray, np.ndarray] | None = None,
    faults: LinkFaults | None = None,
    rng: np.random.Generator | None = None,
) -> dict[str, Any]:
    """Fly ``mission`` until it is done, failed or timed out; write the run into ``out_dir``.

    ``dead`` maps sysids to the mission time at which that vehicle dies (fault injection:
    it stops being controlled and flies straight on, and the phase machine sees it lost).
    ``initial``: start positions and velocities, (n, 2) each, instead of the mission's (to
    replay a flight from the state the ground station started the mission in).
    ``faults``, ``rng``: link faults, as in :func:`fly`.
    Returns the summary (also written to ``summary.json``). ``wall_time_s`` in it starts after
    the compiled kernels are loaded (compiled, the first time on a fresh checkout).
    """
    kernels.warm_up()
    wall0 = time.perf_counter()
    with RunWriter(out_dir, mission_meta(mission, "simulate")) as writer:
        for step in fly(mission, dead=dead, initial=initial, faults=faults, rng=rng):
            writer.write_events(step.tick.events)
            writer.write_step(step.snap, step.tick.decision, step.metrics)
            if on_step is not None:
                on_step(step.snap.time, step.tick)
    run = read_run(out_dir)
    summary = summarize(run, wall_time_s=time.perf_counter() - wall0)
    write_summary(run, summary)
    return summary

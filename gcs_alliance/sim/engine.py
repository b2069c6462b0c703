"""Fly a mission on the point-mass model of docs/algorithm.md §3, in process.

The loop is the ground station's loop without the radio: snapshot -> :func:`control_tick`
(phase machine + control law) -> :func:`step_point_mass` -> record. Time is the simulation's
own clock (docs/algorithm.md §2), stepped at the mission's control period.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gcs_alliance.core import kernels
from gcs_alliance.core.dynamics import step_point_mass
from gcs_alliance.core.phases import FleetSnapshot
from gcs_alliance.core.tick import Tick, control_tick, tick_metrics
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


def simulate(
    mission: Mission,
    out_dir: Path,
    *,
    on_step: StepCallback | None = None,
    dead: dict[int, float] | None = None,
    initial: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Any]:
    """Fly ``mission`` until it is done, failed or timed out; write the run into ``out_dir``.

    ``dead`` maps sysids to the mission time at which that vehicle dies (fault injection:
    it stops being controlled and flies straight on, and the phase machine sees it lost).
    ``initial``: start positions and velocities, (n, 2) each, instead of the mission's (to
    replay a flight from the state the ground station started the mission in).
    Returns the summary (also written to ``summary.json``). ``wall_time_s`` in it starts after
    the compiled kernels are loaded (compiled, the first time on a fresh checkout).
    """
    kernels.warm_up()
    wall0 = time.perf_counter()
    plan, gains = mission_plan(mission), control_gains(mission)
    dt = 1.0 / mission.control.rate_hz
    v_min = np.array(speed_floor(mission))
    sysids = np.array(mission.sysids, dtype=np.int64)
    pos, vel = initial_state(mission) if initial is None else (initial[0].copy(), initial[1].copy())
    alive = np.ones(len(sysids), dtype=bool)
    dead = dead or {}
    state = None
    t = 0.0
    with RunWriter(out_dir, mission_meta(mission, "simulate")) as writer:
        while True:
            for s, at in dead.items():
                if t >= at:
                    alive[mission.sysids.index(s)] = False
            snap = FleetSnapshot(t, sysids, pos, vel, alive.copy())
            tick = control_tick(plan, gains, state, snap, dt, v_min)
            state = tick.state
            writer.write_events(tick.events)
            metrics = tick_metrics(snap, tick.decision, gains, tick.pairs)
            writer.write_step(snap, tick.decision, metrics)
            if on_step is not None:
                on_step(t, tick)
            if tick.decision.finished:
                break
            accel = np.where(alive[:, None], tick.accelerations, 0.0)
            pos, vel = step_point_mass(pos, vel, accel, dt, v_min, gains.v_max, gains.u_max)
            # Step count times dt, not a running sum, so the clock does not drift.
            t = round((writer.rows) * dt, 9)
    run = read_run(out_dir)
    summary = summarize(run, wall_time_s=time.perf_counter() - wall0)
    write_summary(run, summary)
    return summary

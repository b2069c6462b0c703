"""Wall time of the paper scenario in process (issue 2 acceptance: <= 2 s).

Times ``gcs_alliance.sim.engine.simulate(load_mission("configs/paper_drones2022.yaml"), out)``
(the whole run: phase machine, control law, point-mass integration, metrics, the run
directory's states/events, ``read_run`` + ``summarize`` + ``summary.json``; no figures), the
median of ``--repeats`` runs, each into a fresh temporary directory.

Baseline, measured in the same run: the bare point-mass loop of the same number of steps,
``step_point_mass`` on the same 5 vehicles with zero acceleration and nothing else (the floor
of any Python step loop on these arrays); the figure is simulate / baseline. A second
reference is ``control_tick`` alone (phase machine + neighbour pairs + control law + setpoints,
no metrics, no recording, no integration) replayed on the states the simulation recorded.

Breakdown: one more simulate run with timing wrappers around the engine's and the tick's
parts (module attributes replaced for that run, then restored): the phase machine
(``start``/``step``), ``neighbour_pairs``, ``accelerations``, ``setpoints``, ``tick_metrics``,
``step_point_mass``, the recording (``RunWriter.write_step``/``write_events``) and the end
(``read_run``, ``summarize``, ``write_summary``); "other" is the rest of the loop. Drawing the
figures (``plot_all``, what ``gcs-alliance simulate`` adds) is timed once, for information.

``python -m benchmarks.bench_paper [--repeats 5]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

import gcs_alliance.core.tick as tick_mod
import gcs_alliance.sim.engine as engine
from gcs_alliance.core.dynamics import step_point_mass
from gcs_alliance.core.phases import FleetSnapshot
from gcs_alliance.core.tick import control_tick
from gcs_alliance.mission import load_mission
from gcs_alliance.mission.model import Mission
from gcs_alliance.mission.plan import control_gains, mission_plan, speed_floor
from gcs_alliance.record.run import RunWriter, read_run

PAPER = Path(__file__).resolve().parent.parent / "configs" / "paper_drones2022.yaml"


def run_simulate(mission: Mission) -> tuple[float, dict[str, Any]]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = engine.simulate(mission, Path(tmp) / "run")
        return time.perf_counter() - t0, summary


def bare_loop(mission: Mission, steps: int) -> float:
    gains = control_gains(mission)
    dt = 1.0 / mission.control.rate_hz
    v_min = np.array(speed_floor(mission))
    pos, vel = engine.initial_state(mission)
    zero = np.zeros_like(pos)
    t0 = time.perf_counter()
    for _ in range(steps):
        pos, vel = step_point_mass(pos, vel, zero, dt, v_min, gains.v_max, gains.u_max)
    return time.perf_counter() - t0


def ticks_alone(mission: Mission) -> tuple[float, int]:
    """control_tick replayed on a recorded run's states (no metrics, recording, physics)."""
    plan, gains = mission_plan(mission), control_gains(mission)
    dt = 1.0 / mission.control.rate_hz
    v_min = np.array(speed_floor(mission))
    sysids = np.array(mission.sysids, dtype=np.int64)
    with tempfile.TemporaryDirectory() as tmp:
        engine.simulate(mission, Path(tmp) / "run")
        run = read_run(Path(tmp) / "run")
        t, n, e = run.time, run.vcol("north_m"), run.vcol("east_m")
        vn, ve = run.vcol("vn_mps"), run.vcol("ve_mps")
    snaps = [
        FleetSnapshot(
            float(t[k]),
            sysids,
            np.stack([n[k], e[k]], axis=1),
            np.stack([vn[k], ve[k]], axis=1),
            np.ones(sysids.size, dtype=bool),
        )
        for k in range(t.size)
    ]
    state = None
    t0 = time.perf_counter()
    for snap in snaps:
        state = control_tick(plan, gains, state, snap, dt, v_min).state
    return time.perf_counter() - t0, len(snaps)


@contextmanager
def timing_wrappers(totals: dict[str, float]) -> Iterator[None]:
    """Replace the parts by timed wrappers for the duration of the block."""
    patches: list[tuple[Any, str, Any]] = []

    def wrap(owner: Any, name: str, label: str) -> None:
        original = getattr(owner, name)

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                totals[label] += time.perf_counter() - t0

        patches.append((owner, name, original))
        setattr(owner, name, timed)

    phase = "phase machine (start/step)"
    record = "recording (write_step, write_events)"
    end = "end: read_run, summarize, write_summary"
    parts: tuple[tuple[Any, str, str], ...] = (
        (tick_mod, "start", phase),
        (tick_mod, "step", phase),
        (tick_mod, "neighbour_pairs", "neighbour pairs (KD-tree / dense <= 40)"),
        (tick_mod, "accelerations", "control law (accelerations)"),
        (tick_mod, "setpoints", "velocity setpoints"),
        (engine, "tick_metrics", "metrics (tick_metrics)"),
        (engine, "step_point_mass", "point-mass integration"),
        (RunWriter, "write_step", record),
        (RunWriter, "write_events", record),
        (engine, "read_run", end),
        (engine, "summarize", end),
        (engine, "write_summary", end),
    )
    for owner, name, label in parts:
        wrap(owner, name, label)
    try:
        yield
    finally:
        for owner, name, original in reversed(patches):
            setattr(owner, name, original)


def breakdown(mission: Mission) -> tuple[float, dict[str, float]]:
    totals: dict[str, float] = defaultdict(float)
    with timing_wrappers(totals):
        wall, _ = run_simulate(mission)
    return wall, dict(totals)


def plot_time(mission: Mission) -> float:
    from gcs_alliance.record.plots import plot_all

    with tempfile.TemporaryDirectory() as tmp:
        engine.simulate(mission, Path(tmp) / "run")
        t0 = time.perf_counter()
        plot_all(read_run(Path(tmp) / "run"))
        return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-plots", action="store_true", help="skip timing the figures")
    args = ap.parse_args([] if argv is None else argv)
    mission = load_mission(PAPER)
    run_simulate(mission)  # warm-up: imports, caches
    walls, bares = [], []
    summary: dict[str, Any] = {}
    steps = 0
    for _ in range(args.repeats):
        wall, summary = run_simulate(mission)
        walls.append(wall)
        steps = round(summary["mission_time_s"] * mission.control.rate_hz) + 1
        bares.append(bare_loop(mission, steps))
    ratio = statistics.median(w / b for w, b in zip(walls, bares, strict=True))
    tick_s, ticks = ticks_alone(mission)
    bd_wall, parts = breakdown(mission)
    sim = statistics.median(walls)
    print(
        f"paper scenario: mission completed {summary['mission_completed']}, "
        f"{summary['mission_time_s']:.1f} s of mission time, {steps} steps of "
        f"{1e3 / mission.control.rate_hz:.0f} ms, alliances {summary['alliance_count_sequence']}"
    )
    print("| figure | value |")
    print("|---|---|")
    print(f"| simulate wall time, median (min, max) of {args.repeats} | {sim:.3f} s "
          f"({min(walls):.3f}, {max(walls):.3f}) |")  # fmt: skip
    print(f"| baseline: bare point-mass loop, same {steps} steps, median | "
          f"{statistics.median(bares) * 1e3:.1f} ms |")  # fmt: skip
    print(f"| ratio simulate / bare loop (median of per-run ratios) | {ratio:.1f} |")
    print(f"| per step: simulate / bare loop | {sim / steps * 1e6:.0f} us / "
          f"{statistics.median(bares) / steps * 1e6:.1f} us |")  # fmt: skip
    print(f"| control_tick alone on the recorded states ({ticks} ticks) | {tick_s:.3f} s "
          f"({tick_s / ticks * 1e6:.0f} us per tick; "
          f"{tick_s / sim:.2f} of simulate) |")  # fmt: skip
    print(f"\nbreakdown (one run with timing wrappers, {bd_wall:.3f} s):")
    print("| part | s | share |")
    print("|---|---:|---:|")
    accounted = 0.0
    for label, s in sorted(parts.items(), key=lambda kv: -kv[1]):
        accounted += s
        print(f"| {label} | {s:.3f} | {s / bd_wall:.0%} |")
    print(f"| other (loop, snapshots, wrappers) | {bd_wall - accounted:.3f} | "
          f"{(bd_wall - accounted) / bd_wall:.0%} |")  # fmt: skip
    out: dict[str, Any] = {"simulate_s": sim, "ratio": ratio, "parts": parts, "steps": steps}
    if not args.no_plots:
        out["plots_s"] = plot_time(mission)
        print(f"\nfigures (plot_all, not part of the target): {out['plots_s']:.2f} s")
    return out


if __name__ == "__main__":
    main(sys.argv[1:])

"""What the web map's frame costs the ground station's event loop at N vehicles (issue 12:
"updating live at a rate that costs the control loop nothing measurable"), and the other
periodic work of the loop at that size: the link-health sweep and Python's garbage collector.

Everything in this process, no sockets: a real ``Network`` whose fleet holds N vehicles with a
HEARTBEAT, SYS_STATUS and LOCAL_POSITION_NED each (a fifth of the heartbeats renewed per frame,
as at 1 Hz and 5 frames/s), the core's ``control_tick`` on a 100 m grid of them (the plan of
``bench_gcs``), and ``Operator.view`` on a stand-in for the control loop that carries that
tick. Figures are process CPU time (``time.process_time``; meaningful on a busy machine, unlike
wall time), medians over ``--frames`` frames:

- ``view``: ``Operator.view()`` (the gather, one column pass for the link health, the mode,
  armed state and battery decoded again only for the vehicles with a new message); baseline:
  the same with each vehicle's health classified on its own and its status decoded every frame
  (the code before);
- encoding: ``json.dumps`` at one go (the baseline) and ``live.dumps_sliced`` (the publisher's:
  the same text, the loop's turn every ``SLICE_S``), its total and its longest slice (CPU of
  this thread between two turns of a task that counts them);
- the health sweep of ``Network._watch_health`` (5 Hz): ``Fleet.healths`` (one pass over the
  columns) against ``Vehicle.health`` per vehicle (the baseline);
- a full garbage collection with the ground station's modules loaded, and after ``gc.freeze()``
  (what ``ControlLoop.run`` does once preflight is over).

``python -m benchmarks.bench_ui [--counts 250,1000] [--frames 200]``
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from benchmarks.bench_gcs import mission_plan
from gcs_alliance.core.control import ControlGains
from gcs_alliance.core.phases import FleetSnapshot, MissionPlan, MissionState
from gcs_alliance.core.tick import Tick, control_tick
from gcs_alliance.fleet import VehicleKey
from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.orchestrator.operator import Operator, _decode_status
from gcs_alliance.ui.live import SLICE_S, dumps_sliced

SPACING_M = 100.0
GUIDED, ARMED = 4, 0x80 | 0x01  # ArduCopter GUIDED; MAV_MODE_FLAG_SAFETY_ARMED | CUSTOM


@dataclass
class StandIn:
    """What ``Operator.view`` reads of a ``ControlLoop``."""

    net: Network
    keys: list[VehicleKey]
    plan: MissionPlan
    last_snapshot: FleetSnapshot
    last_tick: Tick
    last_down: np.ndarray
    released: np.ndarray
    mission_state: MissionState
    paused: bool = False


def heartbeat() -> Any:
    return mavlink.MAVLink_heartbeat_message(2, 3, ARMED, GUIDED, 4, 3)


def fleet_and_loop(n: int, now: float) -> StandIn:
    net = Network(NetworkConfig(position_source="local"), clock=lambda: now)  # healths: OK
    keys = [VehicleKey(i // 250, 1 + i % 250) for i in range(n)]
    cols = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    pos = (np.stack([idx // cols, idx % cols], axis=1) * SPACING_M + 1.0).astype(np.float64)
    vel = np.tile([12.5, 0.0], (n, 1))
    for i, k in enumerate(keys):
        v = net.fleet.add(k.link, k.sysid, 1, ("127.0.0.1", 20000 + i), now)
        v.record("HEARTBEAT", heartbeat(), now)
        v.record(
            "SYS_STATUS",
            mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 12_600, -1, 80, 0, 0, 0, 0, 0, 0),
            now,
        )
        x, y = pos[i]
        lpn = mavlink.MAVLink_local_position_ned_message(1000, x, y, -20.0, 12.5, 0.0, 0.0)
        v.record("LOCAL_POSITION_NED", lpn, now)
    plan = mission_plan(n, 20.0)
    ids = np.arange(1, n + 1, dtype=np.int64)
    snap = FleetSnapshot(1.0, ids, pos, vel, np.ones(n, dtype=bool))
    tick = control_tick(plan, ControlGains(), None, snap, 0.1, 0.0)
    return StandIn(
        net, keys, plan, snap, tick, np.full(n, -20.0), np.zeros(n, dtype=bool), tick.state
    )


def cpu_ms(f: Callable[[], Any], repeat: int) -> float:
    """Median process CPU ms of ``f()`` over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        f()
        times.append(time.process_time() - t0)
    return 1e3 * statistics.median(times)


async def sliced(frame: dict[str, Any]) -> tuple[float, float]:
    """CPU ms of ``dumps_sliced(frame)`` and of its longest slice (this thread's CPU between
    two turns of a task beside it)."""
    marks: list[float] = []
    done = False

    async def turns() -> None:
        while not done:
            marks.append(time.thread_time())
            await asyncio.sleep(0)

    beside = asyncio.create_task(turns())
    await asyncio.sleep(0)
    t0 = time.thread_time()
    await dumps_sliced(frame)
    total = time.thread_time() - t0
    done = True
    marks.append(time.thread_time())
    await beside
    return 1e3 * total, 1e3 * float(np.max(np.diff(marks)))


def row(n: int, frames: int) -> tuple[dict[str, float], StandIn]:
    now = time.monotonic()
    loop = fleet_and_loop(n, now)
    op = Operator(None)
    op.loop = loop  # type: ignore[assignment]
    fleet = loop.net.fleet
    vehicles = [fleet.get(k) for k in loop.keys]
    renew = iter(range(10**9))

    def view() -> dict[str, Any]:
        for i in range(next(renew) % 5, n, 5):  # a fifth of the heartbeats are new
            vehicles[i].record("HEARTBEAT", heartbeat(), now)
        return op.view()

    out: dict[str, float] = {}
    out["view_ms"] = cpu_ms(view, frames)
    # before: each vehicle's health classified on its own, its status decoded every frame
    health_of, status = fleet.health_of, op._statuses.get
    fleet.health_of = lambda refs, t: [fleet.get(r).health(t) for r in refs]  # type: ignore[method-assign]
    op._statuses.get = _decode_status  # type: ignore[method-assign]
    out["view_before_ms"] = cpu_ms(view, frames)
    fleet.health_of, op._statuses.get = health_of, status  # type: ignore[method-assign]
    frame = op.view()
    text = json.dumps(frame, separators=(",", ":"))
    out["frame_kb"] = len(text) / 1e3
    out["dumps_ms"] = cpu_ms(lambda: json.dumps(frame, separators=(",", ":")), frames)
    runs = [asyncio.run(sliced(frame)) for _ in range(max(5, frames // 10))]
    out["sliced_ms"] = statistics.median(r[0] for r in runs)
    out["slice_max_ms"] = max(r[1] for r in runs)
    out["sweep_ms"] = cpu_ms(lambda: fleet.healths(now), frames)
    out["sweep_before_ms"] = cpu_ms(lambda: [v.health(now) for v in vehicles], frames)
    return out, loop


def gc_figures() -> dict[str, float]:
    """A full collection's CPU ms with the ground station's modules loaded, then after
    ``gc.freeze()``; the objects the collector tracks."""
    import gcs_alliance.cli.main
    import gcs_alliance.ui.seat  # noqa: F401

    gc.collect()
    objects = len(gc.get_objects())
    full = cpu_ms(gc.collect, 5)
    gc.freeze()
    try:
        frozen = cpu_ms(gc.collect, 5)
    finally:
        gc.unfreeze()
    return {"objects": objects, "full_ms": full, "frozen_ms": frozen}


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--counts", default="250,1000")
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args([] if argv is None else argv)
    print(
        "| N | view ms (before) | frame kB | json.dumps at one go ms | sliced ms, "
        f"longest slice (SLICE_S {1e3 * SLICE_S:g} ms) | health sweep ms (before) |"
    )
    print("|---|---|---|---|---|---|")
    rows = []
    kept = None  # the last fleet stays in memory for the collector's figures
    for n in (int(c) for c in args.counts.split(",")):
        r, kept = row(n, args.frames)
        rows.append(r)
        print(
            f"| {n} | {r['view_ms']:.2f} ({r['view_before_ms']:.2f}) | {r['frame_kb']:.0f} "
            f"| {r['dumps_ms']:.2f} | {r['sliced_ms']:.2f}, {r['slice_max_ms']:.2f} "
            f"| {r['sweep_ms']:.3f} ({r['sweep_before_ms']:.2f}) |",
            flush=True,
        )
    g = gc_figures()
    del kept
    print(
        f"\ngarbage collector, the N = {args.counts.split(',')[-1]} fleet above and the ground "
        f"station's modules loaded: {g['objects']:,.0f} objects tracked; a full collection "
        f"{g['full_ms']:.1f} ms CPU, after gc.freeze() {g['frozen_ms']:.2f} ms"
    )
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])

"""The ground station against the mock at scale (issue 4 acceptance): N = 10, 100, 250, 1000
vehicles at 10 Hz; target: N = 1000 holds 10 Hz with p99 < 50 ms.

Mock: ``sitl_mock.Swarm`` in a separate process (``multiprocessing``, spawn), speedup 1 (real
time, so 10 Hz is 10 Hz of wall time), ArduCopter personality, multirotors, one UDP port per
vehicle (past 255 the sysids wrap, one MAVLink network per port). The mock's default layout is
a 20 m grid, far denser than any formation (it would give the control law 8x the neighbour
pairs of a real mission), so the benchmark starts the vehicles on a square grid of ``--spacing``
(100 m) through a ``SwarmConfig`` subclass that only overrides ``vehicle_inits``.

Ground station, in this process: the orchestrator's own pieces. A ``Network`` with one
``udpout`` link per vehicle, position source ``local`` (the mock's LPN is the mission frame),
a ``.tlog`` of every frame, vehicles addressed as ``VehicleKey(link, sysid)``; telemetry
requests: the orchestrator's (``--telemetry default``: ``telemetry_requests``, the position
message fast, GLOBAL_POSITION_INT 1 Hz, ATTITUDE 2 Hz, SYS_STATUS and BATTERY_STATUS 1 Hz, with
the mock's other default streams on) or only what the loop needs (``lean``), the position
message at the orchestrator's rate for N (``position_rate_hz``: 20 Hz up to 500 vehicles,
10 Hz at 1000) unless ``--position-hz``; the orchestrator's ``preflight``
(GUIDED, arm, take off to ``--altitude`` for all at once); then the orchestrator's
``ControlLoop`` itself (clock gate on position telemetry, ``fleet.snapshot``, extrapolation,
``control_tick``, the batch ``setpoints.send_batch``, ``tick_metrics``, ``RunWriter``, and the
refresher that sends each vehicle's setpoint when its sample arrives; ``--at-tick``: every
setpoint at the tick instead) on a
``LoopSpec`` made from core types (a ``Mission`` file stops at 255 sysids): ids 1..N, one
cruise alliance in a 100 m grid heading north at 12.5 m/s, one objective that never activates.

Measured over ``--seconds`` of wall time after ``--warmup`` s of flying: ticks per wall second
(the achieved control rate; "skipped" ticks are periods the loop fell behind the vehicles'
clock), vehicle seconds per wall second, the latency from the arrival of the position frame a
setpoint used (the snapshot's ``receive_time``) to the moment that setpoint was handed to the
socket (``FlightStats.latency``, from the times ``setpoints.send_batch`` returns; 0.1 ms bins),
split into the frame's age at the sending snapshot and the rest (snapshot to sent), p50 /
p99 over every setpoint, the loop's compute time per tick (snapshot to recorded row), CPU (%
of one core: process CPU time / wall time) and RSS of each process (psutil), and the ground
station's garbage collections over the window (``heap.GcPauses``: count and longest per
generation; the heap is frozen for the flight unless ``--no-freeze-heap``).
The baseline for this figure is the target itself (0.1 s period, 50 ms p99); the ingest ratio
against a bare pymavlink ``parse_buffer`` loop in the same run is ``bench_ingest``'s, run at the
end (``--no-ingest`` to skip).

``python -m benchmarks.bench_gcs [--counts 10,100,250,1000] [--seconds 20] [--profile N]``
(``--profile N``: cProfile the ground station's process over the window at that N; the
profiler's overhead then slows that row, so its figures are not the benchmark's).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import cProfile
import logging
import math
import multiprocessing as mp
import pstats
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
import psutil

from gcs_alliance.core.control import ControlGains
from gcs_alliance.core.phases import (
    FleetSnapshot,
    FormationSpec,
    MissionPlan,
    ObjectiveSpec,
)
from gcs_alliance.core.tick import control_tick, tick_metrics
from gcs_alliance.errors import GcsAllianceError
from gcs_alliance.fleet import VehicleKey
from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link.network import Expectation
from gcs_alliance.orchestrator.control_loop import ControlLoop, LoopSpec
from gcs_alliance.orchestrator.heap import GcPauses
from gcs_alliance.orchestrator.latency import DurationHistogram
from gcs_alliance.orchestrator.options import (
    FlightOptions,
    FlightStats,
    position_rate_hz,
    telemetry_requests,
)
from gcs_alliance.orchestrator.preflight import preflight
from gcs_alliance.record.run import RunWriter
from sitl_mock import Swarm, SwarmConfig, VehicleInit
from sitl_mock.config import LEAN_STREAM_RATES

RATE_HZ = 10.0
CRUISE_MPS = 12.5
# "lean" telemetry: what the control loop needs and nothing more. The ground station asks for
# LOCAL_POSITION_NED at 10 Hz and SYS_STATUS at 1 Hz; the vehicles are configured (as an
# autopilot's stream parameters would be) to send nothing else but HEARTBEAT and GPS_RAW_INT.
LEAN_GCS_HZ: tuple[tuple[str, float], ...] = (("LOCAL_POSITION_NED", 10.0), ("SYS_STATUS", 1.0))
LEAN_MOCK_HZ = LEAN_STREAM_RATES


@dataclass(frozen=True)
class SpreadSwarmConfig(SwarmConfig):
    """The default vehicles (sysids wrapping past 255) on a square grid ``spacing_m`` apart."""

    spacing_m: float = 100.0

    def vehicle_inits(self) -> list[VehicleInit]:
        base = super().vehicle_inits()
        cols = math.ceil(math.sqrt(len(base)))
        s = self.spacing_m
        return [
            VehicleInit(v.sysid, (s * (i // cols), s * (i % cols), 0.0), v.kind, v.heading_deg)
            for i, v in enumerate(base)
        ]


def mock_process(n: int, spacing_m: float, lean: bool, conn: Connection) -> None:
    """Run the swarm until told to stop; send its ports, then its end figures."""

    async def serve() -> None:
        cfg = SpreadSwarmConfig(
            count=n,
            spacing_m=spacing_m,
            speedup=1.0,
            base_port=0,
            stream_rates=LEAN_MOCK_HZ if lean else {},
        )
        async with Swarm(cfg) as swarm:
            conn.send([swarm.ports[k] for k in swarm.keys])
            stop = asyncio.Event()
            asyncio.get_running_loop().add_reader(conn.fileno(), stop.set)
            await stop.wait()
            conn.recv()
            totals = {"lag_s": swarm.lag_s, "sim_time_s": swarm.sim_time}
            for name in ("setpoints_accepted", "setpoints_ignored_mode", "setpoint_timeouts"):
                totals[name] = sum(swarm.counters(k)[name] for k in swarm.keys)
            conn.send(totals)

    asyncio.run(serve())


def stream_client(url: str, conn: Connection) -> None:
    """The page's side, in its own process as a browser would be: read the live stream (SSE)
    and decode every frame (``json.loads``, as the page's ``JSON.parse``); between "start" and
    "stop" from the pipe, keep each frame's arrival (monotonic s), its vehicle time and size;
    send those figures back at "stop"."""
    import json

    import httpx2 as httpx  # the test extra's fork of httpx (pyproject.toml)

    arrivals: list[float] = []
    times: list[float] = []
    sizes: list[int] = []
    decode_s: list[float] = []
    vehicles = 0
    measuring = False
    with httpx.stream("GET", url, timeout=None) as r:
        for line in r.iter_lines():
            if not line.startswith("data: "):
                continue
            now = time.monotonic()
            t0 = time.perf_counter()
            frame = json.loads(line[6:])
            dt = time.perf_counter() - t0
            if conn.poll():
                cmd = conn.recv()
                if cmd == "stop":
                    break
                measuring = True
            if not measuring:
                continue
            state = frame.get("state", {})
            arrivals.append(now)
            times.append(float(state.get("time_s", math.nan)))
            sizes.append(len(line))
            decode_s.append(dt)
            vehicles = len(state.get("vehicles", {}).get("sysid", ()))
    wall = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else math.nan
    gaps = np.diff(arrivals) if len(arrivals) > 1 else np.array([math.nan])
    conn.send(
        {
            "frames": len(arrivals),
            "frames_per_s": (len(arrivals) - 1) / wall,
            "gap_p50_ms": 1e3 * float(np.median(gaps)),
            "gap_max_ms": 1e3 * float(np.max(gaps)),
            "vehicle_s_per_wall_s": (times[-1] - times[0]) / wall if len(times) > 1 else math.nan,
            "frame_kb": statistics.median(sizes) / 1e3 if sizes else math.nan,
            "decode_ms": 1e3 * statistics.median(decode_s) if decode_s else math.nan,
            "vehicles": vehicles,
        }
    )


def mission_plan(n: int, altitude_m: float) -> MissionPlan:
    """One cruise alliance of n (ids 1..n) in a 100 m grid flying north; nothing activates."""
    never = ObjectiveSpec("never", (1e6, 1e6), min(3, n), 100.0, 10.0, activation_time=1e9)
    return MissionPlan(
        sysids=tuple(range(1, n + 1)),
        objectives=(never,),
        cruise_heading=0.0,
        cruise_formation=FormationSpec("grid", 100.0),
        regroup_point=(0.0, 0.0),
        regroup_radius=600.0,
        final_formation=FormationSpec("grid", 100.0),
        cruise_speed=CRUISE_MPS,
        v_max=60 / 3.6,
        d_commu=348.0,
        fixed_wing=(False,) * n,
        max_time=1e9,
        altitude=altitude_m,
    )


def _is_closed_expectation(cb: Any) -> bool:
    owner = getattr(cb, "__self__", None)
    return isinstance(owner, Expectation) and owner.future.done()


def leaked_listeners(net: Network) -> int:
    """Subscribers left behind by closed ``Expectation``s (``Network.off_message`` compares
    bound methods with ``is``, so ``Expectation.close`` never removes its ``_check``)."""
    return sum(_is_closed_expectation(cb) for cbs in net._listeners.values() for cb in cbs)


def drop_leaked_listeners(net: Network) -> None:
    """What the one-line fix in ``off_message`` (``!=`` instead of ``is not``) would leave:
    the same subscribers without the closed expectations (``--fix-listener-leak``)."""
    for msg_type, cbs in list(net._listeners.items()):
        net._listeners[msg_type] = tuple(cb for cb in cbs if not _is_closed_expectation(cb))
        net._rebuild_dispatch(msg_type)


def tick_parts(n: int, spacing_m: float, repeat: int = 20) -> dict[str, float]:
    """Median ms of the loop's core parts on a synthetic snapshot of the same layout (no
    network): control_tick (phase machine + pairs + control law + setpoints), tick_metrics,
    RunWriter.write_step."""
    cols = math.ceil(math.sqrt(n))
    idx = np.arange(n)
    pos = (np.stack([idx // cols, idx % cols], axis=1) * spacing_m + 1.0).astype(np.float64)
    vel = np.tile([CRUISE_MPS, 0.0], (n, 1))
    plan, gains = mission_plan(n, 20.0), ControlGains()
    ids, alive = np.arange(1, n + 1, dtype=np.int64), np.ones(n, dtype=bool)
    first = control_tick(plan, gains, None, FleetSnapshot(0.0, ids, pos, vel, alive), 0.1, 0.0)
    times: dict[str, list[float]] = {"control_tick": [], "tick_metrics": [], "write_step": []}
    with tempfile.TemporaryDirectory() as tmp:
        writer = RunWriter(Path(tmp), {"sysids": list(range(1, n + 1))})
        for k in range(1, repeat + 1):
            snap = FleetSnapshot(0.1 * k, ids, pos + vel * 0.1 * k, vel, alive)
            t0 = time.perf_counter()
            tick = control_tick(plan, gains, first.state, snap, 0.1, 0.0)
            t1 = time.perf_counter()
            m = tick_metrics(snap, tick.decision, gains, tick.pairs)
            t2 = time.perf_counter()
            writer.write_step(snap, tick.decision, m)
            t3 = time.perf_counter()
            for name, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2), strict=True):
                times[name].append(dt)
        writer.close()
    return {k: 1e3 * statistics.median(v) for k, v in times.items()}


def _cpu(p: psutil.Process) -> float:
    t = p.cpu_times()
    return float(t.user + t.system)


def _pct(values: list[float], q: float) -> float:
    return 1e3 * float(np.percentile(values, q)) if values else math.nan


def _hist_ms(h: DurationHistogram, q: float) -> float:
    p = h.percentile(q)
    return math.nan if p is None else 1e3 * p


async def gcs(
    n: int, ports: list[int], mock: psutil.Process, args: argparse.Namespace, tmp: Path
) -> dict[str, Any]:
    me = psutil.Process()
    position_hz = args.position_hz or position_rate_hz(RATE_HZ, n)
    rates = dict(
        LEAN_GCS_HZ if args.telemetry == "lean" else telemetry_requests(RATE_HZ, n, "local")
    )
    rates["LOCAL_POSITION_NED"] = position_hz
    cfg = NetworkConfig(
        position_source="local",
        tlog_path=tmp / "flight.tlog",
        telemetry_hz=tuple(rates.items()),
    )
    async with Network(cfg) as net:
        t0 = time.perf_counter()
        for p in ports:
            await net.add_link(f"udpout:127.0.0.1:{p}")
        keys = [VehicleKey(i, 1 + i % 255) for i in range(n)]
        await net.wait_vehicles(keys, timeout=60.0)
        discovered_s = time.perf_counter() - t0
        await preflight(net, keys, args.altitude, say=lambda _: None, climb_timeout_s=120.0)
        preflight_s = time.perf_counter() - t0 - discovered_s
        leaked = leaked_listeners(net)
        if args.fix_listener_leak:
            drop_leaked_listeners(net)
        # The orchestrator's own control loop, on a plan made from core types.
        spec = LoopSpec(mission_plan(n, args.altitude), ControlGains(), RATE_HZ, 0.0)
        st = FlightStats(wall_start=time.perf_counter())
        writer = RunWriter(tmp / "run", {"sysids": list(range(1, n + 1))})
        options = FlightOptions(
            urls=(),
            out_dir=tmp,
            send_on_arrival=not args.at_tick,
            freeze_heap=not args.no_freeze_heap,
        )
        loop = ControlLoop(net, spec, keys, writer, st, options, None, None)
        task = asyncio.create_task(loop.run())
        ui = contextlib.AsyncExitStack()
        client: Any = None
        client_conn: Connection | None = None
        publisher = None
        if args.ui:
            # The web map served in this event loop, a client (another process, as a browser
            # would be) reading and decoding its live stream for the whole window.
            from gcs_alliance.orchestrator.operator import Operator
            from gcs_alliance.ui.app import UiSource
            from gcs_alliance.ui.live import Publisher
            from gcs_alliance.ui.seat import UiOptions, serving

            operator = Operator(None)
            operator.attach(loop)
            publisher = Publisher(operator.view)
            source = UiSource({"mode": "live", "meta": {}}, publisher=publisher)
            server = await ui.enter_async_context(
                serving(source, UiOptions(port=0), announce=lambda _: None)
            )
            ctx = mp.get_context("spawn")
            client_conn, child = ctx.Pipe()
            client = ctx.Process(
                target=stream_client, args=(server.url + "api/stream", child), daemon=True
            )
            client.start()
            async with asyncio.timeout(120):  # a spawned process imports for a while
                while publisher.clients == 0:
                    await asyncio.sleep(0.1)
        await asyncio.sleep(args.warmup)
        if task.done():
            writer.close()
            await task  # the loop's error
        marks = (st.latency.copy(), st.frame_age.copy(), st.processing.copy())
        frames0 = 0 if publisher is None else publisher.frames
        if client_conn is not None:
            client_conn.send("start")
        tick0, skip0, mt0 = len(st.tick_compute_s), st.skipped_ticks, st.mission_time_s
        cpu_me0, cpu_mock0, wall0 = _cpu(me), _cpu(mock), time.perf_counter()
        machine0 = psutil.cpu_times()
        counters0 = dict(net.counters["total"])
        profiler = cProfile.Profile() if n == args.profile else None
        if profiler is not None:
            profiler.enable()
        with GcPauses() as pauses:
            await asyncio.sleep(args.seconds)
        if profiler is not None:
            profiler.disable()
        wall = time.perf_counter() - wall0
        ui_hz = None if publisher is None else (publisher.frames - frames0) / wall
        page: dict[str, Any] | None = None
        if client is not None and client_conn is not None:
            client_conn.send("stop")  # read after its next frame (0.2 s)
            for _ in range(100):
                if client_conn.poll(0):
                    page = client_conn.recv()
                    break
                await asyncio.sleep(0.1)
            client.join(timeout=10)
            if client.is_alive():
                client.kill()
        await ui.aclose()
        cpu_me, cpu_mock = _cpu(me) - cpu_me0, _cpu(mock) - cpu_mock0
        machine1 = psutil.cpu_times()
        hists = (st.latency, st.frame_age, st.processing)
        lat, ages, proc = (h.since(m) for h, m in zip(hists, marks, strict=True))
        compute = st.tick_compute_s[tick0:]
        ticks, skipped, mt1 = len(compute), st.skipped_ticks - skip0, st.mission_time_s
        failed = task.done()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        writer.close()
        if profiler is not None:
            print(f"\ncProfile of the ground station's process over the window, N = {n}:")
            pstats.Stats(profiler).sort_stats("tottime").print_stats(args.profile_lines)
        if failed:
            raise GcsAllianceError("the control loop ended during the window")
        spent = {k: getattr(machine1, k) - getattr(machine0, k) for k in machine1._fields}
        busy = sum(spent.values())
        c = net.counters["total"]
        modes = [net.fleet.get(k).mode for k in keys]
        armed = sum(bool(net.fleet.get(k).armed) for k in keys)
        out: dict[str, Any] = {
            "ui_frames_per_s": ui_hz,
            "page": page,
            "n": n,
            "position_hz": position_hz,
            "discovered_s": discovered_s,
            "preflight_s": preflight_s,
            "window_s": wall,
            "ticks_per_s": ticks / wall,
            "skipped": skipped,
            "vehicle_per_wall": (mt1 - mt0) / wall,
            "lat_p50_ms": _hist_ms(lat, 50),
            "lat_p99_ms": _hist_ms(lat, 99),
            "age_p50_ms": _hist_ms(ages, 50),
            "age_p99_ms": _hist_ms(ages, 99),
            "proc_p50_ms": _hist_ms(proc, 50),
            "proc_p99_ms": _hist_ms(proc, 99),
            "setpoints": lat.count,
            "compute_p50_ms": _pct(compute, 50),
            "compute_p99_ms": _pct(compute, 99),
            "cpu_gcs": cpu_me / wall,
            "cpu_mock": cpu_mock / wall,
            "rss_gcs_mb": me.memory_info().rss / 2**20,
            "rss_mock_mb": mock.memory_info().rss / 2**20,
            "rx_per_s": (c["rx_frames"] - counters0["rx_frames"]) / wall,
            "tx_dropped": c["tx_dropped"] - counters0["tx_dropped"],
            "leaked_listeners": leaked,
            # the whole machine over the window: share of all cores idle / in softirq (the
            # kernel's UDP processing, charged to no process)
            "machine_idle": spent.get("idle", 0.0) / busy,
            "machine_softirq": spent.get("softirq", 0.0) / busy,
            "guided": sum(m == "GUIDED" for m in modes),
            "gc": pauses.summary(),
            "armed": armed,
        }
    return out


def run_one(n: int, args: argparse.Namespace) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    lean = args.telemetry == "lean"
    proc = ctx.Process(target=mock_process, args=(n, args.spacing, lean, child), daemon=True)
    proc.start()
    try:
        if not parent.poll(60.0):
            raise RuntimeError(f"mock with {n} vehicles did not start within 60 s")
        ports = parent.recv()
        assert proc.pid is not None
        with tempfile.TemporaryDirectory() as tmp:
            out = asyncio.run(gcs(n, ports, psutil.Process(proc.pid), args, Path(tmp)))
        parent.send("stop")
        if parent.poll(30.0):
            out["mock"] = parent.recv()
    finally:
        proc.join(timeout=10.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
    return out


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--counts", default="10,100,250,1000")
    ap.add_argument("--seconds", type=float, default=20.0, help="measured wall seconds per N")
    ap.add_argument("--warmup", type=float, default=3.0, help="flying before measuring, s")
    ap.add_argument("--altitude", type=float, default=20.0, help="take-off altitude, m")
    ap.add_argument("--spacing", type=float, default=100.0, help="start grid spacing, m")
    ap.add_argument(
        "--position-hz",
        type=float,
        default=None,
        help="LOCAL_POSITION_NED rate requested (default: the orchestrator's, from N)",
    )
    ap.add_argument(
        "--telemetry",
        choices=("default", "lean"),
        default="default",
        help="default: the orchestrator's requests (as `run` makes them) and the mock's other "
        "default streams; lean: see LEAN_*",
    )
    ap.add_argument(
        "--fix-listener-leak",
        action="store_true",
        help="after preflight, drop the closed expectations' subscribers (the proposed fix)",
    )
    ap.add_argument(
        "--at-tick",
        action="store_true",
        help="FlightOptions.send_on_arrival=False: every setpoint at the tick (the default "
        "sends each when its vehicle's sample arrives)",
    )
    ap.add_argument(
        "--no-freeze-heap",
        action="store_true",
        help="FlightOptions.freeze_heap=False: the garbage collector sees the whole heap during "
        "the flight (orchestrator/heap.py)",
    )
    ap.add_argument("--profile", type=int, default=0, metavar="N", help="cProfile the GCS at N")
    ap.add_argument("--profile-lines", type=int, default=30)
    ap.add_argument("--no-ingest", action="store_true", help="skip bench_ingest at the end")
    ap.add_argument(
        "--ui",
        action="store_true",
        help="serve the web map with a client (its own process) reading and decoding its live "
        "stream (issue 12)",
    )
    args = ap.parse_args([] if argv is None else argv)
    # One warning per vehicle whose message-interval request timed out would flood the table.
    logging.getLogger("gcs_alliance").setLevel(logging.ERROR)
    print(
        f"telemetry: {args.telemetry}; send on arrival: {not args.at_tick}; "
        f"listener-leak fix: {args.fix_listener_leak}; heap frozen: {not args.no_freeze_heap}; "
        f"load average before: {psutil.getloadavg()[0]:.2f} "
        f"on {psutil.cpu_count()} cores"
    )
    print(
        "| N | position Hz | ticks/s (target 10) | skipped | vehicle s / wall s "
        "| latency p50 / p99 ms "
        "| of which frame age at the sending snapshot p50 / p99 | snapshot to sent p50 / p99 "
        "| loop compute p50 / p99 ms | CPU GCS / mock | RSS GCS / mock MB | rx frames/s "
        "| preflight s | GUIDED+armed | load avg |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for n in [int(c) for c in args.counts.split(",")]:
        load = psutil.getloadavg()[0]
        try:
            r = run_one(n, args)
        except GcsAllianceError as exc:  # a preflight that did not finish: say so, go on
            text = str(exc)
            short = f"{text[:200]}{'...' if len(text) > 200 else ''}"
            print(f"| {n} | preflight failed, {text.count('refused:')} vehicles named: {short} |")
            rows.append({"n": n, "error": text})
            continue
        r["load"] = load
        rows.append(r)
        print(
            f"| {n} | {r['position_hz']:g} | {r['ticks_per_s']:.2f} | {r['skipped']} "
            f"| {r['vehicle_per_wall']:.3f} "
            f"| {r['lat_p50_ms']:.1f} / {r['lat_p99_ms']:.1f} "
            f"| {r['age_p50_ms']:.1f} / {r['age_p99_ms']:.1f} "
            f"| {r['proc_p50_ms']:.1f} / {r['proc_p99_ms']:.1f} "
            f"| {r['compute_p50_ms']:.1f} / {r['compute_p99_ms']:.1f} "
            f"| {100 * r['cpu_gcs']:.0f}% / {100 * r['cpu_mock']:.0f}% "
            f"| {r['rss_gcs_mb']:.0f} / {r['rss_mock_mb']:.0f} | {r['rx_per_s']:,.0f} "
            f"| {r['preflight_s']:.1f} | {min(r['guided'], r['armed'])}/{n} | {load:.1f} |",
            flush=True,
        )
        print(
            f"    leaked subscribers after preflight: {r['leaked_listeners']}; machine over "
            f"the window: {r['machine_idle']:.0%} idle, {r['machine_softirq']:.0%} softirq; "
            "GS garbage collections (generation: count, longest ms): "
            + ", ".join(f"{g}: {c}, {m:.1f}" for g, (c, m) in r["gc"].items()),
            flush=True,
        )
        if r.get("ui_frames_per_s") is not None:
            pg = r["page"] or {}
            print(
                f"    web map: {r['ui_frames_per_s']:.2f} frames/s published; the client "
                f"received {pg.get('frames_per_s', math.nan):.2f} frames/s "
                f"({pg.get('frames', 0)} in the window, gap p50 "
                f"{pg.get('gap_p50_ms', math.nan):.0f} / max {pg.get('gap_max_ms', math.nan):.0f}"
                f" ms), {pg.get('vehicle_s_per_wall_s', math.nan):.3f} vehicle s per wall s in "
                f"the frames, {pg.get('vehicles', 0)} vehicles, "
                f"{pg.get('frame_kb', math.nan):.0f} kB a frame, decoded in "
                f"{pg.get('decode_ms', math.nan):.1f} ms",
                flush=True,
            )
        if "mock" in r:
            print(f"    mock: {r['mock']}", flush=True)
    print("\nloop parts offline, same layout, median ms (no network):")
    print("| N | control_tick | tick_metrics | write_step |")
    print("|---|---|---|---|")
    for n in [int(c) for c in args.counts.split(",")]:
        p = tick_parts(n, args.spacing)
        print(
            f"| {n} | {p['control_tick']:.2f} | {p['tick_metrics']:.2f} | {p['write_step']:.2f} |"
        )
    if not args.no_ingest:
        from benchmarks import bench_ingest

        print("\ningest (bench_ingest, same run):", flush=True)
        res = bench_ingest.main(["--repeats", "3", "--socket-s", "0"])
        print(f"ingest ratio to bare parse_buffer loop (median): {res['median_ratio']['ours']:.2f}")
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])

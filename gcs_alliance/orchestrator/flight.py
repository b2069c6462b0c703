"""Fly a mission over MAVLink: discover the fleet, preflight, run the control loop in vehicle
time driving the core's phase machine and control law (:func:`control_tick`, the very code
``simulate`` runs), stream setpoints, record, and leave every vehicle holding.

Time is vehicle time (docs/algorithm.md section 2): a tick happens when the fleet's telemetry
clock (``time_boot_ms`` of the position messages, each vehicle's own, counted from the mission
start) has advanced by one control period, so the loop runs unchanged against a simulator
running 5 or 20 times faster than real time. Each vehicle's last sample is extrapolated to the
tick time with its velocity. A vehicle whose telemetry is older than ``vehicle_lost_after_s``
of vehicle time, or whose link the network declares lost, is lost for the phase machine.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gcs_alliance.core import kernels
from gcs_alliance.core.control import ControlGains
from gcs_alliance.core.guidance import extrapolate_to, vertical_velocity
from gcs_alliance.core.phases import (
    Decision,
    Event,
    FleetSnapshot,
    MissionPlan,
    MissionState,
    ObjectiveSpec,
    add_objective,
)
from gcs_alliance.core.tick import Tick, control_refresh, control_tick, tick_metrics
from gcs_alliance.errors import FleetError
from gcs_alliance.fleet.state import FleetArrays, GeoOrigin, VehicleKey
from gcs_alliance.link.codec import setpoint_values
from gcs_alliance.link.messages import TYPE_MASK_VELOCITY_ACCELERATION
from gcs_alliance.link.network import Network, NetworkConfig
from gcs_alliance.link.signing import SigningKey
from gcs_alliance.mission.model import Mission
from gcs_alliance.mission.plan import control_gains, mission_plan, speed_floor
from gcs_alliance.missionproto.protocol import prepare_failsafe
from gcs_alliance.orchestrator.latency import DurationHistogram
from gcs_alliance.orchestrator.preflight import MAV_AUTOPILOT_PX4, preflight
from gcs_alliance.record.run import RunWriter, mission_meta, read_run
from gcs_alliance.record.summary import summarize, write_summary

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"


@dataclass(frozen=True)
class FlightOptions:
    """How to fly: links, identity, health thresholds, where to record."""

    urls: tuple[str, ...]
    out_dir: Path
    gcs_sysid: int = 255
    gcs_compid: int = 190
    position_source: Literal["local", "global"] = "global"
    geodesy: Literal["wgs84", "flat"] = "wgs84"
    discover_timeout_s: float = 30.0
    climb_timeout_s: float = 120.0
    stale_after_s: float = 3.0
    lost_after_s: float = 5.0
    vehicle_lost_after_s: float = 5.0
    end_action: Literal["hold", "land", "rtl"] | None = None  # None: the mission's on_done
    upload_fallback: bool = True  # fallback routes and failsafe parameters before take-off
    #: Send each vehicle's setpoint as soon as its own position arrives (the last tick's
    #: decision, the control law on that fresh sample: ``core.tick.control_refresh``), about
    #: once per control period, instead of every vehicle's at the tick; the phase machine still
    #: steps once per period. False: every vehicle's setpoint at the tick, on samples up to a
    #: telemetry period old.
    send_on_arrival: bool = True
    #: MAVLink 2 signing on every link (docs/signing.md); None: off
    signing_key: SigningKey | None = None


@dataclass
class FlightStats:
    """What the ground station measured of its own loop."""

    ticks: int = 0
    skipped_ticks: int = 0
    setpoints_offered: int = 0
    #: per setpoint (bounded histograms): its position frame's arrival to the setpoint handed
    #: to the socket, split into the frame's age at the tick's snapshot and the tick's start to
    #: the send
    latency: DurationHistogram = field(default_factory=DurationHistogram)
    frame_age: DurationHistogram = field(default_factory=DurationHistogram)
    processing: DurationHistogram = field(default_factory=DurationHistogram)
    tick_compute_s: list[float] = field(default_factory=list)  # per tick: snapshot to recorded
    wall_start: float = 0.0
    wall_end: float = 0.0
    mission_time_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        wall = max(self.wall_end - self.wall_start, 1e-9)
        p50, p99 = self.latency.percentile(50), self.latency.percentile(99)
        return {
            "ticks": self.ticks,
            "skipped_ticks": self.skipped_ticks,
            "setpoints_offered": self.setpoints_offered,
            "control_rate_vehicle_hz": max(self.ticks - 1, 0) / max(self.mission_time_s, 1e-9),
            "ticks_per_wall_s": self.ticks / wall,
            "latency_p50_ms": None if p50 is None else p50 * 1e3,
            "latency_p99_ms": None if p99 is None else p99 * 1e3,
            "wall_time_s": wall,
        }


@dataclass(frozen=True)
class FlightResult:
    summary: dict[str, Any]
    run_dir: Path
    completed: bool


OnEvent = Callable[[Event], None]
OnTick = Callable[[float, Decision], None]
#: Called with the control loop when it starts and with None when it has ended (the operator's
#: seat attaches there: orchestrator/operator.py).
OnLoop = Callable[["ControlLoop | None"], None]
Say = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


#: Send on arrival: the shortest time between two refresh runs, as a fraction of the control
#: period in vehicle time (5 ms at 10 Hz), so that frames arriving together are served by one
#: run of the control law; converted to wall time with the vehicles' clock rate (a mock 20x
#: faster than real time: 0.25 ms).
REFRESH_GAP_PERIODS = 0.05

#: Position frames per second the ground station budgets for its whole fleet. One Python
#: process takes in ~35,000 frames/s over its sockets on the reference machine (bench_ingest),
#: and at N = 1000 the control tick needs about half of the process's core too; 10,000 position
#: frames/s (plus ~3 slow frames per vehicle per second) leaves it room (docs/benchmarks.md,
#: "Ground station against the mock at scale").
POSITION_FRAMES_BUDGET = 10_000.0


def position_rate_hz(control_hz: float, vehicles: int) -> float:
    """The position message's rate: twice the control rate (at most 50 Hz), so that the
    neighbours' states a setpoint is computed from are at most half a period old, unless
    the fleet would then exceed :data:`POSITION_FRAMES_BUDGET`: then the budget's share per
    vehicle, but never below the control rate (each period a new sample). 10 Hz control:
    20 Hz up to 500 vehicles, 10 Hz at 1000."""
    fast = min(2.0 * control_hz, 50.0)
    return max(control_hz, min(fast, POSITION_FRAMES_BUDGET / max(vehicles, 1)))


def telemetry_requests(
    control_hz: float, vehicles: int, position_source: Literal["local", "global"]
) -> tuple[tuple[str, float], ...]:
    """What the control loop needs from each vehicle: its position message (by
    ``position_source``) at :func:`position_rate_hz`, and the rest slowly."""
    fast = position_rate_hz(control_hz, vehicles)
    local = position_source == "local"
    return (
        ("LOCAL_POSITION_NED", fast if local else 1.0),
        ("GLOBAL_POSITION_INT", 1.0 if local else fast),
        ("ATTITUDE", 2.0),
        ("SYS_STATUS", 1.0),
        ("BATTERY_STATUS", 1.0),
    )


def telemetry_rates(mission: Mission, options: FlightOptions) -> tuple[tuple[str, float], ...]:
    """:func:`telemetry_requests` for a mission's rate and fleet."""
    return telemetry_requests(mission.control.rate_hz, len(mission.sysids), options.position_source)


def network_config(mission: Mission, options: FlightOptions) -> NetworkConfig:
    o = mission.origin
    return NetworkConfig(
        telemetry_hz=telemetry_rates(mission, options),
        gcs_sysid=options.gcs_sysid,
        gcs_compid=options.gcs_compid,
        stale_after_s=options.stale_after_s,
        lost_after_s=options.lost_after_s,
        tlog_path=options.out_dir / "flight.tlog",
        origin=GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m),
        position_source=options.position_source,
        geodesy=options.geodesy,
        signing_key=options.signing_key,
    )


async def fly_mission(
    mission: Mission,
    options: FlightOptions,
    *,
    say: Say = _quiet,
    on_event: OnEvent | None = None,
    on_tick: OnTick | None = None,
    network: Network | None = None,
    on_loop: OnLoop | None = None,
) -> FlightResult:
    """Fly ``mission`` on the vehicles at ``options.urls``; returns when it is done or failed.

    Raises :class:`FleetError` if a vehicle is missing, :class:`PreflightError` if one refuses
    a preflight step (nothing flown), and on any exception or cancellation (Ctrl-C) commands
    every vehicle to hold/brake before it propagates. ``network``: an already running network
    (tests); by default one is made from ``options``.
    """
    options.out_dir.mkdir(parents=True, exist_ok=True)
    if network is not None:
        return await _fly(network, mission, options, say, on_event, on_tick, on_loop)
    async with Network(network_config(mission, options)) as net:
        return await _fly(net, mission, options, say, on_event, on_tick, on_loop)


async def _fly(
    net: Network,
    mission: Mission,
    options: FlightOptions,
    say: Say,
    on_event: OnEvent | None,
    on_tick: OnTick | None,
    on_loop: OnLoop | None = None,
) -> FlightResult:
    if not options.urls and not net.links:
        raise FleetError("no connection URL: give URLs on the command line or fleet[].url")
    # The compiled control law loads (a fresh checkout: compiles) now, not in the first tick.
    kernels.warm_up()
    for url in options.urls:
        await net.add_link(url)
    say(f"waiting for vehicles {', '.join(map(str, mission.sysids))}")
    vehicles = await net.wait_vehicles(mission.sysids, options.discover_timeout_s)
    keys = [v.key for v in vehicles]
    for v in vehicles:
        say(f"vehicle {v.sysid}: {v.autopilot_name}, mode {v.mode}, link {net.links[v.link].url}")
    if options.upload_fallback:
        # Issue 5: every vehicle can finish safely on its own if the ground link dies.
        say("uploading fallback routes" + (" and failsafe parameters" if mission.failsafe else ""))
        reports = await prepare_failsafe(
            net,
            mission.sysids,
            mission,
            geodesy=options.geodesy,
            earth_radius_m=net.config.earth_radius_m,
        )
        items = sum(sum(r.items.values()) for r in reports.values())
        say(f"fallback routes on {len(reports)} vehicle(s), {items} items in all")
    stats = FlightStats(wall_start=time.perf_counter())
    writer = RunWriter(options.out_dir, mission_meta(mission, "gcs"))
    completed = False
    try:
        await preflight(
            net, keys, mission.flight.altitude_m, say=say, climb_timeout_s=options.climb_timeout_s
        )
        spec = LoopSpec.from_mission(mission)
        loop = ControlLoop(net, spec, keys, writer, stats, options, on_event, on_tick)
        if on_loop is not None:
            on_loop(loop)
        try:
            last = await loop.run()
        finally:
            if on_loop is not None:
                on_loop(None)
        if loop.stopped is not None:  # the operator commanded the vehicles already
            say(f"mission stopped by the operator: {loop.stopped}")
            return _finish(net, options, stats, writer, completed=False)
        completed = last.decision.phase.value == "done"
        action = options.end_action or mission.flight.on_done
        say(
            f"mission {'complete' if completed else 'ended: ' + last.decision.phase.value}; "
            f"vehicles: {action if completed else 'hold'}"
        )
        await _end(net, keys, action if completed else "hold")
    except BaseException:
        # Ctrl-C, a refused step, a lost fleet, a bug: never leave vehicles on a stale setpoint.
        with contextlib.suppress(Exception):  # the error in flight is the one to report
            async with asyncio.timeout(10.0):
                await asyncio.shield(net.commands.set_role_mode(keys, "brake"))
        raise
    finally:
        stats.wall_end = time.perf_counter()
        writer.close()
    return _finish(net, options, stats, writer, completed)


def _finish(
    net: Network, options: FlightOptions, stats: FlightStats, writer: RunWriter, completed: bool
) -> FlightResult:
    """Close the record and write its summary with the ground station's own figures."""
    stats.wall_end = stats.wall_end or time.perf_counter()
    writer.close()
    run = read_run(options.out_dir)
    summary = summarize(run, wall_time_s=stats.wall_end - stats.wall_start)
    counters = net.counters
    summary["gcs"] = {
        **stats.as_dict(),
        "setpoints_sent": int(counters["total"]["tx_by_type"].get(SETPOINT, 0)),
        "rx_frames": int(counters["total"]["rx_frames"]),
        "rx_malformed": int(counters["total"]["rx_malformed"]),
        "tx_frames": int(counters["total"]["tx_frames"]),
        "tx_dropped": int(counters["total"]["tx_dropped"]),
        "signing": options.signing_key is not None,
        "rx_unsigned": int(counters["total"]["rx_unsigned"]),
        "rx_bad_signature": int(counters["total"]["rx_bad_signature"]),
        "rx_replayed": int(counters["total"]["rx_replayed"]),
        "commands": counters["commands"],
    }
    write_summary(run, summary)
    return FlightResult(summary, options.out_dir, completed)


async def _end(net: Network, keys: list[VehicleKey], action: str) -> None:
    if action == "land":
        await asyncio.gather(*(net.commands.land(k) for k in keys), return_exceptions=True)
    else:
        await net.commands.set_role_mode(keys, "rtl" if action == "rtl" else "hold")


@dataclass(frozen=True)
class LoopSpec:
    """What the control loop flies, in the core's terms: the plan (its ``sysids`` are the
    loop's vehicles, in the order of its keys), the gains, the rate and each vehicle's minimum
    speed. :meth:`from_mission` for a mission file; the benchmark builds one directly (a file
    stops at 255 sysids)."""

    plan: MissionPlan
    gains: ControlGains
    rate_hz: float
    v_min: np.ndarray | float = 0.0

    @classmethod
    def from_mission(cls, mission: Mission) -> LoopSpec:
        return cls(
            mission_plan(mission),
            control_gains(mission),
            mission.control.rate_hz,
            np.asarray(speed_floor(mission)),
        )


class ControlLoop:
    """The control loop at the mission's rate in vehicle time (issue 4, item 3)."""

    def __init__(
        self,
        net: Network,
        spec: LoopSpec,
        keys: list[VehicleKey],
        writer: RunWriter,
        stats: FlightStats,
        options: FlightOptions,
        on_event: OnEvent | None,
        on_tick: OnTick | None,
    ) -> None:
        self.net, self.keys = net, keys
        self.writer, self.stats, self.options = writer, stats, options
        self.on_event, self.on_tick = on_event, on_tick
        self.plan = spec.plan
        self.gains = spec.gains
        self.dt = 1.0 / spec.rate_hz
        self.v_min = spec.v_min
        self.sysids = np.asarray(spec.plan.sysids, dtype=np.int64)
        self.px4 = [k for k in keys if net.fleet.get(k).autopilot == MAV_AUTOPILOT_PX4]
        # The clock gate: the loop sleeps until half the live vehicles have reported a position
        # at or past the next tick's mission time (the fleet clock is their median), checked
        # per message on its own time_boot_ms, so the fleet is snapshot once per tick, not on
        # every one of the N x 20 position messages a second.
        self._telemetry = asyncio.Event()
        self._row = {(k.link, k.sysid): i for i, k in enumerate(keys)}
        self._base: list[float] = []  # per row: the vehicle's clock at mission time 0
        self._wake_at = 0.0
        self._need = 1
        self._ready: set[tuple[int, int]] = set()
        self._heard = False
        # Send on arrival: the rows whose fresh sample is due a setpoint (its own sample time
        # at least 0.75 period after the one its last setpoint used) and the newest sample's
        # mission time; the refresher serves them (at most once per REFRESH_GAP_PERIODS).
        self.on_arrival = options.send_on_arrival
        self._served_t = np.full(len(keys), -np.inf)  # sample time a setpoint last used
        self._sent_at = np.full(len(keys), -np.inf)  # mission time of the last setpoint
        self._pending: set[int] = set()
        self._arrived = asyncio.Event()
        self._newest_t = -math.inf
        self._last_tick: Tick | None = None
        self._last_tick_t = 0.0
        self._gap_wall_s = REFRESH_GAP_PERIODS * self.dt  # until the clock rate is measured
        self._tick_walls: collections.deque[tuple[float, float]] = collections.deque(maxlen=20)
        # Operator hooks (issue 12; orchestrator/operator.py calls them): a paused loop sends
        # nothing and steps nothing, and its mission clock stops (on resume each vehicle's
        # clock base moves on by the time paused); released rows are lost to the phase
        # machine and get no setpoints; a stopped loop returns its last tick.
        self.paused = False
        self.stopped: str | None = None  # why the operator stopped the loop
        self._resumed = asyncio.Event()
        self._released = np.zeros(len(keys), dtype=bool)
        self._new_objectives: list[ObjectiveSpec] = []
        self._state: MissionState | None = None
        self.last_snapshot: FleetSnapshot | None = None  # the last tick's (for the UI)
        self.last_down: np.ndarray | None = None

    # --- operator hooks ---------------------------------------------------------------------

    def pause(self) -> None:
        """Stop stepping and sending from now on (the caller then puts the vehicles in hold)."""
        self.paused = True
        self._resumed.clear()

    def resume(self) -> None:
        """Step and send again (the caller has put the vehicles back in their guided mode)."""
        self.paused = False
        self._resumed.set()

    def stop(self, reason: str) -> None:
        """End the loop at its next turn, not completed (an operator's abort)."""
        self.stopped = reason
        self.paused = False
        self._resumed.set()
        self._telemetry.set()

    def release(self, sysid: int) -> None:
        """Take a vehicle out of the formation: no more setpoints, lost to the phase machine
        (which re-elects or repairs its alliance as for a lost vehicle)."""
        self._released[self.plan.sysids.index(sysid)] = True

    def add_objective(self, objective: ObjectiveSpec) -> None:
        """A new objective, taken into the plan at the next tick (:func:`core.phases.add_objective`;
        it raises ``ValueError`` here already if the mission is too far along)."""
        if self._state is not None:
            add_objective(self.plan, self._state, objective)  # validate now, apply at the tick
        self._new_objectives.append(objective)

    @property
    def mission_state(self) -> MissionState | None:
        return self._state

    @property
    def last_tick(self) -> Tick | None:
        return self._last_tick

    @property
    def mission_time(self) -> float:
        """The last tick's mission time (s; it stands still while paused)."""
        return self._last_tick_t

    @property
    def released(self) -> np.ndarray:
        """(n,) bool, by row of ``keys``: the vehicles taken out of the formation."""
        return self._released

    def log_event(self, event: Event) -> None:
        """An event from outside the phase machine (an operator's command) in the run record
        and the display, like the machine's own."""
        self.writer.write_events([event])
        if self.on_event is not None:
            self.on_event(event)

    async def _wait_resumed(self, base: np.ndarray) -> None:
        """While paused: wait, then move every vehicle's clock base on by the vehicle time that
        went by, so that the mission resumes where it stopped (the mission clock stopped)."""
        paused_at = self._last_tick_t
        await self._resumed.wait()
        if self.stopped is not None:
            return
        arrays = self.net.fleet.snapshot(self.keys, self.net.now())
        mission_t = arrays.vehicle_time - base
        ok = np.isfinite(mission_t)
        if np.any(ok):
            base += max(0.0, float(np.median(mission_t[ok])) - paused_at - self.dt)
            self._base = base.tolist()

    def _poke(self, msg: Any, link: Any) -> None:
        self._heard = True
        key = (link.id, msg.get_srcSystem())
        row = self._row.get(key)
        if row is None or not self._base:
            return
        t = msg.time_boot_ms * 1e-3 - self._base[row]
        if self.on_arrival and t - self._served_t[row] >= 0.75 * self.dt - 1e-9:
            self._pending.add(row)
            self._newest_t = max(self._newest_t, t)
            self._arrived.set()
        if t < self._wake_at - 1e-9:
            return
        self._ready.add(key)
        if len(self._ready) >= self._need:
            self._telemetry.set()

    async def run(self) -> Tick:
        kinds = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
        unsubscribe = [self.net.on_message(k, self._poke) for k in kinds]
        try:
            async with asyncio.TaskGroup() as tg:
                return await self._loop(tg)
        except BaseExceptionGroup as group:
            # The loop's own error (FleetError) or a mode switch's (CommandError) comes out of
            # the TaskGroup wrapped; report the first one as itself, a one-line message.
            raise group.exceptions[0] from None
        finally:
            for u in unsubscribe:
                u()

    async def _wait_for_clock(self, mission_t: float, live: int) -> None:
        """Sleep until ``ceil(live / 2)`` vehicles report positions at mission time
        ``mission_t`` or later; after ``lost_after_s`` (wall) return anyway so the caller
        re-counts the live vehicles, unless nothing at all was heard (the fleet is lost)."""
        self._wake_at, self._need = mission_t, max(1, math.ceil(live / 2))
        self._ready.clear()
        self._telemetry.clear()
        self._heard = False
        try:
            async with asyncio.timeout(self.options.lost_after_s):
                await self._telemetry.wait()
        except TimeoutError:
            if not self._heard:
                raise FleetError(
                    f"no telemetry from any vehicle for {self.options.lost_after_s:g} s: fleet lost"
                ) from None

    async def _loop(self, tg: asyncio.TaskGroup) -> Tick:
        net = self.net
        arrays = net.fleet.snapshot(self.keys, net.now())
        base = arrays.vehicle_time.copy()  # each vehicle's own clock at mission time 0
        self._base = base.tolist()
        refresher = tg.create_task(self._refresher(base)) if self.on_arrival else None
        try:
            return await self._ticks(tg, base)
        finally:
            if refresher is not None:  # the TaskGroup would wait for it forever
                refresher.cancel()

    async def _ticks(self, tg: asyncio.TaskGroup, base: np.ndarray) -> Tick:
        net, dt = self.net, self.dt
        state: MissionState | None = None
        next_t = 0.0
        offboard_requested = not self.px4
        while True:
            if self.paused:
                await self._wait_resumed(base)
            if self.stopped is not None:
                if self._last_tick is None:
                    raise FleetError(f"stopped before the first tick: {self.stopped}")
                return self._last_tick
            if self._new_objectives and state is not None:
                for o in self._new_objectives:
                    self.plan, state = add_objective(self.plan, state, o)
                self._new_objectives.clear()
            c0 = time.perf_counter()
            tick_start = net.now()
            arrays = net.fleet.snapshot(self.keys, tick_start)
            mission_t = arrays.vehicle_time - base
            ok = np.isfinite(mission_t) & arrays.alive
            if not np.any(ok):
                raise FleetError("every vehicle is lost")
            fleet_t = float(np.median(mission_t[ok]))
            if fleet_t + 1e-9 < next_t:
                await self._wait_for_clock(next_t, int(np.count_nonzero(ok)))
                continue
            behind = int((fleet_t - next_t) // dt)
            if behind > 0:  # the loop fell behind the vehicles' clock: skip, and count it
                self.stats.skipped_ticks += behind
                next_t += behind * dt
            t = round(next_t, 9)
            snap, sample_t = self._snapshot_at(t, base, arrays)
            alive = snap.alive
            tick = control_tick(self.plan, self.gains, state, snap, dt, self.v_min)
            state = self._state = tick.state
            self._last_tick, self._last_tick_t = tick, t
            self.last_snapshot, self.last_down = snap, arrays.down
            self._tick_walls.append((tick_start, t))
            (w0, t0), (w1, t1) = self._tick_walls[0], self._tick_walls[-1]
            if t1 > t0 and w1 > w0:  # vehicle seconds per wall second over the last ticks
                self._gap_wall_s = REFRESH_GAP_PERIODS * dt * (w1 - w0) / (t1 - t0)
            send = alive
            if self.on_arrival:  # the refresher serves fresh samples; the tick the overdue
                send = alive & (t - self._sent_at >= 1.5 * dt - 1e-9)
            self._send(tick, t, sample_t, arrays.down, arrays.receive_time, send, tick_start)
            if not offboard_requested and t >= 1.0:
                # PX4 wants setpoints streaming (> 2 Hz for > 1 s) before OFFBOARD.
                offboard_requested = True
                for k in self.px4:
                    tg.create_task(net.commands.set_mode(k, "OFFBOARD"))
            metrics = tick_metrics(snap, tick.decision, self.gains, tick.pairs)
            self.writer.write_events(tick.events)
            self.writer.write_step(snap, tick.decision, metrics, altitude_m=-arrays.down)
            self.stats.ticks += 1
            self.stats.mission_time_s = t
            self.stats.tick_compute_s.append(time.perf_counter() - c0)
            if self.on_event is not None:
                for e in tick.events:
                    self.on_event(e)
            if self.on_tick is not None:
                self.on_tick(t, tick.decision)
            if tick.decision.finished:
                return tick
            next_t += dt

    def _snapshot_at(
        self, t: float, base: np.ndarray, arrays: FleetArrays
    ) -> tuple[FleetSnapshot, np.ndarray]:
        """The fleet extrapolated to mission time ``t`` (each vehicle by at most one period);
        also each vehicle's own mission time."""
        mission_t = arrays.vehicle_time - base
        pos, vel, alive = extrapolate_to(
            t,
            mission_t,
            arrays.positions,
            arrays.velocities,
            arrays.alive,
            self.options.vehicle_lost_after_s,
            self.dt,
        )
        if self._released.any():
            alive = alive & ~self._released
        return FleetSnapshot(t, self.sysids, pos, vel, alive), mission_t

    async def _refresher(self, base: np.ndarray) -> None:
        """Send on arrival: after each burst of due samples (a couple of event-loop turns to
        read the rest of it), the last tick's control law on the fresh snapshot for those
        vehicles only (over their own neighbour pairs), sent to them."""
        net = self.net
        clock = asyncio.get_running_loop().time
        last = -math.inf
        while True:
            await self._arrived.wait()
            # Batch what arrives together (a mock physics step's burst, a busy link's queue):
            # at most one run per REFRESH_GAP_PERIODS of the period (vehicle time).
            await asyncio.sleep(max(0.0, last + self._gap_wall_s - clock()))
            await asyncio.sleep(0)
            self._arrived.clear()
            last = clock()
            tick = self._last_tick
            if tick is None or not self._pending or self.paused or self.stopped is not None:
                self._pending.clear()
                continue
            rows = np.fromiter(self._pending, dtype=np.intp)
            self._pending.clear()
            start = net.now()
            arrays = net.fleet.snapshot(self.keys, start)
            t = round(max(self._newest_t, self._last_tick_t), 9)
            snap, sample_t = self._snapshot_at(t, base, arrays)
            fresh = control_refresh(
                self.plan, self.gains, tick, snap, self.dt, self.v_min, rows=rows
            )
            send = np.zeros(len(self.keys), dtype=bool)
            send[rows] = True
            self._send(
                fresh, t, sample_t, arrays.down, arrays.receive_time, send & snap.alive, start
            )

    def _send(
        self,
        tick: Tick,
        t: float,
        sample_t: np.ndarray,
        down: np.ndarray,
        receive_time: np.ndarray,
        wanted: np.ndarray,
        snapshot_wall: float,
    ) -> None:
        """Velocity v + u dt and acceleration u (docs/algorithm.md section 8) to the ``wanted``
        vehicles that are controlled, ``t`` being the snapshot's mission time and ``sample_t`` each
        vehicle's own, with a vertical velocity that holds its alliance's altitude (no position
        fields: ArduCopter would read a partly ignored position as a target at x = y = 0), all
        packed and sent at once (``net.setpoints.send_batch``). Latency: from each used position
        frame's arrival to the moment its vehicle's setpoint was handed to the socket."""
        g = tick.decision.guidance
        send = np.flatnonzero(wanted & (g.alliance >= 0))
        if not send.size:
            return
        # Each vehicle's own sample time (mission time) that this setpoint used.
        self._served_t[send] = np.nan_to_num(sample_t[send], nan=t)
        self._sent_at[send] = t
        velocity, accel = tick.velocity_setpoints[send], tick.accelerations[send]
        values = setpoint_values(
            send.size,
            vx=velocity[:, 0],
            vy=velocity[:, 1],
            vz=vertical_velocity(g.altitude_m[send], down[send]),
            afx=accel[:, 0],
            afy=accel[:, 1],
        )
        sent_at = self.net.setpoints.send_batch(
            [self.keys[i] for i in send], values, type_mask=TYPE_MASK_VELOCITY_ACCELERATION
        )
        rx = receive_time[send]
        used = np.isfinite(rx) & np.isfinite(sent_at)
        self.stats.latency.add(sent_at[used] - rx[used])
        self.stats.frame_age.add(snapshot_wall - rx[used])
        self.stats.processing.add(sent_at[used] - snapshot_wall)
        self.stats.setpoints_offered += int(send.size)

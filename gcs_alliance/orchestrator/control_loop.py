"""The control loop over MAVLink at the mission's rate in vehicle time (docs/ground-station.md):
the phase machine once per control period on the fleet's snapshot, each vehicle's setpoint
sent when its own position sample arrives (send on arrival) or at the tick.

Time is vehicle time (docs/algorithm.md section 2): a tick happens when the fleet's telemetry
clock (``time_boot_ms`` of the position messages, each vehicle's own, counted from the mission
start) has advanced by one control period, so the loop runs unchanged against a simulator
running 5 or 20 times faster than real time. Each vehicle's last sample is extrapolated to the
tick time with its velocity.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs_alliance.core.control import ControlGains
from gcs_alliance.core.fixedwing import FixedWingLimits
from gcs_alliance.core.guidance import extrapolate_to, vertical_velocity
from gcs_alliance.core.phases import (
    Event,
    FleetSnapshot,
    MissionPlan,
    MissionState,
    ObjectiveSpec,
    add_objective,
)
from gcs_alliance.core.readmit import readmit
from gcs_alliance.core.tick import Tick, control_refresh, control_tick, tick_metrics
from gcs_alliance.errors import FleetError
from gcs_alliance.fleet.state import FleetArrays, VehicleKey
from gcs_alliance.link.codec import setpoint_values
from gcs_alliance.link.messages import TYPE_MASK_VELOCITY_ACCELERATION
from gcs_alliance.link.network import Network
from gcs_alliance.mission.model import Mission, Reclaim
from gcs_alliance.mission.plan import control_gains, fixed_wing_limits, mission_plan, speed_floor
from gcs_alliance.orchestrator.fixed_wing import FixedWingRows, Refresh
from gcs_alliance.orchestrator.heap import frozen_heap
from gcs_alliance.orchestrator.lifecycle import Lives
from gcs_alliance.orchestrator.options import (
    REFRESH_GAP_PERIODS,
    FlightOptions,
    FlightStats,
    OnEvent,
    OnTick,
)
from gcs_alliance.orchestrator.preflight import MAV_AUTOPILOT_PX4
from gcs_alliance.orchestrator.reboots import rebase_rebooted
from gcs_alliance.orchestrator.reclaim import Reclaimer
from gcs_alliance.record.run import RunWriter

#: a sample more than this many periods past the last tick does not drive the refresh clock,
#: and a served time this far in a sample's future is forgotten (one bogus time never stalls)
CLOCK_HORIZON_PERIODS = 50


@dataclass(frozen=True)
class LoopSpec:
    """What the control loop flies, in the core's terms: the plan (its ``sysids`` are the
    loop's vehicles, in the order of its keys), the gains, the rate and each vehicle's minimum
    speed, and the fixed-wing envelope (for the vehicles whose HEARTBEAT says fixed wing:
    docs/algorithm.md §12). :meth:`from_mission` for a mission file; the benchmark builds one
    directly (a file stops at 255 sysids)."""

    plan: MissionPlan
    gains: ControlGains
    rate_hz: float
    v_min: np.ndarray | float = 0.0
    fixed_wing: FixedWingLimits | None = None

    @classmethod
    def from_mission(cls, mission: Mission) -> LoopSpec:
        return cls(
            mission_plan(mission),
            control_gains(mission),
            mission.control.rate_hz,
            np.asarray(speed_floor(mission)),
            fixed_wing_limits(mission),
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
        setpoint_hz: list[float] | None = None,
        reclaim: Reclaim | None = None,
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
        # Fixed-wing vehicles (HEARTBEAT type 1) get course/speed/altitude commands (ArduPlane)
        # or look-ahead position setpoints (PX4) instead of velocity setpoints
        self.fw = FixedWingRows(net, keys, spec.fixed_wing)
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
        self.outage = options.outage_policy()
        self._outage_from: float | None = None  # an outage of all ended: its mission time
        # Send on arrival: the rows whose fresh sample is due a setpoint (its own sample time
        # at least 0.75 period after the one its last setpoint used) and the newest sample's
        # mission time; the refresher serves them (at most once per REFRESH_GAP_PERIODS).
        self.on_arrival = options.send_on_arrival
        self._served_t = np.full(len(keys), -np.inf)  # sample time a setpoint last used
        self._sent_at = np.full(len(keys), -np.inf)  # mission time of the last setpoint
        self._pending: set[int] = set()
        self._arrived = asyncio.Event()
        self._newest_t = -math.inf
        # each vehicle's clock guard (fleet/state.py): a reboot re-bases its mission clock
        self._guards = [net.fleet.get(k).guard for k in keys]
        self._reboots = [g.reboots for g in self._guards]
        self._last_tick: Tick | None = None
        self._last_tick_t = 0.0
        self._gap_wall_s = REFRESH_GAP_PERIODS * self.dt  # until the clock rate is measured
        self._tick_walls: collections.deque[tuple[float, float]] = collections.deque(maxlen=20)
        # A slow link's setpoint budget (``setpoint_hz`` per row, inf: none): no vehicle gets
        # setpoints closer than 0.75 of its period in mission time (the tick and the refresh
        # of one sample would otherwise both send).
        caps = np.asarray(setpoint_hz if setpoint_hz is not None else [math.inf] * len(keys))
        self._min_gap = np.where(np.isfinite(caps), 0.75 / caps, 0.0)
        self._capped = bool(np.any(self._min_gap > 0))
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
        # Each vehicle's life (orchestrator/lifecycle.py), made when the loop starts; a PX4
        # vehicle re-admitted is asked for OFFBOARD one second (vehicle time) later.
        self.lives: Lives | None = None
        self._offboard_at: dict[int, float] = {}
        self._reclaim = reclaim  # the mission's (orchestrator/reclaim.py); None: never
        self.reclaimer: Reclaimer | None = None

    # --- operator hooks ---------------------------------------------------------------------

    def pause(self) -> None:
        """Stop stepping and sending from now on (the caller then puts the vehicles in hold)."""
        self.paused = True
        self._resumed.clear()
        if self.lives is not None:  # an ArduPlane holds in LOITER: still ours
            self.lives.holding = True

    def resume(self) -> None:
        """Step and send again (the caller has put the vehicles back in their guided mode)."""
        self.paused = False
        self._resumed.set()
        if self.lives is not None:
            self.lives.holding = False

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
        """While paused: wait, then move the mission clock on (:meth:`_clock_stood_still`)."""
        paused_at = self._last_tick_t
        await self._resumed.wait()
        if self.stopped is not None:
            return
        arrays = self.net.fleet.snapshot(self.keys, self.net.now())
        self._clock_stood_still(base, arrays.vehicle_time - base, paused_at)

    def _clock_stood_still(self, base: np.ndarray, mission_t: np.ndarray, since: float) -> None:
        """The mission clock stood still from mission time ``since`` (a pause, an outage of
        every vehicle): move every vehicle's clock base on by the vehicle time that went by
        (the median of ``mission_t``, (n,), the finite ones), so the mission resumes there."""
        ok = np.isfinite(mission_t)
        if np.any(ok):
            base += max(0.0, float(np.median(mission_t[ok])) - since - self.dt)
            self._base = base.tolist()

    def _poke(self, msg: Any, link: Any) -> None:
        key = (link.id, msg.get_srcSystem())
        row = self._row.get(key)
        if row is None or not self._base:
            return
        t = msg.time_boot_ms * 1e-3 - self._base[row]
        # One bogus time must not poison the loop's clocks (the fleet's clock guard drops such
        # frames before they get here; this is the second line): a sample far ahead of the
        # loop is not used for the refresh clock, and a served time in the sample's future
        # (left by one) is forgotten.
        horizon = CLOCK_HORIZON_PERIODS * self.dt
        if self._served_t[row] > t + horizon:
            self._served_t[row] = -math.inf
        if (
            self.on_arrival
            and t <= self._last_tick_t + horizon
            and t - self._served_t[row] >= 0.75 * self.dt - 1e-9
        ):
            self._pending.add(row)
            self._newest_t = max(self._newest_t, t)
            self._arrived.set()
        if t < self._wake_at - 1e-9:
            return
        self._ready.add(key)
        if len(self._ready) >= self._need:
            self._telemetry.set()

    def _on_status(self, msg: Any, link: Any) -> None:
        row = self._row.get((link.id, msg.get_srcSystem()))
        if row is not None and self.lives is not None and not self.paused:
            self.lives.on_status(row, self._last_tick_t)

    async def run(self) -> Tick:
        kinds = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
        unsubscribe = [self.net.on_message(k, self._poke) for k in kinds]
        unsubscribe += [
            self.net.on_message(k, self._on_status) for k in ("HEARTBEAT", "EXTENDED_SYS_STATE")
        ]
        try:
            with frozen_heap(self.options.freeze_heap):
                async with asyncio.TaskGroup() as tg:
                    return await self._loop(tg)
        except BaseExceptionGroup as group:
            # The loop's own error (FleetError) or a mode switch's (CommandError) comes out of
            # the TaskGroup wrapped; report the first one as itself, a one-line message.
            raise group.exceptions[0] from None
        finally:
            for u in unsubscribe:
                u()
            if self.fw.out is not None:
                self.stats.fixed_wing = self.fw.close()

    async def _wait_for_clock(self, mission_t: float, live: int) -> None:
        """Sleep until ``ceil(live / 2)`` vehicles report positions at mission time
        ``mission_t`` or later; after the outage watch's quiet time (wall; at most
        ``lost_after_s``) return anyway so the caller looks again: it re-counts the live
        vehicles, sees an outage begin, or finds every vehicle lost."""
        self._wake_at, self._need = mission_t, max(1, math.ceil(live / 2))
        self._ready.clear()
        self._telemetry.clear()
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(min(self.options.lost_after_s, self.outage.quiet_s)):
                await self._telemetry.wait()

    async def _loop(self, tg: asyncio.TaskGroup) -> Tick:
        net = self.net
        arrays = net.fleet.snapshot(self.keys, net.now())
        base = arrays.vehicle_time.copy()  # each vehicle's own clock at mission time 0
        self._base = base.tolist()
        o = self.options
        self.lives = Lives(
            net,
            self.keys,
            altitude_m=self.plan.altitude,
            stale_after_s=net.config.stale_after_s,
            lost_after_s=o.vehicle_lost_after_s,
            climb_timeout_s=o.climb_timeout_s,
            log=self.log_event,
            spawn=tg.create_task,
            outage=self.outage,
        )
        if (cfg := self._reclaim) is not None:
            self.reclaimer = Reclaimer(
                self.lives, cfg, self.log_event, tg.create_task, self._released
            )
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
            self._rebase_rebooted(base, arrays)
            mission_t = arrays.vehicle_time - base
            lives = self.lives
            assert lives is not None
            if lives.watch_outages(self._last_tick_t, tick_start, mission_t):
                self._outage_from = self._last_tick_t  # the clock stood still: move it on
            if self._outage_from is not None:  # once a position from after it came
                back = mission_t > self._outage_from + 0.5 * self.outage.quiet_s
                if np.any(back):
                    self._clock_stood_still(
                        base, np.where(back, mission_t, np.nan), self._outage_from
                    )
                    self._outage_from = None
                    mission_t = arrays.vehicle_time - base
            arrays, ok, clock = lives.outage_view(arrays, mission_t)
            if not np.any(ok):
                raise FleetError(f"every vehicle is lost{lives.outage_lost}")
            fleet_t = float(np.median(mission_t[clock]))
            if fleet_t + 1e-9 < next_t:
                await self._wait_for_clock(next_t, int(np.count_nonzero(clock)))
                continue
            behind = int((fleet_t - next_t) // dt)
            if behind > 0:  # the loop fell behind the vehicles' clock: skip, and count it
                self.stats.skipped_ticks += behind
                next_t += behind * dt
            t = round(next_t, 9)
            lives.observe_tick(t, mission_t, fleet_t, arrays.fresh)
            if self.reclaimer is not None:
                self.reclaimer.tick(t)
            lives.out[sorted(lives.prepared)] = False  # prepared again: re-admitted below
            snap, sample_t = self._snapshot_at(t, base, arrays)
            alive = snap.alive
            if state is not None:
                state = self._readmit(state, snap, t)
            tick = control_tick(self.plan, self.gains, state, snap, dt, self.v_min)
            state = self._state = tick.state
            self._last_tick, self._last_tick_t = tick, t
            self.last_snapshot, self.last_down = snap, arrays.down
            self._tick_walls.append((tick_start, t))
            (w0, t0), (w1, t1) = self._tick_walls[0], self._tick_walls[-1]
            if t1 > t0 and w1 > w0:  # vehicle seconds per wall second over the last ticks
                self._gap_wall_s = REFRESH_GAP_PERIODS * dt * (w1 - w0) / (t1 - t0)
            send = alive & ~lives.covered  # nothing computed from an outage's stale data
            # a sent-at time ahead of this tick (left by a bogus refresh clock) is forgotten
            np.minimum(self._sent_at, t, out=self._sent_at)
            if self.on_arrival:  # the refresher serves fresh samples; the tick the overdue
                send = alive & (t - self._sent_at >= 1.5 * dt - 1e-9)
            self._send(tick, t, sample_t, arrays.down, arrays.receive_time, send, tick_start, snap)
            self._flown(tick, t, tg)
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

    def _readmit(self, state: MissionState, snap: FleetSnapshot, t: float) -> MissionState:
        """Vehicles alive again in ``snap`` that the phase machine had lost (prepared again
        after their life cycle took them out, or back within the lost threshold) are taken
        back by the core's rule (``core/readmit.py``), with its events."""
        lives = self.lives
        assert lives is not None
        for i in np.flatnonzero(snap.alive & ~self._released).tolist():
            sysid = int(self.sysids[i])
            if sysid in state.lost:
                state, events = readmit(self.plan, state, snap, sysid)
                for e in events:
                    self.log_event(e)
            if i in lives.prepared:
                lives.admitted(i, t)
                if lives.px4[i]:
                    self._offboard_at[i] = t + 1.0
        return state

    def _flown(self, tick: Tick, t: float, tg: asyncio.TaskGroup) -> None:
        """The life cycle learns which vehicles the loop flies now; a PX4 vehicle re-admitted a
        second ago is asked for OFFBOARD (its setpoints have streamed since)."""
        lives = self.lives
        assert lives is not None
        flown = (tick.decision.guidance.alliance >= 0) & ~lives.out & ~lives.in_formation
        if flown.any():
            lives.in_formation |= flown
            lives.observe(t, np.flatnonzero(flown).tolist())
        for i, at in list(self._offboard_at.items()):
            if t >= at:
                del self._offboard_at[i]
                tg.create_task(self.net.commands.set_mode(self.keys[i], "OFFBOARD"))

    def _rebase_rebooted(self, base: np.ndarray, arrays: FleetArrays) -> None:
        """A rebooted vehicle: a new clock base (``reboots.rebase_rebooted``), its served and
        sent times forgotten, the event logged (its life cycle is the life cycle's)."""
        rebooted, now_t = rebase_rebooted(
            self._guards, self._reboots, base, arrays, self.net.now(), self._last_tick_t
        )
        for i in rebooted:
            self._served_t[i] = -math.inf
            self._sent_at[i] = -math.inf
            sysid = int(self.sysids[i])
            self.log_event(
                Event(
                    now_t,
                    "vehicle_clock_rebased",
                    f"vehicle {sysid}: clock restarted (reboot); mission clock re-based",
                    {"sysid": sysid, "reboots": self._guards[i].reboots},
                )
            )
        if rebooted:
            self._base = base.tolist()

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
        if self.lives is not None and self.lives.covered.any():  # held where last seen
            alive = alive | (self.lives.covered & np.isfinite(mission_t))
        if self._released.any():
            alive = alive & ~self._released
        if self.lives is not None and self.lives.out.any():
            alive = alive & ~self.lives.out  # left, lost, rebooted, back: not ours to fly now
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
            # The newest due sample's mission time, never more than two periods past the last
            # tick (a bogus time cannot carry the loop's clocks away), and used once.
            newest, self._newest_t = self._newest_t, -math.inf
            t = round(min(max(newest, self._last_tick_t), self._last_tick_t + 2 * self.dt), 9)
            snap, sample_t = self._snapshot_at(t, base, arrays)
            fresh = control_refresh(
                self.plan, self.gains, tick, snap, self.dt, self.v_min, rows=rows
            )
            send = np.zeros(len(self.keys), dtype=bool)
            send[rows] = True
            if self.lives is not None:
                send &= ~self.lives.covered
            self._send(
                fresh, t, sample_t, arrays.down, arrays.receive_time, send & snap.alive, start,
                snap,
            )  # fmt: skip

    def _refresh_on(self, tick: Tick) -> Refresh:
        """``tick``'s control law on another snapshot, for some rows (the fixed-wing lead)."""
        plan, gains, dt, v_min = self.plan, self.gains, self.dt, self.v_min
        return lambda snap, rows: control_refresh(plan, gains, tick, snap, dt, v_min, rows=rows)

    def _send(
        self,
        tick: Tick,
        t: float,
        sample_t: np.ndarray,
        down: np.ndarray,
        receive_time: np.ndarray,
        wanted: np.ndarray,
        snapshot_wall: float,
        snap: FleetSnapshot,
    ) -> None:
        """Velocity v + u dt and acceleration u (docs/algorithm.md section 8) to the ``wanted``
        vehicles that are controlled, ``t`` being the snapshot's mission time and ``sample_t`` each
        vehicle's own, with a vertical velocity that holds its alliance's altitude (no position
        fields: ArduCopter would read a partly ignored position as a target at x = y = 0), all
        packed and sent at once (``net.setpoints.send_batch``). Latency: from each used position
        frame's arrival to the moment its vehicle's setpoint was handed to the socket."""
        g = tick.decision.guidance
        if self._capped:
            wanted = wanted & (t - self._sent_at >= self._min_gap - 1e-9)
        send = np.flatnonzero(wanted & (g.alliance >= 0))
        if not send.size:
            return
        # Each vehicle's own sample time (mission time) that this setpoint used.
        self._served_t[send] = np.nan_to_num(sample_t[send], nan=t)
        self._sent_at[send] = t
        if self.fw.out is not None:
            fw = self.fw.mask[send]
            self.stats.setpoints_offered += self.fw.send(
                tick, t, send[fw], down, snap, self._refresh_on(tick)
            )
            send = send[~fw]
            if not send.size:
                return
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

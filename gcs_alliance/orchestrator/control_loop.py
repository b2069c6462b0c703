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
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs_alliance.core.control import ControlGains
from gcs_alliance.core.fixedwing import FixedWingLimits
from gcs_alliance.core.phases import (
    Event,
    FleetSnapshot,
    MissionPlan,
    MissionState,
    ObjectiveSpec,
    add_objective,
)
from gcs_alliance.core.tick import Tick, control_refresh, control_tick
from gcs_alliance.errors import FleetError
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.mission.model import Mission, Reclaim
from gcs_alliance.mission.plan import control_gains, fixed_wing_limits, mission_plan, speed_floor
from gcs_alliance.orchestrator.clocks import LoopClocks
from gcs_alliance.orchestrator.fixed_wing import Refresh
from gcs_alliance.orchestrator.heap import frozen_heap
from gcs_alliance.orchestrator.journal import Journal
from gcs_alliance.orchestrator.lifecycle import Lives
from gcs_alliance.orchestrator.options import FlightOptions, FlightStats, OnEvent, OnTick
from gcs_alliance.orchestrator.preflight import MAV_AUTOPILOT_PX4
from gcs_alliance.orchestrator.reclaim import Reclaimer
from gcs_alliance.orchestrator.roster import Roster
from gcs_alliance.orchestrator.setpoints import SetpointOut
from gcs_alliance.record.run import RunWriter


@dataclass(frozen=True)
class LoopSpec:
    """What the control loop flies, in the core's terms: the plan (its ``sysids`` are the
    loop's vehicles, in the order of its keys), the gains, the rate and each vehicle's minimum
    speed, and the fixed-wing envelope (for the vehicles whose HEARTBEAT says fixed wing:
    docs/algorithm.md §12); each vehicle's name for people in the order of the plan's sysids
    (``net2/4`` over several networks; empty: its id), for the events of its life.
    :meth:`from_mission` for a mission file; the benchmark builds one directly (a file stops
    at 255 sysids)."""

    plan: MissionPlan
    gains: ControlGains
    rate_hz: float
    v_min: np.ndarray | float = 0.0
    fixed_wing: FixedWingLimits | None = None
    labels: tuple[str, ...] = ()

    @classmethod
    def from_mission(cls, mission: Mission) -> LoopSpec:
        return cls(
            mission_plan(mission),
            control_gains(mission),
            mission.control.rate_hz,
            np.asarray(speed_floor(mission)),
            fixed_wing_limits(mission),
            mission.labels(),
        )


class ControlLoop:
    """The control loop at the mission's rate in vehicle time (issue 4, item 3).

    Its parts, each in a module of its own: the clocks (``clocks.py``: clock bases, the clock
    gate, served and sent times), the setpoints out (``setpoints.py``), the run record, the
    statistics and the display's callbacks (``journal.py``), who is flown (``roster.py``, over
    each vehicle's life: ``lifecycle.py``)."""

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
        self.stats, self.options = stats, options
        self.plan = spec.plan
        self.gains = spec.gains
        self.dt = 1.0 / spec.rate_hz
        self.v_min = spec.v_min
        # per row of ``keys``: the vehicle's id in the mission (the plan's; ``1000 k + sysid``
        # on the k-th network) and its label; every event names a vehicle by these
        self.sysids = np.asarray(spec.plan.sysids, dtype=np.int64)
        self.labels = spec.labels or tuple(str(s) for s in spec.plan.sysids)
        self.px4 = [k for k in keys if net.fleet.get(k).autopilot == MAV_AUTOPILOT_PX4]
        self.outage = options.outage_policy()
        self.on_arrival = options.send_on_arrival
        self.clocks = LoopClocks(
            net,
            keys,
            self.dt,
            on_arrival=self.on_arrival,
            gate_timeout_s=min(options.lost_after_s, self.outage.quiet_s),
            outage_quiet_s=self.outage.quiet_s,
        )
        self.setpoints = SetpointOut(
            net, keys, stats, self.clocks, spec.fixed_wing, self._refresh_on, setpoint_hz
        )
        self.journal = Journal(writer, stats, spec.gains, on_event, on_tick)
        self._last_tick: Tick | None = None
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
        # Each vehicle's life (orchestrator/lifecycle.py) and who is flown (roster.py), made
        # when the loop starts.
        self.lives: Lives | None = None
        self.roster: Roster | None = None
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
        self.clocks.telemetry.set()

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
        return self.clocks.last_tick_t

    @property
    def released(self) -> np.ndarray:
        """(n,) bool, by row of ``keys``: the vehicles taken out of the formation."""
        return self._released

    def log_event(self, event: Event) -> None:
        """An event from outside the phase machine (an operator's command) in the run record
        and the display, like the machine's own."""
        self.journal.event(event)

    async def _wait_resumed(self) -> None:
        """While paused: wait, then move the mission clock on by the time paused."""
        clocks = self.clocks
        paused_at = clocks.last_tick_t
        await self._resumed.wait()
        if self.stopped is not None:
            return
        arrays = self.net.fleet.snapshot(self.keys, self.net.now())
        clocks.stood_still(arrays.vehicle_time - clocks.base, paused_at)

    def _on_status(self, msg: Any, link: Any) -> None:
        row = self.clocks.rows.get((link.id, msg.get_srcSystem()))
        if row is not None and self.lives is not None and not self.paused:
            self.lives.on_status(row, self.clocks.last_tick_t)

    # --- the loop ---------------------------------------------------------------------------

    async def run(self) -> Tick:
        kinds = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
        unsubscribe = [self.net.on_message(k, self.clocks.poke) for k in kinds]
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
            self.setpoints.close()

    async def _loop(self, tg: asyncio.TaskGroup) -> Tick:
        net = self.net
        self.clocks.start(net.fleet.snapshot(self.keys, net.now()).vehicle_time)
        o, log = self.options, self.journal.event
        self.lives = Lives(
            net,
            self.keys,
            altitude_m=self.plan.altitude,
            stale_after_s=net.config.stale_after_s,
            lost_after_s=o.vehicle_lost_after_s,
            climb_timeout_s=o.climb_timeout_s,
            log=log,
            spawn=tg.create_task,
            outage=self.outage,
            ids=self.sysids.tolist(),
            labels=self.labels,
        )
        self.roster = Roster(
            net, self.keys, self.sysids, self.lives, self._released, self.px4, log, tg.create_task,
            clocks=self.clocks, lost_after_s=o.vehicle_lost_after_s,
        )  # fmt: skip
        if (cfg := self._reclaim) is not None:
            self.reclaimer = Reclaimer(self.lives, cfg, log, tg.create_task, self._released)
        refresher = tg.create_task(self._refresher(self.roster)) if self.on_arrival else None
        try:
            return await self._ticks(self.lives, self.roster)
        finally:
            if refresher is not None:  # the TaskGroup would wait for it forever
                refresher.cancel()

    async def _ticks(self, lives: Lives, roster: Roster) -> Tick:
        net, dt, clocks = self.net, self.dt, self.clocks
        state: MissionState | None = None
        next_t = 0.0
        while True:
            if self.paused:
                await self._wait_resumed()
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
            rebooted, now_t = clocks.after_reboots(arrays, net.now())
            for i in rebooted:
                self.journal.rebooted(
                    now_t, int(self.sysids[i]), clocks.guards[i].reboots, self.labels[i]
                )
            mission_t = arrays.vehicle_time - clocks.base
            if lives.watch_outages(clocks.last_tick_t, tick_start, mission_t):
                clocks.outage_from = clocks.last_tick_t  # the clock stood still: move it on
            mission_t = clocks.after_outage(arrays.vehicle_time, mission_t)
            arrays, ok, clock = lives.outage_view(arrays, mission_t)
            if not np.any(ok):
                raise FleetError(f"every vehicle is lost{lives.outage_lost}")
            fleet_t = float(np.median(mission_t[clock]))
            if fleet_t + 1e-9 < next_t:
                await clocks.wait_for(next_t, int(np.count_nonzero(clock)))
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
            snap, sample_t = roster.snapshot_at(t, arrays)
            if state is not None:
                state = roster.readmit(self.plan, state, snap, t)
            tick = control_tick(self.plan, self.gains, state, snap, dt, self.v_min)
            state = self._state = tick.state
            self._last_tick = tick
            clocks.ticked(t, tick_start)
            self.last_snapshot, self.last_down = snap, arrays.down
            send = clocks.due_at_tick(t, snap.alive, lives.covered)
            self.setpoints.send(
                tick, t, sample_t, arrays.down, arrays.receive_time, send, tick_start, snap
            )
            roster.flown(tick, t)
            self.journal.tick(t, tick, snap, arrays.down, c0)
            if tick.decision.finished:
                return tick
            next_t += dt

    async def _refresher(self, roster: Roster) -> None:
        """Send on arrival: after each burst of due samples (``clocks.burst``), the last
        tick's control law on the fresh snapshot for those vehicles only (over their own
        neighbour pairs), sent to them."""
        net, clocks = self.net, self.clocks
        while True:
            await clocks.burst()
            tick = self._last_tick
            if tick is None or not clocks.pending or self.paused or self.stopped is not None:
                clocks.pending.clear()
                continue
            start = net.now()
            arrays = net.fleet.snapshot(self.keys, start)
            rows, t = clocks.take_due()
            snap, sample_t = roster.snapshot_at(t, arrays)
            fresh = control_refresh(
                self.plan, self.gains, tick, snap, self.dt, self.v_min, rows=rows
            )
            send = np.zeros(len(self.keys), dtype=bool)
            send[rows] = True
            if self.lives is not None:
                send &= ~self.lives.covered
            self.setpoints.send(
                fresh, t, sample_t, arrays.down, arrays.receive_time, send & snap.alive, start,
                snap,
            )  # fmt: skip

    def _refresh_on(self, tick: Tick) -> Refresh:
        """``tick``'s control law on another snapshot, for some rows (the fixed-wing lead)."""
        plan, gains, dt, v_min = self.plan, self.gains, self.dt, self.v_min
        return lambda snap, rows: control_refresh(plan, gains, tick, snap, dt, v_min, rows=rows)

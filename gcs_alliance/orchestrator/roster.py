"""Who the control loop flies, tick by tick (docs/ground-station.md "A vehicle's life"): the
fleet as the phase machine sees it at a tick's (or a refresh's) time; vehicles the phase
machine lost and that are alive again, taken back by the core's rule (``core/readmit.py``); the
life cycle (``lifecycle.py``) told which vehicles are flown; a PX4 vehicle asked for OFFBOARD
once setpoints have streamed to it for a second of vehicle time (at the start, and after a
re-admission). Split out of ``control_loop.py``."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gcs_alliance.core.dynamics import finite
from gcs_alliance.core.guidance import extrapolate_to
from gcs_alliance.core.phases import Event, FleetSnapshot, MissionPlan, MissionState
from gcs_alliance.core.readmit import readmit
from gcs_alliance.core.tick import Tick
from gcs_alliance.fleet.state import FleetArrays, VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.orchestrator.clocks import LoopClocks
from gcs_alliance.orchestrator.lifecycle import Lives, Spawn
from gcs_alliance.orchestrator.preflight import AIRBORNE_M


class Roster:
    """The loop's vehicles (by row of ``keys``; ``sysids`` the plan's) over its :class:`Lives`;
    ``released``: the loop's own (n,) bool of rows the operator took out; ``px4``: the keys
    that fly OFFBOARD; ``spawn`` starts a mode switch in the loop's task group."""

    def __init__(
        self,
        net: Network,
        keys: list[VehicleKey],
        sysids: np.ndarray,
        lives: Lives,
        released: np.ndarray,
        px4: list[VehicleKey],
        log: Callable[[Event], None],
        spawn: Spawn,
        *,
        clocks: LoopClocks,
        lost_after_s: float,
    ) -> None:
        self.net, self.keys, self.sysids, self.lives = net, keys, sysids, lives
        self._clocks, self._lost_after_s = clocks, lost_after_s
        self._released, self._px4 = released, px4
        self._log, self._spawn = log, spawn
        # PX4 wants setpoints streaming (> 2 Hz for > 1 s) before OFFBOARD: asked for all at
        # mission time 1 s, and for a re-admitted one a second (vehicle time) after it
        self._offboard_requested = not px4
        self._offboard_at: dict[int, float] = {}

    def snapshot_at(self, t: float, arrays: FleetArrays) -> tuple[FleetSnapshot, np.ndarray]:
        """The fleet extrapolated to mission time ``t`` (each vehicle by at most one period),
        alive for the phase machine as the loop flies it (held where last seen while an outage
        covers it; not the released, not those out); also each vehicle's own mission time,
        (n,) s."""
        clocks, lives = self._clocks, self.lives
        mission_t = arrays.vehicle_time - clocks.base
        pos, vel, alive = extrapolate_to(
            t,
            mission_t,
            arrays.positions,
            arrays.velocities,
            arrays.alive,
            self._lost_after_s,
            clocks.dt,
        )
        if lives.covered.any():  # held where last seen
            alive = alive | (lives.covered & np.isfinite(mission_t))
        # heard of now and off the ground, flown or not: the guard keeps the flown ones clear
        # of the others, the minimum separation counts them (the law is in the plane: one
        # landed below the formation is no threat)
        present = alive & (finite(arrays.down, fill=0.0) <= -AIRBORNE_M)
        if self._released.any():
            alive = alive & ~self._released
        if lives.out.any():
            alive = alive & ~lives.out  # left, lost, rebooted, back: not ours to fly now
        return FleetSnapshot(t, self.sysids, pos, vel, alive, present), mission_t

    def readmit(
        self, plan: MissionPlan, state: MissionState, snap: FleetSnapshot, t: float
    ) -> MissionState:
        """Vehicles alive again in ``snap`` that the phase machine had lost (prepared again
        after their life cycle took them out, or back within the lost threshold) are taken
        back by the core's rule (``core/readmit.py``), with its events."""
        lives = self.lives
        for i in np.flatnonzero(snap.alive & ~self._released).tolist():
            sysid = int(self.sysids[i])
            if sysid in state.lost:
                state, events = readmit(plan, state, snap, sysid)
                for e in events:
                    self._log(e)
            if i in lives.prepared:
                lives.admitted(i, t)
                if lives.px4[i]:
                    self._offboard_at[i] = t + 1.0
        return state

    def flown(self, tick: Tick, t: float) -> None:
        """The life cycle learns which vehicles the loop flies now; a PX4 vehicle re-admitted a
        second ago is asked for OFFBOARD (its setpoints have streamed since), and every PX4
        vehicle at mission time 1 s."""
        lives = self.lives
        flown = (tick.decision.guidance.alliance >= 0) & ~lives.out & ~lives.in_formation
        if flown.any():
            lives.in_formation |= flown
            lives.observe(t, np.flatnonzero(flown).tolist())
        for i, at in list(self._offboard_at.items()):
            if t >= at:
                del self._offboard_at[i]
                self._spawn(self.net.commands.set_mode(self.keys[i], "OFFBOARD"))
        if not self._offboard_requested and t >= 1.0:
            self._offboard_requested = True
            for k in self._px4:
                self._spawn(self.net.commands.set_mode(k, "OFFBOARD"))

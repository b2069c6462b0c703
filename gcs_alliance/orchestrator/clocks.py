"""The control loop's clocks (docs/ground-station.md): each vehicle's clock base, the clock gate
that wakes the loop for a tick, and the served and sent times of send on arrival. Split out of
``control_loop.py``; the loop reads and writes these fields directly (no accessor on the hot
paths).

Mission time is vehicle time (docs/algorithm.md section 2): a vehicle's mission time is its
``time_boot_ms`` less its clock base (its clock at mission time 0). The base moves on when the
mission clock stood still (a pause, an outage of every vehicle) and is set anew when a vehicle
reboots. :meth:`LoopClocks.poke` sees every position message (N x 20 a second): it wakes the
loop once half the live vehicles have reported at or past the next tick's time (the fleet clock
is their median), and queues the rows whose fresh sample is due a setpoint for the refresher.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import math
from typing import Any

import numpy as np

from gcs_alliance.fleet.arrays import BoolArray, FloatArray
from gcs_alliance.fleet.state import FleetArrays, VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.orchestrator.options import REFRESH_GAP_PERIODS
from gcs_alliance.orchestrator.reboots import rebase_rebooted

#: a sample more than this many periods past the last tick does not drive the refresh clock,
#: and a served time this far in a sample's future is forgotten (one bogus time never stalls)
CLOCK_HORIZON_PERIODS = 50


class LoopClocks:
    """The loop's clocks, by row of ``keys``; ``dt`` the control period (s, vehicle time).

    ``gate_timeout_s``: the longest the gate sleeps (wall) before the loop looks again;
    ``outage_quiet_s``: the outage watch's quiet time (``OutagePolicy.quiet_s``)."""

    def __init__(
        self,
        net: Network,
        keys: list[VehicleKey],
        dt: float,
        *,
        on_arrival: bool,
        gate_timeout_s: float,
        outage_quiet_s: float,
    ) -> None:
        self.dt, self.on_arrival = dt, on_arrival
        self._gate_timeout_s, self._outage_quiet_s = gate_timeout_s, outage_quiet_s
        # The clock gate: the loop sleeps until half the live vehicles have reported a position
        # at or past the next tick's mission time (the fleet clock is their median), checked
        # per message on its own time_boot_ms, so the fleet is snapshot once per tick, not on
        # every one of the N x 20 position messages a second.
        self.telemetry = asyncio.Event()
        #: (link id, sysid) -> row
        self.rows = {(k.link, k.sysid): i for i, k in enumerate(keys)}
        #: (n,) each vehicle's clock at mission time 0 (s; set by :meth:`start`, then moved
        #: on in place); ``_base`` is the same as a list, for the per-message path
        self.base: FloatArray = np.zeros(0)
        self._base: list[float] = []
        self._wake_at = 0.0
        self._need = 1
        self._ready: set[tuple[int, int]] = set()
        #: an outage of all ended: its mission time
        self.outage_from: float | None = None
        # Send on arrival: the rows whose fresh sample is due a setpoint (its own sample time
        # at least 0.75 period after the one its last setpoint used) and the newest sample's
        # mission time; the refresher serves them (at most once per REFRESH_GAP_PERIODS).
        #: (n,) per row: the sample time a setpoint last used, the mission time of the last
        #: setpoint (written in place by the setpoint out, never rebound)
        self.served_t: FloatArray = np.full(len(keys), -np.inf)
        self.sent_at: FloatArray = np.full(len(keys), -np.inf)
        self.pending: set[int] = set()
        self.arrived = asyncio.Event()
        self._newest_t = -math.inf
        self._last_burst = -math.inf
        # each vehicle's clock guard (fleet/state.py): a reboot re-bases its mission clock
        self.guards = [net.fleet.get(k).guard for k in keys]
        self._reboots = [g.reboots for g in self.guards]
        #: the last tick's mission time (s; it stands still while paused)
        self.last_tick_t = 0.0
        self.gap_wall_s = REFRESH_GAP_PERIODS * dt  # until the clock rate is measured
        self._tick_walls: collections.deque[tuple[float, float]] = collections.deque(maxlen=20)

    def start(self, vehicle_time: np.ndarray) -> None:
        """Mission time 0 is now: ``vehicle_time``, (n,) s, each vehicle's clock."""
        self.base = vehicle_time.copy()
        self._base = self.base.tolist()

    def stood_still(self, mission_t: np.ndarray, since: float) -> None:
        """The mission clock stood still from mission time ``since`` (a pause, an outage of
        every vehicle): move every vehicle's clock base on by the vehicle time that went by
        (the median of ``mission_t``, (n,), the finite ones), so the mission resumes there."""
        ok = np.isfinite(mission_t)
        if np.any(ok):
            self.base += max(0.0, float(np.median(mission_t[ok])) - since - self.dt)
            self._base = self.base.tolist()

    def after_outage(self, vehicle_time: FloatArray, mission_t: FloatArray) -> FloatArray:
        """Once a position from after an outage of every vehicle (``outage_from``) came, the
        clock moved on by the time it stood still; the mission times ((n,) s) then."""
        if self.outage_from is None:
            return mission_t
        back = mission_t > self.outage_from + 0.5 * self._outage_quiet_s
        if not np.any(back):
            return mission_t
        self.stood_still(np.where(back, mission_t, np.nan), self.outage_from)
        self.outage_from = None
        return vehicle_time - self.base

    def after_reboots(self, arrays: FleetArrays, wall_now: float) -> tuple[list[int], float]:
        """Rebooted vehicles: a new clock base (``reboots.rebase_rebooted``), their served
        and sent times forgotten. Returns those rows and the mission time now."""
        rebooted, now_t = rebase_rebooted(
            self.guards, self._reboots, self.base, arrays, wall_now, self.last_tick_t
        )
        for i in rebooted:
            self.served_t[i] = -math.inf
            self.sent_at[i] = -math.inf
        if rebooted:
            self._base = self.base.tolist()
        return rebooted, now_t

    def ticked(self, t: float, wall: float) -> None:
        """A tick at mission time ``t`` from a snapshot at ``wall`` (the network's clock):
        the refresher's gap follows the vehicle seconds per wall second of the last ticks."""
        self.last_tick_t = t
        self._tick_walls.append((wall, t))
        (w0, t0), (w1, t1) = self._tick_walls[0], self._tick_walls[-1]
        if t1 > t0 and w1 > w0:
            self.gap_wall_s = REFRESH_GAP_PERIODS * self.dt * (w1 - w0) / (t1 - t0)

    def due_at_tick(self, t: float, alive: BoolArray, covered: BoolArray) -> BoolArray:
        """(n,) bool: whom the tick at mission time ``t`` sends to, of the ``alive`` rows but
        those an outage ``covers`` (nothing computed from its stale data): with send on
        arrival only the overdue (no setpoint for 1.5 periods; the refresher serves fresh
        samples), else all of them."""
        # a sent-at time ahead of this tick (left by a bogus refresh clock) is forgotten
        np.minimum(self.sent_at, t, out=self.sent_at)
        send = alive & ~covered
        if self.on_arrival:
            send &= t - self.sent_at >= 1.5 * self.dt - 1e-9
        return send

    def poke(self, msg: Any, link: Any) -> None:
        """A position message (LOCAL_POSITION_NED, GLOBAL_POSITION_INT) of ``link``."""
        key = (link.id, msg.get_srcSystem())
        row = self.rows.get(key)
        if row is None or not self._base:
            return
        t = msg.time_boot_ms * 1e-3 - self._base[row]
        # One bogus time must not poison the loop's clocks (the fleet's clock guard drops such
        # frames before they get here; this is the second line): a sample far ahead of the
        # loop is not used for the refresh clock, and a served time in the sample's future
        # (left by one) is forgotten.
        horizon = CLOCK_HORIZON_PERIODS * self.dt
        if self.served_t[row] > t + horizon:
            self.served_t[row] = -math.inf
        if (
            self.on_arrival
            and t <= self.last_tick_t + horizon
            and t - self.served_t[row] >= 0.75 * self.dt - 1e-9
        ):
            self.pending.add(row)
            self._newest_t = max(self._newest_t, t)
            self.arrived.set()
        if t < self._wake_at - 1e-9:
            return
        self._ready.add(key)
        if len(self._ready) >= self._need:
            self.telemetry.set()

    async def wait_for(self, mission_t: float, live: int) -> None:
        """Sleep until ``ceil(live / 2)`` vehicles report positions at mission time
        ``mission_t`` or later; after ``gate_timeout_s`` (wall) return anyway so the caller
        looks again: it re-counts the live vehicles, sees an outage begin, or finds every
        vehicle lost."""
        self._wake_at, self._need = mission_t, max(1, math.ceil(live / 2))
        self._ready.clear()
        self.telemetry.clear()
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(self._gate_timeout_s):
                await self.telemetry.wait()

    async def burst(self) -> None:
        """Send on arrival: wait for due samples, then batch what arrives together (a mock
        physics step's burst, a busy link's queue): at most one return per
        REFRESH_GAP_PERIODS of the period (vehicle time), a couple of event-loop turns to read
        the rest of it."""
        clock = asyncio.get_running_loop().time
        await self.arrived.wait()
        await asyncio.sleep(max(0.0, self._last_burst + self.gap_wall_s - clock()))
        await asyncio.sleep(0)
        self.arrived.clear()
        self._last_burst = clock()

    def take_due(self) -> tuple[np.ndarray, float]:
        """The rows due a refresh (then cleared) and the mission time to refresh them at: the
        newest due sample's, never more than two periods past the last tick (a bogus time
        cannot carry the loop's clocks away), and used once."""
        rows = np.fromiter(self.pending, dtype=np.intp)
        self.pending.clear()
        newest, self._newest_t = self._newest_t, -math.inf
        last = self.last_tick_t
        return rows, round(min(max(newest, last), last + 2 * self.dt), 9)

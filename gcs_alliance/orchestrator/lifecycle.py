"""Each vehicle's life cycle while the control loop flies (issue 11, item 1): the pure machine of
``fleet/lifecycle.py`` fed from the fleet's telemetry, its transitions as events, which vehicles
are out, and the preparation of one that is back (docs/ground-station.md "A vehicle's life").

Health is the worse of two clocks: the link layer's (heartbeat and position receive times, wall)
and the vehicle's own (its last position's mission time behind the fleet's by ``stale_after_s``
or ``lost_after_s`` of vehicle time), so that a link drop is seen in vehicle time against a
simulator running 20 times faster as against a real vehicle.

A group of vehicles gone quiet together (a link's, or all of them) is an outage, not as many
losses (``fleet/outage.py``; docs/ground-station.md "Outages"): :meth:`Lives.watch_outages`
logs ``outage_start`` / ``outage_end`` / ``outage_lost`` and keeps ``covered``, the rows whose
silence it explains; their machines read their health as OK meanwhile (nothing happened to the
vehicles), and the loop keeps them in their alliances and sends them nothing.

Every event names a vehicle by its id in the mission (``ids``: ``1000 k + sysid`` on the
mission's k-th network) and its label, as the phase machine's events do; never by its sysid on
its own network, which another network may use too (issues 11/13).
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from gcs_alliance.core.health import LinkHealth
from gcs_alliance.core.phases import Event
from gcs_alliance.errors import GcsAllianceError
from gcs_alliance.fleet.lifecycle import Life, Reading, advance, is_out
from gcs_alliance.fleet.modes import MAV_TYPE_FIXED_WING
from gcs_alliance.fleet.outage import OutageChange, OutagePolicy, OutageWatch
from gcs_alliance.fleet.state import FleetArrays, VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.orchestrator.preflight import MAV_AUTOPILOT_PX4, is_ready, prepare_again

Spawn = Callable[[Coroutine[Any, Any, None]], object]
_ORDER = {LinkHealth.OK: 0, LinkHealth.STALE: 1, LinkHealth.LOST: 2}


class Lives:
    """The life of every vehicle of the loop, by row of ``keys``."""

    def __init__(
        self,
        net: Network,
        keys: list[VehicleKey],
        *,
        altitude_m: float,
        stale_after_s: float,
        lost_after_s: float,
        climb_timeout_s: float,
        log: Callable[[Event], None],
        spawn: Spawn,
        outage: OutagePolicy | None = None,
        ids: Sequence[int] | None = None,
        labels: Sequence[str] | None = None,
    ) -> None:
        self.net, self.keys = net, keys
        #: per row, the vehicle's id in the mission (its sysid on one network, ``1000 k +
        #: sysid`` on the k-th: ``mission.ids``) and its name for people (``net2/4``): every
        #: event names a vehicle by these, as the phase machine's do, never by its sysid on
        #: its own network (two networks may share sysids). Default: the keys' sysids.
        self.ids = [int(s) for s in ids] if ids is not None else [k.sysid for k in keys]
        self.labels = list(labels) if labels else [str(s) for s in self.ids]
        if len(self.ids) != len(keys) or len(self.labels) != len(keys):
            raise ValueError(
                f"{len(keys)} vehicles but {len(self.ids)} ids and {len(self.labels)} labels"
            )
        self.altitude_m, self.climb_timeout_s = altitude_m, climb_timeout_s
        self.stale_after_s, self.lost_after_s = stale_after_s, lost_after_s
        self._log, self._spawn = log, spawn
        n = len(keys)
        self.states = [Life.SEEN] * n
        self._guards = [net.fleet.get(k).guard for k in keys]
        self._reboots = [g.reboots for g in self._guards]
        #: flown by the loop (the orchestrator sets it); out: no setpoints, lost to the core
        self.in_formation = np.zeros(n, dtype=bool)
        self.out = np.zeros(n, dtype=bool)
        self.px4 = [net.fleet.get(k).autopilot == MAV_AUTOPILOT_PX4 for k in keys]
        #: ArduPlane rows: flown in GUIDED, but TAKEOFF while we prepare one again and LOITER
        #: while the loop holds (``holding``, set by the loop's pause) are ours too
        self.arduplane = [
            not p and net.fleet.get(k).mav_type == MAV_TYPE_FIXED_WING
            for p, k in zip(self.px4, keys, strict=True)
        ]
        self.holding = False
        #: PX4 rows whose OFFBOARD the loop has not seen yet (HOLD and TAKEOFF count as ours)
        self.awaiting_offboard = {i for i, p in enumerate(self.px4) if p}
        self._preparing: set[int] = set()
        #: rows prepared again and not yet re-admitted (the loop takes them at its next tick)
        self.prepared: set[int] = set()
        # per row: the last position's mission time, and the fleet's (set at each tick)
        self.sample_t = np.full(n, np.nan)
        self.fleet_t = 0.0
        self._status: list[object] = [None] * n  # what on_status last saw of each row
        #: per row that left: the mission time it left and what telemetry said then (the
        #: mission's ``reclaim``, orchestrator/reclaim.py, decides on it)
        self.left_at: dict[int, tuple[float, Reading]] = {}
        # outages: each link's vehicles a group, and all of them one more when on several links
        self._rows = np.array([net.fleet.get(k).row for k in keys], dtype=np.intp)
        by_link: dict[int, list[int]] = {}
        for i, k in enumerate(keys):
            by_link.setdefault(k.link, []).append(i)
        groups = {
            f"link {link} ({net.link(link).url})": np.array(rows, dtype=np.intp)
            for link, rows in by_link.items()
        }
        if len(by_link) > 1:
            groups["all links"] = np.arange(n, dtype=np.intp)
        self.outages = OutageWatch(groups, n, outage or OutagePolicy())
        #: rows an outage covers: not lost, not fresh, no setpoints (``fleet/outage.py``)
        self.covered = self.outages.covered
        #: which outage outlasted its bound last, for the loop's error ("": none did)
        self.outage_lost = ""
        # outages cover every vehicle flown (the mission clock stands still) since the last
        # look; and such a silence whose end the loop has not been told of yet
        self._every_covered = False
        self._standstill = False

    def _guided(self, i: int, mode: str) -> bool:
        if self.arduplane[i]:
            return (
                mode == "GUIDED"
                or (mode == "TAKEOFF" and i in self._preparing)
                or (mode == "LOITER" and self.holding)
            )
        if not self.px4[i]:
            return mode == "GUIDED"
        if mode == "OFFBOARD":
            self.awaiting_offboard.discard(i)
            return True
        return i in self.awaiting_offboard and mode in ("HOLD", "TAKEOFF")

    def _health(self, i: int, now: float) -> LinkHealth:
        """The worse of the link's health (wall) and the vehicle clock's (its last position's
        age in vehicle time behind the fleet's); OK while an outage covers it."""
        if self.covered[i]:
            return LinkHealth.OK
        link = self.net.fleet.get(self.keys[i]).health(now)
        age = self.fleet_t - self.sample_t[i]  # NaN before any position: the link's word
        own = LinkHealth.OK
        if age > self.lost_after_s:
            own = LinkHealth.LOST
        elif age > self.stale_after_s:
            own = LinkHealth.STALE
        return link if _ORDER[link] >= _ORDER[own] else own

    def observe_tick(
        self, t: float, mission_t: np.ndarray, fleet_t: float, fresh: np.ndarray
    ) -> None:
        """At a tick: each row's last position's mission time ``mission_t`` (n,) and the fleet's
        ``fleet_t``; step the rows whose life may move (not flying in the formation, not
        ``fresh``, behind in vehicle time, or rebooted); the others move on their heartbeat
        (:meth:`on_status`)."""
        self.sample_t, self.fleet_t = mission_t, fleet_t
        with np.errstate(invalid="ignore"):
            behind = (fleet_t - mission_t) > self.stale_after_s
        flying = np.fromiter(
            (s is Life.IN_FORMATION for s in self.states), dtype=bool, count=len(self.states)
        )
        rebooted = [i for i, g in enumerate(self._guards) if g.reboots != self._reboots[i]]
        rows = set(np.flatnonzero(~flying | ~fresh | behind).tolist()) | set(rebooted)
        if rows:
            self.observe(t, sorted(rows))

    def watch_outages(self, t: float, now: float, mission_t: np.ndarray) -> bool:
        """Look for outages at receive time ``now`` (the fleet's clock: the last tick's),
        ``mission_t`` (n,) each row's last position's mission time; log each change as an event
        at mission time ``t``. True, once per such silence, when outages covered every vehicle
        still flown (one outage, or one per link) and one of them ended now (the mission clock
        stood still through it: the caller moves it on)."""
        t_ = self.net.fleet.table
        hb, pos = t_.hb_rx[self._rows], t_.pos_rx[self._rows]
        changes = self.outages.update(
            now, self.fleet_t, np.fmax(hb, pos), np.minimum(hb, pos), mission_t
        )
        ended = False
        for c in changes:
            self._log(self._outage_event(t, c))
            if c.kind == "lost":
                bound = self.outages.policy.lost_after_s
                self.outage_lost = f" (an outage of {c.group} longer than {bound:g} s)"
            ended |= c.kind == "end"
        whole = ended and self._standstill
        if whole:
            self._standstill = False
        every = bool(self.covered.any() and self.covered[~self.out].all())
        if every and not self._every_covered:  # the mission clock stands still from now
            self._standstill = True
        self._every_covered = every
        return whole

    def outage_view(
        self, arrays: FleetArrays, mission_t: np.ndarray
    ) -> tuple[FleetArrays, np.ndarray, np.ndarray]:
        """The snapshot as the loop uses it while outages last: the rows they cover alive (not
        lost) and not fresh; also the rows with a live clock (``ok``, (n,)) and those that set
        the fleet's clock (``ok`` less the covered ones, whose clocks stand still, unless that
        leaves none)."""
        covered = self.covered
        if covered.any():
            alive = arrays.alive | (covered & np.isfinite(mission_t))
            arrays = replace(arrays, alive=alive, fresh=arrays.fresh & ~covered)
        ok = np.isfinite(mission_t) & arrays.alive
        clock = ok & ~covered if np.any(ok & ~covered) else ok
        return arrays, ok, clock

    def _outage_event(self, t: float, c: OutageChange) -> Event:
        sysids = [self.ids[i] for i in c.rows]
        what = {
            "start": f"outage of {c.group}: {len(sysids)} vehicles quiet together for "
            f"{c.duration_s:.1f} s, stale (no setpoints), not lost",
            "end": f"outage of {c.group} over after {c.duration_s:.1f} s: heard again",
            "lost": f"outage of {c.group} longer than {self.outages.policy.lost_after_s:g} s: "
            "its vehicles are lost",
        }[c.kind]
        data = {"link": c.group, "sysids": sysids, "duration_s": round(c.duration_s, 3)}
        return Event(t, f"outage_{c.kind}", what, data)

    def on_status(self, i: int, t: float) -> None:
        """A HEARTBEAT or EXTENDED_SYS_STATE of row ``i`` came: step it if what the machine reads
        of it (mode, armed, system status, landed state) changed."""
        v = self.net.fleet.get(self.keys[i])
        hb, ess = v.last.get("HEARTBEAT"), v.last.get("EXTENDED_SYS_STATE")
        sig = (
            None if hb is None else (hb.custom_mode, hb.base_mode, hb.system_status),
            None if ess is None else ess.landed_state,
        )
        if sig != self._status[i]:
            self._status[i] = sig
            self.observe(t, [i])

    def reading(self, i: int, now: float) -> Reading:
        v = self.net.fleet.get(self.keys[i])
        ess = v.message("EXTENDED_SYS_STATE")
        mode = v.mode
        return Reading(
            health=self._health(i, now),
            ready=is_ready(self.net, self.keys[i]),
            mode=mode,
            guided=self._guided(i, mode),
            armed=v.armed,
            system_status=v.system_status,
            landed_state=None if ess is None else int(ess.landed_state),
            reboots=self._guards[i].reboots,
            in_formation=bool(self.in_formation[i]),
        )

    def observe(self, t: float, rows: list[int] | range | None = None) -> None:
        """Step each row's machine on its telemetry now; log every transition as an event at
        mission time ``t``; keep ``out`` and start the preparation of a vehicle that is back."""
        now = self.net.now()
        for i in range(len(self.keys)) if rows is None else rows:
            r = self.reading(i, now)
            for tr in advance(self.states[i], r, self._reboots[i]):
                self._reboots[i] = r.reboots
                self.states[i] = tr.after
                if tr.after in (Life.LEFT, Life.LOST, Life.REBOOTED):
                    self.prepared.discard(i)  # out again before re-admission: prepare anew
                if tr.after is Life.LEFT:
                    self.left_at[i] = (t, r)
                self._log(
                    Event(
                        t,
                        f"life_{tr.after.value}",
                        f"vehicle {self.labels[i]}: {tr.after.value} ({tr.reason})",
                        {"sysid": self.ids[i], "from": tr.before.value, "reason": tr.reason},
                    )
                )
            state = self.states[i]
            if is_out(state) and i not in self.prepared:
                self.out[i] = True
                self.in_formation[i] = False
            if state is Life.BACK and i not in self._preparing and i not in self.prepared:
                self._preparing.add(i)
                self._spawn(self._prepare(i))

    def admitted(self, i: int, t: float) -> None:
        """The loop flies row ``i`` again (re-admitted to an alliance by the core)."""
        self.prepared.discard(i)
        self.out[i] = False
        self.in_formation[i] = True
        if self.px4[i]:
            self.awaiting_offboard.add(i)
        self.observe(t, [i])

    async def _prepare(self, i: int) -> None:
        key, vid, name = self.keys[i], self.ids[i], self.labels[i]
        try:
            steps = await prepare_again(
                self.net, key, self.altitude_m, climb_timeout_s=self.climb_timeout_s
            )
        except (GcsAllianceError, TimeoutError) as exc:
            self.states[i] = Life.LEFT
            self._log(
                Event(
                    self.fleet_t,
                    "life_left",
                    f"vehicle {name}: left (preparation failed: {exc})",
                    {"sysid": vid, "from": "back", "reason": f"preparation failed: {exc}"},
                )
            )
            return
        finally:
            self._preparing.discard(i)
        if self.states[i] is Life.BACK:
            self.prepared.add(i)
            what = ", ".join(steps) or "nothing to do"
            self._log(
                Event(
                    self.fleet_t,
                    "life_prepared",
                    f"vehicle {name}: prepared again ({what})",
                    {"sysid": vid, "steps": steps},
                )
            )

"""A whole link gone quiet is an outage, not a loss of every vehicle on it (issue 11;
docs/ground-station.md "Outages").

The loss rule of ``core/health.py`` is per vehicle: no heartbeat for ``lost_after_s``. When the
ground station's own link goes quiet (its radio unplugged, its network down, the process
descheduled for seconds on a loaded host) every vehicle on it trips that rule at once, and a
run would end "every vehicle is lost" although nothing happened to the vehicles. So vehicles are
also watched in *groups* (each link's, and all of them together, the ground station's own
reception): when the vehicles of a group that were still being heard went quiet together
(their last frames within ``window_s`` of each other, ``quiet_s`` ago or more: all of them, or
at least ``share`` of them), that is an outage of the group. Its members are *covered*: not
lost, not fresh (no setpoint is computed for them from stale data), kept where they were, until
each is heard again (both a heartbeat and a position since the outage began) or the outage has
lasted ``lost_after_s`` (then the normal rule applies and they are lost). A member the others
came back without is left to the normal rule ``rejoin_s`` after the group's first frame.

One silence is one outage: a vehicle is a member of one outage at most (the groups are looked
at in order, each link's before "all links", so a whole fleet gone quiet on two links is an
outage of each link, not a third of all of them with every vehicle in two), and a vehicle's
silence is reported once: one not heard since an outage it was a member of began is in no new
outage (the members an outage ended without, or one that lasted too long, are left to the loss
rule; no second outage, of their group or another, starts on the silence the first reported).

Silence is counted on two clocks, either will do: receive time (wall) and the fleet's vehicle
clock (the mission time of each vehicle's last position behind the fleet's), so that an outage
of one link among several is seen as early against a mock at 20x as against real vehicles;
when every vehicle is quiet the vehicle clock stands still and wall time is all there is.

Pure: the caller passes the clocks and the receive times (CONTRIBUTING.md rule 9).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class OutagePolicy:
    """Seconds (wall or vehicle time, whichever is larger) and a group size.

    ``quiet_s``: a vehicle not heard for this long is quiet (shorter than the stale and lost
    times, so the outage is declared before any member would go stale), or its last position
    ``quiet_vehicle_s`` of vehicle time behind the fleet's (the stale time: a mock at 20x
    reads 0.1 s of jitter as 2 s of vehicle time; the outage is looked at before a vehicle's
    life goes stale in the same tick); ``window_s``: the
    members are the quiet vehicles whose last frame came within this of the newest of them;
    ``lost_after_s``: an outage longer than this loses its members (``run --outage-lost-after``);
    ``rejoin_s``: after the group's first frame, a member not yet heard again is left to the
    normal rule this much later; ``min_vehicles``: fewer members is not an outage (one vehicle
    alone going quiet is that vehicle's own business); ``share``: nor is it when fewer than
    this share of the group's vehicles heard until then went quiet together (an overloaded
    host drops most frames of a shared port, not all: 982 of 1000 vehicles went quiet at once
    in a 1000-vehicle run, the other 18 still talked).
    """

    quiet_s: float = 1.5
    quiet_vehicle_s: float = 3.0
    window_s: float = 1.0
    lost_after_s: float = 30.0
    rejoin_s: float = 2.0
    min_vehicles: int = 2
    share: float = 0.9

    def __post_init__(self) -> None:
        for name in ("quiet_s", "quiet_vehicle_s", "window_s", "lost_after_s", "rejoin_s"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"outage {name} must be > 0, got {value}")
        if self.min_vehicles < 2:
            raise ValueError(f"outage min_vehicles must be >= 2, got {self.min_vehicles}")
        if not 0.5 < self.share <= 1.0:
            raise ValueError(f"outage share must be in (0.5, 1], got {self.share}")


@dataclass(frozen=True)
class OutageChange:
    """An outage of group ``group`` began (``kind`` ``start``), ended (``end``: its first frame
    came) or lasted too long (``lost``: its members are left to the loss rule). ``rows`` its
    members; ``duration_s`` from its last frame before (larger of the two clocks)."""

    kind: str
    group: str
    rows: tuple[int, ...]
    duration_s: float


@dataclass
class _Outage:
    rows: npt.NDArray[np.intp]
    wall0: float  # the group's last frame before the silence (receive time)
    fleet0: float  # the fleet's clock then (mission time)
    ended_wall: float | None = None


@dataclass
class OutageWatch:
    """The outages of named groups of rows (a row is a vehicle, as in the fleet's arrays).

    :meth:`update` at each look (a tick, a wait that timed out) returns what changed;
    ``covered`` is then the rows an outage shields from the loss rule."""

    groups: dict[str, npt.NDArray[np.intp]]
    n: int
    policy: OutagePolicy = field(default_factory=OutagePolicy)
    covered: BoolArray = field(init=False)
    _active: dict[str, _Outage] = field(default_factory=dict, init=False)
    #: per row, the last frame before the last outage it was in: a silence reported once
    _spent: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.covered = np.zeros(self.n, dtype=bool)
        self._spent = np.full(self.n, -np.inf)
        # a group too small for an outage is never looked at (1000 links of one vehicle each
        # leave one group to watch per tick: all of them)
        small = [g for g, rows in self.groups.items() if rows.size < self.policy.min_vehicles]
        for g in small:
            del self.groups[g]

    @property
    def active(self) -> list[str]:
        """The groups in an outage now (not yet heard again)."""
        return [g for g, o in self._active.items() if o.ended_wall is None]

    def update(
        self,
        now: float,
        fleet_t: float,
        heard_any: FloatArray,
        heard_all: FloatArray,
        sample_t: FloatArray,
    ) -> list[OutageChange]:
        """At receive time ``now`` and fleet clock ``fleet_t`` (mission s), with per row the
        receive time of its last frame of any kind ``heard_any`` (n,), of the older of its last
        heartbeat and last position ``heard_all`` (n,), and its last position's mission time
        ``sample_t`` (n,); NaN: never. Returns the changes, in group order."""
        p = self.policy
        changes: list[OutageChange] = []
        for name, rows in self.groups.items():
            o = self._active.get(name)
            if o is None:
                o = self._begin(name, rows, now, fleet_t, heard_any, sample_t, changes)
                if o is None:
                    continue
            wall = now - o.wall0
            vehicle = fleet_t - o.fleet0
            back = heard_all[o.rows] > o.wall0  # NaN compares False
            if o.ended_wall is None and np.any(heard_any[o.rows] > o.wall0):
                o.ended_wall = now
                changes.append(OutageChange("end", name, _t(o.rows), max(wall, vehicle)))
            if max(wall, vehicle) > p.lost_after_s and o.ended_wall is None:
                changes.append(OutageChange("lost", name, _t(o.rows), max(wall, vehicle)))
                del self._active[name]
                continue
            if o.ended_wall is not None:  # wall only: the vehicle clock may jump at the end
                since = now - o.ended_wall
                if np.all(back) or since > p.rejoin_s:
                    del self._active[name]
                    continue
                o.rows = o.rows[~back]  # those heard again are on their own again
        self.covered[:] = False
        for o in self._active.values():
            self.covered[o.rows] = True
        return changes

    def _begin(
        self,
        name: str,
        rows: npt.NDArray[np.intp],
        now: float,
        fleet_t: float,
        heard_any: FloatArray,
        sample_t: FloatArray,
        changes: list[OutageChange],
    ) -> _Outage | None:
        p = self.policy
        heard, samples = heard_any[rows], sample_t[rows]
        with np.errstate(invalid="ignore"):  # NaN (never heard) is never quiet
            quiet = ((now - heard) >= p.quiet_s) | ((fleet_t - samples) >= p.quiet_vehicle_s)
        if not np.any(quiet & np.isfinite(heard)):
            return None
        # not looked at: other outages' members (theirs), and the rows not heard since an
        # outage they were in began (that silence was reported)
        with np.errstate(invalid="ignore"):
            free = ~(heard <= self._spent[rows])
        if self._active:
            free &= ~self._taken()[rows]
        if not np.all(free):
            rows, heard, samples, quiet = rows[free], heard[free], samples[free], quiet[free]
            if not np.any(quiet & np.isfinite(heard)):
                return None
        last = float(np.nanmax(np.where(quiet, heard, np.nan)))
        with np.errstate(invalid="ignore"):
            together = quiet & (last - heard <= p.window_s)
            talking = heard >= last - p.window_s  # heard then: quiet together, or still
        n = int(np.count_nonzero(together))
        if n < p.min_vehicles or n < p.share * int(np.count_nonzero(talking)):
            return None
        members = rows[together]
        ms = samples[together]
        newest = float(np.nanmax(ms)) if np.any(np.isfinite(ms)) else fleet_t
        o = _Outage(members, last, min(newest, fleet_t))
        self._active[name] = o
        self._spent[members] = last
        changes.append(OutageChange("start", name, _t(members), max(now - last, fleet_t - newest)))
        return o

    def _taken(self) -> BoolArray:
        """The rows some active outage has as members, (n,)."""
        taken = np.zeros(self.n, dtype=bool)
        for o in self._active.values():
            taken[o.rows] = True
        return taken


def _t(rows: npt.NDArray[np.intp]) -> tuple[int, ...]:
    return tuple(int(r) for r in rows)

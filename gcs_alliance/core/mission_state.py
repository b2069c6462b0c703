"""The mission phase machine's data: the plan, the fleet snapshot it steps on, alliances,
events, the state and the decision (docs/algorithm.md section 5), and the small helpers every
part of the machine shares. The machine itself is :mod:`gcs_alliance.core.phases`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_alliance.core.control import Guidance
from gcs_alliance.core.dynamics import FloatArray
from gcs_alliance.core.formations import assign_slots, formation_offsets
from gcs_alliance.core.iccm import elect_leader
from gcs_alliance.core.obstacles import (
    ObstacleField,
)


class Phase(StrEnum):
    """The mission as a whole."""

    CRUISE = "cruise"
    TASKING = "tasking"
    REGROUP = "regroup"
    FINAL = "final"
    DONE = "done"
    FAILED = "failed"


class Stage(StrEnum):
    """One alliance's stage."""

    FORMATION = "formation"  # the cruise group: flies the initial formation's heading
    TRANSIT = "transit"  # to its objective
    TASK = "task"  # orbit or hold at the objective for the task duration
    RETURN = "return"  # to the regroup point
    WAIT = "wait"  # orbit the regroup point until every alliance is there
    FINAL = "final"  # the regrouped fleet in its final formation


class ObjectiveStatus(StrEnum):
    PENDING = "pending"  # not yet detected
    ACTIVE = "active"  # detected, waiting for enough PAMs
    ASSIGNED = "assigned"  # an alliance serves it
    DONE = "done"  # its task is complete


@dataclass(frozen=True)
class FormationSpec:
    """Shape of a formation; angles in radians (see ``core.formations``)."""

    shape: str
    spacing: float
    heading: float = 0.0
    arm_angle: float = 3 * math.pi / 4
    offsets: tuple[tuple[float, float], ...] | None = None

    def slots(self, n: int, heading: float | None = None) -> FloatArray:
        """(n, 2) slots in the mission frame about the formation's reference."""
        return formation_offsets(
            self.shape,
            n,
            self.spacing,
            self.heading if heading is None else heading,
            arm_angle=self.arm_angle,
            offsets=self.offsets,
        )


@dataclass(frozen=True)
class ObjectiveSpec:
    name: str
    position: tuple[float, float]
    required: int
    zone_radius: float
    task_duration: float
    detection_radius: float | None = None
    activation_time: float | None = None
    task_kind: str = "orbit"
    orbit_radius: float = 300.0
    orbit_direction: int = 1  # +1 clockwise seen from above, -1 anticlockwise
    formation: FormationSpec = FormationSpec("line", 100.0)


@dataclass(frozen=True)
class MissionPlan:
    """Everything the phase machine needs, in SI units and radians."""

    sysids: tuple[int, ...]
    objectives: tuple[ObjectiveSpec, ...]
    cruise_heading: float
    cruise_formation: FormationSpec
    regroup_point: tuple[float, float]
    regroup_radius: float
    final_formation: FormationSpec
    cruise_speed: float
    v_max: float
    d_commu: float
    fixed_wing: tuple[bool, ...] = ()
    settle_time: float = 60.0
    formation_tolerance: float = 2.0
    max_final_time: float = 600.0
    max_time: float = 3600.0
    sigma_1: float = 1.0
    sigma_2: float = 1.0
    alpha: float = 6.0
    beta: float = 5.0
    ants: int | None = None  # None: ACPPA's default effort for the fleet size
    max_rounds: int = 50
    iterations: int | None = None
    seed: int = 0
    altitude: float = 100.0
    altitude_step: float = 0.0
    fence: tuple[tuple[float, float], ...] | None = None  # inclusion polygon, [north, east]
    # No-fly zones and the escape from local minima (docs/obstacles.md). A leader in transit
    # or returning that gets no nearer its goal by stall_progress metres in stall_time
    # seconds is stalled; with escape on it then flies the sub-goals of escape_route().
    obstacles: ObstacleField | None = None
    # off: no progress tracking at all (the paper's phase machine, state for state)
    detect_stalls: bool = False
    escape: bool = True
    stall_time: float = 45.0
    stall_progress: float = 50.0
    escape_accept: float = 150.0  # a sub-goal within this is reached
    escape_detour: float = 300.0  # side step of a detour when no obstacle blocks the goal
    # cruise_speed^2 / u_max: the tightest turn at cruise speed (m); the escape plans no leg
    # nearer a zone than this plus the guard's buffer (escape.escape_clearances); 0: unknown
    cruise_turn_radius: float = 0.0


@dataclass(frozen=True)
class FleetSnapshot:
    """The fleet at one instant of vehicle time.

    ``sysids`` (n,), ``positions`` and ``velocities`` (n, 2) in the mission frame, ``alive``
    (n,) False for a vehicle the ground station has declared lost (or does not fly now).
    ``present`` (n,): True for every vehicle whose position is current, flown or not (one that
    left, was released or is being prepared again); the separation guard keeps the flown
    vehicles clear of it and the minimum separation counts it. None: the ``alive`` vehicles.
    """

    time: float
    sysids: NDArray[np.int64]
    positions: FloatArray
    velocities: FloatArray
    alive: NDArray[np.bool_]
    present: NDArray[np.bool_] | None = None

    @property
    def here(self) -> NDArray[np.bool_]:
        """(n,) bool: the vehicles with a current position, ``present | alive`` (``alive``
        when ``present`` is None)."""
        return self.alive if self.present is None else self.present | self.alive


@dataclass(frozen=True)
class FollowerWatch:
    """A follower farther than ``escape_accept`` from its slot (docs/obstacles.md, followers):
    its best distance to the slot and when it was reached (restarted when its escape's
    sub-goals are flown or planned again); the last progress before the current stall (None:
    not stalled); the escape's sub-goals left and the clearance they were planned with."""

    sysid: int
    best: float
    since: float
    stalled_at: float | None = None
    escape: tuple[tuple[float, float], ...] = ()
    escape_clearance: float = 0.0


@dataclass(frozen=True)
class Alliance:
    """An alliance: its members (sysids), leader, formation slots, stage."""

    id: int
    objective: int | None
    members: tuple[int, ...]
    leader: int
    offsets: tuple[tuple[float, float], ...]
    stage: Stage
    since: float
    layer: int = 0
    orbit_direction: int = 1
    arrivals: tuple[tuple[int, float], ...] = ()
    # Stagnation (docs/obstacles.md): the stage, the leader's best distance to its goal and
    # when it was reached (restarted when an escape's sub-goals are flown or replanned); the
    # last progress before the current stall (None: not stalled); the escape's sub-goals
    # left and the clearance they were planned with.
    progress: tuple[str, float, float] | None = None
    stalled_at: float | None = None
    escape: tuple[tuple[float, float], ...] = ()
    escape_clearance: float = 0.0
    # The followers far from their slots, watched the same way (docs/obstacles.md).
    followers: tuple[FollowerWatch, ...] = ()


@dataclass(frozen=True)
class Event:
    """Something that happened, for the log, the display and the summary."""

    time: float
    kind: str
    message: str
    data: dict[str, Any]


@dataclass(frozen=True)
class MissionState:
    phase: Phase
    started_at: float
    alliances: tuple[Alliance, ...]
    objectives: tuple[ObjectiveStatus, ...]
    next_id: int = 0
    partitions: int = 0
    lost: frozenset[int] = frozenset()
    waiting_reported: frozenset[int] = frozenset()
    merged_at: float | None = None
    settled_since: float | None = None
    finished_at: float | None = None
    fence_clipped: frozenset[int] = frozenset()  # sysids whose setpoint the fence clips


@dataclass(frozen=True)
class Decision:
    """The phase machine's output for one snapshot."""

    phase: Phase
    guidance: Guidance
    events: tuple[Event, ...]
    alliance_count: int
    alliance_ids: tuple[int, ...] = ()
    """Stable id of each alliance, indexed like ``guidance.alliance``."""

    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)


class Index:
    """sysid -> row of the snapshot."""

    def __init__(self, snap: FleetSnapshot) -> None:
        self.snap = snap
        self.row = {int(s): i for i, s in enumerate(snap.sysids)}

    def pos(self, sysids: tuple[int, ...] | list[int]) -> FloatArray:
        return self.snap.positions[[self.row[s] for s in sysids]]


def dist(a: FloatArray | tuple[float, float], b: FloatArray | tuple[float, float]) -> float:
    return float(math.hypot(a[0] - b[0], a[1] - b[1]))


def heading_to(idx: Index, members: tuple[int, ...], target: tuple[float, float]) -> float:
    """The direction (rad from north) from the members' centroid to ``target``."""
    c = idx.pos(members).mean(axis=0)
    return float(math.atan2(target[1] - c[1], target[0] - c[0]))


def elect(plan: MissionPlan, idx: Index, members: tuple[int, ...]) -> int:
    """ICCM (docs/algorithm.md §7) over the members' current positions; returns the leader's
    sysid."""
    k = elect_leader(idx.pos(members), np.array(members), plan.d_commu, plan.sigma_1, plan.sigma_2)
    return members[k]


def event(t: float, kind: str, message: str, **data: Any) -> Event:
    return Event(t, kind, message, data)


def obj_name(plan: MissionPlan, k: int | None) -> str | None:
    return None if k is None else plan.objectives[k].name


def form(
    plan: MissionPlan,
    idx: Index,
    members: tuple[int, ...],
    formation: FormationSpec,
    heading: float | None,
) -> tuple[tuple[tuple[float, float], ...], int]:
    """Lay ``formation`` about the members' centroid, give each the nearest slot by minimum
    total distance (so that they do not cross), and elect the leader."""
    pos = idx.pos(members)
    slots = formation.slots(len(members), heading)
    slots = slots - slots.mean(axis=0) + pos.mean(axis=0)
    assigned = assign_slots(pos, slots)
    offsets = tuple((float(slots[a, 0]), float(slots[a, 1])) for a in assigned)
    return offsets, elect(plan, idx, members)

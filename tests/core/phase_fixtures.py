"""Hand-built plans, snapshots and states for the phase machine's transition tests."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from gcs_alliance.core.phases import (
    Alliance,
    Decision,
    FleetSnapshot,
    FormationSpec,
    MissionPlan,
    MissionState,
    ObjectiveSpec,
    ObjectiveStatus,
    Phase,
    Stage,
)

PENDING, ACTIVE = ObjectiveStatus.PENDING, ObjectiveStatus.ACTIVE
ASSIGNED, DONE = ObjectiveStatus.ASSIGNED, ObjectiveStatus.DONE

A_POS = (2000.0, 0.0)
B_POS = (0.0, 2000.0)
REGROUP = (-1000.0, 0.0)

OBJ_A = ObjectiveSpec(
    "A",
    A_POS,
    required=2,
    zone_radius=100.0,
    task_duration=30.0,
    detection_radius=1000.0,
    orbit_direction=-1,
)
OBJ_B = ObjectiveSpec(
    "B", B_POS, required=2, zone_radius=100.0, task_duration=30.0, activation_time=500.0
)

# The cruise line abreast, far from both objectives and from the regroup point.
HOME = {1: (0.0, -150.0), 2: (0.0, -50.0), 3: (0.0, 50.0), 4: (0.0, 150.0)}


def _plan(*objectives: ObjectiveSpec, **changes: Any) -> MissionPlan:
    plan = MissionPlan(
        sysids=(1, 2, 3, 4),
        objectives=objectives or (OBJ_A, OBJ_B),
        cruise_heading=0.0,
        cruise_formation=FormationSpec("line", 100.0),
        regroup_point=REGROUP,
        regroup_radius=200.0,
        final_formation=FormationSpec("line", 100.0),
        cruise_speed=10.0,
        v_max=20.0,
        d_commu=500.0,
        settle_time=10.0,
        formation_tolerance=2.0,
        max_final_time=100.0,
        max_time=1000.0,
        seed=7,
    )
    return replace(plan, **changes)


def _snap(
    t: float, positions: dict[int, tuple[float, float]], dead: tuple[int, ...] = ()
) -> FleetSnapshot:
    """The vehicles of ``positions`` (in sysid order), at rest; ``dead`` declared lost."""
    sysids = sorted(positions)
    return FleetSnapshot(
        time=t,
        sysids=np.array(sysids, dtype=np.int64),
        positions=np.array([positions[s] for s in sysids], dtype=float),
        velocities=np.zeros((len(sysids), 2)),
        alive=np.array([s not in dead for s in sysids], dtype=bool),
    )


def _alliance(
    aid: int,
    objective: int | None,
    members: tuple[int, ...],
    leader: int,
    stage: Stage,
    since: float = 0.0,
    **changes: Any,
) -> Alliance:
    offsets = tuple((0.0, 100.0 * i) for i in range(len(members)))
    return replace(
        Alliance(aid, objective, members, leader, offsets, stage, since, layer=aid), **changes
    )


def _cruise(
    members: tuple[int, ...] = (1, 2, 3, 4),
    leader: int = 2,
    stage: Stage = Stage.FORMATION,
    **changes: Any,
) -> Alliance:
    """The group without an objective (alliance 0)."""
    return _alliance(0, None, members, leader, stage, **changes)


def _state(
    *alliances: Alliance,
    objectives: tuple[ObjectiveStatus, ...] = (PENDING, PENDING),
    phase: Phase = Phase.CRUISE,
    **changes: Any,
) -> MissionState:
    """A mission started at t = 0 holding ``alliances``; the next alliance id follows theirs."""
    next_id = max((a.id for a in alliances), default=0) + 1
    return replace(
        MissionState(phase, 0.0, alliances, objectives, next_id=next_id, partitions=next_id - 1),
        **changes,
    )


def _kinds(decision: Decision) -> list[str]:
    return [e.kind for e in decision.events]


def _event(decision: Decision, kind: str) -> dict[str, Any]:
    """The data of the decision's one event of ``kind``."""
    (event,) = [e for e in decision.events if e.kind == kind]
    return event.data


def _by_objective(state: MissionState, k: int | None) -> Alliance:
    (a,) = [a for a in state.alliances if a.objective == k]
    return a

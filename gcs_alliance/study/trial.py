"""One trial: a pure function of (mission, link faults, seed) to one result row
(CONTRIBUTING.md rule 21). No files, no clock: the engine that runs it adds the wall time."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gcs_alliance.core.comms import LinkFaults
from gcs_alliance.core.phases import Phase
from gcs_alliance.mission.model import Mission
from gcs_alliance.sim.engine import fly

#: The result columns a trial returns, in order.
RESULT_COLUMNS = (
    "completed",
    "failure",
    "mission_time_s",
    "min_separation_m",
    "collision",
    "final_formation_error_m",
    "alliances_formed",
    "max_alliances",
    "alliance_sequence",
    "leader_changes",
    "steps",
)


def trial_rng(seed: int, trial: int) -> np.random.Generator:
    """The link faults' generator of trial ``trial`` of seed ``seed``: the same draws in every
    cell of a study (common random numbers, docs/algorithm.md §11.1)."""
    return np.random.default_rng([seed, trial])


def run_trial(
    mission: Mission, faults: LinkFaults | None, rng_seed: tuple[int, int]
) -> dict[str, Any]:
    """Fly ``mission`` (its own ``seed`` drives ACPPA) with ``faults`` drawn from
    ``trial_rng(*rng_seed)``; return the row of :data:`RESULT_COLUMNS`.

    ``completed``: the mission reached ``done``. ``failure``: the reason it failed
    (``timeout``, ``not_settled``, ...) or None. ``mission_time_s``: time of ``mission_done``, or
    of the last step. ``min_separation_m``: over the flight, live vehicles. ``collision``: it
    went below the wingspan. ``final_formation_error_m``: the worst alliance's mean pair error
    at the last step (docs/algorithm.md §9). ``alliances_formed``: ``alliance_formed`` events;
    ``alliance_sequence``: the alliance count's successive values (``"1-2-1"``).
    """
    rng = trial_rng(*rng_seed)
    sep = math.inf
    sequence: list[int] = []
    formed = 0
    leader_changes = 0
    failure: str | None = None
    steps = 0
    last = None
    for step in fly(mission, faults=faults, rng=rng):
        steps += 1
        last = step
        sep = min(sep, step.metrics.min_separation_m)
        count = step.tick.decision.alliance_count
        if not sequence or sequence[-1] != count:
            sequence.append(count)
        for e in step.tick.events:
            if e.kind == "alliance_formed":
                formed += 1
            elif e.kind == "leader_elected":
                leader_changes += 1
            elif e.kind == "mission_failed":
                failure = str(e.data.get("reason", e.message))
    assert last is not None
    completed = last.tick.decision.phase == Phase.DONE
    d_wing = mission.parameters.d_wing_m
    return {
        "completed": bool(completed),
        "failure": failure,
        "mission_time_s": float(last.snap.time),
        "min_separation_m": float(sep) if math.isfinite(sep) else None,
        "collision": bool(math.isfinite(sep) and sep < d_wing),
        "final_formation_error_m": float(last.metrics.formation_error_m),
        "alliances_formed": formed,
        "max_alliances": max(sequence) if sequence else 0,
        "alliance_sequence": "-".join(str(c) for c in sequence),
        "leader_changes": leader_changes,
        "steps": steps,
    }

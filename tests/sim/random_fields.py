"""Random no-fly-zone fields for the issue 14 property test (tests/sim/test_obstacle_fields.py):
1-5 circles and rectangles between three UAVs and their objective, each field with a free path
at the repulsion's full berth.

Hypothesis draws a field's seed (:data:`SEED_RANGE`); the field is drawn from a numpy generator
seeded by it. Hypothesis (6.1xx) mixes into its integer draws, with a small probability,
literals it collects from the project's modules that happen to be imported (not the tests')
and from a fixed pool of its own, so when it drew the zones' numbers itself, even derandomized,
the fields depended on what else the process had loaded and on every number in the package's
source. It only mixes in literals that the strategy permits, and no literal lies in
:data:`SEED_RANGE` (``test_no_literal_lies_in_the_seed_range`` checks, with every module of the
package imported), so the sample is the same in every process. A completion count over the
sample must be over the same sample every time.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gcs_alliance.core.obstacles import plan_path
from gcs_alliance.errors import MissionFileError
from gcs_alliance.mission import parse_mission
from gcs_alliance.mission.model import Mission
from gcs_alliance.mission.plan import obstacle_field

FIELDS = 20
SEED = 14  # issue 14; fixed before any field was flown, not chosen by outcome
#: the seeds hypothesis draws a field's from: a range no literal of the project's or of
#: hypothesis's pool falls in (chosen before any field was flown)
SEED_RANGE = (3 * 10**12 + 7, 3 * 10**12 + 10**9)
OBJECTIVE = (2800.0, 0.0)

ROOT = Path(__file__).resolve().parents[2]
BASE = yaml.safe_load((ROOT / "configs" / "obstacles_corridor.yaml").read_text())
BASE.update(max_time_s=1200, objectives=[{**BASE["objectives"][0], "position_m": list(OBJECTIVE)}])
BASE["fleet"] = BASE["fleet"][1:]  # three UAVs
BASE["objectives"][0].update(required_uavs=3, task={"kind": "orbit", "orbit_radius_m": 250,
                                                     "duration_s": 20})  # fmt: skip
BASE["regroup"].update(position_m=[3800, 0], settle_time_s=15)

Zone = tuple[str, float, float, float, float]  # kind, north, east, size, angle (rad)


def zone(kind: str, n: float, e: float, size: float, angle: float) -> dict[str, Any]:
    """A mission-file obstacle: a circle of radius ``size``, or a ``2 size`` by ``0.8 size``
    rectangle about (``n``, ``e``) turned by ``angle``; margin 20 m."""
    if kind == "circle":
        return {"center_m": [n, e], "radius_m": size, "margin_m": 20}
    c, s = math.cos(angle), math.sin(angle)
    half = [(-size, -0.4 * size), (size, -0.4 * size), (size, 0.4 * size), (-size, 0.4 * size)]
    return {
        "polygon_m": [[n + x * c - y * s, e + x * s + y * c] for x, y in half],
        "margin_m": 20,
    }


def candidate(k: int) -> list[Zone]:
    """Candidate field ``k``: 1-5 zones, centres north 900-1900 m and east +-900 m, sizes
    60-350 m, from its own generator (so that one field can be flown alone)."""
    rng = np.random.default_rng([SEED, k])
    out: list[Zone] = []
    for _ in range(int(rng.integers(1, 6))):
        kind = "circle" if rng.random() < 0.5 else "box"
        n, e = float(rng.uniform(900.0, 1900.0)), float(rng.uniform(-900.0, 900.0))
        out.append((kind, n, e, float(rng.uniform(60.0, 350.0)), float(rng.uniform(0.0, 3.1))))
    return out


def field_mission(spec: list[Zone]) -> Mission | None:
    """The mission of one field; None when it is not a field the property is about: a zone on
    a start, the objective or its orbit (the file is invalid), or no path to the objective
    with the repulsion's full berth."""
    try:
        m = parse_mission({**BASE, "obstacles": [zone(*z) for z in spec]})
    except MissionFileError:
        return None
    field = obstacle_field(m)
    assert field is not None
    if plan_path((0.0, 0.0), OBJECTIVE, field, field.influence_m) is None:
        return None
    return m

"""Issue 14 property: random no-fly-zone fields with a guaranteed free path between the
fleet and its objective (the planner finds one with the repulsion's full clearance). The
mission completes within its time bound in >= 95 % of the fields, and no vehicle ever enters
a zone grown by its margin (docs/obstacles.md). Twenty seeded fields
(:mod:`tests.sim.random_fields`: numpy generators, not hypothesis, which says why), flown in
one module fixture; the same twenty, and the same outcomes, on every run."""

from __future__ import annotations

import json
from typing import Any

import pytest

from gcs_alliance.sim.engine import simulate
from tests.sim.random_fields import FIELDS, fields

# The module fixture flies all twenty missions inside the first test's time budget: 308 s
# with the host at load 11-13 (2026-12-17), past pytest's default 300 s; a second run beside
# two e2e flights was cut off by it after 17 fields.
pytestmark = pytest.mark.timeout(1200)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    """One simulation per field: its summary's figures, with the field's number and zones."""
    tmp = tmp_path_factory.mktemp("fields")
    found: list[dict[str, Any]] = []
    for k, spec, mission in fields():
        out = tmp / f"field{k}"
        simulate(mission, out)
        s = json.loads((out / "summary.json").read_text())
        found.append({"field": k, "spec": spec, **s})
        # The per-field outcome (pytest -rA shows it): what two runs must agree on.
        print(
            f"field {k}: completed={s['mission_completed']} at {s['mission_time_s']:.1f} s, "
            f"clearance {s['min_obstacle_clearance_m']:.2f} m, failure {s['failure']!r}"
        )
    return found


def test_no_vehicle_ever_enters_a_zone(outcomes: list[dict[str, Any]]) -> None:
    assert len(outcomes) == FIELDS
    for s in outcomes:
        assert s["min_obstacle_clearance_m"] > 0.0, (s["field"], s["min_obstacle_clearance_m"])


def test_every_mission_ends_within_its_time_bound(outcomes: list[dict[str, Any]]) -> None:
    assert all(s["mission_time_s"] <= 1200.0 + 1.0 for s in outcomes)


def test_completes_in_95_percent_of_fields(outcomes: list[dict[str, Any]]) -> None:
    """At least 19 of the 20 complete (docs/obstacles.md, random fields, says how many)."""
    done = sum(bool(s["mission_completed"]) for s in outcomes)
    failed = [(s["field"], s["spec"], s["failure"]) for s in outcomes if not s["mission_completed"]]
    assert done >= 0.95 * FIELDS, failed

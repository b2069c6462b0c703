"""Issue 14 property (hypothesis): random no-fly-zone fields with a guaranteed free path between
the fleet and its objective (the planner finds one with the repulsion's full clearance). The
mission completes within its time bound in >= 95 % of the fields, and no vehicle ever enters
a zone grown by its margin (docs/obstacles.md). Hypothesis draws twenty field seeds
(:mod:`tests.sim.random_fields` says why from that range), a field that is not one of the
property's (a zone on a start or the objective, no free path) is rejected with ``assume``, and
the twenty are flown in one module fixture; the same twenty, and the same outcomes, on every
run."""

from __future__ import annotations

import importlib
import json
import pkgutil
from typing import Any

import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st
from hypothesis.internal.conjecture import providers

import gcs_alliance
import sitl_mock
from gcs_alliance.sim.engine import simulate
from tests.sim.random_fields import FIELDS, SEED_RANGE, candidate, field_mission

# The module fixture flies all twenty missions inside the first test's time budget: 308 s
# with the host at load 11-13 (2026-12-17), past pytest's default 300 s; a second run beside
# two e2e flights was cut off by it after 17 fields.
pytestmark = pytest.mark.timeout(1200)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    """One simulation per field hypothesis draws: its summary's figures, with the field's
    seed and zones."""
    tmp = tmp_path_factory.mktemp("fields")
    found: list[dict[str, Any]] = []

    @settings(
        max_examples=FIELDS,
        derandomize=True,
        database=None,
        deadline=None,
        phases=[Phase.generate],  # a count over a sample, nothing to shrink
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(k=st.integers(*SEED_RANGE))
    def fly(k: int) -> None:
        spec = candidate(k)
        mission = field_mission(spec)
        assume(mission is not None)
        assert mission is not None
        out = tmp / f"field{k}"
        simulate(mission, out)
        s = json.loads((out / "summary.json").read_text())
        found.append({"field": k, "spec": spec, **s})
        # The per-field outcome (pytest -rA shows it): what two runs must agree on.
        print(
            f"field {k}: completed={s['mission_completed']} at {s['mission_time_s']:.1f} s, "
            f"clearance {s['min_obstacle_clearance_m']:.2f} m, failure {s['failure']!r}"
        )

    fly()
    return found


def test_no_literal_lies_in_the_seed_range() -> None:
    """What makes the sample the same in every process: hypothesis mixes in only the literals a
    strategy permits, and neither its own pool nor the package's and the mock's (every module
    imported, as the fullest xdist worker has them) has one in SEED_RANGE."""
    for package in (gcs_alliance, sitl_mock):
        for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}."):
            if not info.name.endswith("__main__"):  # (runs the command line)
                importlib.import_module(info.name)
    lo, hi = SEED_RANGE
    pools = (providers.GLOBAL_CONSTANTS, providers._get_local_constants())
    integers = [c for pool in pools for c in pool.set_for_type("integer")]
    found = [c for c in integers if isinstance(c, int) and lo <= c <= hi]
    assert found == []
    assert len(providers._get_local_constants().set_for_type("integer")) > 50  # it did look (93)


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

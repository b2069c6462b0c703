"""Issue 14 acceptance over the in-process simulator: on each no-fly-zone scenario of
configs/, the paper's law with the escape off stalls (its record says where and for how
long) and ours reaches every objective and completes, with the minimum separation above
D_wing and no vehicle inside a zone grown by its margin (docs/obstacles.md)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs_alliance.mission import Mission, load_mission
from gcs_alliance.record.run import read_run
from gcs_alliance.sim.engine import simulate

ROOT = Path(__file__).resolve().parents[2]
D_WING = 6.0


def _mission(name: str, escape: bool) -> Mission:
    m = load_mission(ROOT / "configs" / f"{name}.yaml")
    return m.model_copy(update={"avoidance": m.avoidance.model_copy(update={"escape": escape})})


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, bool], dict[str, Any]]:
    out: dict[tuple[str, bool], dict[str, Any]] = {}
    for name in ("obstacles_u_trap", "obstacles_corridor", "obstacles_head_on"):
        for escape in (False, True):
            d = tmp_path_factory.mktemp(f"{name}_{escape}")
            simulate(_mission(name, escape), d)
            out[name, escape] = {"dir": d, **json.loads((d / "summary.json").read_text())}
    return out


@pytest.mark.parametrize("name", ["obstacles_u_trap", "obstacles_corridor"])
def test_the_papers_law_stalls_and_the_record_says_where_and_how_long(
    runs: dict[tuple[str, bool], dict[str, Any]], name: str
) -> None:
    s = runs[name, False]
    assert not s["mission_completed"]
    (stall, *_) = s["stalls"]
    # Where: the leader's position, its distance to the goal and the zone it is stuck at.
    assert len(stall["position_m"]) == 2 and stall["distance_m"] > 1000.0
    assert stall["obstacle"] is not None
    # How long: at least the detector's 45 s, here minutes (or to the end of the run).
    assert stall["duration_s"] >= 45.0
    if stall["escaped_at_s"] is None:
        assert stall["since_s"] + stall["duration_s"] == pytest.approx(s["mission_time_s"])


@pytest.mark.parametrize("name", ["obstacles_u_trap", "obstacles_corridor"])
def test_ours_escapes_and_completes(
    runs: dict[tuple[str, bool], dict[str, Any]], name: str
) -> None:
    s = runs[name, True]
    assert s["mission_completed"], s["failure"]
    assert s["events"]["task_done"] == 1  # every objective reached and served
    assert s["stalls"] and all(st["escaped_at_s"] is not None for st in s["stalls"])
    assert s["min_separation_m"] > D_WING
    assert s["min_obstacle_clearance_m"] > 0.0


@pytest.mark.parametrize("escape", [False, True])
def test_no_run_enters_a_zone(runs: dict[tuple[str, bool], dict[str, Any]], escape: bool) -> None:
    for name in ("obstacles_u_trap", "obstacles_corridor"):
        assert runs[name, escape]["min_obstacle_clearance_m"] > 0.0


def test_head_on_the_papers_law_stops_nose_to_nose_and_ours_passes(
    runs: dict[tuple[str, bool], dict[str, Any]],
) -> None:
    """The head-on saddle (docs/obstacles.md): with the escape off the guard pushes the two
    leaders apart along the line of centres and both stop facing each other (the record says
    where and for how long) until rounding noise ends it; ours dodges sideways and passes."""
    off, ours = runs["obstacles_head_on", False], runs["obstacles_head_on", True]
    window = load_mission(ROOT / "configs" / "obstacles_head_on.yaml").avoidance.stall_time_s
    stalls = sorted(off["stalls"], key=lambda st: st["leader"])
    assert [(st["leader"], st["objective"]) for st in stalls] == [(2, "A"), (5, "B")]
    for st in stalls:
        assert st["obstacle"] is None and st["distance_m"] > 1000.0  # not at its goal
        assert abs(st["position_m"][0]) < 0.1  # on the line
        assert st["duration_s"] >= window and st["escaped_at_s"] is not None
    a, b = (np.array(st["position_m"]) for st in stalls)
    assert D_WING < float(np.linalg.norm(a - b)) < 25.0  # nose to nose, apart
    assert abs(stalls[0]["since_s"] - stalls[1]["since_s"]) < 2.0  # the same stop
    # Ours: no stop, every objective served, done sooner, apart.
    assert ours["mission_completed"], ours["failure"]
    assert ours.get("stalls", []) == []
    assert ours["events"]["task_done"] == 2 and ours["min_separation_m"] > D_WING
    assert off["mission_completed"] and ours["mission_time_s"] < off["mission_time_s"] - 20.0
    assert off["min_separation_m"] > D_WING
    run = read_run(runs["obstacles_head_on", True]["dir"])
    formed = [e for e in run.events if e["kind"] == "alliance_formed"]
    assert [e["objective"] for e in formed] == ["A", "B"]


def test_events_are_in_the_record(runs: dict[tuple[str, bool], dict[str, Any]]) -> None:
    run = read_run(runs["obstacles_u_trap", True]["dir"])
    kinds = [e["kind"] for e in run.events]
    assert kinds.index("stalled") < kinds.index("escaped") < kinds.index("task_started")
    stalled = next(e for e in run.events if e["kind"] == "stalled")
    assert stalled["escape"]  # the sub-goals it flew
    assert "obstacles[0] (U)" in stalled["message"]

"""Issue 14 acceptance: the paper mission's numbers are unchanged by the no-fly-zone code.

The paper's file has no ``obstacles``; the same mission with a zone that no vehicle comes near
runs the obstacle pass of the control law every step and the stall detector every phase step
(``detect_stalls``), and must write the same states, bit for bit, and the same events. (On
2026-12-17 the paper mission's ``states.f64`` was also compared with the one written by the
commit before any obstacle code, 573bbcb^: identical.)"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gcs_alliance.mission import load_mission, parse_mission
from gcs_alliance.mission.plan import mission_plan
from gcs_alliance.sim.engine import simulate

ROOT = Path(__file__).resolve().parents[2]


def test_a_zone_nobody_comes_near_changes_no_number(tmp_path: Path) -> None:
    paper = load_mission(ROOT / "configs" / "paper_drones2022.yaml")
    assert not paper.obstacles
    doc = paper.model_dump(mode="json", exclude_unset=True)
    doc["obstacles"] = [
        {"name": "far", "center_m": [-6000, -6000], "radius_m": 100, "margin_m": 20}
    ]
    doc["avoidance"] = {"escape": True}
    zoned = parse_mission(doc)
    assert mission_plan(zoned).detect_stalls and not mission_plan(paper).detect_stalls
    simulate(paper, tmp_path / "paper")
    simulate(zoned, tmp_path / "zoned")
    a = np.fromfile(tmp_path / "paper" / "states.f64", dtype="<f8")
    b = np.fromfile(tmp_path / "zoned" / "states.f64", dtype="<f8")
    assert a.size > 100_000 and np.array_equal(a, b)
    events = [(p / "events.jsonl").read_text() for p in (tmp_path / "paper", tmp_path / "zoned")]
    assert events[0] == events[1]
    sa, sb = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("paper", "zoned"))
    assert sa["mission_completed"] and sa["mission_time_s"] == sb["mission_time_s"]
    assert sa["min_separation_m"] == sb["min_separation_m"]
    assert sb["min_obstacle_clearance_m"] > 5000.0  # the zone was really far from everyone

"""The phase machine's fault paths (issue 2): leader lost -> re-election within one control
period, member lost -> repair from a PAM or a reported shortfall, objectives that wait."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcs_alliance.core.phases import FleetSnapshot, Stage, start
from gcs_alliance.mission import parse_mission
from gcs_alliance.mission.plan import mission_plan
from gcs_alliance.record.run import read_run
from gcs_alliance.sim.engine import simulate

ROOT = Path(__file__).resolve().parents[2]
PAPER: dict[str, Any] = yaml.safe_load((ROOT / "configs" / "paper_drones2022.yaml").read_text())


def _events(out: Path) -> list[dict[str, Any]]:
    return read_run(out).events


def test_start_puts_everyone_in_one_formation_led_by_the_most_central() -> None:
    m = parse_mission(PAPER)
    pos = np.array([v.start_m for v in m.fleet], dtype=float)
    snap = FleetSnapshot(
        0.0, np.array(m.sysids), pos, np.tile([8.8, 8.8], (5, 1)), np.ones(5, dtype=bool)
    )
    state, decision = start(mission_plan(m), snap)
    (cruise,) = state.alliances
    assert cruise.stage is Stage.FORMATION
    assert cruise.members == (1, 2, 3, 4, 5)
    # docs/algorithm.md §7: all tie on W; 2 and 4 tie on centrality (565.7 m); the lower sysid wins.
    assert cruise.leader == 2
    assert decision.alliance_count == 1
    # The V slots are the start positions: zero formation error at t = 0.
    offsets = np.array(cruise.offsets)
    np.testing.assert_allclose((pos - pos[0]) - (offsets - offsets[0]), 0.0, atol=1e-9)


def test_leader_killed_during_task_is_replaced_within_one_period(tmp_path: Path) -> None:
    m = parse_mission(PAPER)
    summary = simulate(m, tmp_path, dead={4: 280.0})  # alliance A's leader, mid-task
    events = _events(tmp_path)
    lost = next(e for e in events if e["kind"] == "vehicle_lost")
    assert lost["sysid"] == 4
    period = 1.0 / m.control.rate_hz
    assert 280.0 <= lost["time_s"] < 280.0 + period + 1e-9
    elected = next(e for e in events if e["kind"] == "leader_elected" and e["previous"] == 4)
    assert elected["reason"] == "leader_lost"
    assert elected["time_s"] - lost["time_s"] <= period + 1e-9
    assert elected["leader"] in (1, 5)
    # No PAM is left to recruit: the shortfall is reported, never silent.
    short = next(e for e in events if e["kind"] == "alliance_short")
    assert short["objective"] == "A" and short["missing"] == 1
    assert summary["mission_completed"] is True
    assert summary["min_separation_m"] > m.parameters.d_wing_m
    assert "4" not in summary["final_speeds_mps"]
    assert summary["final_formation_error_m"] < 2.0


def _six_uavs_one_objective() -> dict[str, Any]:
    d = copy.deepcopy(PAPER)
    d["name"] = "six"
    d["fleet"].append({"sysid": 6, "start_m": [100, 100]})
    d["objectives"] = [d["objectives"][0]]  # A needs 3: three UAVs stay PAMs in cruise
    d["cruise"]["formation"] = {"shape": "grid", "spacing_m": 100, "heading_deg": 45}
    return d


def test_member_lost_is_replaced_by_the_nearest_pam(tmp_path: Path) -> None:
    m = parse_mission(_six_uavs_one_objective())
    first = tmp_path / "first"
    simulate(m, first)
    formed = next(e for e in _events(first) if e["kind"] == "alliance_formed")
    victim = next(s for s in formed["members"] if s != formed["leader"])
    t_kill = formed["time_s"] + 20.0
    second = tmp_path / "second"
    summary = simulate(m, second, dead={victim: t_kill})
    events = _events(second)
    repaired = next(e for e in events if e["kind"] == "alliance_repaired")
    assert repaired["objective"] == "A"
    (recruit,) = repaired["recruited"]
    assert recruit not in formed["members"]
    assert len(repaired["members"]) == 3 and victim not in repaired["members"]
    assert not any(e["kind"] == "alliance_short" for e in events)
    assert summary["mission_completed"] is True
    assert summary["min_separation_m"] > m.parameters.d_wing_m


def test_objective_waits_for_free_uavs_when_vehicles_are_lost(tmp_path: Path) -> None:
    """With one UAV of the cruise group dead before B is found, B (2 UAVs) waits until A's
    alliance finishes its task, then is served by its members: reported, never dropped."""
    d = copy.deepcopy(PAPER)
    d["objectives"][1]["detection_radius_m"] = 900  # B found after A's split
    d["shortfall"] = "queue"
    m = parse_mission(d)
    probe = tmp_path / "probe"
    simulate(m, probe)
    ev = _events(probe)
    a_formed = next(e for e in ev if e["kind"] == "alliance_formed" and e["objective"] == "A")
    spare = sorted({1, 2, 3, 4, 5} - set(a_formed["members"]))
    out = tmp_path / "run"
    summary = simulate(m, out, dead={spare[0]: a_formed["time_s"] + 1.0})
    events = _events(out)
    waiting = next(e for e in events if e["kind"] == "objective_waiting")
    assert waiting["objective"] == "B" and waiting["available"] == 1
    b_formed = next(e for e in events if e["kind"] == "alliance_formed" and e["objective"] == "B")
    assert b_formed["time_s"] > waiting["time_s"]
    assert summary["mission_completed"] is True


@pytest.mark.parametrize("field", ["lambda_1"])
def test_paper_literal_gains_config_is_valid(field: str) -> None:
    m = parse_mission(yaml.safe_load((ROOT / "configs" / "paper_literal_gains.yaml").read_text()))
    assert getattr(m.parameters, field) == 5.0

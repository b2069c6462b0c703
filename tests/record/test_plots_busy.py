"""The figures do not depend on how busy the machine is: matplotlib warns "Creating legend with
loc="best" can be slow" when a legend left at its default place took over 1 s of wall time to
place (seen on a loaded machine, where the warning, an error in the tests, failed
tests/sim/test_paper_scenario.py). Here every legend search "takes" 2 s: a clock that jumps."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from gcs_alliance.mission.load import load_mission
from gcs_alliance.record.plots import FIGURES, plot_all
from gcs_alliance.record.run import read_run
from gcs_alliance.sim.engine import simulate

TINY = Path(__file__).resolve().parents[1] / "study" / "tiny_mission.yaml"


def test_a_slow_legend_search_does_not_warn(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    simulate(load_mission(TINY), tmp_path)
    run = read_run(tmp_path)
    clock = itertools.count(0.0, 2.0)
    monkeypatch.setattr("matplotlib.legend.time.perf_counter", lambda: next(clock))
    paths = plot_all(run)  # warnings are errors here (pyproject.toml)
    assert sorted(p.name for p in paths) == sorted(FIGURES)

"""Issue 11, item 8: ``plot DIR`` never drops what ``run`` wrote in summary.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from gcs_alliance.cli import plot
from gcs_alliance.sim.engine import simulate
from tests.e2e.conftest import paper


def test_plot_keeps_every_key_run_wrote(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    simulate(paper(), tmp_path)
    path = tmp_path / "summary.json"
    written = json.loads(path.read_text())
    written["gcs"] = {"setpoints_sent": 123, "commands": {"sent": 4}}
    written["wall_time_s"] = 42.0
    written["failure"] = "interrupted"
    path.write_text(json.dumps(written))
    monkeypatch.setattr(plot, "plot_all", lambda run: [])
    assert plot.main(argparse.Namespace(directory=str(tmp_path))) == 0
    after = json.loads(path.read_text())
    assert set(written) <= set(after)
    assert {k: after[k] for k in written} == written


def test_plot_writes_a_summary_for_a_run_without_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    simulate(paper(), tmp_path)
    (tmp_path / "summary.json").unlink()
    monkeypatch.setattr(plot, "plot_all", lambda run: [])
    assert plot.main(argparse.Namespace(directory=str(tmp_path))) == 0
    assert "mission_completed" in json.loads((tmp_path / "summary.json").read_text())

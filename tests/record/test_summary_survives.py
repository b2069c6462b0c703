"""Issue 11, item 8: ``plot DIR`` never drops what ``run`` wrote in summary.json."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import pytest

from gcs_alliance.cli import plot
from gcs_alliance.sim.engine import simulate
from tests.e2e.conftest import paper


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One simulation of the paper mission for the module; each test changes a copy."""
    out = tmp_path_factory.mktemp("paper") / "run"
    simulate(paper(), out)
    return out


def test_plot_keeps_every_key_run_wrote(
    paper_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "run"
    shutil.copytree(paper_run, run)
    path = run / "summary.json"
    written = json.loads(path.read_text())
    written["gcs"] = {"setpoints_sent": 123, "commands": {"sent": 4}}
    written["wall_time_s"] = 42.0
    written["failure"] = "interrupted"
    path.write_text(json.dumps(written))
    monkeypatch.setattr(plot, "plot_all", lambda run: [])
    assert plot.main(argparse.Namespace(directory=str(run))) == 0
    after = json.loads(path.read_text())
    assert set(written) <= set(after)
    assert {k: after[k] for k in written} == written


def test_plot_writes_a_summary_for_a_run_without_one(
    paper_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "run"
    shutil.copytree(paper_run, run)
    (run / "summary.json").unlink()
    monkeypatch.setattr(plot, "plot_all", lambda run: [])
    assert plot.main(argparse.Namespace(directory=str(run))) == 0
    assert "mission_completed" in json.loads((run / "summary.json").read_text())

"""Acceptance of issue 2: `gcs-alliance simulate configs/paper_drones2022.yaml` reproduces the
paper (docs/algorithm.md §10). One simulation, every number checked."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from gcs_alliance.cli.main import main
from gcs_alliance.record.plots import FIGURES
from gcs_alliance.record.run import read_run

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper_drones2022.yaml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("paper") / "run"
    assert main(["simulate", str(PAPER), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def summary(run_dir: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((run_dir / "summary.json").read_text())
    return data


def test_mission_completed(summary: dict[str, Any]) -> None:
    assert summary["mission_completed"] is True
    assert summary["failure"] is None
    assert summary["seed"] == 2022


def test_alliance_count_goes_one_two_one(summary: dict[str, Any]) -> None:
    assert summary["alliance_count_sequence"] == [1, 2, 1]


def test_alliances_of_three_and_two_led_by_the_middle_member(summary: dict[str, Any]) -> None:
    by_objective = {a["objective"]: a for a in summary["alliances"]}
    assert sorted(len(a["members"]) for a in summary["alliances"]) == [2, 3]
    three = by_objective["A"]
    assert len(three["members"]) == 3
    # docs/algorithm.md §10: UAV 4 sits in the middle of the 3-member alliance and leads it.
    assert three["leader"] == 4
    assert len(by_objective["B"]["members"]) == 2
    assert set(three["members"]).isdisjoint(by_objective["B"]["members"])
    for a in summary["alliances"]:
        assert a["arrival_spread_s"] is not None and a["arrival_spread_s"] >= 0.0


def test_minimum_separation_above_wingspan(summary: dict[str, Any]) -> None:
    assert summary["min_separation_m"] > 6.0


def test_final_speeds_converge_to_cruise(summary: dict[str, Any]) -> None:
    speeds = summary["final_speeds_mps"]
    assert sorted(speeds) == ["1", "2", "3", "4", "5"]
    for v in speeds.values():
        assert abs(v - 12.5) <= 0.3


def test_final_yaw_spread_and_formation_error(summary: dict[str, Any]) -> None:
    assert summary["final_yaw_spread_deg"] < 2.0
    assert summary["final_formation_error_m"] < 2.0


def test_communications_counted(summary: dict[str, Any]) -> None:
    assert summary["communications_total"] > 0


def test_figures_and_records_written(run_dir: Path) -> None:
    for name in FIGURES:
        assert (run_dir / name).stat().st_size > 10_000, name
    events = [json.loads(x) for x in (run_dir / "events.jsonl").read_text().splitlines()]
    kinds = [e["kind"] for e in events]
    for k in (
        "mission_started",
        "objective_detected",
        "alliance_formed",
        "task_done",
        "regrouped",
        "mission_done",
    ):
        assert k in kinds
    assert kinds.index("alliance_formed") < kinds.index("task_done") < kinds.index("regrouped")


def test_plot_redraws_a_run(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (run_dir / "speeds.png").unlink()
    assert main(["plot", str(run_dir)]) == 0
    assert (run_dir / "speeds.png").exists()
    assert "speeds.png" in capsys.readouterr().out


def test_figures_read_at_a_glance(run_dir: Path, tmp_path: Path) -> None:
    """Issue 12, item 7: start labels apart, "regroup" outside its zone, integer ticks and a
    caption on the communications figure, every reference line in a legend. (On a copy of
    the module's run: the figures are drawn again into it.)"""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gcs_alliance.record import plots

    shutil.copytree(run_dir, tmp_path / "run")
    run = read_run(tmp_path / "run")
    figs: dict[str, Any] = {}
    real_save = plots._save

    def keep(fig: Any, path: Path, caption: str | None = None) -> Path:
        figs[path.name] = (fig, caption)
        fig.canvas.draw()
        return real_save(fig, path, caption)

    plots._save = keep  # type: ignore[assignment]
    try:
        plots.plot_all(run)
    finally:
        plots._save = real_save  # type: ignore[assignment]
    fig, _ = figs["trajectories.png"]
    ax = fig.axes[0]
    starts = {t.get_text(): t for t in ax.texts if t.get_text().isdigit()}
    assert sorted(starts) == ["1", "2", "3", "4", "5"]
    from matplotlib.text import Text

    boxes = [Text.get_window_extent(t) for t in starts.values()]  # the text, not its line
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    regroup = next(t for t in ax.texts if t.get_text() == "regroup")
    rn, _ = run.meta["regroup"]["position_m"]
    assert regroup.xy[1] >= rn + run.meta["regroup"]["radius_m"]  # at the zone's top edge
    fig, caption = figs["communications.png"]
    ticks = fig.axes[0].get_yticks()
    assert all(float(t).is_integer() for t in ticks)
    assert caption and "per control step" in caption
    for name in ("speeds.png", "min_separation.png"):
        ax = figs[name][0].axes[0]
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("cruise speed" in s or "D_wing" in s for s in labels)
    plt.close("all")

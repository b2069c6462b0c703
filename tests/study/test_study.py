"""`gcs-alliance study` (issue 13): the study file, the pure trial, and a small study on a real
Ray session (local, 2 CPUs, shared by the tests of this file): run, interrupted and resumed
without repeating a row, summary and figures."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gcs_alliance.cli.main import main
from gcs_alliance.core.comms import LinkFaults
from gcs_alliance.errors import StudyFileError
from gcs_alliance.mission.load import load_mission
from gcs_alliance.study.engine import jobs_of
from gcs_alliance.study.spec import load_study
from gcs_alliance.study.stats import mean_ci, wilson
from gcs_alliance.study.trial import run_trial

HERE = Path(__file__).resolve().parent
TINY = HERE / "tiny_mission.yaml"

SMALL = f"""\
name: small
mission: {TINY}
seeds: [7]
trials: 2
axes:
  loss: [0.0, 0.3]
  latency_s: [0.0, 0.6]
"""


def _write(tmp_path: Path, text: str, name: str = "study.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


#: Ray starts its workers at nice 15 (its `worker_niceness`), so on a busy machine they get only
#: what the processes at nice 0 leave: beside two busy loops this file's Ray test took 220 s,
#: against ~30 s on a quiet machine. The tests run them at the suite's own priority.
WORKERS_AT_NICE_0 = ("RAY_worker_niceness", "0")


@pytest.fixture(scope="module")
def ray_session() -> Iterator[None]:
    """One local Ray of 2 CPUs for the module (start-up is slow); loopback only."""
    ray = pytest.importorskip("ray")
    mp = pytest.MonkeyPatch()
    mp.setenv("RAY_USAGE_STATS_ENABLED", "0")
    mp.setenv(*WORKERS_AT_NICE_0)
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        logging_level="WARNING",
        _node_ip_address="127.0.0.1",
    )
    try:
        yield
    finally:
        ray.shutdown()
        mp.undo()


def test_the_grid_is_every_cell_times_seeds_times_trials(tmp_path: Path) -> None:
    study = load_study(_write(tmp_path, SMALL))
    assert len(study.trials) == 2 * 2 * 1 * 2
    assert len({t.key for t in study.trials}) == len(study.trials)
    cell = dict(study.trials[-1].cell)
    assert cell == {"loss": 0.3, "latency_s": 0.6}
    assert study.trials[-1].faults == LinkFaults(loss=0.3, latency_s=0.6)
    # The key does not depend on where the file is, only on what decides the trial.
    again = load_study(_write(tmp_path, SMALL, "copy.yaml"))
    assert [t.key for t in again.trials] == [t.key for t in study.trials]


def test_mission_paths_and_fleet_size_make_valid_missions(tmp_path: Path) -> None:
    text = SMALL.replace(
        "  latency_s: [0.0, 0.6]\n",
        "  parameters.lambda_1: [0.5, 1]\n  fleet_size: [3, 4]\n"
        "  objectives[0].required_uavs: [2]\n",
    )
    study = load_study(_write(tmp_path, text))
    sizes = sorted({len(m.fleet) for m in study.missions})
    assert sizes == [3, 4]
    assert {m.parameters.lambda_1 for m in study.missions} == {0.5, 1.0}
    assert all(m.seed == 7 for m in study.missions)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("trials: 2", "trials: 0"), "trials: must be >= 1"),
        (("  loss: [0.0, 0.3]", "  loss: [0.0, 1.5]"), "loss must be in [0, 1)"),
        (("  loss: [0.0, 0.3]", "  parameters.nope: [1]"), "parameters.nope"),
        (("  loss: [0.0, 0.3]", "  objectives[0].required_uavs: [9]"), "required_uavs"),
        (("  loss: [0.0, 0.3]", "  loss: []"), "at least one value"),
        (("name: small", "name: small\nbogus: 1"), "bogus: unknown field"),
    ],
)
def test_a_bad_study_file_is_one_clear_error_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: tuple[str, str], message: str
) -> None:
    path = _write(tmp_path, SMALL.replace(*change))
    with pytest.raises(StudyFileError, match=None) as info:
        load_study(path)
    assert message in str(info.value)
    assert main(["study", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_jobs_fly_trial_zero_of_every_cell_first_and_draw_free_cells_once(
    tmp_path: Path,
) -> None:
    study = load_study(_write(tmp_path, SMALL.replace("trials: 2", "trials: 3")))
    jobs = jobs_of(list(study.trials))
    assert sum(len(j) for j in jobs) == len(study.trials) == 12
    # loss 0: one flight answers a cell's three trials; loss 0.3: one flight per trial
    assert sorted(len(j) for j in jobs) == [1] * 6 + [3, 3]
    assert [j[0].trial for j in jobs] == [0, 0, 0, 0, 1, 1, 2, 2]
    assert {dict(j[0].cell)["loss"] for j in jobs if len(j) == 3} == {0.0}
    assert not LinkFaults(latency_s=1.0).draws and LinkFaults(jitter_s=0.1).draws
    assert LinkFaults(setpoint_loss=0.1).draws and LinkFaults(loss=0.1).draws


def test_a_run_leaves_one_part_with_one_row_per_key(tmp_path: Path) -> None:
    from gcs_alliance.study.store import RowStore

    store = RowStore(tmp_path)
    assert store.compact() is None
    store.append([{"key": "a", "x": 1.0}, {"key": "b", "x": 2.0}])
    store.append([{"key": "c", "x": 3.0}])
    store.append([{"key": "a", "x": 9.0}])  # as if a merge had died before removing parts
    merged = store.compact()
    assert store.parts() == [merged]
    rows = pq.read_table(merged).to_pylist()
    assert [(r["key"], r["x"]) for r in rows] == [("a", 1.0), ("b", 2.0), ("c", 3.0)]
    assert store.compact() is None and store.keys() == {"a", "b", "c"}


def test_intervals() -> None:
    low, high = wilson(10, 10)
    assert high == pytest.approx(1.0) and 0.69 < low < 0.73
    assert wilson(0, 0) == (0.0, 1.0)
    m, lo, hi = mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0 and lo == pytest.approx(2 - 2.4841, abs=1e-3) and hi > 3.0


def test_a_trial_is_a_pure_function_of_mission_faults_and_seed() -> None:
    mission = load_mission(TINY)
    faults = LinkFaults(loss=0.3, latency_s=0.2, jitter_s=0.2)
    a = run_trial(mission, faults, (7, 0))
    assert a == run_trial(mission, faults, (7, 0))
    assert a["completed"] == (a["failure"] is None)
    assert a["alliance_sequence"] == "1-2-1" and a["alliances_formed"] == 1
    plain = run_trial(mission, None, (7, 0))
    assert plain["completed"] and plain["min_separation_m"] == pytest.approx(51.4, abs=0.1)
    assert np.isfinite(a["final_formation_error_m"])


def test_the_ray_workers_run_at_the_suites_priority(ray_session: None) -> None:
    import ray

    @ray.remote
    def niceness() -> int:
        return os.nice(0)

    assert ray.get(niceness.remote(), timeout=120) == os.nice(0)


def test_study_runs_on_ray_resumes_without_repeating_and_draws(
    ray_session: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, SMALL)
    out = tmp_path / "out"
    argv = ["study", str(path), "--out", str(out), "--quiet"]
    # Interrupted after 3 flights (as if stopped), then resumed. Trial 0 of each cell comes
    # first; the loss-free cells fly once and store that row for both trials: 5 rows.
    assert main([*argv, "--max-trials", "3"]) == 0
    assert (
        "5 trial(s) run now (3 flown, the others copies of a flight whose faults draw "
        "nothing), 0 already stored; 5/8 stored" in capsys.readouterr().out
    )
    assert main(argv) == 0
    assert "3 trial(s) run now, 5 already stored; 8/8 stored" in capsys.readouterr().out
    assert main(argv) == 0
    assert "0 trial(s) run now, 8 already stored" in capsys.readouterr().out
    assert len(list((out / "rows").glob("part-*.parquet"))) == 1  # merged at each run's end
    table = pq.read_table(out / "rows")
    keys = table.column("key").to_pylist()
    assert len(keys) == 8 and len(set(keys)) == 8
    assert {t.key for t in load_study(path).trials} == set(keys)
    rows = table.to_pylist()
    clean = [r for r in rows if r["loss"] == 0.0 and r["latency_s"] == 0.0]
    assert all(r["completed"] for r in clean)
    # Same cell, same seed and trial: a row computed on Ray is the row of the plain function.
    r = next(r for r in rows if r["loss"] == 0.3 and r["latency_s"] == 0.0 and r["trial"] == 1)
    mine = run_trial(load_mission(TINY), LinkFaults(loss=0.3), (7, 1))
    assert {k: r[k] for k in mine} == mine
    # A copied row is the row its own flight gives (no loss, no jitter: nothing drawn).
    copy = next(r for r in rows if r["latency_s"] == 0.6 and r["loss"] == 0.0 and r["trial"] == 1)
    assert copy["worker"] == "copy of trial 0" and copy["wall_s"] == 0.0
    mine = run_trial(load_mission(TINY), LinkFaults(latency_s=0.6), (7, 1))
    assert {k: copy[k] for k in mine} == mine
    assert sum(r["worker"].startswith("copy") for r in rows) == 2
    for name in ("loss.png", "latency_s.png", "summary.csv", "summary.md", "study.json"):
        assert (out / name).stat().st_size > 0
    assert (out / "summary.md").read_text().count("\n") == 2 + 4


def test_parts_have_one_schema_when_a_batch_has_no_failure(tmp_path: Path) -> None:
    from gcs_alliance.study.store import RowStore

    store = RowStore(tmp_path)
    store.append([{"key": "a", "failure": None, "min_separation_m": None}])
    store.append([{"key": "b", "failure": "timeout", "min_separation_m": 3.0}])
    table = pq.read_table(tmp_path / "rows")
    assert table.column("failure").to_pylist() == [None, "timeout"]
    assert store.keys() == {"a", "b"}


@pytest.mark.parametrize(
    ("name", "cells", "trials"),
    [("study_comms.yaml", 25, 1500)],
)
def test_shipped_study_files_are_valid(name: str, cells: int, trials: int) -> None:
    """The shipped studies load: their grid (loss x latency) and trial count as documented."""
    study = load_study(Path(__file__).resolve().parents[2] / "configs" / name)
    assert int(np.prod([len(v) for v in study.axes.values()])) == cells
    assert len(study.trials) == trials

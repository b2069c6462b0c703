"""Benchmark of the study engine (issue 13): trials per second on Ray against the same trials in
a plain loop in one process, and Ray's overhead per trial.

The trials: ``tests/study/tiny_mission.yaml`` (3 UAVs, ~920 control steps) with 20 % loss on
every link, N trials with different fault draws. Baseline, in the same run: the plain loop
(``gcs_alliance.study.engine.local_loop``), one process, after the compiled kernels are loaded.
Ray: ``run_study`` on a local ``ray.init(num_cpus=C)`` started beforehand (its start-up is
reported apart), rows stored in Parquet as ``gcs-alliance study`` does. Overhead per trial:
(elapsed x C - sum of the trials' own wall times) / N, i.e. the CPU time a trial's slot spends
outside the trial (scheduling, shipping the mission and the row, worker start, storing); and the
round trip of an empty task.

Run: ``python -m benchmarks.bench_study [--trials 24] [--cpus 2] [--repeat 1]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "study" / "tiny_mission.yaml"


def _study_file(directory: Path, trials: int) -> Path:
    path = directory / "bench.yaml"
    path.write_text(
        f"name: bench\nmission: {TINY}\nseeds: [7]\ntrials: {trials}\naxes:\n  loss: [0.2]\n"
    )
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=24)
    parser.add_argument("--cpus", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args(argv if argv is not None else [])
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    from gcs_alliance.core import kernels
    from gcs_alliance.study.engine import local_loop, run_study
    from gcs_alliance.study.spec import load_study

    kernels.warm_up()
    with tempfile.TemporaryDirectory() as tmp:
        study = load_study(_study_file(Path(tmp), args.trials))
        n = len(study.trials)
        local_loop(study, list(study.trials[:1]))  # warm
        loops = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            rows = local_loop(study)
            loops.append(time.perf_counter() - t0)
        plain = statistics.median(loops)
        trial_s = statistics.median(r["wall_s"] for r in rows)
        t0 = time.perf_counter()
        ray.init(num_cpus=args.cpus, include_dashboard=False, logging_level="WARNING")
        init_s = time.perf_counter() - t0
        try:
            # Start the workers and load their kernels once, as a long study would.
            run_study(study, Path(tmp) / "warm", max_trials=args.cpus * 2)
            runs, overheads = [], []
            for k in range(args.repeat):
                out = Path(tmp) / f"ray{k}"
                t0 = time.perf_counter()
                run_study(study, out, flush_rows=10**9, flush_s=1e9)
                elapsed = time.perf_counter() - t0
                import pyarrow.parquet as pq

                walls = pq.read_table(out / "rows").column("wall_s").to_pylist()
                runs.append(elapsed)
                overheads.append((elapsed * args.cpus - sum(walls)) / n)
            noop = ray.remote(lambda: None)
            ray.get([noop.remote() for _ in range(50)])
            t0 = time.perf_counter()
            ray.get([noop.remote() for _ in range(500)])
            empty = (time.perf_counter() - t0) / 500
        finally:
            ray.shutdown()
    on_ray = statistics.median(runs)
    print(
        f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}, Ray {ray.__version__}"
    )
    print(f"trials: {n} (tiny mission, 20 % loss), one trial {trial_s * 1000:.0f} ms (median)")
    print(f"plain loop, one process : {plain:7.2f} s  {n / plain:6.2f} trials/s")
    print(f"Ray, {args.cpus} CPUs (local)    : {on_ray:7.2f} s  {n / on_ray:6.2f} trials/s "
          f"({plain / on_ray:.2f}x the loop)")  # fmt: skip
    print(f"Ray start-up (ray.init) : {init_s:7.2f} s (once per study)")
    print(f"Ray overhead per trial  : {statistics.median(overheads) * 1000:7.1f} ms CPU-slot time")
    print(f"empty task round trip   : {empty * 1000:7.2f} ms (500 in flight)")


if __name__ == "__main__":
    main(sys.argv[1:])

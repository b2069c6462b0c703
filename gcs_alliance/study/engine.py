"""Run a study's trials on Ray: locally (``ray.init()`` with this machine's cores) or on the
cluster at ``address`` (``auto``, ``ray://HOST:PORT``), the same code either way.

The trial function (:func:`gcs_alliance.study.trial.run_trial`) knows nothing of Ray
(CONTRIBUTING.md rule 21): this module only ships it, its mission and its seed to a worker and
stores the row that comes back. At most a window of trials (twice the cluster's CPUs) is in
flight, so an interrupted study loses at most that many; finished rows are written every
``flush_rows`` rows or ``flush_s`` seconds, and on the way out.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs_alliance.core.comms import LinkFaults
from gcs_alliance.mission.model import Mission
from gcs_alliance.study.spec import Study, TrialSpec
from gcs_alliance.study.store import RowStore
from gcs_alliance.study.trial import run_trial

Report = Callable[[int, int], None]  # (trials stored for this study, trials in the study)


@dataclass(frozen=True)
class StudyRun:
    """What one invocation did: trials run now, stored before, in the study, interrupted."""

    ran: int
    already: int
    total: int
    interrupted: bool


def timed_trial(
    mission: Mission, faults: LinkFaults | None, seed: int, trial: int
) -> dict[str, Any]:
    """:func:`run_trial` and where and how long it ran (the engine's columns)."""
    t0 = time.perf_counter()
    row = run_trial(mission, faults, (seed, trial))
    row["wall_s"] = time.perf_counter() - t0
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def row_of(spec: TrialSpec, result: dict[str, Any]) -> dict[str, Any]:
    """The stored row: key, cell values (one column per axis), seed, trial, then the result."""
    return {"key": spec.key, **dict(spec.cell), "seed": spec.seed, "trial": spec.trial, **result}


#: Joining a cluster by ``ray://``: attempts, and the wait between them (s).
CONNECT_ATTEMPTS, CONNECT_RETRY_S = 3, 2.0


def connect(address: str | None, num_cpus: int | None) -> bool:
    """Start or join Ray; True if this call started it (and should shut it down). A process
    where Ray is already initialised (a notebook, the tests) keeps its session."""
    import ray

    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"logging_level": "WARNING", "include_dashboard": False}
    if address is None:
        ray.init(num_cpus=num_cpus, **kwargs)
    else:
        kwargs.pop("include_dashboard")
        for attempt in range(1, CONNECT_ATTEMPTS + 1):
            try:
                ray.init(address=address, **kwargs)
                break
            except (RuntimeError, ConnectionError) as exc:
                # Ray's client proxy starts one server per client on a port of its own
                # (23000 up); that start can fail (the port still held by a server of an
                # earlier session, or taken by another cluster on the machine), and the next
                # attempt gets the next port. The client sees the proxy's RuntimeError as a
                # ConnectionAbortedError ("Initialization failure from server"), a
                # ConnectionError.
                if "client server failed" not in str(exc) or attempt == CONNECT_ATTEMPTS:
                    raise
                ray.shutdown()
                time.sleep(CONNECT_RETRY_S)
    return True


def run_study(
    study: Study,
    out_dir: Path,
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    max_trials: int | None = None,
    report: Report | None = None,
    flush_rows: int = 50,
    flush_s: float = 10.0,
) -> StudyRun:
    """Run the trials of ``study`` not yet stored in ``out_dir``; Ctrl-C stops cleanly, keeping
    every finished row. ``max_trials``: run at most that many now (then stop, resumable)."""
    import ray

    store = RowStore(out_dir)
    stored = store.keys()
    wanted = {t.key for t in study.trials}
    already = len(stored & wanted)
    todo = [t for t in study.trials if t.key not in stored]
    if max_trials is not None:
        todo = todo[:max_trials]
    total = len(study.trials)
    if report is not None:
        report(already, total)
    if not todo:
        return StudyRun(0, already, total, False)
    started = connect(address, num_cpus)
    remote = ray.remote(num_cpus=1)(timed_trial)
    pending: dict[Any, TrialSpec] = {}
    buffer: list[dict[str, Any]] = []
    ran = 0
    interrupted = False
    last_flush = time.monotonic()
    try:
        missions = {i: ray.put(study.missions[i]) for i in {t.mission_index for t in todo}}
        window = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = iter(todo)
        exhausted = False
        while True:
            while not exhausted and len(pending) < window:
                spec = next(queue, None)
                if spec is None:
                    exhausted = True
                    break
                ref = remote.remote(
                    missions[spec.mission_index], spec.faults, spec.seed, spec.trial
                )
                pending[ref] = spec
            if not pending:
                break
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in ready:
                spec = pending.pop(ref)
                buffer.append(row_of(spec, ray.get(ref)))
                ran += 1
                if report is not None:
                    report(already + ran, total)
            if len(buffer) >= flush_rows or time.monotonic() - last_flush >= flush_s:
                store.append(buffer)
                buffer = []
                last_flush = time.monotonic()
    except KeyboardInterrupt:
        interrupted = True
        for ref in pending:
            ray.cancel(ref, force=True)
    finally:
        store.append(buffer)
        if started:
            ray.shutdown()
    return StudyRun(ran, already, total, interrupted)


def local_loop(study: Study, trials: list[TrialSpec] | None = None) -> list[dict[str, Any]]:
    """The same trials in a plain loop in this process (the benchmark's baseline)."""
    return [
        row_of(t, timed_trial(study.missions[t.mission_index], t.faults, t.seed, t.trial))
        for t in (study.trials if trials is None else trials)
    ]

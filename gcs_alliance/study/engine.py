"""Run a study's trials on Ray: locally (``ray.init()`` with this machine's cores) or on the
cluster at ``address`` (``auto``, ``ray://HOST:PORT``), the same code either way.

The trial function (:func:`gcs_alliance.study.trial.run_trial`) knows nothing of Ray
(CONTRIBUTING.md rule 21): this module only ships it, its mission and its seed to a worker and
stores the row that comes back. At most a window of trials (twice the cluster's CPUs) is in
flight, so an interrupted study loses at most that many; finished rows are written every
``flush_rows`` rows or ``flush_s`` seconds, and on the way out.

Two rules make a long study cheaper and its partial results useful (docs/studies.md):

- The trials are run trial index first (trial 0 of every cell and seed, then trial 1, ...), so
  a study stopped part-way has every cell at about the same count, not the first cells full
  and the last empty.
- The trials of a cell whose faults draw nothing (no loss, no jitter: ``LinkFaults.draws``)
  are all the same flight, so one per seed and mission is flown and its row stored for each
  of them, with ``wall_s`` 0 and ``worker`` ``"copy of trial K"``.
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
from gcs_alliance.errors import LinkError
from gcs_alliance.mission.model import Mission
from gcs_alliance.study.spec import Study, TrialSpec
from gcs_alliance.study.store import RowStore
from gcs_alliance.study.trial import run_trial

Report = Callable[[int, int], None]  # (trials stored for this study, trials in the study)


@dataclass(frozen=True)
class StudyRun:
    """What one invocation did: trials stored now, stored before, in the study, interrupted,
    and the flights made now (fewer than ``ran`` where a flight's row was copied)."""

    ran: int
    already: int
    total: int
    interrupted: bool
    flown: int = 0


def timed_trial(
    mission: Mission, faults: LinkFaults | None, seed: int, trial: int
) -> dict[str, Any]:
    """:func:`run_trial` and where and how long it ran (the engine's columns)."""
    t0 = time.perf_counter()
    row = run_trial(mission, faults, (seed, trial))
    row["wall_s"] = time.perf_counter() - t0
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def jobs_of(trials: list[TrialSpec]) -> list[list[TrialSpec]]:
    """The flights to make for ``trials``, in the order to make them: each job is the trials
    one flight answers (its first is flown; more than one only where the faults draw nothing),
    ordered by trial index, then seed, then the study's order of the cells."""
    jobs: dict[Any, list[TrialSpec]] = {}
    for order, t in enumerate(trials):
        same = t.faults is None or not t.faults.draws
        key = (t.mission_index, t.faults, t.seed) if same else order
        jobs.setdefault(key, []).append(t)
    return sorted(jobs.values(), key=lambda job: (job[0].trial, job[0].seed))


def copies(job: list[TrialSpec], result: dict[str, Any]) -> list[dict[str, Any]]:
    """The stored rows of one job's flight: the flown trial's, then its copies'."""
    first = job[0]
    out = [row_of(first, result)]
    copy = {**result, "wall_s": 0.0, "worker": f"copy of trial {first.trial}"}
    out += [row_of(t, copy) for t in job[1:]]
    return out


def row_of(spec: TrialSpec, result: dict[str, Any]) -> dict[str, Any]:
    """The stored row: key, cell values (one column per axis), seed, trial, then the result."""
    return {"key": spec.key, **dict(spec.cell), "seed": spec.seed, "trial": spec.trial, **result}


#: Joining a cluster by ``ray://``: attempts, and the wait between them (s).
CONNECT_ATTEMPTS, CONNECT_RETRY_S = 4, 5.0


def _server_start_failed(exc: BaseException) -> bool:
    """Whether ``ray.init(address="ray://...")`` failed after reaching the cluster's client
    proxy, in the start of this client's own server (worth another attempt), rather than for
    want of a cluster there. Ray reports it as a ConnectionAbortedError "Initialization failure
    from server: ..." whatever the cause (a RuntimeError "Starting Ray client server failed", a
    psutil.ZombieProcess), or as that RuntimeError itself in older versions."""
    text = str(exc)
    if isinstance(exc, ConnectionAbortedError):
        return text.startswith("Initialization failure from server")
    return "client server failed" in text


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
                # earlier session, the server process exiting at start on a loaded host, or
                # the proxy finding it a zombie), and the next attempt starts another.
                if not _server_start_failed(exc) or attempt == CONNECT_ATTEMPTS:
                    ray.shutdown()
                    first = str(exc).strip().splitlines()[-1] if str(exc).strip() else ""
                    raise LinkError(
                        f"--address {address}: cannot join the Ray cluster after {attempt} "
                        f"attempt(s) ({type(exc).__name__}: {first}). Check that a Ray head "
                        "runs there (`ray start --head`) and that ADDRESS is its client port "
                        "(ray://HOST:PORT, --ray-client-server-port, 10001 by default)."
                    ) from exc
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
    every finished row. ``max_trials``: fly at most that many now (then stop, resumable)."""
    import ray

    store = RowStore(out_dir)
    stored = store.keys()
    wanted = {t.key for t in study.trials}
    already = len(stored & wanted)
    jobs = jobs_of([t for t in study.trials if t.key not in stored])
    if max_trials is not None:
        jobs = jobs[:max_trials]
    total = len(study.trials)
    if report is not None:
        report(already, total)
    if not jobs:
        return StudyRun(0, already, total, False)
    started = connect(address, num_cpus)
    remote = ray.remote(num_cpus=1)(timed_trial)
    pending: dict[Any, list[TrialSpec]] = {}
    buffer: list[dict[str, Any]] = []
    ran = flown = 0
    interrupted = False
    last_flush = time.monotonic()
    try:
        missions = {i: ray.put(study.missions[i]) for i in {j[0].mission_index for j in jobs}}
        window = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = iter(jobs)
        exhausted = False
        while True:
            while not exhausted and len(pending) < window:
                job = next(queue, None)
                if job is None:
                    exhausted = True
                    break
                spec = job[0]
                ref = remote.remote(
                    missions[spec.mission_index], spec.faults, spec.seed, spec.trial
                )
                pending[ref] = job
            if not pending:
                break
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in ready:
                job = pending.pop(ref)
                buffer += copies(job, ray.get(ref))
                ran += len(job)
                flown += 1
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
        store.compact()
        if started:
            ray.shutdown()
    return StudyRun(ran, already, total, interrupted, flown)


def local_loop(study: Study, trials: list[TrialSpec] | None = None) -> list[dict[str, Any]]:
    """The same trials in a plain loop in this process (the benchmark's baseline)."""
    return [
        row_of(t, timed_trial(study.missions[t.mission_index], t.faults, t.seed, t.trial))
        for t in (study.trials if trials is None else trials)
    ]

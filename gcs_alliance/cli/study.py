"""``gcs-alliance study FILE [--out DIR] [--address ADDR]``: a robustness study on Ray."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from gcs_alliance.errors import EXIT_INTERRUPTED, EXIT_OK, UsageError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Run a robustness study: every trial of the grid the study file names (a base mission, "
        "the axes to sweep, seeds, trials per cell; see docs/studies.md) on Ray, one row per "
        "trial in DIR/rows/*.parquet. Trials already stored are not run again, so a study that "
        "was interrupted resumes where it stopped. Then the summary table (printed, and "
        "DIR/summary.csv, DIR/summary.md) and one figure per axis (DIR/<axis>.png). Exit 0 "
        "when done, 2 for a bad study file, 130 if interrupted (the rows done are kept)."
    )
    parser.add_argument("file", metavar="FILE", help="study YAML file")
    parser.add_argument(
        "--out",
        metavar="DIR",
        type=Path,
        default=None,
        help="study directory (default: runs/study-<name>/; reused to resume)",
    )
    parser.add_argument(
        "--address",
        metavar="ADDR",
        default=None,
        help="Ray cluster to use: 'auto' (the cluster this machine is part of) or "
        "ray://HOST:PORT (Ray client); default: start Ray locally on this machine's cores",
    )
    parser.add_argument(
        "--cpus", type=int, default=None, metavar="N", help="local Ray: use N CPUs (default all)"
    )
    parser.add_argument(
        "--max-trials",
        type=int,
        default=None,
        metavar="N",
        help="fly at most N trials now, then stop (run again to go on)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


class _Lines:
    """Progress when stderr is not a terminal: one line every ``every`` seconds."""

    def __init__(self, name: str, every: float = 10.0) -> None:
        self.name, self.every = name, every
        self.t0 = self.last = time.monotonic()
        self.first: int | None = None

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if self.first is None:
            self.first = done
        if now - self.last < self.every and done < total:
            return
        self.last = now
        rate = (done - self.first) / max(now - self.t0, 1e-9)
        print(
            f"study {self.name}: {done}/{total} trials ({100 * done / max(total, 1):.0f} %), "
            f"{rate:.2f} trials/s",
            file=sys.stderr,
            flush=True,
        )


def main(args: argparse.Namespace) -> int:
    from gcs_alliance.study.engine import run_study
    from gcs_alliance.study.report import write_report
    from gcs_alliance.study.spec import load_study

    if args.cpus is not None and args.cpus < 1:
        raise UsageError(f"--cpus must be >= 1, got {args.cpus}")
    if args.max_trials is not None and args.max_trials < 0:
        raise UsageError(f"--max-trials must be >= 0, got {args.max_trials}")
    if args.cpus is not None and args.address is not None:
        raise UsageError("--cpus is for a local Ray; a cluster has its own")
    if args.address is not None and not (
        args.address == "auto" or args.address.startswith("ray://") or ":" in args.address
    ):
        raise UsageError(f"--address {args.address!r}: expected auto, ray://HOST:PORT or HOST:PORT")
    study = load_study(args.file)
    out: Path = args.out or Path("runs") / f"study-{study.name}"
    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(
        json.dumps(
            {
                "name": study.name,
                "file": str(args.file),  # as given: no machine path in a shared study directory
                "fingerprint": study.fingerprint,
                "axes": study.axes,
                "trials": len(study.trials),
            },
            indent=2,
        )
        + "\n"
    )
    console = Console(stderr=True, quiet=args.quiet)
    live = console.is_terminal and not args.quiet
    with Progress(
        TextColumn(f"[bold]{study.name}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("trials"),
        TimeRemainingColumn(),
        console=console,
        disable=not live,
    ) as progress:
        task = progress.add_task(study.name, total=len(study.trials))
        if live:

            def report(done: int, total: int) -> None:
                progress.update(task, completed=done, total=total)

        else:
            report = _Lines(study.name) if not args.quiet else (lambda done, total: None)
        result = run_study(
            study,
            out,
            address=args.address,
            num_cpus=args.cpus,
            max_trials=args.max_trials,
            report=report,
        )
    rep = write_report(study, out, figures=not args.no_plots)
    if rep.lines and not args.quiet:
        _print_table(console, rep.lines, rep.by)
    stored = len(rep.rows)
    print(f"study directory: {out}")
    print(
        f"{result.ran} trial(s) run now"
        + (
            f" ({result.flown} flown, the others copies of a flight whose faults draw nothing)"
            if result.flown != result.ran
            else ""
        )
        + f", {result.already} already stored; "
        f"{stored}/{result.total} stored"
        + ("" if stored == result.total else " (run the same command again to go on)")
    )
    if rep.figures:
        print(f"figures: {', '.join(str(p) for p in rep.figures)}")
    if result.interrupted:
        print("gcs-alliance: interrupted (the rows done are kept)", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _print_table(console: Console, lines: list[dict[str, object]], by: list[str]) -> None:
    table = Table(title="study summary (95 % intervals)")
    for c in [*by, "n", "completed", "min sep. m", "time s", "form. err. m"]:
        table.add_column(c, justify="right")

    def ci(ln: dict[str, object], name: str, digits: int) -> str:
        return (
            f"{ln[name]:.{digits}f} [{ln[name + '_low']:.{digits}f}, "
            f"{ln[name + '_high']:.{digits}f}]"
        )

    for ln in lines:
        table.add_row(
            *(f"{ln[c]}" for c in by),
            str(ln["n"]),
            ci(ln, "completion", 2),
            ci(ln, "min_separation_m", 1),
            ci(ln, "mission_time_s", 0),
            ci(ln, "final_formation_error_m", 2),
        )
    Console().print(table)

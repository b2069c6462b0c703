"""``gcs-alliance plot DIR``: redraw the figures (and summary.json) of a run directory."""

from __future__ import annotations

import argparse

from gcs_alliance.errors import EXIT_OK
from gcs_alliance.record.plots import plot_all
from gcs_alliance.record.run import read_run
from gcs_alliance.record.summary import summarize, write_summary


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Redraw the figures of a run directory made by 'simulate', 'run' or 'demo' "
        "(also works on a killed run: every complete step is used), and rewrite summary.json."
    )
    parser.add_argument("directory", metavar="DIR", help="run directory")


def main(args: argparse.Namespace) -> int:
    run = read_run(args.directory)
    summary = summarize(run)
    old = run.directory / "summary.json"
    if old.exists():
        import json

        wall = json.loads(old.read_text()).get("wall_time_s")
        if wall is not None:
            summary["wall_time_s"] = wall
    write_summary(run, summary)
    for p in plot_all(run):
        print(p)
    return EXIT_OK

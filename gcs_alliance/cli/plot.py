"""``gcs-alliance plot DIR``: redraw the figures (and summary.json) of a run directory."""

from __future__ import annotations

import argparse

from gcs_alliance.errors import EXIT_OK
from gcs_alliance.record.plots import plot_all
from gcs_alliance.record.run import read_run
from gcs_alliance.record.summary import refresh_summary, write_summary


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Redraw the figures of a run directory made by 'simulate', 'run' or 'demo' "
        "(also works on a killed run: every complete step is used), and rewrite summary.json "
        "(adding what is missing, keeping every key the run wrote)."
    )
    parser.add_argument("directory", metavar="DIR", help="run directory")


def main(args: argparse.Namespace) -> int:
    run = read_run(args.directory)
    write_summary(run, refresh_summary(run))
    for p in plot_all(run):
        print(p)
    return EXIT_OK

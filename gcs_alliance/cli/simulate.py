"""``gcs-alliance simulate FILE [--out DIR]``."""

from __future__ import annotations

import argparse

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from gcs_alliance.cli.common import add_out_argument, default_run_dir
from gcs_alliance.core.tick import Tick
from gcs_alliance.errors import EXIT_FAILED, EXIT_OK
from gcs_alliance.mission.load import load_mission
from gcs_alliance.record.plots import plot_all
from gcs_alliance.record.run import read_run


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Fly a mission in-process on the point-mass model (no MAVLink), showing progress, and "
        "write the run directory: states.f64 and events.jsonl (see docs/run-format.md), "
        "summary.json and the figures (trajectories, alliance count, communications, speeds, "
        "yaw, formation error, minimum separation). Exit 0 if the mission completed, 1 if not, "
        "2 if the file is invalid."
    )
    parser.add_argument("file", metavar="FILE", help="mission YAML file")
    add_out_argument(parser)
    parser.add_argument("--no-plots", action="store_true", help="skip drawing the figures")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def main(args: argparse.Namespace) -> int:
    from gcs_alliance.sim.engine import simulate

    mission = load_mission(args.file)
    out = args.out or default_run_dir(mission.name)
    console = Console(stderr=True, quiet=args.quiet)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("t={task.completed:7.1f} s {task.fields[phase]}"),
        TimeElapsedColumn(),
        console=console,
        disable=args.quiet,
    ) as progress:
        task = progress.add_task(mission.name, total=mission.max_time_s, phase="")

        def on_step(t: float, tick: Tick) -> None:
            for e in tick.events:
                progress.console.print(f"[dim]{e.time:8.1f} s[/dim] {e.message}")
            if int(t * 10) % 10 == 0 or tick.events:
                progress.update(task, completed=t, phase=tick.decision.phase.value)

        summary = simulate(mission, out, on_step=on_step)
    if not args.no_plots:
        plot_all(read_run(out))
    ok = summary["mission_completed"]
    print(f"run directory: {out}")
    print(
        f"mission {'completed' if ok else 'NOT completed'} in {summary['mission_time_s']:.1f} s "
        f"(wall {summary['wall_time_s']:.2f} s); alliances {summary['alliance_count_sequence']}; "
        f"min separation {summary['min_separation_m']:.1f} m; "
        f"final formation error {summary['final_formation_error_m']:.2f} m"
    )
    if not args.no_plots:
        print(f"figures: {out}/*.png")
    return EXIT_OK if ok else EXIT_FAILED

"""``gcs-alliance replay RUN_DIR``: the live map's page on a recorded run, with a time slider,
play/pause and speed (docs/ui.md). Serves until Ctrl-C; the figures are ``plot``'s."""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path

from gcs_alliance.cli.seat import DEFAULT_UI_PORT
from gcs_alliance.errors import EXIT_OK
from gcs_alliance.record.run import read_run
from gcs_alliance.ui.seat import UiOptions, replay_source, serving


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Serve the web map on a recorded run directory (from run, demo or simulate): the "
        "mission frame, every vehicle's track, alliance and leader, the phases and the event "
        "log, with a time slider, play/pause and speed. Ctrl-C stops it."
    )
    parser.add_argument("run_dir", metavar="RUN_DIR", type=Path, help="a run directory")
    parser.add_argument("--ui-host", default="127.0.0.1", metavar="HOST", help="(127.0.0.1)")
    parser.add_argument(
        "--ui-port",
        type=int,
        default=None,
        metavar="PORT",
        help=f"0 for an ephemeral port (default {DEFAULT_UI_PORT}, or an ephemeral one if taken)",
    )
    parser.add_argument("--ui-tiles", default=None, metavar="URL", help="a tile server URL")


async def serve_replay(run_dir: Path, options: UiOptions, any_port: bool) -> None:
    source = replay_source(read_run(run_dir), options)
    async with serving(source, options, any_port_if_taken=any_port):
        await asyncio.Event().wait()  # until Ctrl-C


def main(args: argparse.Namespace) -> int:
    port = DEFAULT_UI_PORT if args.ui_port is None else args.ui_port
    options = UiOptions(host=args.ui_host, port=port, tile_url=args.ui_tiles)
    read_run(args.run_dir)  # a bad directory is exit 2 before anything is served
    asyncio.run(serve_replay(args.run_dir, options, args.ui_port is None))
    return EXIT_OK

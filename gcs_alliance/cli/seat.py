"""The web map's options on ``run``, ``demo`` and ``status`` (docs/ui.md), and a flight with
the map beside it in the same event loop."""

from __future__ import annotations

import argparse
import asyncio
from collections.abc import Awaitable, Callable
from typing import TypeVar

from gcs_alliance.cli.signals import stop_on_sigterm
from gcs_alliance.core.phases import Event
from gcs_alliance.errors import UsageError
from gcs_alliance.mission.model import Mission
from gcs_alliance.orchestrator.operator import Operator
from gcs_alliance.orchestrator.options import OnEvent
from gcs_alliance.ui.seat import UiOptions, live_source, serving

#: The map's port unless ``--ui-port`` says otherwise; taken already: an ephemeral one.
DEFAULT_UI_PORT = 8765

T = TypeVar("T")


def add_ui_arguments(
    parser: argparse.ArgumentParser,
    *,
    default: bool = True,
    what: str = "the live web map and its controls",
) -> None:
    """``--ui/--no-ui`` (on by ``default``: ``run`` and ``demo``; ``status`` has it off),
    ``--ui-host``, ``--ui-port``, ``--ui-tiles``."""
    parser.add_argument(
        "--ui",
        action=argparse.BooleanOptionalAction,
        default=default,
        help=f"serve {what} (default: {'on' if default else 'off'}; docs/ui.md)",
    )
    parser.add_argument(
        "--ui-host",
        default="127.0.0.1",
        metavar="HOST",
        help="address the map listens on (127.0.0.1); any other needs the token printed at start",
    )
    parser.add_argument(
        "--ui-port",
        type=int,
        default=None,
        metavar="PORT",
        help=f"the map's port, 0 for an ephemeral one (default {DEFAULT_UI_PORT}, or an "
        "ephemeral one if it is taken)",
    )
    parser.add_argument(
        "--ui-tiles",
        default=None,
        metavar="URL",
        help="a tile server URL template for the map's background "
        "(e.g. https://tile.openstreetmap.org/{z}/{x}/{y}.png); none by default, nothing is "
        "fetched",
    )


def ui_options(args: argparse.Namespace) -> UiOptions | None:
    if not args.ui:
        return None
    port = DEFAULT_UI_PORT if args.ui_port is None else args.ui_port
    if not 0 <= port <= 65535:
        raise UsageError(f"--ui-port {port}: not a port number")
    return UiOptions(host=args.ui_host, port=port, tile_url=args.ui_tiles)


def _both(a: OnEvent, b: OnEvent) -> OnEvent:
    def on_event(e: Event) -> None:
        a(e)
        b(e)

    return on_event


async def with_seat(
    mission: Mission,
    options: UiOptions | None,
    on_event: OnEvent,
    fly: Callable[[Operator | None, OnEvent], Awaitable[T]],
    *,
    default_port: bool = False,
    beside: Callable[[], Awaitable[None]] | None = None,
) -> T:
    """``fly(operator, on_event)`` with the map served beside it (``options`` None: no map)
    and ``beside()`` (the display's plain progress lines) running until it returns."""
    async with asyncio.TaskGroup() as tg:
        extra = None if beside is None else tg.create_task(_run(beside))
        try:
            if options is None:
                return await fly(None, on_event)
            operator = Operator(mission)
            source = live_source(operator, mission, options)
            async with serving(source, options, any_port_if_taken=default_port):
                return await fly(operator, _both(on_event, operator.on_event))
        finally:
            if extra is not None:
                extra.cancel()


async def _run(f: Callable[[], Awaitable[None]]) -> None:
    await f()


def run_with_seat(
    mission: Mission,
    args: argparse.Namespace,
    on_event: OnEvent,
    fly: Callable[[Operator | None, OnEvent], Awaitable[T]],
    beside: Callable[[], Awaitable[None]] | None = None,
) -> T:
    """The flight of ``run`` or ``demo`` in its own event loop; SIGTERM stops it as Ctrl-C
    does (``cli/signals.py``)."""
    options = ui_options(args)
    seat = with_seat(
        mission, options, on_event, fly, default_port=args.ui_port is None, beside=beside
    )
    return asyncio.run(stop_on_sigterm(seat))

"""The app's sources: a live flight (an :class:`Operator`), a fleet flying no mission (a
:class:`FleetWatch`, ``status --ui``) or a recorded run (a run directory), and
:func:`serving`, the web server beside whatever the caller runs in the same TaskGroup."""

from __future__ import annotations

import asyncio
import contextlib
import math
import sys
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from gcs_alliance.errors import UsageError
from gcs_alliance.mission.model import Mission
from gcs_alliance.orchestrator.operator import Operator, Outcome
from gcs_alliance.orchestrator.watch import ACTIONS as FLEET_ACTIONS
from gcs_alliance.orchestrator.watch import FleetWatch
from gcs_alliance.record.run import PHASE_CODES, RunData, mission_meta
from gcs_alliance.ui.app import UiSource, make_app
from gcs_alliance.ui.live import UI_RATE_HZ, Publisher
from gcs_alliance.ui.server import UiServer, new_token

PHASES = [p.value for p in PHASE_CODES]
#: The page's per-vehicle buttons during a run (``status --ui``: ``watch.ACTIONS``).
MISSION_ACTIONS = ("release", "hold", "land", "rtl")


@dataclass(frozen=True)
class UiOptions:
    host: str = "127.0.0.1"
    port: int = 0
    tile_url: str | None = None
    rate_hz: float = UI_RATE_HZ


def live_source(operator: Operator, mission: Mission, options: UiOptions) -> UiSource:
    """A run: the mission's layers, its controls, per vehicle release / hold / land / rtl."""
    meta = mission_meta(mission, "gcs")
    return _live("mission", meta, operator.view, operator.events, operator.execute, options)


def fleet_source(watch: FleetWatch, options: UiOptions) -> UiSource:
    """The page's "no mission" mode (``status --ui``): the vehicles at some links, their
    events, per vehicle hold / land / rtl; no pause, resume, abort or objectives."""
    return _live("fleet", watch.meta(), watch.view, watch.events, watch.execute, options)


def _live(
    kind: Literal["mission", "fleet"],
    meta: dict[str, Any],
    view: Callable[[], dict[str, Any]],
    events: list[dict[str, Any]],
    execute: Callable[[Any], Awaitable[Outcome]],
    options: UiOptions,
) -> UiSource:
    info = {
        "mode": "live",
        "kind": kind,
        "meta": meta,
        "tile_url": options.tile_url,
        "rate_hz": options.rate_hz,
        "vehicle_actions": list(MISSION_ACTIONS if kind == "mission" else FLEET_ACTIONS),
        "mission_controls": kind == "mission",
    }
    publisher = Publisher(view, options.rate_hz)
    return UiSource(info, publisher=publisher, events=events, execute=execute)


def replay_source(run: RunData, options: UiOptions) -> UiSource:
    info = {"mode": "replay", "meta": run.meta, "tile_url": options.tile_url}
    return UiSource(info, events=run.events, recording=lambda: recording(run))


def recording(run: RunData) -> dict[str, Any]:
    """The whole run for the page's player: per step the time, phase and alliance count, and
    per vehicle (in ``meta.sysids`` order) its track, alliance, leader flag and liveness."""

    def col(name: str) -> list[list[float | None]]:
        a = np.round(run.vcol(name).T, 1)
        return [[None if not math.isfinite(x) else x for x in row] for row in a.tolist()]

    return {
        "time_s": np.round(run.time, 3).tolist(),
        "phase": [PHASES[int(c)] for c in run.column("phase")],
        "alliance_count": run.column("alliance_count").astype(int).tolist(),
        "sysids": run.meta["sysids"],
        "north": col("north_m"),
        "east": col("east_m"),
        "alt": col("alt_m"),
        "vn": col("vn_mps"),
        "ve": col("ve_mps"),
        "alliance": col("alliance"),
        "leader": col("leader"),
        "alive": col("alive"),
        "events": run.events,
    }


def _announce(text: str) -> None:
    # Always shown, even with --quiet: the only way to find the page (and its token).
    print(f"gcs-alliance: {text}", file=sys.stderr, flush=True)


@contextlib.asynccontextmanager
async def serving(
    source: UiSource,
    options: UiOptions,
    announce: Callable[[str], None] | None = None,
    *,
    any_port_if_taken: bool = False,
) -> AsyncIterator[UiServer]:
    """Serve ``source`` while the body runs (the server and the frame publisher are tasks of a
    TaskGroup of their own, in this event loop); the URL is announced once bound.
    ``announce`` (default: a line on stderr) gets the URL line. ``any_port_if_taken``: an
    ephemeral port if ``options.port`` is taken (the default port)."""
    announce = announce or _announce
    token = new_token(options.host)
    server = UiServer(make_app(source, token), options.host, options.port)
    try:
        server.bind()
    except UsageError:
        if not any_port_if_taken:
            raise
        server.port = 0
        server.bind()
    url = server.url if token is None else f"{server.url}#token={token}"
    announce(f"map at {url}" + ("" if token is None else "  (the token is shown only now)"))
    async with asyncio.TaskGroup() as tg:
        tg.create_task(server.run())
        if source.publisher is not None:
            tg.create_task(source.publisher.run())
        try:
            yield server
        finally:
            if source.publisher is not None:
                source.publisher.close()
            server.stop()

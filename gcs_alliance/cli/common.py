"""Pieces several commands share: the run directory, ``--out``, ``--origin``, discovering the
vehicles a command acts on."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime as dt
import math
from collections.abc import Sequence
from pathlib import Path

from gcs_alliance.errors import FleetError, UsageError
from gcs_alliance.fleet.state import GeoOrigin, Vehicle
from gcs_alliance.link import Network

#: With no sysid named, listen this long (wall s) after the last new vehicle for the others'
#: 1 Hz heartbeats; a listening window, not a readiness wait.
LISTEN_AFTER_S = 1.5


def default_run_dir(mission_name: str, now: dt.datetime | None = None) -> Path:
    """``runs/<UTC time>-<mission name>/`` under the current directory."""
    now = now or dt.datetime.now(dt.UTC)
    return Path("runs") / f"{now.strftime('%Y%m%dT%H%M%SZ')}-{mission_name}"


def add_out_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        metavar="DIR",
        type=Path,
        default=None,
        help="run directory (default: runs/<UTC time>-<mission name>/)",
    )


def add_discovery_arguments(parser: argparse.ArgumentParser) -> None:
    """``--wait`` (for the vehicles' heartbeats) and our MAVLink identity, for the commands
    that act on the vehicles they find (:func:`discover`)."""
    parser.add_argument(
        "--wait",
        type=float,
        default=10.0,
        metavar="S",
        help="how long to wait for the vehicles' heartbeats (10 s)",
    )
    parser.add_argument("--gcs-sysid", type=int, default=255, help="our MAVLink system id (255)")
    parser.add_argument("--gcs-compid", type=int, default=190, help="our component id (190)")


def parse_origin(text: str | None) -> GeoOrigin | None:
    if text is None:
        return None
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) not in (2, 3) or not all(math.isfinite(p) for p in parts):
        raise UsageError(
            f"--origin {text!r}: expected LAT,LON or LAT,LON,ALT in degrees and metres"
        )
    if not (-90 <= parts[0] <= 90 and -180 <= parts[1] <= 180):
        raise UsageError(f"--origin {text!r}: latitude or longitude out of range")
    return GeoOrigin(*parts)


async def discover(
    net: Network, sysids: Sequence[int] | None, wait: float
) -> tuple[list[Vehicle], list[int]]:
    """The vehicles a command acts on, sorted by (sysid, link), and the named ones not seen.

    ``sysids`` given: each of them, waited for up to ``wait`` s. None or empty: every vehicle
    seen, the first within ``wait`` s (FleetError naming the links if none came), then the
    others until :data:`LISTEN_AFTER_S` passes without a new one."""
    if sysids:
        wanted = list(dict.fromkeys(sysids))
        with contextlib.suppress(FleetError):  # the missing ones are the caller's to report
            await net.wait_vehicles(wanted, timeout=wait)
        found = [v for s in wanted if (v := net.fleet.find(s)) is not None]
        missing = [s for s in wanted if net.fleet.find(s) is None]
        return sorted(found, key=lambda v: (v.sysid, v.link)), missing
    new = asyncio.Event()
    net.on_vehicle(lambda v: new.set())
    budget = LISTEN_AFTER_S if len(net.fleet) else wait
    while True:
        new.clear()
        try:
            async with asyncio.timeout(budget):
                await new.wait()
        except TimeoutError:
            break
        budget = LISTEN_AFTER_S
    if not len(net.fleet):
        where = ", ".join(str(link.url) for link in net.links)
        raise FleetError(f"no vehicle seen within {wait:g} s (no heartbeat on {where})")
    return sorted(net.fleet, key=lambda v: (v.sysid, v.link)), []

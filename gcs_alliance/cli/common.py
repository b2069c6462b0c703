"""Pieces several commands share: the run directory, ``--out``, ``--origin``."""

from __future__ import annotations

import argparse
import datetime as dt
import math
from pathlib import Path

from gcs_alliance.errors import UsageError
from gcs_alliance.fleet.state import GeoOrigin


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

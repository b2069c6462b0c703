"""``gcs-alliance mission upload | download | clear``: the mission protocol from the command
line (issue 5). Registered by :mod:`gcs_alliance.cli.mission`.

Exit status: 0 every vehicle done; 1 a vehicle failed, refused or was not seen; 2 bad input
(an invalid mission file: nothing is sent, no link is even opened; a bad URL or argument).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from gcs_alliance.cli.common import add_discovery_arguments, discover, parse_origin
from gcs_alliance.core.geodesy import EARTH_RADIUS_M
from gcs_alliance.errors import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_OK,
    FleetError,
    MissionFileError,
    MissionProtocolError,
    UsageError,
)
from gcs_alliance.fleet.state import Vehicle, VehicleRef
from gcs_alliance.link import Network, NetworkConfig, parse_url
from gcs_alliance.mission.export import dump, vehicle_document
from gcs_alliance.mission.items import MISSION_TYPES
from gcs_alliance.mission.load import load_mission
from gcs_alliance.mission.model import Mission, Origin
from gcs_alliance.missionproto.protocol import (
    UploadReport,
    clear,
    download,
    fallback_plans,
    prepare_failsafe,
    upload_fleet,
)
from gcs_alliance.missionproto.transaction import Policy
from gcs_alliance.orchestrator.networks import network_urls, open_networks, parse_network_args

TYPE_NAMES = {v.lower(): k for k, v in MISSION_TYPES.items()}


# --- arguments ---------------------------------------------------------------------------


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--timeout", type=float, default=0.5, metavar="S", help="per-message timeout (0.5 s)"
    )
    p.add_argument("--retries", type=int, default=5, metavar="N", help="resends of a message (5)")
    add_discovery_arguments(p)


def _vehicles(p: argparse.ArgumentParser) -> None:
    p.add_argument("urls", nargs="+", metavar="URL", help="connection URL(s)")
    p.add_argument(
        "--sysid", type=int, action="append", help="a vehicle (repeatable; default: all seen)"
    )


def _geodesy(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--geodesy",
        choices=("wgs84", "flat"),
        default="wgs84",
        help="mission frame <-> lat/lon: exact WGS-84 (default) or the equirectangular sphere "
        "a simulator uses (flat; sitl_mock)",
    )
    p.add_argument(
        "--earth-radius",
        type=float,
        default=EARTH_RADIUS_M,
        metavar="M",
        help="sphere radius for --geodesy flat (6371000; ArduPilot 6378100)",
    )


def configure(sub: Any) -> None:
    """Add the upload, download and clear subcommands to the ``mission`` subparsers."""
    up = sub.add_parser(
        "upload",
        help="validate a mission file, then upload each vehicle's fallback route to the fleet",
        description="Validate FILE (nothing is sent if it is invalid: exit 2), connect, wait "
        "for every vehicle of the file's fleet, then upload to all at once, each its fallback "
        "route (take-off, its alliance's route to its objective, the task loiter, the regroup "
        "point, land/RTL/hold) and the file's geofence and rally points. Exit 0 if every "
        "vehicle accepted everything, 1 if any failed or is missing, 2 for bad input.",
    )
    up.add_argument("file", metavar="FILE", help="mission YAML file")
    up.add_argument(
        "urls", nargs="*", metavar="URL", help="connection URLs (added to the file's fleet[].url)"
    )
    up.add_argument(
        "--only-these-urls",
        action="store_true",
        help="use only the URLs given here, not the file's fleet[].url",
    )
    up.add_argument(
        "--network",
        action="append",
        default=[],
        metavar="NAME=URL",
        help="a mission with networks: this network's URL instead of the file's (repeatable)",
    )
    up.add_argument(
        "--failsafe",
        action="store_true",
        help="also set the GCS-failsafe and fence parameters (as 'gcs-alliance run' does)",
    )
    up.add_argument(
        "--keep-partial",
        action="store_true",
        help="after a refused or failed upload, leave what the vehicle then holds (ArduPilot: "
        "the items before the failure) instead of clearing it",
    )
    _common(up)
    _geodesy(up)
    up.set_defaults(_action=_upload_main)

    down = sub.add_parser(
        "download",
        help="download a vehicle's mission, fence and rally points as YAML",
        description="Connect to URL, download MISSION, FENCE and RALLY items of the vehicle "
        "(--sysid, or every vehicle seen) and write them as YAML (stdout or --out). Exit 0 if "
        "the missions came, 1 if not.",
    )
    _vehicles(down)
    down.add_argument("--out", metavar="FILE", help="write the YAML here (default stdout)")
    down.add_argument(
        "--origin", metavar="LAT,LON[,ALT]", help="add north_m/east_m about this mission origin"
    )
    down.add_argument("--mission", metavar="FILE", help="take --origin from this mission file")
    _common(down)
    _geodesy(down)
    down.set_defaults(_action=_download_main)

    cl = sub.add_parser(
        "clear",
        help="clear the missions of vehicles",
        description="MISSION_CLEAR_ALL for each mission type on each vehicle (--sysid, or "
        "every vehicle seen). Exit 0 if every vehicle acknowledged, 1 if not.",
    )
    _vehicles(cl)
    cl.add_argument(
        "--types",
        default="mission,fence,rally",
        help="comma-separated mission types to clear (mission,fence,rally)",
    )
    _common(cl)
    cl.set_defaults(_action=_clear_main)


def _policy(args: argparse.Namespace) -> Policy:
    try:
        return Policy(timeout_s=args.timeout, retries=args.retries)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _network(args: argparse.Namespace) -> Network:
    if not (1 <= args.gcs_sysid <= 255 and 0 <= args.gcs_compid <= 255):
        raise UsageError("--gcs-sysid must be 1..255 and --gcs-compid 0..255")
    return Network(
        NetworkConfig(gcs_sysid=args.gcs_sysid, gcs_compid=args.gcs_compid, request_telemetry=False)
    )


def _urls(given: Sequence[str]) -> list[str]:
    for u in given:
        parse_url(u)  # a LinkError (exit 2) before any link is opened
    return list(dict.fromkeys(given))


async def _discover(net: Network, sysids: Sequence[int] | None, wait: float) -> list[Vehicle]:
    """The named vehicles (FleetError naming the missing ones), or every vehicle seen
    (:func:`~gcs_alliance.cli.common.discover`)."""
    found, missing = await discover(net, sysids, wait)
    if missing:
        where = ", ".join(str(link.url) for link in net.links)
        raise FleetError(
            f"vehicle(s) {', '.join(map(str, missing))} not seen within {wait:g} s "
            f"(no heartbeat on {where})"
        )
    return found


# --- upload ------------------------------------------------------------------------------


def _load_or_report(path: str) -> Mission | None:
    try:
        return load_mission(path)
    except MissionFileError as exc:
        print(f"{exc.source}: INVALID ({len(exc.errors)} error(s)); nothing sent", file=sys.stderr)
        for e in exc.errors:
            print(f"  {e}", file=sys.stderr)
        return None


def _upload_main(args: argparse.Namespace) -> int:
    mission = _load_or_report(args.file)
    if mission is None:
        return EXIT_BAD_INPUT
    policy = _policy(args)
    nets = network_urls(mission, parse_network_args(args.network))
    file_urls = [] if args.only_these_urls else [v.url for v in mission.fleet if v.url]
    urls = _urls([*args.urls, *file_urls])
    if mission.networks and args.urls:
        raise UsageError(
            "the mission file declares networks: give a network's URL as --network NAME=URL"
        )
    if not urls and not nets:
        raise UsageError(
            "no connection URL: give URLs on the command line or fleet[].url in the file"
        )
    reports = asyncio.run(_upload(args, mission, urls, nets, policy))
    _print_reports(reports, "uploaded")
    return EXIT_OK if all(r.ok for r in reports.values()) else EXIT_FAILED


def _progress() -> Progress:
    return Progress(
        TextColumn("vehicle {task.fields[sysid]:>3}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[what]}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
    )


async def _upload(
    args: argparse.Namespace,
    mission: Mission,
    urls: list[str],
    nets: dict[str, tuple[str, ...]],
    policy: Policy,
) -> dict[str, UploadReport]:
    """Upload to the fleet; the reports by vehicle label (``3``, or ``north/3``)."""
    async with _network(args) as net:
        refs: list[VehicleRef]
        if mission.networks:
            refs = await open_networks(net, mission, nets)
        else:
            for u in urls:
                await net.add_link(u)
            refs = list(mission.sysids)
        labels = mission.labels()
        found = await net.wait_vehicles(refs, timeout=args.wait, labels=labels)
        if mission.networks:  # the keys found stand for the vehicles from here on
            refs = [v.key for v in found]
        name: dict[VehicleRef, str] = dict(zip(refs, labels, strict=True))
        plans = fallback_plans(
            net,
            mission.sysids,
            mission,
            refs=refs,
            geodesy=args.geodesy,
            earth_radius_m=args.earth_radius,
        )
        with _progress() as bars:
            tasks = {}
            offsets: dict[VehicleRef, dict[int, int]] = {}
            for ref, plan in plans.items():
                total = sum(len(items) for items in plan.values())
                tasks[ref] = bars.add_task("", total=total, sysid=name[ref], what="")
                running = 0
                offsets[ref] = {}
                for mtype in sorted(plan):
                    offsets[ref][mtype] = running
                    running += len(plan[mtype])

            def on_progress(ref: VehicleRef, mtype: int, done: int, total: int) -> None:
                bars.update(
                    tasks[ref],
                    completed=offsets[ref][mtype] + done,
                    what=MISSION_TYPES[mtype],
                )

            if args.failsafe:
                reports = await prepare_failsafe(
                    net,
                    mission.sysids,
                    mission,
                    refs=refs,
                    policy=policy,
                    geodesy=args.geodesy,
                    earth_radius_m=args.earth_radius,
                    on_progress=on_progress,
                    strict=False,
                    keep_partial=args.keep_partial,
                )
            else:
                reports = await upload_fleet(
                    net, plans, policy, on_progress, keep_partial=args.keep_partial
                )
        return {name[ref]: reports[ref] for ref in refs}


def _print_reports(reports: Mapping[str, UploadReport], verb: str) -> None:
    """A table of the reports, in the order given (fleet order)."""
    table = Table(title=f"mission {verb}")
    for col in ("vehicle", "result", "items", "resends", "time"):
        table.add_column(col)
    for s, r in reports.items():
        items = ", ".join(f"{k} {n}" for k, n in r.items.items()) or "-"
        if r.params:
            items += "; " + ", ".join(f"{k}={v:g}" for k, v in r.params.items())
        table.add_row(
            str(s),
            "OK" if r.ok else f"FAILED: {r.error}",
            items,
            str(r.resends),
            f"{r.duration_s:.2f} s",
        )
    Console(width=200).print(table)
    failed = [s for s, r in reports.items() if not r.ok]
    if failed:
        print(
            f"{len(failed)} of {len(reports)} vehicle(s) failed: "
            + ", ".join(str(s) for s in failed),
            file=sys.stderr,
        )


# --- download ----------------------------------------------------------------------------


def _download_main(args: argparse.Namespace) -> int:
    policy = _policy(args)
    origin: Origin | None = None
    if args.mission:
        m = _load_or_report(args.mission)
        if m is None:
            return EXIT_BAD_INPUT
        origin = m.origin
    if args.origin:
        geo = parse_origin(args.origin)
        assert geo is not None
        origin = Origin(lat_deg=geo.lat_deg, lon_deg=geo.lon_deg, alt_m=geo.alt_m)
    urls = _urls(args.urls)
    docs, ok = asyncio.run(_download(args, urls, policy, origin))
    header = f"gcs-alliance mission download from {', '.join(urls)}"
    text = dump(docs, header) + "\n"
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"{args.out}: {len(docs)} vehicle(s)", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return EXIT_OK if ok else EXIT_FAILED


async def _download(
    args: argparse.Namespace, urls: list[str], policy: Policy, origin: Origin | None
) -> tuple[list[dict[str, Any]], bool]:
    async with _network(args) as net:
        for u in urls:
            await net.add_link(u)
        vehicles = await _discover(net, args.sysid, args.wait)

        async def one(v: Vehicle) -> tuple[dict[str, Any], bool]:
            got: dict[int, Any] = {}
            ok = True
            for mtype in (0, 1, 2):
                try:
                    got[mtype] = await download(net, v.key, mtype, policy)
                except MissionProtocolError as exc:
                    got[mtype] = exc.reason
                    ok = ok and mtype != 0  # a vehicle without fence/rally support is fine
            doc = vehicle_document(
                v.sysid, v.autopilot_name, got, origin, args.geodesy, args.earth_radius
            )
            return doc, ok

        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(one(v)) for v in vehicles]
        results = [t.result() for t in tasks]
    return [d for d, _ in results], all(ok for _, ok in results)


# --- clear -------------------------------------------------------------------------------


def _clear_main(args: argparse.Namespace) -> int:
    policy = _policy(args)
    try:
        types = [TYPE_NAMES[t.strip().lower()] for t in args.types.split(",") if t.strip()]
    except KeyError as exc:
        raise UsageError(f"--types: unknown mission type {exc}; use mission,fence,rally") from None
    urls = _urls(args.urls)
    results = asyncio.run(_clear(args, urls, types, policy))
    for s, err in sorted(results.items()):
        print(f"vehicle {s}: {'cleared' if not err else 'FAILED: ' + err}")
    return EXIT_OK if not any(results.values()) else EXIT_FAILED


async def _clear(
    args: argparse.Namespace, urls: list[str], types: list[int], policy: Policy
) -> dict[int, str]:
    async with _network(args) as net:
        for u in urls:
            await net.add_link(u)
        vehicles = await _discover(net, args.sysid, args.wait)

        async def one(v: Vehicle) -> str:
            try:
                await clear(net, v.key, types, policy)
            except MissionProtocolError as exc:
                return exc.reason
            return ""

        async with asyncio.TaskGroup() as tg:
            tasks = {v.sysid: tg.create_task(one(v)) for v in vehicles}
    return {s: t.result() for s, t in tasks.items()}

"""``gcs-alliance run --mission FILE [URL ...] [--out DIR]``."""

from __future__ import annotations

import argparse
from pathlib import Path

from gcs_alliance.cli.common import add_out_argument, default_run_dir
from gcs_alliance.cli.display import FlightDisplay
from gcs_alliance.cli.seat import add_ui_arguments, run_with_seat
from gcs_alliance.errors import EXIT_FAILED, EXIT_OK, LinkError, UsageError
from gcs_alliance.link.signing import KEY_ENV, SigningKey, load_key
from gcs_alliance.link.urls import parse_url
from gcs_alliance.mission.load import load_mission
from gcs_alliance.mission.model import Mission
from gcs_alliance.orchestrator.flight import fly_mission
from gcs_alliance.orchestrator.networks import network_urls, parse_network_args
from gcs_alliance.orchestrator.operator import Operator
from gcs_alliance.orchestrator.options import FlightOptions, FlightResult, OnEvent
from gcs_alliance.record.plots import plot_all
from gcs_alliance.record.run import read_run


def add_flight_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``run`` and ``demo``."""
    add_out_argument(parser)
    parser.add_argument("--gcs-sysid", type=int, default=255, help="our MAVLink sysid (255)")
    parser.add_argument("--gcs-compid", type=int, default=190, help="our MAVLink compid (190)")
    parser.add_argument(
        "--lost-after",
        type=float,
        default=5.0,
        metavar="S",
        help="a vehicle is lost after S seconds without heartbeat (wall) or "
        "without telemetry (vehicle time) (5)",
    )
    parser.add_argument(
        "--stale-after",
        type=float,
        default=3.0,
        metavar="S",
        help="telemetry is stale after S seconds (3)",
    )
    parser.add_argument(
        "--outage-lost-after",
        type=float,
        default=30.0,
        metavar="S",
        help="vehicles of a link gone quiet together are an outage, lost only after S "
        "seconds of it; during preflight a step waits up to S for such a link to be heard "
        "again (30; docs/ground-station.md 'Outages')",
    )
    parser.add_argument(
        "--no-fallback",
        action="store_true",
        help="do not upload the fallback routes and failsafe parameters "
        "before take-off (docs/missions-on-vehicles.md)",
    )
    parser.add_argument(
        "--no-failsafe",
        action="store_true",
        help="without a failsafe section in the mission file, leave each vehicle's GCS-loss "
        "failsafe as it is (by default it is set to RTL after 5 s without the ground station, "
        "as ArduPilot and PX4 both take it; so a vehicle left holding "
        "when run exits holds while some ground station, QGC or MAVProxy, is connected)",
    )
    parser.add_argument(
        "--command-timeout",
        type=float,
        default=1.0,
        metavar="S",
        help="resend a command (and a parameter or mission message) after S seconds "
        "without an answer (1.0)",
    )
    parser.add_argument(
        "--command-retries",
        type=int,
        default=7,
        metavar="N",
        help="resend it at most N times before reporting 'no answer' (7: 8 sends in all, "
        "enough for a link losing 30 %% each way)",
    )
    parser.add_argument(
        "--send-at-tick",
        action="store_true",
        help="send every vehicle's setpoint at the control tick, not as soon as its own "
        "position arrives (docs/ground-station.md)",
    )
    parser.add_argument(
        "--signing-key-file",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing key (32 raw bytes or 64 hex digits): sign every frame, refuse "
        f"unsigned ones; without it the key comes from ${KEY_ENV} if set (docs/signing.md)",
    )
    parser.add_argument(
        "--forward",
        action="append",
        default=[],
        metavar="URL",
        help="relay every vehicle's frames to another ground station and its frames back, "
        "unchanged (signed ones stay signed), as mavlink-router does: QGroundControl "
        "udpout:127.0.0.1:14550, or udpin:127.0.0.1:14551 for MAVProxy's "
        "--master=udpout:127.0.0.1:14551 (repeatable; docs/ground-station.md)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip drawing the figures")
    parser.add_argument("--quiet", action="store_true", help="no live progress")
    add_ui_arguments(parser)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Fly a mission on a fleet over MAVLink: wait for every vehicle of the mission, put each "
        "in its guided mode (ArduCopter GUIDED, PX4 OFFBOARD), arm, take off to the alliance "
        "altitude, then run the alliance algorithms at the mission's control rate in vehicle "
        "time, streaming velocity and acceleration setpoints. The run directory gets a .tlog "
        "of every frame, the states and events, summary.json and the figures. Ctrl-C, SIGTERM or "
        "a fatal error commands every vehicle to brake/hold first. A PX4 fixed wing's "
        "FW_AIRSPD_TRIM (its airspeed in offboard) is read before the flight and put back at "
        "its end, however it ends. There is no speedup flag: the "
        "loop follows the vehicles' clock. Exit 0 when the mission is done, 1 if it failed or "
        "a vehicle refused a step, 2 for a bad file or URL, 130 on Ctrl-C, 143 on SIGTERM."
    )
    parser.add_argument("--mission", metavar="FILE", required=True, help="mission YAML file")
    parser.add_argument(
        "urls",
        metavar="URL",
        nargs="*",
        help="connection URLs, added to the fleet[].url of the file",
    )
    parser.add_argument(
        "--ignore-file-urls", action="store_true", help="use only the URLs of the command line"
    )
    parser.add_argument(
        "--network",
        action="append",
        default=[],
        metavar="NAME=URL",
        help="a mission with networks: open URL for the network NAME instead of the file's "
        "URLs for it (repeatable; twice for one name: both URLs); gcs-alliance sitl "
        "--networks K prints these words",
    )
    parser.add_argument(
        "--position-source",
        choices=("global", "local"),
        default="global",
        help="GLOBAL_POSITION_INT converted about the mission origin (default), "
        "or LOCAL_POSITION_NED as is (when the vehicles' local origin is the "
        "mission origin, as with sitl_mock)",
    )
    parser.add_argument(
        "--discover-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="how long to wait for every vehicle's heartbeat (30)",
    )
    add_flight_arguments(parser)


def mission_urls(mission: Mission, cli_urls: list[str], ignore_file: bool) -> tuple[str, ...]:
    """The links to open: the file's fleet[].url then the command line's, each once, all
    checked before any is opened (a bad URL is exit 2)."""
    urls = [] if ignore_file else [v.url for v in mission.fleet if v.url]
    urls += cli_urls
    seen: dict[str, None] = {}
    for u in urls:
        parse_url(u)
        seen.setdefault(u, None)
    return tuple(seen)


def report(result: FlightResult, plots: bool) -> int:
    s = result.summary
    if plots:
        plot_all(read_run(result.run_dir))
    g = s["gcs"]
    print(f"run directory: {result.run_dir}")
    print(
        f"mission {'completed' if result.completed else 'NOT completed'} in "
        f"{s['mission_time_s']:.1f} s of vehicle time (wall {g['wall_time_s']:.1f} s); "
        f"alliances {s['alliance_count_sequence']}; min separation "
        f"{s.get('min_separation_m') or float('nan'):.1f} m; {g['setpoints_sent']} setpoints sent"
        + (
            f", {_guided_commands(g['fixed_wing'])} fixed-wing commands"
            if "fixed_wing" in g
            else ""
        )
    )
    if plots:
        print(f"figures: {result.run_dir}/*.png")
    if not result.completed and s.get("failure"):
        print(f"failure: {s['failure']}")
    return EXIT_OK if result.completed else EXIT_FAILED


def signing_key(args: argparse.Namespace, mission: Mission) -> SigningKey | None:
    """The mission's signing key: ``--signing-key-file``, else the mission file's ``signing``
    (its ``key_file`` relative to the mission file, or its ``key_env``), else
    ``$GCS_ALLIANCE_SIGNING_KEY``, else None (signing off). A key named but missing: exit 2."""
    if args.signing_key_file is not None or mission.signing is None:
        return load_key(args.signing_key_file)
    ref = mission.signing
    if ref.key_file is not None:
        return load_key(Path(args.mission).parent / ref.key_file)
    return load_key(env=ref.key_env)


def flight_options(args: argparse.Namespace, out: Path, **extra: object) -> FlightOptions:
    """The options of ``add_flight_arguments`` (and ``extra``) as :class:`FlightOptions`."""
    if not args.command_timeout > 0 or args.command_retries < 0:
        raise UsageError("--command-timeout must be > 0 and --command-retries >= 0")
    if not args.outage_lost_after > 0 or not args.stale_after > 0 or not args.lost_after > 0:
        raise UsageError("--outage-lost-after, --stale-after and --lost-after must be > 0")
    return FlightOptions(
        out_dir=out,
        gcs_sysid=args.gcs_sysid,
        gcs_compid=args.gcs_compid,
        stale_after_s=args.stale_after,
        lost_after_s=args.lost_after,
        vehicle_lost_after_s=args.lost_after,
        outage_lost_after_s=args.outage_lost_after,
        upload_fallback=not args.no_fallback,
        default_failsafe=not args.no_failsafe,
        command_timeout_s=args.command_timeout,
        command_attempts=args.command_retries + 1,
        send_on_arrival=not args.send_at_tick,
        forward=forward_urls(args.forward),
        **extra,  # type: ignore[arg-type]
    )


def forward_urls(given: list[str]) -> tuple[str, ...]:
    """The ``--forward`` URLs, each once, every one checked before any link is opened."""
    for u in given:
        try:
            parse_url(u)
        except LinkError as exc:
            raise LinkError(f"--forward: {exc}") from None
    return tuple(dict.fromkeys(given))


def main(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    nets = network_urls(mission, parse_network_args(args.network))
    if mission.networks and args.urls:
        raise UsageError(
            f"{args.mission} declares networks ({', '.join(mission.networks)}): give a "
            "network's URL as --network NAME=URL, not as a URL argument"
        )
    urls = mission_urls(mission, list(args.urls), args.ignore_file_urls)
    if not urls and not nets:
        raise UsageError(
            "no connection URL: give the vehicles' URLs on the command line "
            "(e.g. udpout:127.0.0.1:14540) or as fleet[].url in the mission file"
        )
    out = args.out or default_run_dir(mission.name)
    options = flight_options(
        args,
        out,
        urls=urls,
        networks=tuple(nets.items()),
        position_source=args.position_source,
        discover_timeout_s=args.discover_timeout,
        signing_key=signing_key(args, mission),
    )
    with FlightDisplay(mission.name, mission, quiet=args.quiet) as display:

        async def fly(operator: Operator | None, on_event: OnEvent) -> FlightResult:
            return await fly_mission(
                mission,
                options,
                say=display.say,
                on_event=on_event,
                on_tick=display.on_tick,
                on_loop=None if operator is None else operator.attach,
            )

        result = run_with_seat(mission, args, display.on_event, fly, display.run)
    return report(result, not args.no_plots)


def _guided_commands(counters: dict[str, int]) -> int:
    """The course, speed and altitude commands sent to fixed wings (link/fixed_wing.py)."""
    return sum(n for k, n in counters.items() if k.endswith("_sent"))

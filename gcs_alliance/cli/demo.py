"""``gcs-alliance demo``: the paper's mission flown over UDP on a mock swarm (sitl_mock)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from gcs_alliance.cli.common import default_run_dir
from gcs_alliance.cli.display import FlightDisplay
from gcs_alliance.cli.run import add_flight_arguments, flight_options, report, signing_key
from gcs_alliance.cli.seat import run_with_seat
from gcs_alliance.mission.load import load_mission
from gcs_alliance.mission.model import Mission
from gcs_alliance.orchestrator.flight import OnLoop, fly_mission
from gcs_alliance.orchestrator.operator import Operator
from gcs_alliance.orchestrator.options import FlightOptions, FlightResult, OnEvent, OnTick
from sitl_mock import Swarm, SwarmConfig

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper_drones2022.yaml"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Start a mock swarm (sitl_mock) for the paper's mission, faster than real time, and fly "
        "the mission on it over UDP on 127.0.0.1 exactly as 'run' flies real vehicles (the "
        "paper's fixed-wing UAVs as ArduPlane, or PX4 fixed wing with --autopilot px4, unless "
        "--fixed-wing copter); show live progress "
        "and print where the run directory and the figures are."
    )
    parser.add_argument(
        "--mission",
        metavar="FILE",
        type=Path,
        default=PAPER,
        help=f"mission YAML file (default: {PAPER.name})",
    )
    parser.add_argument(
        "--speedup", type=float, default=30.0, help="simulation clock / wall clock of the mock (30)"
    )
    parser.add_argument(
        "--autopilot",
        choices=("ardupilot", "px4"),
        default="ardupilot",
        help="the mock's personality (ardupilot)",
    )
    parser.add_argument(
        "--fixed-wing",
        choices=("plane", "copter"),
        default=None,
        help="how the mock presents the mission's fixed-wing vehicles: 'plane' (the default) as "
        "ArduPlane, taken off in TAKEOFF mode and flown with course, airspeed and altitude "
        "commands, or with --autopilot px4 as PX4 fixed wing, taken off in AUTO.TAKEOFF and "
        "flown with look-ahead position setpoints and FW_AIRSPD_TRIM; 'copter' as a multirotor "
        "flown with velocity setpoints",
    )
    add_flight_arguments(parser)


async def fly_on_mock(
    mission: Mission,
    out: Path,
    *,
    speedup: float,
    autopilot: str,
    fixed_wing: str = "copter",
    options: FlightOptions | None = None,
    setup: Callable[[Swarm], None] | None = None,
    say: Callable[[str], None] | None = None,
    on_event: OnEvent | None = None,
    on_tick: OnTick | None = None,
    on_loop: OnLoop | None = None,
) -> tuple[FlightResult, Swarm]:
    """Start the mock swarm of ``mission``, fly the mission on it over UDP, stop the swarm.

    ``setup(swarm)`` runs before the flight (fault injection in tests); the swarm is returned
    with the result so that its counters can be read after. With ``options.signing_key`` the
    mock gets the same key: both ends sign and refuse unsigned frames. ``fixed_wing``: the
    mock's personality for the mission's fixed-wing vehicles, ``"plane"`` (ArduPlane or PX4
    fixed wing, flown as such: docs/mavlink.md "Fixed-wing guidance") or ``"copter"``."""
    key = None if options is None or options.signing_key is None else options.signing_key.secret
    cfg = SwarmConfig.from_mission(
        mission,
        speedup=speedup,
        autopilot=autopilot,
        base_port=0,
        signing_key=key,
        fixed_wing=fixed_wing,
    )
    async with Swarm(cfg) as swarm:
        if setup is not None:
            setup(swarm)
        if mission.networks:  # one shared port per network, as the file names them
            nets = tuple((n["name"], (n["pymavlink"],)) for n in swarm.network_urls())
            urls: tuple[str, ...] = ()
            first = nets[0][1][0]
        else:
            nets = ()
            urls = tuple(swarm.urls(s)["pymavlink"] for s in mission.sysids)
            first = urls[0]
        if say is not None:
            on = f" on {len(nets)} networks" if nets else ""
            say(f"mock swarm: {swarm.n} {autopilot} vehicles{on} at {speedup:g}x, {first} ...")
        opts = replace(
            options or FlightOptions(urls=(), out_dir=out),
            urls=urls,
            networks=nets,
            out_dir=out,
            position_source="local",  # the mock's LOCAL_POSITION_NED is the mission frame
            geodesy="flat",  # and it converts lat/lon on a sphere (fallback routes)
            stop_hint=False,  # the mock ends with us: no fleet command to use after a stop
        )
        result = await fly_mission(
            mission,
            opts,
            say=say or (lambda _: None),
            on_event=on_event,
            on_tick=on_tick,
            on_loop=on_loop,
        )
    return result, swarm


def fixed_wing_personality(args: argparse.Namespace) -> str:
    """``--fixed-wing``, or its default: the mission's fixed wings as planes (ArduPlane, or PX4
    fixed wing with ``--autopilot px4``; both complete the paper mission:
    tests/e2e/test_fixed_wing_over_udp.py)."""
    return "plane" if args.fixed_wing is None else str(args.fixed_wing)


def main(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    out = args.out or default_run_dir(mission.name)
    options = flight_options(args, out, urls=(), signing_key=signing_key(args, mission))
    with FlightDisplay(f"demo {mission.name}", mission, quiet=args.quiet) as display:

        async def fly(operator: Operator | None, on_event: OnEvent) -> FlightResult:
            result, _ = await fly_on_mock(
                mission,
                out,
                speedup=args.speedup,
                autopilot=args.autopilot,
                fixed_wing=fixed_wing_personality(args),
                options=options,
                say=display.say,
                on_event=on_event,
                on_tick=display.on_tick,
                on_loop=None if operator is None else operator.attach,
            )
            return result

        result = run_with_seat(mission, args, display.on_event, fly, display.run)
    return report(result, not args.no_plots)

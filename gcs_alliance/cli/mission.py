"""``gcs-alliance mission validate|generate|upload|download|clear``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs_alliance.cli import mission_vehicles as commands
from gcs_alliance.errors import EXIT_BAD_INPUT, EXIT_OK, MissionFileError, UsageError
from gcs_alliance.mission.generate import generate, to_yaml
from gcs_alliance.mission.load import load_mission, parse_mission


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="mission_command", metavar="ACTION", required=True)
    v = sub.add_parser(
        "validate",
        help="check a mission file; print OK or every error (exit 2 on any)",
        description="Parse and validate a mission YAML file. Prints OK and a summary, or each "
        "error as 'field.path: rule, got value'. Exit status 0 if valid, 2 otherwise.",
    )
    v.add_argument("file", metavar="FILE", help="mission YAML file")
    v.set_defaults(_action=_validate)
    g = sub.add_parser(
        "generate",
        help="write a valid N-vehicle mission on K MAVLink networks",
        description="Write a mission of --count vehicles on --networks MAVLink networks "
        "(ceil(count / networks) per network, sysids 1.. on each, networks named net1..netK "
        "as 'gcs-alliance sitl --networks K' names them): the fleet on a square grid, two "
        "objectives a quarter of the fleet each, a regroup into a grid "
        "(gcs_alliance/mission/generate.py). The file is validated before it is written. "
        "Exit 0 when written, 2 for bad arguments.",
    )
    g.add_argument("--count", "-n", type=int, required=True, help="vehicles (2 or more)")
    g.add_argument("--networks", "-k", type=int, default=1, help="MAVLink networks (1)")
    g.add_argument("--out", "-o", metavar="FILE", help="write here (default: stdout)")
    g.add_argument("--name", help="the mission's name (default generated_NxK)")
    g.add_argument("--spacing", type=float, default=100.0, metavar="M", help="grid step (100)")
    g.add_argument("--kind", choices=("fixed_wing", "multirotor"), default="fixed_wing")
    g.add_argument(
        "--url",
        action="append",
        metavar="URL",
        help="each network's URL in order (repeat once per network; default "
        "udpin:127.0.0.1:14550+k; 'run --network NAME=URL' replaces them)",
    )
    g.add_argument("--seed", type=int, default=0)
    g.set_defaults(_action=_generate)
    commands.configure(sub)  # upload, download, clear (issue 5)


def _validate(args: argparse.Namespace) -> int:
    try:
        m = load_mission(args.file)
    except MissionFileError as exc:
        print(f"{exc.source}: INVALID ({len(exc.errors)} error(s))", file=sys.stderr)
        for e in exc.errors:
            print(f"  {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    need = sum(o.required_uavs for o in m.objectives)
    on = f" on {len(m.networks)} networks" if m.multi_network else ""
    print(
        f"{args.file}: OK - mission '{m.name}', {len(m.fleet)} vehicles{on}, "
        f"{len(m.objectives)} objectives needing {need} UAVs, "
        f"d_expect {m.parameters.d_expect_m:g} m >= eq. (5) bound "
        f"{m.parameters.eq5_bound_m():.1f} m"
    )
    return EXIT_OK


def _generate(args: argparse.Namespace) -> int:
    try:
        doc = generate(
            args.count,
            args.networks,
            name=args.name,
            spacing_m=args.spacing,
            kind=args.kind,
            urls=args.url,
            seed=args.seed,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    m = parse_mission(doc, "generated")  # a generator bug is a MissionFileError here, not a file
    text = to_yaml(doc)
    if args.out is None:
        sys.stdout.write(text)
        return EXIT_OK
    Path(args.out).write_text(text)
    print(
        f"{args.out}: {len(m.fleet)} vehicles on {max(1, len(m.networks))} network(s), "
        f"{len(m.objectives)} objectives",
        file=sys.stderr,
    )
    return EXIT_OK


def main(args: argparse.Namespace) -> int:
    code: int = args._action(args)
    return code

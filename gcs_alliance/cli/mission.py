"""``gcs-alliance mission validate|upload|download|clear``."""

from __future__ import annotations

import argparse
import sys

from gcs_alliance.cli import mission_vehicles as commands
from gcs_alliance.errors import EXIT_BAD_INPUT, EXIT_OK, MissionFileError
from gcs_alliance.mission.load import load_mission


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


def main(args: argparse.Namespace) -> int:
    code: int = args._action(args)
    return code

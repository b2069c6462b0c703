"""``gcs-alliance fleet hold|land|rtl|disarm|arm|mode NAME URL...``: one command to every
vehicle seen on some links (or the ``--sysid`` ones), when no run is active (issue 12, item 3).

It connects, discovers the vehicles (bounded by ``--wait``), sends the command to all of them at
once through the link layer's vehicle commands (``net.commands``: the same retry cycle, mode
table and hold as a run), and prints one row per vehicle: the command, its MAV_RESULT (or "no
answer"), the vehicle's own words when it refused (its STATUSTEXT), and the mode and armed
state its heartbeat shows afterwards.

- ``hold``: what a run's hold is (``fleet/modes.py``): ArduPilot GUIDED plus a position target
  where the vehicle is, PX4 AUTO.LOITER.
- ``rtl``: the autopilot's RTL mode; ``land``: MAV_CMD_NAV_LAND where the vehicle is, but for a
  fixed wing (HEARTBEAT type 1), which takes no NAV_LAND command and lands only through a
  landing mission, its mode for the "land" role (``fleet/modes.py``): ArduPlane RTL (it climbs
  to its RTL altitude and circles home), PX4 LAND, as a run's abort does.
- ``arm`` / ``disarm``: MAV_CMD_COMPONENT_ARM_DISARM; a flying vehicle refuses a disarm unless
  ``--force`` (which stops its motors: it falls).
- ``mode NAME``: MAV_CMD_DO_SET_MODE with the autopilot's numbers for NAME.

Exit status: 0 every vehicle accepted (and shows the mode or armed state asked for), 1 one
refused, did not answer or was not seen, 2 a bad URL or argument (nothing is sent).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from rich.console import Console
from rich.table import Table

from gcs_alliance.cli.common import add_discovery_arguments, discover
from gcs_alliance.errors import EXIT_FAILED, EXIT_OK, CommandError, UsageError
from gcs_alliance.fleet.modes import (
    ARDUCOPTER_MODES,
    ARDUPLANE_MODES,
    MAV_TYPE_FIXED_WING,
    NEEDS_PILOT,
    PX4_MODES,
    ModeRole,
)
from gcs_alliance.fleet.state import Vehicle
from gcs_alliance.link import Network, NetworkConfig, parse_url
from gcs_alliance.link.signing import KEY_ENV, load_key

#: Positions for ``hold`` (its target is where the vehicle is), asked for on discovery.
FLEET_TELEMETRY_HZ = (("LOCAL_POSITION_NED", 4.0), ("GLOBAL_POSITION_INT", 4.0))
#: ``hold`` waits this long (wall s) for a vehicle's first position before it holds it in
#: GUIDED alone (ArduPilot brakes and holds where it is, docs/mavlink.md).
POSITION_WAIT_S = 2.0
#: Every mode name some autopilot has: a NAME none has is a bad argument (exit 2).
KNOWN_MODES = frozenset(
    {*ARDUCOPTER_MODES.values(), *ARDUPLANE_MODES.values(), *PX4_MODES.values()}
)
ACCEPTED = "MAV_RESULT_ACCEPTED"

ACTIONS: dict[str, str] = {
    "hold": "hold every vehicle where it is (ArduPilot GUIDED + position target, PX4 AUTO.LOITER)",
    "land": "land every vehicle where it is (MAV_CMD_NAV_LAND; a fixed wing, which lands only "
    "through a landing mission: ArduPlane RTL, PX4 LAND)",
    "rtl": "return every vehicle to launch (the autopilot's RTL mode)",
    "arm": "arm every vehicle (MAV_CMD_COMPONENT_ARM_DISARM)",
    "disarm": "disarm every vehicle (refused in flight unless --force)",
    "mode": "switch every vehicle to mode NAME (MAV_CMD_DO_SET_MODE)",
}

EPILOG = """\
The vehicles are every one whose heartbeat comes on the URLs (the first within --wait
seconds, then the others until 1.5 s pass without a new one), or the --sysid ones. Each
vehicle's row shows its answer: MAV_RESULT_ACCEPTED, the MAV_RESULT of a refusal with the
vehicle's reason (its STATUSTEXT), "no answer" (no COMMAND_ACK after 3 tries of 0.5 s), or
"not seen". Use it when no 'gcs-alliance run' is active (for instance after Ctrl-C, which
leaves the vehicles braking in the air); a run's own controls are on its web map.

examples:
  gcs-alliance fleet rtl udpout:127.0.0.1:14540 udpout:127.0.0.1:14541
  gcs-alliance fleet land udpin:0.0.0.0:14550 --sysid 3
  gcs-alliance fleet mode AUTO /dev/ttyUSB0,57600   # the mission it holds (fallback route)

exit status: 0 every vehicle accepted, 1 one refused, did not answer or was not seen,
2 a bad URL or argument (nothing sent)."""


@dataclass(frozen=True)
class Outcome:
    """One vehicle's answer: ``result`` is a MAV_RESULT name, "no answer", "not seen" or what
    went wrong after the ack (``MODE_NOT_REACHED``, ``NOT_DISARMED``, ...)."""

    sysid: int
    vehicle: str
    autopilot: str
    command: str
    result: str
    reason: str = ""
    mode: str = "-"
    armed: str = "-"

    @property
    def ok(self) -> bool:
        return self.result == ACCEPTED


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Send one command to every vehicle on some links, or to the --sysid ones: hold,\n"
        "land, rtl, arm, disarm or mode NAME, and print each vehicle's answer."
    )
    parser.epilog = EPILOG
    sub = parser.add_subparsers(dest="fleet_command", metavar="ACTION", required=True)
    for name, help_text in ACTIONS.items():
        p = sub.add_parser(
            name,
            help=help_text,
            description=help_text[:1].upper() + help_text[1:] + ".",
            epilog=EPILOG,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if name == "mode":
            p.add_argument("mode_name", metavar="NAME", help="mode name (GUIDED, AUTO, HOLD...)")
        _add_common(p)
        if name in ("arm", "disarm"):
            p.add_argument(
                "--force",
                action="store_true",
                help="force it (MAVLink's 21196): arms past pre-arm checks; disarms in flight, "
                "which stops the motors in the air",
            )


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "urls", nargs="+", metavar="URL", help="connection URL(s) (see gcs-alliance --help)"
    )
    p.add_argument(
        "--sysid",
        type=int,
        action="append",
        metavar="N",
        help="only this vehicle (repeatable; default: every vehicle seen)",
    )
    add_discovery_arguments(p)
    p.add_argument(
        "--signing-key-file",
        type=Path,
        metavar="FILE",
        help=f"MAVLink 2 signing key (else ${KEY_ENV} if set): sign, refuse unsigned frames",
    )
    p.set_defaults(force=False)


def _check(args: argparse.Namespace) -> None:
    if not (math.isfinite(args.wait) and args.wait > 0):
        raise UsageError(f"--wait must be a positive number of seconds, got {args.wait}")
    for s in args.sysid or ():
        if not 1 <= s <= 255:
            raise UsageError(f"--sysid {s}: a MAVLink system id is 1..255")
    if not (1 <= args.gcs_sysid <= 255 and 0 <= args.gcs_compid <= 255):
        raise UsageError("--gcs-sysid must be 1..255 and --gcs-compid 0..255")
    if args.fleet_command == "mode":
        name = args.mode_name.strip().upper()
        if name not in KNOWN_MODES:
            raise UsageError(
                f"mode {args.mode_name!r}: no autopilot has it; ArduCopter: "
                f"{', '.join(sorted(set(ARDUCOPTER_MODES.values())))}; PX4: "
                f"{', '.join(sorted(set(PX4_MODES.values())))}"
            )
        args.mode_name = name
        if name in NEEDS_PILOT:
            print(
                f"gcs-alliance: note: {name} reads the pilot's sticks: an ArduCopter without RC "
                "does not hover in it (in LOITER, ALT_HOLD, POSHOLD it descends and lands); "
                "for a hover use 'fleet hold'",
                file=sys.stderr,
            )


def _action(
    args: argparse.Namespace, net: Network
) -> tuple[str, Callable[[Vehicle], Awaitable[str]]]:
    """The command's name (for the table) and what to do to one vehicle (returns the name of
    what it sent; raises CommandError)."""
    cmds = net.commands
    what: str = args.fleet_command

    if what in ("hold", "rtl"):
        role: ModeRole = "hold" if what == "hold" else "rtl"

        async def enter(v: Vehicle) -> str:
            if role == "hold":
                await _position(net, v)
            return f"MAV_CMD_DO_SET_MODE {await cmds.enter_role(v.key, role)}"

        return what, enter
    if what == "land":

        async def land(v: Vehicle) -> str:
            if v.mav_type == MAV_TYPE_FIXED_WING:  # no NAV_LAND: a plane lands by a mission
                mode = await cmds.enter_role(v.key, "land")
                return f"MAV_CMD_DO_SET_MODE {mode} (fixed wing: lands only by a mission)"
            await cmds.land(v.key)
            return "MAV_CMD_NAV_LAND"

        return what, land
    if what in ("arm", "disarm"):

        async def arm(v: Vehicle) -> str:
            await cmds.arm(v.key, arm=what == "arm", force=args.force)
            return f"MAV_CMD_COMPONENT_ARM_DISARM {what}{' (force)' if args.force else ''}"

        return what, arm
    mode = args.mode_name

    async def set_mode(v: Vehicle) -> str:
        await cmds.set_mode(v.key, mode)
        return f"MAV_CMD_DO_SET_MODE {mode}"

    return f"mode {mode}", set_mode


async def _position(net: Network, v: Vehicle) -> None:
    """Wait (bounded) for the vehicle's first position, the target of its hold."""
    types = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
    if any(v.message(t) is not None for t in types):
        return
    # none: ArduPilot's GUIDED alone brakes and holds; PX4's HOLD needs no target
    with contextlib.suppress(TimeoutError):
        await net.expect(types, ref=v.key, timeout=POSITION_WAIT_S)


async def command_fleet(args: argparse.Namespace, net: Network) -> list[Outcome]:
    """Discover the vehicles on ``net`` (its links open) and command them all at once; one
    :class:`Outcome` per vehicle, the missing ``--sysid`` ones included."""
    title, act = _action(args, net)
    vehicles, missing = await discover(net, args.sysid, args.wait)

    async def one(v: Vehicle) -> Outcome:
        def row(command: str, result: str, reason: str = "") -> Outcome:
            where = f"{v.link}:{v.sysid}"
            return Outcome(v.sysid, where, v.autopilot_name, command, result, reason,
                           mode=v.mode, armed=_armed(v))  # fmt: skip

        try:
            sent = await act(v)
        except CommandError as exc:
            result = "no answer" if exc.result == "TIMEOUT" else exc.result
            reason = exc.reason or exc.detail
            if result == "no answer" and net.config.signing_key is None and _signs(v):
                reason += "; the vehicle signs its frames: give --signing-key-file"
            return row(exc.command, result, reason)
        except ValueError as exc:  # no mode for the role on this autopilot
            return row(title, "NOT_SENT", str(exc))
        return row(sent, ACCEPTED)

    outcomes = list(await asyncio.gather(*(one(v) for v in vehicles)))
    for s in missing:
        outcomes.append(
            Outcome(s, f"?:{s}", "-", title, "not seen", f"no heartbeat within {args.wait:g} s")
        )
    return sorted(outcomes, key=lambda o: o.sysid)


def _signs(v: Vehicle) -> bool:
    """Whether the vehicle's last heartbeat was a signed MAVLink 2 frame (a vehicle that signs
    refuses unsigned commands)."""
    buf = getattr(v.message("HEARTBEAT"), "_msgbuf", b"")
    return len(buf) > 2 and buf[0] == 0xFD and bool(buf[2] & 0x01)


def _armed(v: Vehicle) -> str:
    return "ARMED" if v.armed else "disarmed"


def outcome_table(title: str, outcomes: list[Outcome]) -> Table:
    ok = sum(o.ok for o in outcomes)
    table = Table(title=f"fleet {title}: {ok} of {len(outcomes)} vehicle(s) accepted")
    for col in ("vehicle", "autopilot", "command", "result", "reason", "mode", "armed"):
        table.add_column(col)
    for o in outcomes:
        table.add_row(o.vehicle, o.autopilot, o.command, o.result, o.reason or "-", o.mode, o.armed)
    return table


async def run_fleet(args: argparse.Namespace, out: TextIO) -> int:
    """The command's body (async, so tests run it in their own event loop)."""
    _check(args)
    urls = [parse_url(u) for u in dict.fromkeys(args.urls)]  # all checked before any opens
    cfg = NetworkConfig(
        gcs_sysid=args.gcs_sysid,
        gcs_compid=args.gcs_compid,
        telemetry_hz=FLEET_TELEMETRY_HZ if args.fleet_command == "hold" else (),
        request_telemetry=args.fleet_command == "hold",
        signing_key=load_key(args.signing_key_file),
    )
    async with Network(cfg) as net:
        for url in urls:
            await net.add_link(url)
        outcomes = await command_fleet(args, net)
    title = args.fleet_command if args.fleet_command != "mode" else f"mode {args.mode_name}"
    Console(file=out, width=160 if not out.isatty() else None).print(outcome_table(title, outcomes))
    failed = [o for o in outcomes if not o.ok]
    if failed:
        print(
            f"gcs-alliance: {len(failed)} of {len(outcomes)} vehicle(s) did not accept: "
            + ", ".join(f"{o.sysid} ({o.result})" for o in failed),
            file=sys.stderr,
        )
        return EXIT_FAILED
    return EXIT_OK


def main(args: argparse.Namespace) -> int:
    return asyncio.run(run_fleet(args, sys.stdout))

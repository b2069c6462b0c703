"""The ``gcs-alliance`` command line.

Each subcommand lives in the module of its layer, which exposes ``configure(parser)`` to add
its arguments and ``main(args) -> int`` to run it; this module only dispatches, and turns
every :class:`~gcs_alliance.errors.GcsAllianceError` into a one-line message and its exit code
(0 ok, 1 run failed, 2 bad input, 130 interrupted, 143 terminated by SIGTERM), never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from collections.abc import Sequence

from gcs_alliance import __version__
from gcs_alliance.argv import attach_negative_values
from gcs_alliance.errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    GcsAllianceError,
    Terminated,
)

# name -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "mission": ("gcs_alliance.cli.mission", "validate, upload, download or clear mission files"),
    "simulate": ("gcs_alliance.cli.simulate", "fly a mission in-process on the point-mass model"),
    "plot": ("gcs_alliance.cli.plot", "redraw the figures of a run directory"),
    "replay": ("gcs_alliance.cli.replay", "the web map on a recorded run, with a time slider"),
    "study": ("gcs_alliance.cli.study", "run a robustness study (trials over a grid) on Ray"),
    "run": ("gcs_alliance.cli.run", "fly a mission on a fleet over MAVLink"),
    "demo": ("gcs_alliance.cli.demo", "fly the paper's mission on a mock swarm"),
    "status": (
        "gcs_alliance.cli.status",
        "live table (--ui: and web map) of the vehicles at some URLs",
    ),
    "fleet": ("gcs_alliance.cli.fleet", "hold, land, rtl, arm, disarm or mode NAME every vehicle"),
    "signing": ("gcs_alliance.cli.signing", "provision a MAVLink 2 signing key (SETUP_SIGNING)"),
    "sitl": ("sitl_mock.cli", "run a MAVLink point-mass swarm (mock SITL)"),
}

EPILOG = """\
exit status: 0 success, 1 the run failed, 2 bad input (mission file, URL, argument),
130 interrupted (Ctrl-C), 143 terminated (SIGTERM: run and demo hold every vehicle first, as
on Ctrl-C). Run 'gcs-alliance COMMAND --help' for a command's options.
Connection URLs: udpin:HOST:PORT, udpout:HOST:PORT, udp:, tcp:HOST:PORT, tcpin:HOST:PORT,
/dev/ttyUSB0[,BAUD] (pymavlink) or udpin://HOST:PORT, udpout://, udp://, tcp://, tcpout://,
serial:///dev/ttyUSB0:BAUD (MAVSDK)."""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gcs-alliance",
        description="Ground station for multi-UAV alliance formation flight over MAVLink "
        "(ACPPA partitioning, ICCM leader election, improved APF control).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"gcs-alliance {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(
            name,
            help=help_text,
            description=help_text[:1].upper() + help_text[1:] + ".",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if only is None or name == only:
            module = importlib.import_module(module_name)
            module.configure(p)
            p.set_defaults(_module=module)
    return parser


def take_back_sigint() -> bool:
    """Make SIGINT interrupt us even if we were started with it ignored; True if it was.

    A command started in the background by a non-interactive shell (``cmd &`` in a script,
    ``nohup``, some CI runners and test harnesses) inherits SIGINT ignored (POSIX). Python then
    installs no KeyboardInterrupt handler, ``asyncio.run`` none of its own either (it only
    replaces the default one), and Ctrl-C or ``kill -INT`` does nothing: ``run`` flew its
    mission to the end and exited 0. An interrupt is how an operator stops a flight (every
    vehicle brakes), so a ground station must never ignore it (docs/ground-station.md
    "Ctrl-C"). Only from the main thread (``signal`` allows no other)."""
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        return False
    signal.signal(signal.SIGINT, signal.default_int_handler)
    return True


def main(argv: Sequence[str] | None = None) -> int:
    take_back_sigint()
    args_list = attach_negative_values(sys.argv[1:] if argv is None else argv)
    # Import only the module of the command asked for, so that one command's imports never
    # slow down or break another; '--help' on the top level needs none of them.
    first = next((a for a in args_list if not a.startswith("-")), None)
    only = first if first in COMMANDS else "__none__"
    try:
        parser = build_parser(only)  # in the try: Ctrl-C during the imports is "interrupted"
        args = parser.parse_args(args_list)
        code: int = args._module.main(args)
        return code
    except GcsAllianceError as exc:
        print(f"gcs-alliance: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except BaseExceptionGroup as group:
        # Errors of concurrent tasks (a TaskGroup): user-facing ones are still one line each.
        ours, rest = group.split(GcsAllianceError)
        if ours is None or rest is not None:
            raise
        errors = _leaves(ours)
        for e in errors:
            print(f"gcs-alliance: error: {e}", file=sys.stderr)
        return errors[0].exit_code
    except KeyboardInterrupt:
        print("gcs-alliance: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print("gcs-alliance: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    except BrokenPipeError:
        return EXIT_BAD_INPUT


def _leaves(group: BaseExceptionGroup[GcsAllianceError]) -> list[GcsAllianceError]:
    out: list[GcsAllianceError] = []
    for e in group.exceptions:
        out += _leaves(e) if isinstance(e, BaseExceptionGroup) else [e]
    return out


if __name__ == "__main__":
    raise SystemExit(main())

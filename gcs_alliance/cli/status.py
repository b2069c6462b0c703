"""``gcs-alliance status URL ...``: a live table of the vehicles at some connection URLs.

Columns: the vehicle (``link:sysid``, or ``network/sysid`` on a link given as ``--network
NAME=URL``: the same sysid on two networks is two rows), autopilot, mode, armed, position
(north, east, altitude in the mission frame: GLOBAL_POSITION_INT about ``--origin`` if
given, else LOCAL_POSITION_NED), ground speed, battery, and link quality (health, frames per
second, loss from sequence gaps, age of the last heartbeat). ``--once`` prints one table
after ``--wait`` seconds and exits;
``--duration S`` refreshes live for S seconds; otherwise until Ctrl-C. After the table (and
when the live table ends, Ctrl-C included) one line per link counts every frame it received:
known, unknown ids, malformed, and the known ones dropped (rejected, impostor, unrouted).

``--ui`` also serves the web map of these vehicles (docs/ui.md "status --ui"; off by default,
``--ui-host``, ``--ui-port``, ``--ui-tiles`` as for ``run``): each vehicle at its position
about ``--origin``, else about the first position fix heard, its heading, mode, armed state,
battery, link health and trail, their life-cycle events, and per vehicle hold, land and RTL
(``orchestrator/watch.py``). It runs until Ctrl-C (or ``--duration``), which ends it cleanly
with the exit status below; without ``--ui``, Ctrl-C is "interrupted" (130) as before.

Exit status: 0 when at least one vehicle was seen, 1 when none was, 2 for a bad URL or
argument (one line on stderr).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TextIO

from rich.console import Console
from rich.live import Live
from rich.table import Table

from gcs_alliance.cli.common import parse_origin
from gcs_alliance.cli.seat import add_ui_arguments, ui_options
from gcs_alliance.errors import EXIT_FAILED, EXIT_OK, UsageError
from gcs_alliance.fleet.state import Vehicle
from gcs_alliance.link import Network, NetworkConfig, parse_url
from gcs_alliance.link.signing import KEY_ENV, load_key
from gcs_alliance.orchestrator.networks import parse_network_args
from gcs_alliance.orchestrator.watch import FleetWatch
from gcs_alliance.ui.seat import fleet_source, serving

STATUS_TELEMETRY_HZ = (
    ("LOCAL_POSITION_NED", 4.0),
    ("GLOBAL_POSITION_INT", 4.0),
    ("SYS_STATUS", 1.0),
    ("BATTERY_STATUS", 1.0),
)


EPILOG = """\
With --ui the map's URL is printed at start on stderr (with its token, shown only then, for
any --ui-host beyond loopback); the map and the table run until Ctrl-C (or --duration S),
which ends them cleanly with the exit status below. --ui and --once exclude each other.

examples:
  gcs-alliance status udpout:127.0.0.1:14540 udpout:127.0.0.1:14541 --ui
  gcs-alliance status udpin:0.0.0.0:14550 --ui --origin=-35.363261,149.165230 --ui-port 0

exit status: 0 a vehicle was seen, 1 none was, 2 bad URL or argument"""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Show a live table of the vehicles reachable at the given connection URLs: sysid, "
        "autopilot, mode, armed, position, speed, battery and link quality; with --ui, a live "
        "web map of them too, with per-vehicle hold, land and RTL."
    )
    parser.epilog = EPILOG
    parser.add_argument(
        "urls", nargs="*", metavar="URL", help="connection URL (see gcs-alliance --help)"
    )
    parser.add_argument(
        "--network",
        action="append",
        default=[],
        metavar="NAME=URL",
        help="a link of the MAVLink network NAME (repeatable): its vehicles are shown as "
        "NAME/sysid (a mission file's networks; gcs-alliance sitl --networks prints them)",
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--once", action="store_true", help="print one table after --wait s and exit")
    mode.add_argument(
        "--duration", type=float, metavar="S", help="refresh live for S seconds, then exit"
    )
    parser.add_argument(
        "--wait",
        type=float,
        default=3.0,
        metavar="S",
        help="seconds to listen before --once prints (default 3)",
    )
    parser.add_argument(
        "--refresh", type=float, default=2.0, metavar="HZ", help="table refresh rate (default 2 Hz)"
    )
    parser.add_argument(
        "--origin",
        metavar="LAT,LON[,ALT]",
        help="mission origin: positions from GLOBAL_POSITION_INT about it",
    )
    parser.add_argument(
        "--gcs-sysid", type=int, default=255, help="our MAVLink system id (default 255)"
    )
    parser.add_argument(
        "--gcs-compid", type=int, default=190, help="our MAVLink component id (default 190)"
    )
    parser.add_argument(
        "--no-request", action="store_true", help="do not ask the vehicles for telemetry rates"
    )
    parser.add_argument(
        "--signing-key-file",
        type=Path,
        metavar="FILE",
        help=f"MAVLink 2 signing key (else ${KEY_ENV} if set): sign, refuse unsigned frames",
    )
    add_ui_arguments(
        parser,
        default=False,
        what="a live web map of these vehicles (positions about --origin, else about the "
        "first position fix), their events and per-vehicle hold/land/rtl, until Ctrl-C",
    )


def _check(args: argparse.Namespace) -> None:
    if args.ui and args.once:
        raise UsageError(
            "--once prints one table and exits; --ui serves the map until Ctrl-C (or "
            "--duration S): give one of them"
        )
    for name in ("wait", "refresh", "duration"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UsageError(f"--{name} must be a positive number of seconds/hertz, got {value}")
    if not (1 <= args.gcs_sysid <= 255 and 0 <= args.gcs_compid <= 255):
        raise UsageError("--gcs-sysid must be 1..255 and --gcs-compid 0..255")


def _fmt(value: float | None, spec: str, unit: str = "") -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:{spec}}{unit}"


def vehicle_row(
    net: Network, v: Vehicle, now: float, names: dict[int, str] | None = None
) -> list[str]:
    """The table row of one vehicle (strings); ``names``: link id -> its network's name."""
    state = v.state_ned()
    if state is None:
        position, speed = "-", "-"
    else:
        n, e, d, vn, ve, _vd = state
        position = f"{n:8.1f} {e:8.1f} {round(-d, 1) + 0.0:6.1f}"  # + 0.0: no "-0.0"
        speed = f"{math.hypot(vn, ve):5.1f} m/s"
    volts, remaining = v.battery
    battery = " ".join(
        x for x in (_fmt(volts, ".1f", " V"), _fmt(remaining, ".0f", "%")) if x != "-"
    )
    age = now - v.rx.get("HEARTBEAT", -math.inf)
    elapsed = max(now - v.discovered_at, 1e-9)
    g = v.guard
    health = v.health(now).value
    pos_rx = v.rx.get(net.fleet.config.position_message, -math.inf)
    if g.last_bad_rx > pos_rx or (g.last_bad_rx == g.last_bad_rx and health != "ok"):
        health = "bad data"  # its latest position frames were dropped by the sanity check
    quality = (
        f"{health} · {v.rx_count / elapsed:4.0f}/s · loss {100 * v.loss:4.1f}% "
        f"· hb {_fmt(age, '.1f', ' s')}"
    )
    impostor = sum(n for (k, _), n in net.impostors.items() if k == v.key)
    counts = (
        ("bad", g.bad_data),
        ("clock", g.clock_outliers),
        ("reboots", g.reboots),
        ("impostor", impostor),
    )
    dropped = [f"{label} {n}" for label, n in counts if n]
    if dropped:
        quality += " · " + ", ".join(dropped)
    name = (names or {}).get(v.link)
    return [
        f"{name}/{v.sysid}" if name is not None else f"{v.link}:{v.sysid}",
        v.autopilot_name,
        v.mode,
        "ARMED" if v.armed else "disarmed",
        position,
        speed,
        battery or "-",
        quality,
    ]


def status_table(net: Network, names: dict[int, str] | None = None) -> Table:
    frame = "N E alt (m, about origin)" if net.config.origin is not None else "N E alt (m, local)"
    on = f", {len(set(names.values()))} network(s)" if names else ""
    table = Table(
        title=f"{len(net.fleet)} vehicle(s) on {len(net.links)} link(s){on}", expand=False
    )
    for col in (
        "network/sysid" if names else "link:sysid",
        "autopilot",
        "mode",
        "armed",
        frame,
        "speed",
        "battery",
        "link quality",
    ):
        table.add_column(col)
    now = net.now()
    for v in sorted(net.fleet, key=lambda v: v.key):
        table.add_row(*vehicle_row(net, v, now, names))
    if net.config.signing_key is not None:
        t = net.counters["total"]
        table.caption = (
            f"signing on: refused {t['rx_unsigned']} unsigned, {t['rx_bad_signature']} badly "
            f"signed, {t['rx_replayed']} replayed frame(s)"
        )
    return table


def link_lines(net: Network) -> list[str]:
    """One line per link: every frame it received, by what became of it (a frame is counted
    once: a known message, an unknown id, or malformed; rejected, impostor and unrouted frames
    are known messages dropped afterwards; docs/link-layer.md "Bounds")."""
    out = []
    for link in net.links:
        c = link.counters
        out.append(
            f"link {link.id} {link.url.original}: rx {c.rx_frames + c.rx_malformed} frames: "
            f"{c.rx_frames - c.rx_unknown} known, {c.rx_unknown} unknown ids, "
            f"{c.rx_malformed} malformed; dropped {c.rx_rejected} rejected, "
            f"{c.rx_impostor} impostor, {c.rx_unrouted} unrouted"
        )
    return out


def _print_links(console: Console, net: Network) -> None:
    for line in link_lines(net):
        console.print(line, soft_wrap=True, highlight=False, markup=False)


async def run_status(
    args: argparse.Namespace,
    out: TextIO,
    *,
    announce: Callable[[str], None] | None = None,
    stop: asyncio.Event | None = None,
) -> int:
    """The command's body (async, so tests run it in their own event loop). With ``--ui``
    the map is served until ``stop`` is set (Ctrl-C sets it), or ``--duration`` ends;
    ``announce`` gets the map's URL line (default: stderr)."""
    _check(args)
    urls = [parse_url(u) for u in args.urls]  # every URL checked before any is opened
    networks = parse_network_args(args.network)
    if not urls and not networks:
        raise UsageError("give at least one URL or --network NAME=URL")
    options = ui_options(args)
    cfg = NetworkConfig(
        gcs_sysid=args.gcs_sysid,
        gcs_compid=args.gcs_compid,
        origin=parse_origin(args.origin),
        telemetry_hz=STATUS_TELEMETRY_HZ,
        request_telemetry=not args.no_request,
        signing_key=load_key(args.signing_key_file),
    )
    console = Console(file=out, width=140 if not out.isatty() else None)
    stop = stop or asyncio.Event()
    with _sigint_sets(stop) if options is not None else contextlib.nullcontext():
        async with Network(cfg) as net:
            names: dict[int, str] = {}
            watch = None
            if options is not None:
                watch = FleetWatch(net, names, cfg.origin)
                watch.attach()
            for url in urls:
                await net.add_link(url)
            for name, net_urls in networks.items():
                for u in net_urls:
                    names[(await net.add_link(u)).id] = name
            if args.once:
                await asyncio.sleep(args.wait)
                console.print(status_table(net, names))
                _print_links(console, net)
            elif watch is None or options is None:
                await _live(args, console, net, names, stop)
            else:
                source = fleet_source(watch, options)
                taken_ok = args.ui_port is None  # the default port taken: any other
                async with serving(source, options, announce, any_port_if_taken=taken_ok):
                    await _live(args, console, net, names, stop)
            seen = len(net.fleet)
    if not seen:
        where = ", ".join([*args.urls, *(u for us in networks.values() for u in us)])
        print(f"gcs-alliance: no vehicle seen on {where}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


async def _live(
    args: argparse.Namespace,
    console: Console,
    net: Network,
    names: dict[int, str],
    stop: asyncio.Event,
) -> None:
    """The live table until ``--duration`` ends or ``stop`` is set (else until Ctrl-C)."""
    period = 1.0 / args.refresh
    loop = asyncio.get_running_loop()
    end = math.inf if args.duration is None else loop.time() + args.duration
    try:
        with Live(status_table(net, names), console=console, auto_refresh=False) as live:
            while loop.time() < end and not stop.is_set():
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(min(period, max(end - loop.time(), 0.0))):
                        await stop.wait()
                live.update(status_table(net, names), refresh=True)
    finally:  # also on Ctrl-C: what every link received, to the last frame
        _print_links(console, net)


@contextlib.contextmanager
def _sigint_sets(stop: asyncio.Event) -> Iterator[None]:
    """Ctrl-C (SIGINT) ends ``status --ui`` cleanly: the first one sets ``stop`` (the map and
    the links close, exit 0); one more while it closes interrupts as usual (exit 130). Only
    where the event loop takes signal handlers (the main thread, not Windows)."""
    loop = asyncio.get_running_loop()
    before = signal.getsignal(signal.SIGINT)

    def restore() -> None:
        if loop.remove_signal_handler(signal.SIGINT):
            signal.signal(signal.SIGINT, before if before is not None else signal.SIG_DFL)

    def first() -> None:
        stop.set()
        restore()

    with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
        loop.add_signal_handler(signal.SIGINT, first)
    try:
        yield
    finally:
        restore()


def main(args: argparse.Namespace) -> int:
    return asyncio.run(run_status(args, sys.stdout))

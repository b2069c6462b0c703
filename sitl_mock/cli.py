"""``gcs-alliance sitl`` / ``python -m sitl_mock``: run a mock swarm until Ctrl-C.

Prints each vehicle's sysid and URLs (pymavlink and MAVSDK syntax), then a live line of
counters (rewritten in place on a terminal, one line every few seconds otherwise). Ctrl-C (or
SIGTERM) is the normal way to stop it: the swarm closes its ports and the command exits 0.
Bad arguments exit 2 with a one-line message.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from gcs_alliance.errors import EXIT_OK, UsageError
from sitl_mock.config import LEAN_STREAM_RATES, SwarmConfig, VehicleInit
from sitl_mock.faults import parse_fault_spec
from sitl_mock.signing import load_key_file
from sitl_mock.swarm import Swarm

TTY_PERIOD_S = 0.5
LOG_PERIOD_S = 5.0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--count", "-n", type=int, default=3, help="vehicles (default 3)")
    parser.add_argument(
        "--base-port",
        type=int,
        default=14540,
        help="UDP port of vehicle 1; vehicle i listens on base+i-1 (0 = free ports; default 14540)",
    )
    parser.add_argument("--speedup", type=float, default=1.0, help="sim clock / wall clock")
    parser.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    parser.add_argument("--mission", metavar="FILE", help="take vehicles, origin, kinds from it")
    parser.add_argument("--origin", metavar="LAT,LON,ALT", help="mission-frame origin (WGS84)")
    parser.add_argument("--kind", choices=("multirotor", "fixed_wing"), default="multirotor")
    parser.add_argument(
        "--fixed-wing",
        choices=("copter", "plane"),
        default="copter",
        help="how fixed-wing vehicles speak: 'plane' as ArduPlane 4.7 or PX4 fixed-wing "
        "(HEARTBEAT type 1, their modes, guided targets, no velocity setpoints on ArduPlane); "
        "'copter' (default) with the multirotor personality and fixed-wing dynamics "
        "(docs/sitl-mock.md)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sim-rate", type=float, default=50.0, help="physics rate, sim Hz")
    parser.add_argument("--shared-port", action="store_true", help="one UDP port for all")
    parser.add_argument(
        "--networks",
        type=int,
        default=1,
        metavar="K",
        help="K MAVLink networks of count/K vehicles, each a shared UDP port (base+k) with "
        "sysids 1.. of its own (e.g. --networks 4 --count 1000: 250 per port); prints one URL "
        "per network, named net1..netK (with --mission: the file's networks)",
    )
    parser.add_argument("--tcp", action="store_true", help="also serve each vehicle over TCP")
    parser.add_argument(
        "--lean-streams",
        action="store_true",
        help="send only HEARTBEAT, SYS_STATUS, GPS_RAW_INT and LOCAL_POSITION_NED unasked, as "
        "an autopilot's stream parameters would be set for a big fleet (others on request)",
    )
    parser.add_argument(
        "--serial",
        type=int,
        metavar="BAUD",
        help="also serve each vehicle (with --shared-port: all of them) on a pseudo-terminal "
        "at BAUD of vehicle time, like a telemetry radio (sitl_mock/serial_bridge.py)",
    )
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="[SYSID:]NAME=VALUE,...",
        help="inject faults, e.g. 'loss=0.1,latency_s=0.05' or '2:die_at=60' (repeatable)",
    )
    parser.add_argument(
        "--signing-key-file",
        metavar="FILE",
        help="MAVLink 2 signing key (32 raw bytes or 64 hex digits): sign every frame, refuse "
        "unsigned ones (docs/signing.md)",
    )
    parser.add_argument("--duration", type=float, help="stop after this many sim seconds")
    parser.add_argument("--quiet", "-q", action="store_true", help="no live counters line")
    real = parser.add_argument_group(
        "real ArduPilot SITL (your own build; docs/real-sitl.md)",
        "With --ardupilot, start one ArduPilot SITL process per fleet member of --mission "
        "instead of the mock: arducopter or arduplane by each vehicle's kind, instance -I N "
        "(URL tcp:127.0.0.1:5760+10N), home at its start_m, its sysid, --speedup.",
    )
    real.add_argument(
        "--ardupilot",
        metavar="PATH",
        type=Path,
        help="your arducopter/arduplane binary, or your ArduPilot checkout (build/sitl/bin)",
    )
    real.add_argument(
        "--run-dir",
        metavar="DIR",
        type=Path,
        help="with --ardupilot: each instance's working directory and log (default runs/sitl-...)",
    )
    real.add_argument(
        "--instance-base", type=int, default=0, help="with --ardupilot: -I of the first vehicle"
    )


def parse_origin(text: str) -> tuple[float, float, float]:
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        raise UsageError(f"--origin must be LAT,LON[,ALT], got {text!r}") from None
    if len(parts) == 2:
        parts.append(0.0)
    if len(parts) != 3 or not all(math.isfinite(p) for p in parts):
        raise UsageError(f"--origin must be LAT,LON[,ALT], got {text!r}")
    return parts[0], parts[1], parts[2]


def config_from_args(args: argparse.Namespace) -> SwarmConfig:
    common: dict[str, Any] = {
        "base_port": args.base_port,
        "speedup": args.speedup,
        "autopilot": args.autopilot,
        "seed": args.seed,
        "sim_rate_hz": args.sim_rate,
        "shared_port": args.shared_port,
        "networks": args.networks,
        "stream_rates": LEAN_STREAM_RATES if args.lean_streams else {},
        "tcp": args.tcp,
        "fixed_wing": args.fixed_wing,
    }
    if args.origin:
        common["origin"] = parse_origin(args.origin)
    if args.signing_key_file:
        try:
            common["signing_key"] = load_key_file(args.signing_key_file)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if args.mission:
        from gcs_alliance.mission import load_mission

        mission = load_mission(args.mission)
        if args.networks != 1 and args.networks != max(1, len(mission.networks)):
            raise UsageError(
                f"--networks {args.networks} but {args.mission} declares "
                f"{len(mission.networks)} network(s); with --mission leave --networks out"
            )
        del common["networks"]
        common["shared_port"] = args.shared_port or bool(mission.networks)
        return SwarmConfig.from_mission(mission, **common)
    if args.kind != "multirotor":
        base = SwarmConfig(count=args.count, **common)
        common["vehicles"] = [
            VehicleInit(v.sysid, v.start_ned, args.kind, v.heading_deg)
            for v in base.vehicle_inits()
        ]
    return SwarmConfig(count=args.count, **common)


def print_urls(swarm: Swarm, out: TextIO) -> None:
    kind = {v.key: v.init.kind + (" as plane" if v.p.plane else "") for v in swarm.vehicles}
    print(
        f"sitl_mock: {swarm.n} vehicle(s), {swarm.cfg.autopilot}, speedup {swarm.cfg.speedup:g}, "
        f"origin {swarm.cfg.origin}",
        file=out,
    )
    if swarm.n > 255 and not swarm.cfg.shared:
        print(
            f"  {swarm.n} vehicles > 255 sysids: vehicle i (1..{swarm.n}) has sysid "
            "1 + (i - 1) % 255 on a port of its own, so each port is its own MAVLink network "
            "and the sysids repeat across ports",
            file=out,
        )
    if swarm.networks > 1:
        for net in swarm.network_urls():
            print(
                f"  network {net['name']}: {net['vehicles']} vehicles, sysids {net['sysids']}: "
                f"pymavlink {net['pymavlink']}  mavsdk {net['mavsdk']}",
                file=out,
            )
        words = " ".join(f"--network {n['name']}={n['pymavlink']}" for n in swarm.network_urls())
        print(f"  run: gcs-alliance run --mission FILE {words}", file=out)
        out.flush()
        return
    for key in swarm.keys:
        urls = swarm.urls(key)
        v = swarm.vehicle(key)
        extra = f"  tcp {urls['pymavlink_tcp']}" if "pymavlink_tcp" in urls else ""
        print(
            f"  sysid {v.sysid:3d} ({kind[key]}): pymavlink {urls['pymavlink']}  "
            f"mavsdk {urls['mavsdk']}{extra}",
            file=out,
        )
    out.flush()


async def serve_serial(
    swarm: Swarm, baud: int, stack: contextlib.AsyncExitStack, out: TextIO
) -> None:
    """A pty bridged to each vehicle's UDP port (one for all with ``--shared-port``) at
    ``baud`` of the swarm's clock; prints the serial URLs."""
    from sitl_mock.serial_bridge import SerialBridge

    if baud <= 0:
        raise UsageError(f"--serial must be a baud rate > 0, got {baud}")
    scale = swarm.cfg.speedup if math.isfinite(swarm.cfg.speedup) else 1000.0
    by_port: dict[int, list[int]] = {}
    for key in swarm.keys:
        by_port.setdefault(swarm.ports[key], []).append(swarm.vehicle(key).sysid)
    for port, sysids in by_port.items():
        bridge = SerialBridge(
            swarm.cfg.host, port, baud=baud, time_scale=scale, clock=lambda: swarm.sim_time
        )
        await stack.enter_async_context(bridge)
        who = (
            f"sysid {sysids[0]:3d}" if len(sysids) == 1 else f"sysids {', '.join(map(str, sysids))}"
        )
        print(
            f"  {who}: serial {bridge.url}  mavsdk serial://{bridge.device}:{baud}",
            file=out,
        )
    out.flush()


def counters_line(swarm: Swarm, wall_elapsed: float) -> str:
    total: dict[str, int] = {}
    for v in swarm.vehicles:
        for k in ("rx_frames", "tx_frames", "rx_bad_crc", "rx_garbage_bytes", "dropped_by_fault"):
            total[k] = total.get(k, 0) + v.counters[k]
    ratio = swarm.sim_time / wall_elapsed if wall_elapsed > 0 else 0.0
    linked = int(swarm.connected.sum())
    armed = int(swarm.true_state().armed.sum())
    return (
        f"t={swarm.sim_time:8.1f}s x{ratio:5.1f}  linked {linked}/{swarm.n} armed {armed}  "
        f"rx {total['rx_frames']} tx {total['tx_frames']} bad_crc {total['rx_bad_crc']} "
        f"garbage {total['rx_garbage_bytes']}B dropped {total['dropped_by_fault']}"
    )


async def serve(cfg: SwarmConfig, args: argparse.Namespace, out: TextIO) -> int:
    swarm = Swarm(cfg)
    for spec in args.fault:
        target, changes = parse_fault_spec(spec)
        swarm.faults(target).set(**changes)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    tty = out.isatty()
    period = TTY_PERIOD_S if tty else LOG_PERIOD_S
    async with swarm, contextlib.AsyncExitStack() as bridges:
        print_urls(swarm, out)
        if args.serial is not None:
            await serve_serial(swarm, args.serial, bridges, out)
        t0 = time.monotonic()
        try:
            while not stop.is_set():
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(period):
                        await stop.wait()
                if not args.quiet:
                    line = counters_line(swarm, time.monotonic() - t0)
                    out.write(f"\r{line}\x1b[K" if tty else line + "\n")
                    out.flush()
                if args.duration is not None and swarm.sim_time >= args.duration:
                    break
        finally:
            if tty and not args.quiet:
                out.write("\n")
    print("sitl_mock: stopped", file=out)
    return EXIT_OK


async def serve_ardupilot(args: argparse.Namespace, out: TextIO) -> int:
    """``--ardupilot PATH``: the user's own ArduPilot SITL, one process per fleet member."""
    from gcs_alliance.mission import load_mission
    from sitl_mock.ardupilot import plan_instances, run_instances

    if not args.mission:
        raise UsageError("--ardupilot needs --mission FILE (the fleet to start)")
    run_dir = args.run_dir or Path("runs") / time.strftime("sitl-%Y%m%dT%H%M%SZ", time.gmtime())
    instances = plan_instances(
        load_mission(args.mission),
        args.ardupilot,
        speedup=args.speedup,
        run_dir=run_dir,
        instance_base=args.instance_base,
    )
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    return await run_instances(instances, out, stop)


def main(args: argparse.Namespace) -> int:
    if args.ardupilot is not None:
        return asyncio.run(serve_ardupilot(args, sys.stdout))
    cfg = config_from_args(args)
    return asyncio.run(serve(cfg, args, sys.stdout))

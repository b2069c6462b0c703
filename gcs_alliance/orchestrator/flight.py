"""Fly a mission over MAVLink: discover the fleet, preflight, run the control loop in vehicle
time driving the core's phase machine and control law (:func:`control_tick`, the very code
``simulate`` runs), stream setpoints, record, and leave every vehicle holding.

Time is vehicle time (docs/algorithm.md section 2): a tick happens when the fleet's telemetry
clock (``time_boot_ms`` of the position messages, each vehicle's own, counted from the mission
start) has advanced by one control period, so the loop runs unchanged against a simulator
running 5 or 20 times faster than real time. Each vehicle's last sample is extrapolated to the
tick time with its velocity. A vehicle whose telemetry is older than ``vehicle_lost_after_s``
of vehicle time, or whose link the network declares lost, is lost for the phase machine.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable

from gcs_alliance.core import kernels
from gcs_alliance.errors import FleetError
from gcs_alliance.fleet.modes import MAV_TYPE_FIXED_WING
from gcs_alliance.fleet.state import GeoOrigin, VehicleKey
from gcs_alliance.link.bandwidth import LinkPlan
from gcs_alliance.link.network import Network, NetworkConfig
from gcs_alliance.link.urls import parse_url
from gcs_alliance.mission.model import Mission
from gcs_alliance.missionproto.protocol import prepare_failsafe
from gcs_alliance.orchestrator.control_loop import ControlLoop, LoopSpec
from gcs_alliance.orchestrator.options import (
    SETPOINT,
    FlightOptions,
    FlightResult,
    FlightStats,
    OnEvent,
    OnTick,
    Say,
    expected_on_link,
    quiet,
    serial_link_plan,
    telemetry_rates,
)
from gcs_alliance.orchestrator.preflight import preflight
from gcs_alliance.record.run import RunWriter, mission_meta, read_run
from gcs_alliance.record.summary import summarize, write_summary

#: Called with the control loop when it starts and with None when it has ended (the operator's
#: seat attaches there: orchestrator/operator.py).
OnLoop = Callable[[ControlLoop | None], None]


def network_config(mission: Mission, options: FlightOptions) -> NetworkConfig:
    o = mission.origin
    return NetworkConfig(
        telemetry_hz=telemetry_rates(mission, options),
        gcs_sysid=options.gcs_sysid,
        gcs_compid=options.gcs_compid,
        stale_after_s=options.stale_after_s,
        lost_after_s=options.lost_after_s,
        tlog_path=options.out_dir / "flight.tlog",
        origin=GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m),
        position_source=options.position_source,
        geodesy=options.geodesy,
        signing_key=options.signing_key,
        heartbeat_hz=options.heartbeat_hz,
    )


async def fly_mission(
    mission: Mission,
    options: FlightOptions,
    *,
    say: Say = quiet,
    on_event: OnEvent | None = None,
    on_tick: OnTick | None = None,
    network: Network | None = None,
    on_loop: OnLoop | None = None,
) -> FlightResult:
    """Fly ``mission`` on the vehicles at ``options.urls``; returns when it is done or failed.

    Raises :class:`FleetError` if a vehicle is missing, :class:`PreflightError` if one refuses
    a preflight step (nothing flown), and on any exception or cancellation (Ctrl-C) commands
    every vehicle to hold/brake before it propagates. ``network``: an already running network
    (tests); by default one is made from ``options``.
    """
    options.out_dir.mkdir(parents=True, exist_ok=True)
    if network is not None:
        return await _fly(network, mission, options, say, on_event, on_tick, on_loop)
    async with Network(network_config(mission, options)) as net:
        return await _fly(net, mission, options, say, on_event, on_tick, on_loop)


async def _fly(
    net: Network,
    mission: Mission,
    options: FlightOptions,
    say: Say,
    on_event: OnEvent | None,
    on_tick: OnTick | None,
    on_loop: OnLoop | None = None,
) -> FlightResult:
    if not options.urls and not net.links:
        raise FleetError("no connection URL: give URLs on the command line or fleet[].url")
    # The compiled control law loads (a fresh checkout: compiles) now, not in the first tick.
    kernels.warm_up()
    plans: dict[int, LinkPlan] = {}
    for url in options.urls:
        parsed = parse_url(url)
        plan = None
        if parsed.kind == "serial" and parsed.baud:  # a slow link: rates that fit (issue 10)
            plan = serial_link_plan(
                mission, options, parsed.baud, expected_on_link(mission, url, options.urls)
            )
        link = await net.add_link(parsed)
        if plan is not None:
            link.telemetry_hz, plans[link.id] = plan.telemetry, plan
            say(f"link {parsed}: {plan.describe()}")
    say(f"waiting for vehicles {', '.join(map(str, mission.sysids))}")
    vehicles = await net.wait_vehicles(mission.sysids, options.discover_timeout_s)
    keys = [v.key for v in vehicles]
    for v in vehicles:
        say(f"vehicle {v.sysid}: {v.autopilot_name}, mode {v.mode}, link {net.links[v.link].url}")
    for link_id, plan in plans.items():
        link = net.links[link_id]
        seen = len(link.vehicles)
        if seen and seen != plan.vehicles:  # fewer than feared (or more): the rates for them
            plan = serial_link_plan(mission, options, plan.baud, seen)
            link.telemetry_hz, plans[link_id] = plan.telemetry, plan
            say(f"link {link.url}, {seen} vehicle(s) on it: {plan.describe()}")
            await asyncio.gather(
                *(net.commands.request_telemetry(v.key) for v in link.vehicles.values())
            )
    if options.upload_fallback:
        # Issue 5: every vehicle can finish safely on its own if the ground link dies.
        say("uploading fallback routes" + (" and failsafe parameters" if mission.failsafe else ""))
        reports = await prepare_failsafe(
            net,
            mission.sysids,
            mission,
            geodesy=options.geodesy,
            earth_radius_m=net.config.earth_radius_m,
        )
        items = sum(sum(r.items.values()) for r in reports.values())
        say(f"fallback routes on {len(reports)} vehicle(s), {items} items in all")
    stats = FlightStats(wall_start=time.perf_counter())
    writer = RunWriter(options.out_dir, mission_meta(mission, "gcs"))
    completed = False
    try:
        fs = mission.failsafe
        await preflight(
            net,
            keys,
            mission.flight.altitude_m,
            say=say,
            climb_timeout_s=options.climb_timeout_s,
            gcs_loss=(fs.on_gcs_loss, fs.timeout_s) if fs is not None else ("rtl", 5.0),
        )
        spec = LoopSpec.from_mission(mission)
        caps = [plans[k.link].setpoint_hz if k.link in plans else math.inf for k in keys]
        loop = ControlLoop(
            net, spec, keys, writer, stats, options, on_event, on_tick, setpoint_hz=caps
        )
        if on_loop is not None:
            on_loop(loop)
        try:
            last = await loop.run()
        finally:
            if on_loop is not None:
                on_loop(None)
        if loop.stopped is not None:  # the operator commanded the vehicles already
            say(f"mission stopped by the operator: {loop.stopped}")
            return _finish(net, options, stats, writer, completed=False)
        completed = last.decision.phase.value == "done"
        action = options.end_action or mission.flight.on_done
        say(
            f"mission {'complete' if completed else 'ended: ' + last.decision.phase.value}; "
            f"vehicles: {action if completed else 'hold'}"
        )
        await _end(net, keys, action if completed else "hold")
    except BaseException:
        # Ctrl-C, a refused step, a lost fleet, a bug: never leave vehicles on a stale setpoint.
        with contextlib.suppress(Exception):  # the error in flight is the one to report
            async with asyncio.timeout(10.0):
                await asyncio.shield(net.commands.set_role_mode(keys, "brake"))
        raise
    finally:
        stats.wall_end = time.perf_counter()
        writer.close()
    return _finish(net, options, stats, writer, completed)


def _finish(
    net: Network, options: FlightOptions, stats: FlightStats, writer: RunWriter, completed: bool
) -> FlightResult:
    """Close the record and write its summary with the ground station's own figures."""
    stats.wall_end = stats.wall_end or time.perf_counter()
    writer.close()
    run = read_run(options.out_dir)
    summary = summarize(run, wall_time_s=stats.wall_end - stats.wall_start)
    counters = net.counters
    summary["gcs"] = {
        **stats.as_dict(),
        "setpoints_sent": int(counters["total"]["tx_by_type"].get(SETPOINT, 0)),
        "rx_frames": int(counters["total"]["rx_frames"]),
        "rx_malformed": int(counters["total"]["rx_malformed"]),
        "tx_frames": int(counters["total"]["tx_frames"]),
        "tx_dropped": int(counters["total"]["tx_dropped"]),
        "signing": options.signing_key is not None,
        "rx_unsigned": int(counters["total"]["rx_unsigned"]),
        "rx_bad_signature": int(counters["total"]["rx_bad_signature"]),
        "rx_replayed": int(counters["total"]["rx_replayed"]),
        "commands": counters["commands"],
        # what the guards dropped (docs/link-layer.md "Identity", "Sanity", "Bounds")
        "dropped": {
            k: int(counters["total"][k])
            for k in (
                "rx_unknown",
                "rx_impostor",
                "rx_rejected",
                "rx_unrouted",
                "rx_peers_evicted",
                "rx_peers_expired",
                "tx_refused",
                "tx_errors",
            )
        },
        "vehicles_guard": counters["guard"],
        "impostors": counters["impostors"],
    }
    write_summary(run, summary)
    return FlightResult(summary, options.out_dir, completed)


async def _end(net: Network, keys: list[VehicleKey], action: str) -> None:
    if action == "land":
        # a fixed wing takes no NAV_LAND command: its "land" role is RTL (fleet/modes.py)
        planes = [k for k in keys if net.fleet.get(k).mav_type == MAV_TYPE_FIXED_WING]
        others = [k for k in keys if k not in planes]
        await asyncio.gather(*(net.commands.land(k) for k in others), return_exceptions=True)
        if planes:
            await net.commands.set_role_mode(planes, "land")
    else:
        await net.commands.set_role_mode(keys, "rtl" if action == "rtl" else "hold")

"""Fly a mission over MAVLink: discover the fleet, preflight, run the control loop in vehicle
time driving the core's phase machine and control law (:func:`control_tick`, the very code
``simulate`` runs), stream setpoints, record, and leave every vehicle holding, with a PX4 fixed
wing's FW_AIRSPD_TRIM as the run found it (``airspeed_trim.py``), however the run ends.

Time is vehicle time (docs/algorithm.md section 2): a tick happens when the fleet's telemetry
clock (``time_boot_ms`` of the position messages, each vehicle's own, counted from the mission
start) has advanced by one control period, so the loop runs unchanged against a simulator
running 5 or 20 times faster than real time. Each vehicle's last sample is extrapolated to the
tick time with its velocity. A vehicle whose telemetry is older than ``vehicle_lost_after_s``
of vehicle time, or whose link the network declares lost, is lost for the phase machine.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import math
import time
from collections.abc import Callable, Sequence

from gcs_alliance.core import kernels
from gcs_alliance.errors import TERMINATED, FleetError
from gcs_alliance.fleet.lifecycle import Life
from gcs_alliance.fleet.modes import MAV_TYPE_FIXED_WING, role_mode
from gcs_alliance.fleet.state import GeoOrigin, VehicleKey, VehicleRef
from gcs_alliance.link.bandwidth import LinkPlan
from gcs_alliance.link.forward import Forwarder
from gcs_alliance.link.link import Link
from gcs_alliance.link.network import Network, NetworkConfig
from gcs_alliance.link.urls import LinkUrl, parse_url
from gcs_alliance.mission.model import Mission
from gcs_alliance.missionproto.transaction import Policy
from gcs_alliance.orchestrator.airspeed_trim import TrimRestore, read_trims, restore_trims
from gcs_alliance.orchestrator.control_loop import ControlLoop, LoopSpec
from gcs_alliance.orchestrator.failsafe import (
    PACE_WAIT_S,
    after_run_note,
    describe_failsafe,
    pace_heartbeats,
    set_gcs_loss_params,
    with_default_failsafe,
)
from gcs_alliance.orchestrator.networks import open_networks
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
from gcs_alliance.orchestrator.preflight_outage import prepare_failsafe_riding_out
from gcs_alliance.orchestrator.reclaim import describe_reclaim
from gcs_alliance.record.run import RunWriter, mission_meta, read_run
from gcs_alliance.record.summary import summarize, write_summary

#: the per-link counters of summary.json's ``gcs.links``
_LINK_KEYS = ("rx_frames", "rx_malformed", "rx_unknown", "rx_rejected", "rx_impostor",
              "rx_unrouted")  # fmt: skip

#: Up to this many vehicles, one line each as they are seen; a bigger fleet gets a summary.
MAX_LINES = 20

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
        command_timeout_s=options.command_timeout_s,
        command_attempts=options.command_attempts,
    )


async def _ensure_telemetry(
    net: Network, keys: list[VehicleKey], say: Say, rounds: int = 3
) -> None:
    """Ask every vehicle for the loop's telemetry rates again until each accepted them (the
    request made at discovery may go unanswered on a lossy link); a vehicle that never
    answers is said, not fatal (it keeps its default rates)."""
    if not net.config.request_telemetry or not net.config.telemetry_hz:
        return
    pending = list(keys)
    for _ in range(rounds):
        results = await asyncio.gather(*(net.commands.request_telemetry(k) for k in pending))
        pending = [
            k for k, r in zip(pending, results, strict=True) if set(r.values()) != {"ACCEPTED"}
        ]
        if not pending:
            return
    say(f"telemetry rates not accepted by vehicle(s) {', '.join(str(k.sysid) for k in pending)}")


def param_policy(options: FlightOptions) -> Policy:
    """The mission-protocol and PARAM_SET policy: ``param_policy``, else the commands' own."""
    if options.param_policy is not None:
        return options.param_policy
    return Policy(timeout_s=options.command_timeout_s, retries=options.command_attempts - 1)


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
    if not options.urls and not mission.networks and not net.links:
        raise FleetError("no connection URL: give URLs on the command line or fleet[].url")
    # The compiled control law loads (a fresh checkout: compiles) now, not in the first tick.
    kernels.warm_up()
    plans: dict[int, LinkPlan] = {}

    def on_link(link: Link, parsed: LinkUrl, vehicles: int) -> None:
        if parsed.kind == "serial" and parsed.baud:  # a slow link: rates that fit (issue 10)
            plan = serial_link_plan(mission, options, parsed.baud, vehicles)
            link.telemetry_hz, plans[link.id] = plan.telemetry, plan
            say(f"link {parsed}: {plan.describe()}")

    refs: list[VehicleRef]
    if mission.networks:
        refs = await open_networks(net, mission, dict(options.networks), on_link)
    else:
        for url in options.urls:
            parsed = parse_url(url)
            on_link(
                await net.add_link(parsed), parsed, expected_on_link(mission, url, options.urls)
            )
        refs = list(mission.sysids)
    if options.forward:
        forwarder = Forwarder(net)
        for url in options.forward:
            fwd = await forwarder.add(url)
            here = fwd.local_address
            say(
                f"forwarding every vehicle's frames to {url} and its frames back"
                + (f" (from {here[0]}:{here[1]})" if here is not None else "")
            )
    labels = mission.labels()
    where = f" on {len(mission.networks)} networks" if mission.multi_network else ""
    say(f"waiting for {_some(labels)}{where}")
    vehicles = await net.wait_vehicles(refs, options.discover_timeout_s, labels)
    keys = [v.key for v in vehicles]
    if len(vehicles) <= MAX_LINES:
        for label, v in zip(labels, vehicles, strict=True):
            say(f"vehicle {label}: {v.autopilot_name}, mode {v.mode}, link {net.links[v.link].url}")
    else:
        kinds = collections.Counter(f"{v.autopilot_name} in {v.mode}" for v in vehicles)
        say(f"{len(vehicles)} vehicles seen: " + ", ".join(f"{n} {k}" for k, n in kinds.items()))
    for link_id, plan in plans.items():
        link = net.links[link_id]
        seen = len(link.vehicles)
        if seen and seen != plan.vehicles:  # fewer than feared (or more): the rates for them
            plan = serial_link_plan(mission, options, plan.baud, seen)
            link.telemetry_hz, plans[link_id] = plan.telemetry, plan
            say(f"link {link.url}, {seen} vehicle(s) on it: {plan.describe()}")
    # Our heartbeat at >= 1 Hz of the vehicles' clock, before any failsafe is armed.
    measured = asyncio.Event()
    net.spawn(pace_heartbeats(net, keys, measured))
    await _ensure_telemetry(net, keys, say)  # with the serial plans just made, if any
    planes = any(net.fleet.get(k).mav_type == MAV_TYPE_FIXED_WING for k in keys)
    if options.default_failsafe or mission.failsafe is not None or planes:
        # no GCS-loss failsafe armed before our heartbeat keeps pace with the vehicles' clocks
        # (a fixed wing's is always set, in preflight: it has no guided timeout)
        try:
            async with asyncio.timeout(PACE_WAIT_S):
                await measured.wait()
        except TimeoutError:
            say(f"the vehicles' clock rates are unknown after {PACE_WAIT_S:g} s: heartbeat "
                f"at {net.heartbeat_hz:g} Hz")  # fmt: skip
    own = mission.failsafe is not None
    mission = with_default_failsafe(mission, enabled=options.default_failsafe)
    if options.upload_fallback:
        # Issue 5: every vehicle can finish safely on its own if the ground link dies.
        say("uploading fallback routes" + (" and failsafe parameters" if mission.failsafe else ""))
        reports = await prepare_failsafe_riding_out(
            net,
            mission,
            keys,
            options.outage_policy(),
            policy=param_policy(options),
            geodesy=options.geodesy,
            earth_radius_m=net.config.earth_radius_m,
        )
        items = sum(sum(r.items.values()) for r in reports.values())
        say(f"fallback routes on {len(reports)} vehicle(s), {items} items in all")
    elif mission.failsafe is not None:
        await set_gcs_loss_params(net, keys, mission, param_policy(options))
    say(describe_failsafe(mission, default=not own))
    stats = FlightStats(wall_start=time.perf_counter())
    writer = RunWriter(options.out_dir, mission_meta(mission, "gcs"))
    completed = False
    loop: ControlLoop | None = None
    # PX4 fixed wings' FW_AIRSPD_TRIM, read before the loop writes it, put back at the end
    trims: dict[VehicleKey, float] = {}
    restored: TrimRestore | None = None

    async def put_back() -> TrimRestore:
        nonlocal restored
        if restored is None:
            restored = await asyncio.shield(restore_trims(net, trims))
            for line in restored.lines():
                say(line)
        return restored

    try:
        fs = mission.failsafe
        trims.update(await read_trims(net, keys, param_policy(options), say))
        await preflight(
            net,
            keys,
            mission.flight.altitude_m,
            say=say,
            climb_timeout_s=options.climb_timeout_s,
            gcs_loss=(fs.on_gcs_loss, fs.timeout_s) if fs is not None else ("rtl", 5.0),
            policy=param_policy(options),
            outage=options.outage_policy(),
        )
        spec = LoopSpec.from_mission(mission)
        caps = [plans[k.link].setpoint_hz if k.link in plans else math.inf for k in keys]
        say(describe_reclaim(mission.reclaim))
        loop = ControlLoop(
            net, spec, keys, writer, stats, options, on_event, on_tick, setpoint_hz=caps,
            reclaim=mission.reclaim,
        )  # fmt: skip
        if on_loop is not None:
            on_loop(loop)
        try:
            last = await loop.run()
        finally:
            if on_loop is not None:
                on_loop(None)
        if loop.stopped is not None:  # the operator commanded the vehicles already
            say(f"mission stopped by the operator: {loop.stopped}")
            trim = await put_back()
            return _finish(net, options, stats, writer, completed=False, trim=trim)
        completed = last.decision.phase.value == "done"
        action = options.end_action or mission.flight.on_done
        say(
            f"mission {'complete' if completed else 'ended: ' + last.decision.phase.value}; "
            f"vehicles: {action if completed else 'hold'}"
        )
        await _end(net, _ours(keys, loop), action if completed else "hold")
        if note := after_run_note(mission, action if completed else "hold"):
            say(note)
        await put_back()
    except BaseException as exc:
        # Ctrl-C, a refused step, a lost fleet, a bug: never leave vehicles on a stale setpoint.
        commanded: dict[VehicleKey, str] = {}
        ours = _ours(keys, loop)
        with contextlib.suppress(Exception):  # the error in flight is the one to report
            async with asyncio.timeout(10.0):
                commanded = await asyncio.shield(net.commands.set_role_mode(ours, "brake"))
        with contextlib.suppress(Exception):  # bounded; its failures are in the report
            await put_back()
        lines = stop_report(net, keys, commanded, options.urls, ours, labels)
        # each vehicle by its id in the mission (two networks may share a sysid)
        told = {
            str(vid): commanded[k]
            for k, vid in zip(keys, mission.ids, strict=True)
            if k in commanded
        }
        for line in lines[:-2]:
            say(line)
        # The record survives (issue 11, item 8): the reason, what each vehicle was told.
        reason = _abort_reason(exc)
        try:
            _finish(
                net, options, stats, writer, False, failure=reason, commanded=told,
                trim=restored,
            )  # fmt: skip
        except Exception:  # nothing recorded yet (a preflight refusal): the reason alone
            with contextlib.suppress(Exception):
                aborted = {"reason": reason, "commanded": told}
                alone = {"mission_completed": False, "failure": reason, "aborted": aborted}
                if restored is not None and restored.original:
                    alone["airspeed_trim"] = restored.as_dict()
                (options.out_dir / "summary.json").write_text(json.dumps(alone, indent=2) + "\n")
        say(f"run {reason}; run directory: {options.out_dir} (summary.json has the reason)")
        say(f"next: gcs-alliance plot {options.out_dir}  (figures), gcs-alliance status URL")
        for line in lines[-2:] if options.stop_hint else ():
            say(line)  # last: what brings the vehicles back once we have exited
        raise
    finally:
        stats.wall_end = time.perf_counter()
        writer.close()
    return _finish(net, options, stats, writer, completed, trim=restored)


def _ours(keys: list[VehicleKey], loop: ControlLoop | None) -> list[VehicleKey]:
    """The vehicles the end (or the brake) commands: not those that left the formation
    (fleet/lifecycle.py): whoever took them (a pilot, another GCS, the autopilot) keeps them."""
    lives = None if loop is None else loop.lives
    if lives is None:
        return keys
    return [k for k, s in zip(keys, lives.states, strict=True) if s is not Life.LEFT]


def _abort_reason(exc: BaseException) -> str:
    """summary.json's ``failure``: "terminated" for a SIGTERM (the task cancelled with that
    message: cli/signals.py), "interrupted" for Ctrl-C (or any other cancellation)."""
    if isinstance(exc, asyncio.CancelledError) and exc.args[:1] == (TERMINATED,):
        return TERMINATED
    if isinstance(exc, KeyboardInterrupt | asyncio.CancelledError):
        return "interrupted"
    return f"failed: {type(exc).__name__}: {exc}"


def _finish(
    net: Network,
    options: FlightOptions,
    stats: FlightStats,
    writer: RunWriter,
    completed: bool,
    *,
    failure: str | None = None,
    commanded: dict[str, str] | None = None,
    trim: TrimRestore | None = None,
) -> FlightResult:
    """Close the record and write its summary with the ground station's own figures;
    ``failure``: why the run stopped early, ``commanded``: what each vehicle (by its id in the
    mission) was told then, ``trim``: the PX4 fixed wings' FW_AIRSPD_TRIM put back
    (summary.json's ``airspeed_trim``)."""
    stats.wall_end = stats.wall_end or time.perf_counter()
    writer.close()
    run = read_run(options.out_dir)
    summary = summarize(run, wall_time_s=stats.wall_end - stats.wall_start)
    if failure is not None:
        summary["mission_completed"] = False
        summary["failure"] = failure
        summary["aborted"] = {
            "reason": failure,
            "commanded": dict(commanded or {}),
        }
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
        # per link, every frame received by what became of it (status prints the same)
        "links": {
            link.url.original: {k: int(counters["links"][link.id][k]) for k in _LINK_KEYS}
            for link in net.links
        },
    }
    if trim is not None and trim.original:
        summary["airspeed_trim"] = trim.as_dict()
    write_summary(run, summary)
    return FlightResult(summary, options.out_dir, completed)


def stop_report(
    net: Network,
    keys: list[VehicleKey],
    results: dict[VehicleKey, str],
    urls: tuple[str, ...],
    ours: list[VehicleKey] | None = None,
    labels: Sequence[str] | None = None,
) -> list[str]:
    """What the stop (Ctrl-C, a fatal error) commanded each vehicle, a line each (``labels``:
    each key's name for people, ``net2/4``; default its sysid), then two lines of hint: the
    command that brings them back once the ground station has exited (``gcs-alliance
    fleet``). A vehicle not in ``ours`` had left the formation (the life cycle) and was not
    commanded."""
    lines = []
    names = list(labels) if labels else [str(k.sysid) for k in keys]
    for k, name in zip(keys, names, strict=True):
        v = net.fleet.get(k)
        if ours is not None and k not in ours:
            lines.append(f"stopped: vehicle {name}: not commanded (it left), now {v.mode}")
            continue
        try:
            mode = role_mode(v.autopilot, "brake", v.mav_type)
        except ValueError:
            mode = "brake"
        outcome = results.get(k, "no answer before the ground station stopped")
        if outcome == "OK":
            outcome = f"now {v.mode}, {'armed' if v.armed else 'disarmed'}"
        lines.append(f"stopped: vehicle {name}: commanded {mode}, {outcome}")
    where = " ".join(urls) or " ".join(str(link.url) for link in net.links)
    lines.append(f"the vehicles stay where they stopped; next: gcs-alliance fleet rtl {where}")
    lines.append("(or fleet land | hold | mode NAME with the same URLs, --sysid N for one vehicle)")
    return lines


def _some(labels: tuple[str, ...]) -> str:
    """``vehicles 1, 2, 3`` or, for a big fleet, ``1000 vehicles (net1/1 .. net4/250)``."""
    if len(labels) <= MAX_LINES:
        return "vehicles " + ", ".join(labels)
    return f"{len(labels)} vehicles ({labels[0]} .. {labels[-1]})"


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

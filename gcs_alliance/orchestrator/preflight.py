"""Preflight: every vehicle of the mission into its guided mode, armed and at the alliance
altitude, step by step for the whole fleet, so that nothing is flown half-prepared.

ArduPilot: GUIDED, arm, NAV_TAKEOFF. PX4: arm, NAV_TAKEOFF (AUTO.TAKEOFF); OFFBOARD is entered
by the control loop once setpoints stream (PX4 wants them before the switch). A fixed wing
(HEARTBEAT type 1) first gets its GCS-loss failsafe (it has no guided timeout); ArduPlane
refuses NAV_TAKEOFF as a command, so it gets TKOFF_ALT, GUIDED, arm, TAKEOFF mode (13), and
GUIDED again once it has climbed out (docs/mavlink.md "Fixed-wing guidance"). A step that one
vehicle refuses stops the preflight before the next step for every vehicle: if arming fails,
the vehicles already armed are disarmed and none takes off. A command whose ack is lost
counts as done when the telemetry shows its effect (the mode in the heartbeat, the armed bit,
the climb), since its retry is refused by a vehicle already doing it. A link gone quiet
meanwhile is waited out up to the outage bound, then fails its vehicles with a message naming
the link (``preflight_outage.py``).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Sequence

from gcs_alliance.errors import CommandError, FleetError, GcsAllianceError, MissionProtocolError
from gcs_alliance.fleet.modes import MAV_TYPE_FIXED_WING
from gcs_alliance.fleet.outage import OutagePolicy
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.missionproto.protocol import ParamSetting, fixed_wing_failsafe, set_param
from gcs_alliance.missionproto.transaction import Policy
from gcs_alliance.orchestrator.preflight_outage import ride_out, wait_riding_out, wait_until

MAV_AUTOPILOT_PX4 = 12

Say = Callable[[str], None]


class PreflightError(GcsAllianceError):
    """A vehicle refused a preflight step; nothing was flown."""


VERIFY_WAIT_S = 2.0  # wall time to see a step's effect in telemetry after a lost ack
#: Vehicles with a step's command in flight at once (issue 13): 1000 vehicles would put 1000
#: COMMAND_LONGs and their retries on the links in one instant, and the acks would queue
#: behind the telemetry of the whole fleet; 64 at a time keeps each answer prompt.
MAX_IN_FLIGHT = 64
#: A step over more vehicles than this says its progress (every tenth of the fleet).
PROGRESS_ABOVE = 20
#: Up to this many vehicles, the messages name each one.
NAMED_UP_TO = 20
#: Height above the origin (m) from which a vehicle is airborne: below it `prepare_again`
#: takes it off; above it, one the loop does not fly still counts for the separation guard.
AIRBORNE_M = 1.0


async def _each(
    net: Network,
    keys: Sequence[VehicleKey],
    step: Callable[[VehicleKey], Awaitable[object]],
    done: Callable[[VehicleKey], bool] | None = None,
    say: Say | None = None,
    what: str = "",
    outage: OutagePolicy | None = None,
    doing: str = "",
) -> list[tuple[VehicleKey, BaseException]]:
    """Run ``step`` on every vehicle, :data:`MAX_IN_FLIGHT` at a time; the failures, except
    those whose effect ``done(key)`` shows in the telemetry anyway (the command went through,
    its ack was lost, and the retry was refused because the vehicle was already doing it).
    Over :data:`PROGRESS_ABOVE` vehicles, ``say`` gets ``what: k/n`` as they finish. With
    ``outage``, failures on a link gone quiet are waited out and sent again once
    (``preflight_outage.ride_out``; ``doing`` names the step in its error)."""
    gate = asyncio.Semaphore(MAX_IN_FLIGHT)
    n = len(keys)
    every = max(1, n // 10) if say is not None and n > PROGRESS_ABOVE else 0
    finished = 0

    async def one(k: VehicleKey) -> object:
        nonlocal finished
        async with gate:
            try:
                return await step(k)
            finally:
                finished += 1
                if every and say is not None and (finished % every == 0 or finished == n):
                    say(f"{what}: {finished}/{n}")

    results = await asyncio.gather(*(one(k) for k in keys), return_exceptions=True)
    failures: list[tuple[VehicleKey, BaseException]] = []
    for k, r in zip(keys, results, strict=True):
        if isinstance(r, BaseException):
            if not isinstance(
                r, CommandError | FleetError | MissionProtocolError | TimeoutError | ValueError
            ):
                raise r
            failures.append((k, r))
    if failures and outage is not None:

        async def again(ks: list[VehicleKey]) -> list[tuple[VehicleKey, BaseException]]:
            return await _each(net, ks, step, done)

        failures = await ride_out(net, keys, failures, again, outage, doing or what)
    if done is None or not failures:
        return failures
    errors = dict(failures)
    still = await wait_until(net, list(errors), done, VERIFY_WAIT_S)
    return [(k, errors[k]) for k in still]


def _describe(failures: list[tuple[VehicleKey, BaseException]]) -> str:
    """Each failure's words once (a link's outage is one error shared by its vehicles)."""
    lines = (str(e) or f"vehicle {k.sysid}: {type(e).__name__}" for k, e in failures)
    return "; ".join(dict.fromkeys(lines))


async def preflight(
    net: Network,
    keys: Sequence[VehicleKey],
    altitude_m: float,
    *,
    say: Say,
    climb_timeout_s: float = 120.0,
    gcs_loss: tuple[str, float] = ("rtl", 5.0),
    policy: Policy | None = None,
    outage: OutagePolicy | None = None,
) -> None:
    """Guided mode, arm, take off to ``altitude_m`` above the origin; wait until every vehicle
    is within 10 % of it. Raises :class:`PreflightError` naming the vehicle and the MAV_RESULT.
    ``climb_timeout_s`` is wall time. ``gcs_loss``: the fixed wings' failsafe (action, timeout
    s; :func:`~gcs_alliance.missionproto.protocol.fixed_wing_failsafe`), set per ``policy``.
    ``outage``: a link gone quiet is waited out up to its bound (``preflight_outage.py``)."""
    await _wait_ready(net, keys, climb_timeout_s, say, outage)
    planes = [k for k in keys if is_fixed_wing(net, k)]
    if planes:
        await _prepare_planes(net, planes, altitude_m, gcs_loss, say, policy)
    ardupilot = [k for k in keys if net.fleet.get(k).autopilot != MAV_AUTOPILOT_PX4]
    if ardupilot:
        say(f"guided mode: {_sysids(ardupilot)} -> GUIDED")
        await _guided(net, ardupilot, "no vehicle was armed", say, outage)
    say(f"arming {len(keys)} vehicle(s)")
    failures = await _each(
        net, keys, net.commands.arm, lambda k: bool(net.fleet.get(k).armed), say, "armed",
        outage, "arming",
    )  # fmt: skip
    if failures:
        refused = {k for k, _ in failures}
        armed = [k for k in keys if k not in refused]
        await _each(net, armed, lambda k: net.commands.arm(k, arm=False))
        raise PreflightError(f"{_describe(failures)}; the others were disarmed, none took off")
    say(f"taking off to {altitude_m:g} m")
    ap_planes = [k for k in planes if k in ardupilot]
    failures = await _each(
        net,
        keys,
        lambda k: (
            net.commands.set_mode(k, "TAKEOFF")
            if k in ap_planes
            else net.commands.takeoff(k, altitude_m)
        ),
        lambda k: _climbing(net, k),
        say,
        "take-off commanded",
        outage,
        "take-off",
    )
    if failures:
        raise PreflightError(f"{_describe(failures)}; the fleet is holding")
    await _wait_altitude(net, keys, altitude_m, climb_timeout_s, say, outage)
    if ap_planes:  # climbed out: from TAKEOFF (which loiters at TKOFF_ALT) to GUIDED
        say(f"climbed out: {_sysids(ap_planes)} -> GUIDED")
        await _guided(net, ap_planes, "it keeps loitering in TAKEOFF", say, outage)


async def _guided(
    net: Network,
    keys: Sequence[VehicleKey],
    otherwise: str,
    say: Say | None = None,
    outage: OutagePolicy | None = None,
) -> None:
    """Every one of ``keys`` to GUIDED (ArduPilot); PreflightError ``...; otherwise``."""
    failures = await _each(
        net,
        keys,
        lambda k: net.commands.set_mode(k, "GUIDED"),
        lambda k: net.fleet.get(k).mode == "GUIDED",
        say,
        "GUIDED",
        outage,
        "the switch to GUIDED",
    )
    if failures:
        raise PreflightError(f"{_describe(failures)}; {otherwise}")


def is_fixed_wing(net: Network, key: VehicleKey) -> bool:
    """The vehicle says it is a fixed wing (HEARTBEAT type 1): it is flown as one."""
    return net.fleet.get(key).mav_type == MAV_TYPE_FIXED_WING


async def _prepare_planes(
    net: Network,
    planes: Sequence[VehicleKey],
    altitude_m: float,
    gcs_loss: tuple[str, float],
    say: Say,
    policy: Policy | None = None,
) -> None:
    """Before anything is armed: every fixed wing's GCS-loss failsafe, and ArduPlane's take-off
    altitude (TKOFF_ALT, above home: the TAKEOFF mode climbs to it)."""
    action, timeout_s = gcs_loss
    say(f"fixed wing {_sysids(planes)}: GCS-loss failsafe {action} after {timeout_s:g} s")

    async def prepare(k: VehicleKey) -> None:
        autopilot = net.fleet.get(k).autopilot
        settings = list(fixed_wing_failsafe(autopilot, action, timeout_s))
        if autopilot != MAV_AUTOPILOT_PX4:
            settings.append(ParamSetting("TKOFF_ALT", altitude_m))
        for setting in settings:
            await set_param(net, k, setting, policy)

    failures = await _each(net, planes, prepare, None, say, "fixed-wing failsafe set")
    if failures:
        raise PreflightError(f"{_describe(failures)}; no vehicle was armed")


def _climbing(net: Network, key: VehicleKey) -> bool:
    a = net.fleet.snapshot([key], net.now())
    return bool(-a.down[0] > 1.0 or -a.down_rate[0] > 0.5)


PREARM_CHECK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK
GPS_3D_FIX = 3


def is_ready(net: Network, key: VehicleKey) -> bool:
    """The vehicle says it can fly: SYS_STATUS pre-arm checks pass (when it reports them) and
    GPS_RAW_INT shows a 3D fix (when it sends one), as a ground station checks before arming
    (ArduCopter refuses GUIDED and arming until its EKF has a position)."""
    v = net.fleet.get(key)
    status = v.message("SYS_STATUS")
    if status is None:
        return False
    present = status.onboard_control_sensors_present & PREARM_CHECK
    if present and not status.onboard_control_sensors_health & PREARM_CHECK:
        return False
    gps = v.message("GPS_RAW_INT")
    return gps is None or gps.fix_type >= GPS_3D_FIX


def _sysids(keys: Sequence[VehicleKey]) -> str:
    """The vehicles for a message: each sysid up to :data:`NAMED_UP_TO`, else how many."""
    if len(keys) > NAMED_UP_TO:
        return f"{len(keys)} vehicles"
    return ", ".join(str(k.sysid) for k in keys)


async def _wait_ready(
    net: Network,
    keys: Sequence[VehicleKey],
    timeout_s: float,
    say: Say,
    outage: OutagePolicy | None = None,
) -> None:
    if not all(is_ready(net, k) for k in keys):
        say(f"waiting for position and pre-arm checks: {_sysids(keys)}")
    try:
        waiting = await wait_riding_out(
            net, keys, lambda k: is_ready(net, k), timeout_s, outage, "the pre-arm checks"
        )
    except FleetError as exc:
        raise PreflightError(f"{exc}; no vehicle was armed") from None
    if waiting:
        raise PreflightError(
            f"vehicle(s) {_sysids(waiting)} not ready to fly (pre-arm checks or GPS fix) "
            f"within {timeout_s:g} s; no vehicle was armed"
        )


async def _wait_altitude(
    net: Network,
    keys: Sequence[VehicleKey],
    altitude_m: float,
    timeout_s: float,
    say: Say,
    outage: OutagePolicy | None = None,
) -> None:
    def high(k: VehicleKey) -> bool:
        return bool(-net.fleet.snapshot([k], net.now()).down[0] >= 0.9 * altitude_m)

    try:
        low = await wait_riding_out(net, keys, high, timeout_s, outage, "the climb")
    except FleetError as exc:
        raise PreflightError(f"{exc}; the fleet is holding") from None
    if low:
        raise PreflightError(
            f"vehicle(s) {_sysids(low)} did not reach {0.9 * altitude_m:.0f} m "
            f"within {timeout_s:g} s"
        )
    say(f"all {len(keys)} vehicle(s) at {0.9 * altitude_m:.0f} m or more")


async def prepare_again(
    net: Network, key: VehicleKey, altitude_m: float, *, climb_timeout_s: float = 120.0
) -> list[str]:
    """A vehicle that is back (fleet/lifecycle.py) made ready for the formation again, doing only
    what it needs, judged on a HEARTBEAT that came after the call: ArduPilot GUIDED (PX4 HOLD,
    until the control loop asks for OFFBOARD), arm, and take off if it is on the ground (an
    ArduPlane in TAKEOFF mode, then GUIDED).
    Returns the steps taken; raises
    :class:`PreflightError` naming the step and the answer."""
    v = net.fleet.get(key)
    # The mode and armed bit of now, not of before a link drop: a HEARTBEAT received from here on
    since = net.now()
    if await wait_until(net, [key], lambda k: v.rx.get("HEARTBEAT", -1.0) > since, VERIFY_WAIT_S):
        raise PreflightError(f"vehicle {key.sysid}: no heartbeat within {VERIFY_WAIT_S:g} s")
    steps: list[str] = []
    mode = "HOLD" if v.autopilot == MAV_AUTOPILOT_PX4 else "GUIDED"
    # ArduPlane refuses NAV_TAKEOFF: TAKEOFF mode, then GUIDED once climbed out (as preflight)
    plane = v.autopilot != MAV_AUTOPILOT_PX4 and v.mav_type == MAV_TYPE_FIXED_WING
    if v.mode not in (mode, "OFFBOARD", "TAKEOFF"):
        steps.append(f"{v.mode} -> {mode}")
        failures = await _each(
            net,
            [key],
            lambda k: net.commands.set_mode(k, mode),
            lambda k: net.fleet.get(k).mode == mode,
        )
        if failures:
            raise PreflightError(_describe(failures))
    if not v.armed:
        steps.append("arm")
        failures = await _each(net, [key], net.commands.arm, lambda k: net.fleet.get(k).armed)
        if failures:
            raise PreflightError(_describe(failures))
    if -net.fleet.snapshot([key], net.now()).down[0] < AIRBORNE_M:
        steps.append(f"take off to {altitude_m:g} m")
        failures = await _each(
            net,
            [key],
            lambda k: (
                net.commands.set_mode(k, "TAKEOFF")
                if plane
                else net.commands.takeoff(k, altitude_m)
            ),
            lambda k: _climbing(net, k),
        )
        if failures:
            raise PreflightError(_describe(failures))
        await _wait_altitude(net, [key], altitude_m, climb_timeout_s, lambda _: None)
    if plane and v.mode != "GUIDED":  # climbed out (or back in the air) in TAKEOFF
        steps.append(f"{v.mode} -> GUIDED")
        await _guided(net, [key], "it keeps loitering in TAKEOFF")
    return steps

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
the climb), since its retry is refused by a vehicle already doing it.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Sequence

from gcs_alliance.errors import CommandError, FleetError, GcsAllianceError, MissionProtocolError
from gcs_alliance.fleet.modes import MAV_TYPE_FIXED_WING
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.missionproto.protocol import ParamSetting, fixed_wing_failsafe, set_param

MAV_AUTOPILOT_PX4 = 12

Say = Callable[[str], None]


class PreflightError(GcsAllianceError):
    """A vehicle refused a preflight step; nothing was flown."""


VERIFY_WAIT_S = 2.0  # wall time to see a step's effect in telemetry after a lost ack


async def _each(
    net: Network,
    keys: Sequence[VehicleKey],
    step: Callable[[VehicleKey], Awaitable[object]],
    done: Callable[[VehicleKey], bool] | None = None,
) -> list[tuple[VehicleKey, BaseException]]:
    """Run ``step`` on every vehicle at once; the failures, except those whose effect
    ``done(key)`` shows in the telemetry anyway (the command went through, its ack was lost,
    and the retry was refused because the vehicle was already doing it)."""
    results = await asyncio.gather(*(step(k) for k in keys), return_exceptions=True)
    failures: list[tuple[VehicleKey, BaseException]] = []
    for k, r in zip(keys, results, strict=True):
        if isinstance(r, BaseException):
            if not isinstance(
                r, CommandError | FleetError | MissionProtocolError | TimeoutError | ValueError
            ):
                raise r
            failures.append((k, r))
    if done is None or not failures:
        return failures
    errors = dict(failures)
    still = await wait_until(net, list(errors), done, VERIFY_WAIT_S)
    return [(k, errors[k]) for k in still]


def _describe(failures: list[tuple[VehicleKey, BaseException]]) -> str:
    return "; ".join(str(e) or f"vehicle {k.sysid}: {type(e).__name__}" for k, e in failures)


async def preflight(
    net: Network,
    keys: Sequence[VehicleKey],
    altitude_m: float,
    *,
    say: Say,
    climb_timeout_s: float = 120.0,
    gcs_loss: tuple[str, float] = ("rtl", 5.0),
) -> None:
    """Guided mode, arm, take off to ``altitude_m`` above the origin; wait until every vehicle
    is within 10 % of it. Raises :class:`PreflightError` naming the vehicle and the MAV_RESULT.
    ``climb_timeout_s`` is wall time. ``gcs_loss``: the fixed wings' failsafe (action, timeout
    s; :func:`~gcs_alliance.missionproto.protocol.fixed_wing_failsafe`)."""
    await _wait_ready(net, keys, climb_timeout_s, say)
    planes = [k for k in keys if is_fixed_wing(net, k)]
    if planes:
        await _prepare_planes(net, planes, altitude_m, gcs_loss, say)
    ardupilot = [k for k in keys if net.fleet.get(k).autopilot != MAV_AUTOPILOT_PX4]
    if ardupilot:
        say(f"guided mode: {_sysids(ardupilot)} -> GUIDED")
        await _guided(net, ardupilot, "no vehicle was armed")
    say(f"arming {len(keys)} vehicle(s)")
    failures = await _each(net, keys, net.commands.arm, lambda k: bool(net.fleet.get(k).armed))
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
    )
    if failures:
        raise PreflightError(f"{_describe(failures)}; the fleet is holding")
    await _wait_altitude(net, keys, altitude_m, climb_timeout_s, say)
    if ap_planes:  # climbed out: from TAKEOFF (which loiters at TKOFF_ALT) to GUIDED
        say(f"climbed out: {_sysids(ap_planes)} -> GUIDED")
        await _guided(net, ap_planes, "it keeps loitering in TAKEOFF")


async def _guided(net: Network, keys: Sequence[VehicleKey], otherwise: str) -> None:
    """Every one of ``keys`` to GUIDED (ArduPilot); PreflightError ``...; otherwise``."""
    failures = await _each(
        net,
        keys,
        lambda k: net.commands.set_mode(k, "GUIDED"),
        lambda k: net.fleet.get(k).mode == "GUIDED",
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
            await set_param(net, k, setting)

    failures = await _each(net, planes, prepare)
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


TELEMETRY = ("HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")


async def wait_until(
    net: Network, keys: Sequence[VehicleKey], ok: Callable[[VehicleKey], bool], timeout_s: float
) -> list[VehicleKey]:
    """Wait, woken by each telemetry message, until ``ok(key)`` holds for every vehicle or
    ``timeout_s`` (wall) has passed; returns the vehicles for which it still does not."""
    waiting = [k for k in keys if not ok(k)]
    if not waiting:
        return []
    event = asyncio.Event()

    def poke(*_: object) -> None:
        event.set()

    unsubscribe = [net.on_message(t, poke) for t in TELEMETRY]
    try:
        async with asyncio.timeout(timeout_s):
            while waiting:
                event.clear()
                await event.wait()
                waiting = [k for k in waiting if not ok(k)]
    except TimeoutError:
        pass
    finally:
        for u in unsubscribe:
            u()
    return waiting


def _sysids(keys: Sequence[VehicleKey]) -> str:
    return ", ".join(str(k.sysid) for k in keys)


async def _wait_ready(net: Network, keys: Sequence[VehicleKey], timeout_s: float, say: Say) -> None:
    if not all(is_ready(net, k) for k in keys):
        say(f"waiting for position and pre-arm checks: {_sysids(keys)}")
    waiting = await wait_until(net, keys, lambda k: is_ready(net, k), timeout_s)
    if waiting:
        raise PreflightError(
            f"vehicle(s) {_sysids(waiting)} not ready to fly (pre-arm checks or GPS fix) "
            f"within {timeout_s:g} s; no vehicle was armed"
        )


async def _wait_altitude(
    net: Network, keys: Sequence[VehicleKey], altitude_m: float, timeout_s: float, say: Say
) -> None:
    def high(k: VehicleKey) -> bool:
        return bool(-net.fleet.snapshot([k], net.now()).down[0] >= 0.9 * altitude_m)

    low = await wait_until(net, keys, high, timeout_s)
    if low:
        raise PreflightError(
            f"vehicle(s) {_sysids(low)} did not reach {0.9 * altitude_m:.0f} m "
            f"within {timeout_s:g} s"
        )
    say(f"all {len(keys)} vehicle(s) at {0.9 * altitude_m:.0f} m or more")

"""The GCS-loss failsafe ``run`` sets by default (issue 11, item 7), and the heartbeat pace it
needs.

A vehicle counts its GCS-loss timeout in its own clock and (ArduPilot, PX4) only our HEARTBEAT
resets it. Our heartbeat is sent in wall time, so against a simulator 20 times faster than real
time a 1 Hz heartbeat is one every 20 of the vehicle's seconds, beyond any timeout:
:func:`pace_heartbeats` measures the vehicles' clock rate (``time_boot_ms`` against the receive
time; until that spans enough, the clock guard's own estimate, there from the vehicle's first
frames) and keeps the heartbeat at :data:`HEARTBEATS_PER_VEHICLE_S` of the fastest vehicle's
clock.
"""

from __future__ import annotations

import asyncio
import collections
import math
from collections.abc import Iterable

from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.mission.model import Failsafe, Mission
from gcs_alliance.missionproto.protocol import ParamSetting, failsafe_params, set_param
from gcs_alliance.missionproto.transaction import Policy

#: Our heartbeats per second of the vehicles' clock (>= 1, so that a 2 s timeout holds).
HEARTBEATS_PER_VEHICLE_S = 2.0
#: Never above this many heartbeats per wall second (a clock estimate gone wrong).
MAX_HEARTBEAT_HZ = 100.0
#: How often the clock rate is measured, and over how long (wall seconds).
PACE_INTERVAL_S = 0.25
PACE_WINDOW_S = 2.0
#: Until every vehicle's clock rate is known, it is looked for this often (wall seconds).
FIRST_PACE_S = 0.02
#: How long ``run`` waits for the clock rates before it sets a GCS-loss failsafe (wall s).
PACE_WAIT_S = 10.0

#: What a vehicle does on GCS loss, by the mission's ``failsafe.on_gcs_loss``.
_WHAT = {
    "continue_mission": "continue its fallback route",
    "rtl": "return to launch",
    "land": "land",
    "hold": "hold",
}

_GCS_LOSS_PARAMS = frozenset(
    {"FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "NAV_DLL_ACT", "COM_DL_LOSS_T"}
    | {"FS_GCS_ENABL", "FS_LONG_ACTN", "FS_LONG_TIMEOUT"}  # ArduPlane's
)


def with_default_failsafe(mission: Mission, *, enabled: bool = True) -> Mission:
    """``mission`` with a GCS-loss failsafe: its own section if it has one; else, when
    ``enabled``, RTL, whether or not fallback routes are uploaded. Never "continue the fallback
    route" by default: ArduCopter 4.x removed FS_GCS_ENABLE 2 (its pre-arm check fails with it
    set, so the vehicle would not arm) and PX4's NAV_DLL_ACT has no such action; RTL is what
    both real autopilots do (docs/missions-on-vehicles.md). Uploaded routes stay on the vehicle
    for the operator (mode AUTO flies them)."""
    if mission.failsafe is not None or not enabled:
        return mission
    return mission.model_copy(update={"failsafe": Failsafe(on_gcs_loss="rtl")})


def describe_failsafe(mission: Mission, *, default: bool) -> str:
    """One line for the operator: what each vehicle will do if the ground station goes silent."""
    fs = mission.failsafe
    if fs is None:
        return "GCS-loss failsafe: left as the vehicles have it (--no-failsafe)"
    what = _WHAT[fs.on_gcs_loss]
    origin = "by default (--no-failsafe to leave it)" if default else "from the mission file"
    return (
        f"GCS-loss failsafe {origin}: after {fs.timeout_s:g} s without us, each vehicle will {what}"
    )


def after_run_note(mission: Mission, action: str) -> str:
    """What the vehicles do once ``run`` has exited after ``action`` (hold, land, rtl): a hold
    lasts while some ground station's heartbeat reaches them (QGC, MAVProxy, another ``run``),
    as ArduPilot and PX4 count GCS loss from any GCS of their MAV_GCS_SYSID; with none, the
    GCS-loss failsafe takes over. Empty when there is nothing to add (land, rtl, no failsafe)."""
    fs = mission.failsafe
    if action != "hold" or fs is None:
        return ""
    return (
        f"the vehicles hold while a ground station's heartbeat reaches them (keep QGC or "
        f"MAVProxy connected); with none, {fs.timeout_s:g} s after this run exits their "
        f"GCS-loss failsafe takes over: each will {_WHAT[fs.on_gcs_loss]}"
    )


async def set_gcs_loss_params(
    net: Network, keys: Iterable[VehicleKey], mission: Mission, policy: Policy | None = None
) -> dict[int, dict[str, float]]:
    """Only the GCS-loss failsafe parameters (no route, no fence) on every vehicle: what
    ``run --no-fallback`` sets. Returns {sysid: {name: value in force}}."""

    async def one(key: VehicleKey) -> dict[str, float]:
        settings: list[ParamSetting] = [
            s
            for s in failsafe_params(
                mission, net.fleet.get(key).autopilot, net.fleet.get(key).mav_type
            )
            if s.name in _GCS_LOSS_PARAMS
        ]
        return {s.name: await set_param(net, key, s, policy) for s in settings}

    keys = list(keys)
    async with asyncio.TaskGroup() as tg:
        tasks = {k.sysid: tg.create_task(one(k)) for k in keys}
    return {s: t.result() for s, t in tasks.items()}


def clock_rate(samples: Iterable[tuple[float, float]]) -> float | None:
    """Vehicle seconds per wall second from (wall receive time, vehicle time) samples, oldest
    first; None if they span too little or go backwards (a reboot)."""
    s = list(samples)
    if len(s) < 2:
        return None
    (w0, t0), (w1, t1) = s[0], s[-1]
    if w1 - w0 < 0.2 or t1 <= t0:
        return None
    return (t1 - t0) / (w1 - w0)


async def pace_heartbeats(
    net: Network, keys: Iterable[VehicleKey], measured: asyncio.Event | None = None
) -> None:
    """Until cancelled: keep ``net.heartbeat_hz`` at :data:`HEARTBEATS_PER_VEHICLE_S` of the
    fastest vehicle's clock (never below the configured rate). ``measured`` is set once every
    vehicle's clock rate is known; until then the rates are looked at every
    :data:`FIRST_PACE_S`, not every :data:`PACE_INTERVAL_S`: a mock at 20x counts a 5 s
    GCS-loss timeout in 0.25 s of wall time, less than one slow interval."""
    keys = list(keys)
    base = net.config.heartbeat_hz
    history: dict[VehicleKey, collections.deque[tuple[float, float]]] = {
        k: collections.deque() for k in keys
    }
    position = net.config.fleet.position_message
    while True:
        rates: list[float] = []
        for k in keys:
            v = net.fleet.find(k)
            if v is None:
                continue
            t, rx = v.vehicle_time(), v.rx.get(position)
            h = history[k]
            if t is None or rx is None:
                continue
            if h and t < h[-1][1]:  # the clock went back (a reboot): start again
                h.clear()
            if not h or rx > h[-1][0]:
                h.append((rx, t))
            while h and h[-1][0] - h[0][0] > PACE_WINDOW_S:
                h.popleft()
            r = clock_rate(h)
            g = v.guard.rate  # the clock guard's estimate, there from the first frames on
            if r is None and math.isfinite(g) and g > 0:
                r = g
            if r is not None:
                rates.append(r)
        if rates:
            net.heartbeat_hz = min(
                MAX_HEARTBEAT_HZ, max(base, HEARTBEATS_PER_VEHICLE_S * max(rates))
            )
        if measured is not None and not measured.is_set() and len(rates) == len(keys):
            measured.set()
        fast = measured is not None and not measured.is_set()
        await asyncio.sleep(FIRST_PACE_S if fast else PACE_INTERVAL_S)

"""The mission-protocol client over a :class:`~gcs_alliance.link.Network` (issue 5): the thin
async driver of :mod:`gcs_alliance.missionproto.transaction`, the whole fleet at once, and the
GCS-loss failsafe set-up.

- :func:`upload`, :func:`download`, :func:`clear`: one vehicle, one mission type; a failure is a
  :class:`~gcs_alliance.errors.MissionProtocolError` whose reason names the MAV_MISSION_RESULT
  or what was waited for.
- :func:`upload_fleet`: every vehicle concurrently (a TaskGroup), each vehicle's mission types
  in turn; never raises for one vehicle: a :class:`UploadReport` each.
- :func:`prepare_failsafe`: upload each vehicle's fallback route (and the fence and rally
  points) and set its GCS-failsafe (and fence) parameters for its autopilot.

Only one transaction may run with a vehicle at a time (the protocol has no transaction id).
"""

from __future__ import annotations

import asyncio
import math
import struct
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.geodesy import EARTH_RADIUS_M, Geodesy
from gcs_alliance.errors import FleetError, MissionProtocolError
from gcs_alliance.fleet.state import VehicleKey, VehicleRef
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.link import Link
from gcs_alliance.link.network import Network
from gcs_alliance.mission.fallback import fallback_routes, vehicle_items
from gcs_alliance.mission.items import Item, mission_type_name
from gcs_alliance.mission.model import Mission
from gcs_alliance.missionproto import transaction as tr
from gcs_alliance.missionproto.transaction import Op, Policy, Transaction

MAV_AUTOPILOT_PX4 = 12
_INBOX_SIZE = 256
_TYPES = (
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_ACK",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
)

#: on_progress(vehicle, mission_type, done, total); vehicle: the ref its plan is keyed by
ProgressCallback = Callable[[VehicleRef, int, int, int], None]


def event_of(msg: Any) -> tr.Event | None:
    """The transaction event a decoded mission message is (None for other messages)."""
    kind = msg.get_type()
    mtype = int(getattr(msg, "mission_type", 0))
    if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
        return tr.Request(int(msg.seq), mtype)
    if kind == "MISSION_ACK":
        return tr.Ack(int(msg.type), mtype)
    if kind == "MISSION_COUNT":
        return tr.Count(int(msg.count), mtype)
    if kind == "MISSION_ITEM_INT":
        return tr.ItemReceived(
            Item(
                int(msg.seq),
                int(msg.frame),
                int(msg.command),
                int(msg.current),
                int(msg.autocontinue),
                float(msg.param1),
                float(msg.param2),
                float(msg.param3),
                float(msg.param4),
                int(msg.x),
                int(msg.y),
                float(msg.z),
                mtype,
            )
        )
    return None


async def run_transaction(
    net: Network,
    ref: VehicleRef,
    first: tr.Step,
    policy: Policy,
    on_progress: Callable[[Transaction], None] | None = None,
) -> Transaction:
    """Drive a transaction from its first step to DONE or FAILED (never raises for the
    protocol's outcomes). Messages from the vehicle addressed to us are queued from before the
    first send; the timer restarts only when the machine says so (``epoch``)."""
    v = net.fleet.get(ref)
    me = net.config.gcs_sysid, net.config.gcs_compid
    inbox: asyncio.Queue[tr.Event] = asyncio.Queue(_INBOX_SIZE)

    def on_message(msg: Any, link: Link) -> None:
        if link.id != v.link or msg.get_srcSystem() != v.sysid:
            return
        if getattr(msg, "target_system", 0) not in (0, me[0]):
            return
        if getattr(msg, "target_component", 0) not in (0, me[1]):
            return
        event = event_of(msg)
        if event is not None and not inbox.full():
            inbox.put_nowait(event)

    unsubscribe = [net.on_message(t, on_message) for t in _TYPES]
    loop = asyncio.get_running_loop()
    try:
        tx, out = first
        for m in out:
            await net.send(ref, m)
        deadline = loop.time() + policy.timeout_s
        while not tx.finished:
            event: tr.Event
            try:
                async with asyncio.timeout_at(deadline):
                    event = await inbox.get()
            except TimeoutError:
                event = tr.Timeout()
            epoch = tx.epoch
            tx, out = tr.step(tx, event, policy)
            for m in out:
                await net.send(ref, m)
            if tx.epoch != epoch:
                deadline = loop.time() + policy.timeout_s
                if on_progress is not None:
                    on_progress(tx)
        return tx
    finally:
        for off in unsubscribe:
            off()


def _target(net: Network, ref: VehicleRef) -> tuple[int, int]:
    v = net.fleet.get(ref)
    return v.sysid, v.compid


def _check(tx: Transaction) -> Transaction:
    if not tx.ok:
        raise MissionProtocolError(
            tx.target[0], f"{tx.op.value} ({mission_type_name(tx.mission_type)})", tx.error
        )
    return tx


async def upload(
    net: Network,
    ref: VehicleRef,
    items: Sequence[Item],
    mission_type: int = 0,
    policy: Policy | None = None,
    on_progress: Callable[[Transaction], None] | None = None,
) -> Transaction:
    """Upload ``items`` (seq 0..n-1, all of ``mission_type``) to one vehicle; the finished
    transaction (resend counts...), or MissionProtocolError."""
    first = tr.start(Op.UPLOAD, _target(net, ref), mission_type, tuple(items))
    return _check(await run_transaction(net, ref, first, policy or Policy(), on_progress))


async def download(
    net: Network, ref: VehicleRef, mission_type: int = 0, policy: Policy | None = None
) -> tuple[Item, ...]:
    """The vehicle's items of ``mission_type``; MissionProtocolError on failure."""
    first = tr.start(Op.DOWNLOAD, _target(net, ref), mission_type)
    return _check(await run_transaction(net, ref, first, policy or Policy())).items


async def clear(
    net: Network,
    ref: VehicleRef,
    mission_types: Iterable[int] = (0, 1, 2),
    policy: Policy | None = None,
) -> None:
    """MISSION_CLEAR_ALL for each mission type in turn; MissionProtocolError on failure."""
    for mtype in mission_types:
        first = tr.start(Op.CLEAR, _target(net, ref), mtype)
        _check(await run_transaction(net, ref, first, policy or Policy()))


# --- the fleet ---------------------------------------------------------------------------


@dataclass(frozen=True)
class UploadReport:
    """One vehicle's upload: ``ok``, or ``error`` (the first failure; later types are not
    tried); ``items`` uploaded per mission type name; ``resends`` of our messages;
    ``ignored`` vehicle messages the client ignored; ``duration_s`` wall seconds."""

    key: VehicleKey | None
    sysid: int
    ok: bool
    error: str = ""
    items: dict[str, int] = field(default_factory=dict)
    resends: int = 0
    ignored: int = 0
    duration_s: float = 0.0
    params: dict[str, float] = field(default_factory=dict)
    #: after a failed upload: items of the failed type the vehicle then held (downloaded;
    #: None if it did not say), and whether we cleared them (MISSION_CLEAR_ALL)
    held: int | None = None
    cleared: bool = False


async def after_failed_upload(
    net: Network, ref: VehicleRef, mission_type: int, policy: Policy, *, keep_partial: bool
) -> tuple[int | None, bool, str]:
    """What a vehicle holds after a refused or failed upload, and by default clear it.

    ArduPilot empties the mission type when MISSION_COUNT arrives and writes each item as it
    comes, so a refused item leaves the items before it (a truncated route); PX4 and sitl_mock
    keep the old mission until an upload completes (docs/missions-on-vehicles.md). Returns
    (items held as downloaded, or None if the download failed; cleared; a sentence to append
    to the error)."""
    name = mission_type_name(mission_type)
    try:
        held: int | None = len(await download(net, ref, mission_type, policy))
    except MissionProtocolError as exc:
        held, said = None, f"what it holds is unknown ({exc.reason})"
    else:
        said = f"it holds {held} {name} item(s)"
    if keep_partial:
        return held, False, f"{said}; kept (--keep-partial)"
    if held == 0:
        return held, False, said
    try:
        await clear(net, ref, (mission_type,), policy)
    except MissionProtocolError as exc:
        return held, False, f"{said}; clearing it failed: {exc.reason}"
    return held, True, f"{said}; cleared"


#: Uploads of one mission type to one vehicle: a vehicle that cancels an upload itself
#: (MISSION_ACK OPERATION_CANCELLED: ArduPilot does 8 s after the last item it got, on a lossy
#: link or when we were late), or that went silent part-way (it had asked for items: its
#: cancel was lost too), is sent the whole upload again; any other failure is final.
UPLOAD_ATTEMPTS = 3


async def _upload_vehicle(
    net: Network,
    ref: VehicleRef,
    plan: Mapping[int, Sequence[Item]],
    policy: Policy,
    on_progress: ProgressCallback | None,
    keep_partial: bool = False,
) -> UploadReport:
    t0 = time.monotonic()
    v = net.fleet.find(ref)
    sysid = ref if isinstance(ref, int) else ref.sysid
    if v is None:
        return UploadReport(None, sysid, False, "vehicle not connected (no heartbeat)")
    done: dict[str, int] = {}
    resends = ignored = 0

    def progress(tx: Transaction) -> None:
        if on_progress is not None:
            on_progress(ref, tx.mission_type, *tx.progress)

    for mtype in sorted(plan):
        items = tuple(plan[mtype])
        for _ in range(UPLOAD_ATTEMPTS):
            first = tr.start(Op.UPLOAD, (v.sysid, v.compid), mtype, items)
            tx = await run_transaction(net, v.key, first, policy, progress)
            resends += tx.resends
            ignored += sum(n for _, n in tx.ignored)
            silent = not tx.ok and tx.result is None and tx.asked >= 0  # went quiet part-way
            if tx.result != tr.MAV_MISSION_OPERATION_CANCELLED and not silent:
                break
        if not tx.ok:
            held, cleared, said = await after_failed_upload(
                net, v.key, mtype, policy, keep_partial=keep_partial
            )
            return UploadReport(
                v.key, v.sysid, False,
                f"{mission_type_name(mtype)} upload failed: {tx.error}; {said}",
                done, resends, ignored, time.monotonic() - t0, held=held, cleared=cleared,
            )  # fmt: skip
        done[mission_type_name(mtype)] = len(items)
    return UploadReport(v.key, v.sysid, True, "", done, resends, ignored, time.monotonic() - t0)


async def upload_fleet(
    net: Network,
    plans: Mapping[VehicleRef, Mapping[int, Sequence[Item]]],
    policy: Policy | None = None,
    on_progress: ProgressCallback | None = None,
    *,
    keep_partial: bool = False,
) -> dict[VehicleRef, UploadReport]:
    """Upload to every vehicle at once: ``plans`` maps a vehicle to {mission_type: items}.
    Returns a report per vehicle, keyed as ``plans`` (a sysid, or a key on several networks);
    a failed vehicle does not stop the others.
    After a failed upload the vehicle's items of that type are downloaded (``held``) and,
    unless ``keep_partial``, cleared (:func:`after_failed_upload`)."""
    policy = policy or Policy()
    tasks: dict[VehicleRef, asyncio.Task[UploadReport]] = {}
    async with asyncio.TaskGroup() as tg:
        for ref, plan in plans.items():
            tasks[ref] = tg.create_task(
                _upload_vehicle(net, ref, plan, policy, on_progress, keep_partial)
            )
    return {s: t.result() for s, t in tasks.items()}


# --- parameters and the GCS-loss failsafe ------------------------------------------------

#: on_gcs_loss -> (ArduPilot FS_GCS_ENABLE, PX4 NAV_DLL_ACT). ArduCopter: 1 RTL, 2 continue
#: the mission in AUTO, 5 LAND, 7 BRAKE; PX4: 1 Hold, 2 Return, 3 Land, 4 Mission (a sitl_mock
#: extension; real PX4 has no "continue mission" data-link action).
FAILSAFE_ACTIONS: dict[str, tuple[int, int]] = {
    "continue_mission": (2, 4),
    "rtl": (1, 2),
    "land": (5, 3),
    "hold": (7, 1),
}


#: ArduPilot FENCE_TYPE bits (1 max altitude, 2 circle about home, 4 polygon, 8 min altitude)
#: and FENCE_ACTION 1 (RTL, or LAND if it cannot).
FENCE_TYPE_ALT_MAX, FENCE_TYPE_CIRCLE, FENCE_TYPE_POLYGON = 1, 2, 4
FENCE_ACTION_RTL = 1


@dataclass(frozen=True)
class ParamSetting:
    name: str
    value: float
    integer: bool = False


#: ArduPlane's FS_LONG_ACTN (0 continue: AUTO goes on, any other mode returns; 1 RTL). A plane
#: cannot stop or land where it is: hold and land return too (RTL circles home at RTL_ALTITUDE).
PLANE_FAILSAFE_ACTIONS = {"continue_mission": 0, "rtl": 1, "land": 1, "hold": 1}


def fixed_wing_failsafe(
    autopilot: int, on_gcs_loss: str = "rtl", timeout_s: float = 5.0
) -> tuple[ParamSetting, ...]:
    """The GCS-loss failsafe of a fixed wing, always set (a plane has no guided timeout: with
    no ground station it flies its last course on, docs/mavlink.md). ArduPlane: FS_GCS_ENABL 1
    (on heartbeat loss), FS_LONG_ACTN, FS_LONG_TIMEOUT; PX4: NAV_DLL_ACT, COM_DL_LOSS_T."""
    if autopilot == MAV_AUTOPILOT_PX4:
        return (ParamSetting("NAV_DLL_ACT", FAILSAFE_ACTIONS[on_gcs_loss][1], True),
                ParamSetting("COM_DL_LOSS_T", math.ceil(timeout_s), True))  # fmt: skip
    return (ParamSetting("FS_GCS_ENABL", 1, True),
            ParamSetting("FS_LONG_ACTN", PLANE_FAILSAFE_ACTIONS[on_gcs_loss], True),
            ParamSetting("FS_LONG_TIMEOUT", timeout_s))  # fmt: skip


def failsafe_params(
    mission: Mission, autopilot: int, mav_type: int = 0
) -> tuple[ParamSetting, ...]:
    """The parameters for the mission's failsafe and geofence on a vehicle of ``autopilot``
    (MAV_AUTOPILOT) and ``mav_type`` (none without them; fixed wing: fixed_wing_failsafe)."""
    px4 = autopilot == MAV_AUTOPILOT_PX4
    out: list[ParamSetting] = []
    fs = mission.failsafe
    if fs is not None:
        ap_action, px4_action = FAILSAFE_ACTIONS[fs.on_gcs_loss]
        if mav_type == mavlink.MAV_TYPE_FIXED_WING:
            out += fixed_wing_failsafe(autopilot, fs.on_gcs_loss, fs.timeout_s)
        elif px4:
            # COM_DL_LOSS_T is an INT32 of whole seconds in PX4 (its parameter reference):
            # rounded up, never a shorter timeout than the mission asks
            out += [ParamSetting("NAV_DLL_ACT", px4_action, True),
                    ParamSetting("COM_DL_LOSS_T", math.ceil(fs.timeout_s), True)]  # fmt: skip
        else:
            out += [ParamSetting("FS_GCS_ENABLE", ap_action, True),
                    ParamSetting("FS_GCS_TIMEOUT", fs.timeout_s)]  # fmt: skip
    g = mission.geofence
    zones = bool(mission.obstacles)
    if g is not None or zones:
        if px4:
            # GF_ACTION 3 = Return; the uploaded fence items are enforced whenever GF_ACTION is
            # not 0. GF_MAX_HOR_DIST 0: no circle about home; GF_MAX_VER_DIST 0: no ceiling.
            out += [ParamSetting("GF_ACTION", 3, True),
                    ParamSetting("GF_MAX_HOR_DIST", 0.0),
                    ParamSetting("GF_MAX_VER_DIST", g.max_altitude_m if g else 0.0)]  # fmt: skip
        else:
            # FENCE_TYPE: 1 max altitude + 4 polygon (inclusion and exclusion polygons and
            # circles from the fence items); never 2, the circle of FENCE_RADIUS about home
            # (ArduCopter's default 7). FENCE_ENABLE last, so no other type is ever enabled.
            fence_type = (FENCE_TYPE_ALT_MAX if g else 0) | FENCE_TYPE_POLYGON
            out += [ParamSetting("FENCE_TYPE", fence_type, True),
                    ParamSetting("FENCE_ACTION", FENCE_ACTION_RTL, True)]  # fmt: skip
            if g is not None:
                out.append(ParamSetting("FENCE_ALT_MAX", g.max_altitude_m))
            out.append(ParamSetting("FENCE_ENABLE", 1, True))
    return tuple(out)


def _param_wire(value: float, integer: bool, bytewise: bool) -> float:
    """PARAM_SET's float: PX4 copies an integer's bytes into it, ArduPilot casts (MAVSDK)."""
    if integer and bytewise:
        return float(struct.unpack("<f", struct.pack("<i", round(value)))[0])
    return float(value)


def _param_value(wire: float, integer: bool, bytewise: bool) -> float:
    if integer and bytewise:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)


def _param_id(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).rstrip("\x00")


async def set_param(
    net: Network, ref: VehicleRef, setting: ParamSetting, policy: Policy | None = None
) -> float:
    """PARAM_SET and wait for the PARAM_VALUE echo (resent per ``policy``); returns the value
    now in force, or MissionProtocolError if none came or the vehicle kept another value."""
    policy = policy or Policy()
    v = net.fleet.get(ref)
    bytewise = v.autopilot == MAV_AUTOPILOT_PX4
    ptype = mavlink.MAV_PARAM_TYPE_INT32 if setting.integer else mavlink.MAV_PARAM_TYPE_REAL32
    wire = _param_wire(setting.value, setting.integer, bytewise)
    message = msgs.param_set(v.sysid, setting.name, wire, ptype, v.compid)
    try:
        echo = await net.request(
            v.key,
            message,
            "PARAM_VALUE",
            lambda m: _param_id(m.param_id) == setting.name,
            timeout=policy.timeout_s,
            attempts=policy.retries + 1,
        )
    except TimeoutError:
        raise MissionProtocolError(
            v.sysid,
            "failsafe set-up",
            f"no PARAM_VALUE echo for {setting.name} after {policy.retries + 1} x "
            f"{policy.timeout_s:g} s",
        ) from None
    got = _param_value(float(echo.param_value), setting.integer, bytewise)
    if not math.isclose(got, setting.value, rel_tol=1e-6, abs_tol=1e-4):
        raise MissionProtocolError(
            v.sysid,
            "failsafe set-up",
            f"{setting.name} is {got:g} after PARAM_SET {setting.value:g} (refused or clamped)",
        )
    return got


async def read_param(
    net: Network, ref: VehicleRef, name: str, *, integer: bool = False, policy: Policy | None = None
) -> float:
    """PARAM_REQUEST_READ by name (resent per ``policy``): the value the vehicle holds, decoded
    its way (PX4 integers bytewise); MissionProtocolError if no PARAM_VALUE came."""
    policy = policy or Policy()
    v = net.fleet.get(ref)
    bytewise = v.autopilot == MAV_AUTOPILOT_PX4
    try:
        m = await net.request(
            v.key,
            msgs.param_request_read(v.sysid, name, target_component=v.compid),
            "PARAM_VALUE",
            lambda m: _param_id(m.param_id) == name,
            timeout=policy.timeout_s,
            attempts=policy.retries + 1,
        )
    except TimeoutError:
        raise MissionProtocolError(
            v.sysid,
            "failsafe set-up",
            f"no PARAM_VALUE for {name} after {policy.retries + 1} x {policy.timeout_s:g} s "
            "of PARAM_REQUEST_READ",
        ) from None
    return _param_value(float(m.param_value), integer, bytewise)


async def read_back(
    net: Network, ref: VehicleRef, setting: ParamSetting, policy: Policy | None = None
) -> float:
    """Read ``setting`` back (:func:`read_param`) and check it; MissionProtocolError naming
    the parameter, what was set and what the vehicle holds if they differ."""
    got = await read_param(net, ref, setting.name, integer=setting.integer, policy=policy)
    if not math.isclose(got, setting.value, rel_tol=1e-6, abs_tol=1e-4):
        raise MissionProtocolError(
            net.fleet.get(ref).sysid,
            "failsafe set-up",
            f"{setting.name} reads back {got:g} after it was set to {setting.value:g}",
        )
    return got


async def _params_vehicle(
    net: Network, report: UploadReport, settings: Sequence[ParamSetting], policy: Policy
) -> UploadReport:
    if not report.ok or report.key is None:
        return report
    values: dict[str, float] = {}
    try:
        for s in settings:
            values[s.name] = await set_param(net, report.key, s, policy)
        for s in settings:  # every one read back once all are set: nothing changed another
            values[s.name] = await read_back(net, report.key, s, policy)
    except MissionProtocolError as exc:
        return UploadReport(
            report.key, report.sysid, False, exc.reason, report.items, report.resends,
            report.ignored, report.duration_s, values,
        )  # fmt: skip
    return UploadReport(
        report.key, report.sysid, True, "", report.items, report.resends, report.ignored,
        report.duration_s, values,
    )  # fmt: skip


def fallback_plans(
    net: Network,
    sysids: Iterable[int],
    mission: Mission,
    *,
    refs: Sequence[VehicleRef] | None = None,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
) -> dict[VehicleRef, dict[int, tuple[Item, ...]]]:
    """{vehicle: {mission_type: items}}: each vehicle's fallback route (with ArduPilot's home
    item 0 if it is an ArduPilot), the fence and the rally points. ``sysids``: the vehicles'
    mission ids (``Mission.ids``); ``refs``: where each is on the links, one per id (default:
    the ids themselves, right on one network), and the plans' keys."""
    routes = fallback_routes(mission)
    plans: dict[VehicleRef, dict[int, tuple[Item, ...]]] = {}
    sysids = list(sysids)
    for s, ref in zip(sysids, sysids if refs is None else refs, strict=True):
        if s not in routes:
            raise FleetError(f"vehicle {s} is not in the mission's fleet")
        v = net.fleet.find(ref)
        home_item = v is not None and v.autopilot != MAV_AUTOPILOT_PX4
        plans[ref] = vehicle_items(
            mission, routes[s], home_item=home_item, geodesy=geodesy, earth_radius_m=earth_radius_m
        )
    return plans


async def prepare_failsafe(
    net: Network,
    sysids: Iterable[int],
    mission: Mission,
    *,
    policy: Policy | None = None,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
    on_progress: ProgressCallback | None = None,
    strict: bool = True,
    keep_partial: bool = False,
    refs: Sequence[VehicleRef] | None = None,
) -> dict[VehicleRef, UploadReport]:
    """Upload every vehicle's fallback route (and fence, rally points), then set its failsafe
    and fence parameters (:func:`failsafe_params`; PARAM_SET, waiting for each echo).

    Every parameter is then read back (PARAM_REQUEST_READ) and compared: a mismatch fails
    the vehicle. A failed upload is cleared from the vehicle unless ``keep_partial``
    (:func:`upload_fleet`). Returns a report per vehicle, keyed by its ref (``refs``, as
    :func:`fallback_plans`; default its sysid), ``params``: the values read back.
    ``strict``: raise a FleetError naming every vehicle that is not ready (the orchestrator
    then must not take off). The vehicles must have been discovered (``net.wait_vehicles``) first.
    """
    policy = policy or Policy()
    sysids = list(sysids)
    plans = fallback_plans(
        net, sysids, mission, refs=refs, geodesy=geodesy, earth_radius_m=earth_radius_m
    )
    reports = await upload_fleet(net, plans, policy, on_progress, keep_partial=keep_partial)
    async with asyncio.TaskGroup() as tg:
        tasks = {
            s: tg.create_task(
                _params_vehicle(
                    net,
                    r,
                    failsafe_params(mission, *_kind(net, r.key)) if r.key else (),
                    policy,
                )
            )
            for s, r in reports.items()
        }
    reports = {s: t.result() for s, t in tasks.items()}
    failed = [r for r in reports.values() if not r.ok]
    if strict and failed:
        detail = "; ".join(f"vehicle {r.sysid}: {r.error}" for r in failed)
        raise FleetError(f"fallback not ready on {len(failed)} vehicle(s): {detail}")
    return reports


def _kind(net: Network, key: VehicleKey) -> tuple[int, int]:
    v = net.fleet.get(key)
    return v.autopilot, v.mav_type

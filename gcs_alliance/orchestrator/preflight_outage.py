"""A link gone quiet during preflight (issue 11; docs/ground-station.md "Outages"): waited
out up to the outage bound, then its vehicles fail the step with a message naming the link.

In flight, a link whose vehicles go quiet together is an outage, not as many losses
(``fleet/outage.py``). Before, preflight had no such notion: a link gone quiet while its
vehicles were being put in GUIDED, armed or taken off made every command of the step burn its
retries (8 sends, 1 s apart) and fail as "no answer", one line per vehicle, after 10 s; a
silence during the climb was "did not reach 27 m within 120 s". For one vehicle that does not
answer, preflight fails the step (the mission does not fly short of a vehicle); applied per
link, with the outage's wait first, that is:

- a step whose commands (or fallback uploads) failed on a **quiet link** (every vehicle of
  the step on it silent, no frame of any kind, for the outage's quiet time; at least two
  vehicles, as in flight: one vehicle alone going quiet is that vehicle's own business) waits
  until that link is heard again, up to the outage bound (``run --outage-lost-after``, counted
  from its last frame), then sends the step again to its vehicles that failed; the link still
  quiet then, they fail with one line naming the link, its vehicles, the step and how long it
  was silent;
- every vehicle of the step quiet together (two or more, on any number of links) is one such
  group, "all links": the ground station's own reception;
- a wait (ready to fly, the climb) goes on past its own timeout while a quiet link's vehicles
  are what it waits for, and fails early, naming the link, once the silence passes the bound.

Wall time only: preflight has no mission clock yet. :func:`wait_until`, the wait of every
preflight step for what telemetry shows, is here too.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass

from gcs_alliance.core.geodesy import Geodesy
from gcs_alliance.errors import FleetError
from gcs_alliance.fleet.outage import OutagePolicy
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.mission.model import Mission
from gcs_alliance.missionproto.protocol import UploadReport, prepare_failsafe
from gcs_alliance.missionproto.transaction import Policy

Failures = list[tuple[VehicleKey, BaseException]]
#: a step's commands again, on some of its vehicles: their failures
Retry = Callable[[list[VehicleKey]], Awaitable[Failures]]


#: after a quiet link is heard again past a wait's timeout, this long (wall) for its telemetry
#: to show what the wait waits for
HEARD_GRACE_S = 2.0


class LinkOutageError(FleetError):
    """The vehicles of a link (or of every link) stayed silent through a preflight step for
    longer than the outage bound."""


@dataclass(frozen=True)
class QuietGroup:
    """Vehicles of one step silent together: ``name`` the link (``link 1 (udpout:...)``) or
    "all links", ``keys`` them, ``last`` the newest frame of any of them (receive time)."""

    name: str
    keys: tuple[VehicleKey, ...]
    last: float

    def error(self, now: float, doing: str, bound_s: float) -> LinkOutageError:
        sysids = ", ".join(str(k.sysid) for k in self.keys)
        return LinkOutageError(
            f"{self.name}: vehicle(s) {sysids} silent for {now - self.last:.1f} s during "
            f"{doing}, longer than the outage bound ({bound_s:g} s, --outage-lost-after)"
        )


def last_heard(net: Network, key: VehicleKey) -> float:
    """The receive time of the vehicle's last frame of any kind (-inf: none yet)."""
    return max(net.fleet.get(key).rx.values(), default=float("-inf"))


def quiet_groups(
    net: Network, keys: Sequence[VehicleKey], policy: OutagePolicy
) -> list[QuietGroup]:
    """The groups of ``keys`` gone quiet together (see the module docstring): every one of
    them, if all are (two or more), else each link's, two or more vehicles a link."""
    now = net.now()
    heard = {k: last_heard(net, k) for k in keys}
    quiet = {k for k, t in heard.items() if now - t >= policy.quiet_s}
    if len(quiet) == len(keys) >= policy.min_vehicles:
        return [QuietGroup("all links", tuple(keys), max(heard.values()))]
    by_link: dict[int, list[VehicleKey]] = {}
    for k in keys:
        by_link.setdefault(k.link, []).append(k)
    out: list[QuietGroup] = []
    for link, members in by_link.items():
        if len(members) >= policy.min_vehicles and quiet.issuperset(members):
            name = f"link {link} ({net.link(link).url})"
            out.append(QuietGroup(name, tuple(members), max(heard[k] for k in members)))
    return out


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


async def _heard_again(net: Network, group: QuietGroup, timeout_s: float) -> bool:
    """Wait, woken by telemetry, until a frame of one of the group's vehicles comes after its
    ``last``, or ``timeout_s`` (wall) has passed; whether one came."""

    def heard(_: VehicleKey) -> bool:
        return any(last_heard(net, k) > group.last for k in group.keys)

    return not await wait_until(net, group.keys[:1], heard, max(0.0, timeout_s))


async def ride_out(
    net: Network,
    keys: Sequence[VehicleKey],
    failures: Failures,
    retry: Retry,
    policy: OutagePolicy,
    doing: str,
) -> Failures:
    """A step's ``failures`` over ``keys``, with those on a quiet group waited out: each such
    group waited for until heard again (the bound from its last frame), its failed vehicles
    sent the step again (``retry``: their failures then), or failed as a
    :class:`LinkOutageError`. The other failures are returned as they were."""
    groups = quiet_groups(net, keys, policy)
    if not groups:
        return failures
    failed = {k for k, _ in failures}
    on_quiet = {k for g in groups for k in g.keys}
    out: Failures = [(k, e) for k, e in failures if k not in on_quiet]

    async def one(g: QuietGroup) -> Failures:
        mine = [k for k in g.keys if k in failed]
        if not mine:
            return []
        if await _heard_again(net, g, g.last + policy.lost_after_s - net.now()):
            return await retry(mine)
        error = g.error(net.now(), doing, policy.lost_after_s)
        return [(k, error) for k in mine]

    for more in await asyncio.gather(*(one(g) for g in groups)):
        out += more
    return out


async def wait_riding_out(
    net: Network,
    keys: Sequence[VehicleKey],
    ok: Callable[[VehicleKey], bool],
    timeout_s: float,
    policy: OutagePolicy | None,
    doing: str,
) -> list[VehicleKey]:
    """:func:`wait_until`, but past ``timeout_s`` while
    the vehicles still waited for include a quiet group, until it is heard again; raises
    :class:`LinkOutageError` naming the group once its silence passes the outage bound.
    Returns the vehicles for which ``ok`` still does not hold."""
    if policy is None:
        return await wait_until(net, keys, ok, timeout_s)
    end = net.now() + timeout_s
    waiting = list(keys)
    while True:
        left = end - net.now()
        waiting = await wait_until(net, waiting, ok, max(0.0, min(left, policy.quiet_s)))
        if not waiting:
            return []
        now = net.now()
        groups = [g for g in quiet_groups(net, keys, policy) if set(g.keys) & set(waiting)]
        for g in groups:
            if now - g.last > policy.lost_after_s:
                raise g.error(now, doing, policy.lost_after_s)
        if now >= end and not groups:
            return waiting
        if now >= end:  # only a quiet group's vehicles keep it going: wait for a frame
            g = groups[0]
            if await _heard_again(net, g, g.last + policy.lost_after_s - now):
                end = max(end, net.now() + HEARD_GRACE_S)  # for its telemetry to say


async def prepare_failsafe_riding_out(
    net: Network,
    mission: Mission,
    keys: Sequence[VehicleKey],
    outage: OutagePolicy | None,
    *,
    policy: Policy,
    geodesy: Geodesy,
    earth_radius_m: float,
) -> dict[VehicleKey, UploadReport]:
    """:func:`~gcs_alliance.missionproto.protocol.prepare_failsafe` of every vehicle (``keys``
    in the order of ``mission.fleet``), the vehicles of a link gone quiet meanwhile waited out
    and uploaded again (:func:`ride_out`). Raises FleetError naming every vehicle whose
    fallback is still not ready, as ``prepare_failsafe`` does."""
    ids = dict(zip(keys, mission.sysids, strict=True))
    reports: dict[VehicleKey, UploadReport] = {}

    async def attempt(ks: list[VehicleKey]) -> Failures:
        got = await prepare_failsafe(
            net,
            [ids[k] for k in ks],
            mission,
            refs=ks,
            policy=policy,
            geodesy=geodesy,
            earth_radius_m=earth_radius_m,
            strict=False,
        )
        reports.update({k: r for k, r in got.items() if isinstance(k, VehicleKey)})
        return [
            (k, FleetError(f"vehicle {r.sysid}: {r.error}"))
            for k, r in got.items()
            if isinstance(k, VehicleKey) and not r.ok
        ]

    failures = await attempt(list(keys))
    if failures and outage is not None:
        failures = await ride_out(net, keys, failures, attempt, outage, "the fallback upload")
    if failures:
        detail = "; ".join(dict.fromkeys(str(e) for _, e in failures))
        raise FleetError(f"fallback not ready on {len(failures)} vehicle(s): {detail}")
    return reports

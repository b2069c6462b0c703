"""A link gone quiet during preflight (orchestrator/preflight_outage.py), no sockets: four
copters, two on each of two links; link 1 goes quiet at one step. Heard again within the
outage bound, the step is sent again to its vehicles and the preflight completes; still quiet
at the bound, the step fails with one line naming the link, its vehicles and the step (the
others disarmed when it was arming), and a climb fails at the bound, not at its own timeout."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.errors import CommandError
from gcs_alliance.fleet.outage import OutagePolicy
from gcs_alliance.fleet.state import Fleet, FleetConfig, VehicleKey
from gcs_alliance.orchestrator.preflight import PREARM_CHECK, PreflightError, preflight

STABILIZE, GUIDED = 0, 4  # ArduCopter custom modes
MODES = {"GUIDED": GUIDED}
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
POLICY = OutagePolicy(quiet_s=0.2, lost_after_s=1.5)
TELEMETRY_S = 0.05  # wall seconds between a vehicle's telemetry rounds


class FakeNet:
    """What preflight reads of a Network: a real Fleet fed by a telemetry task for every
    vehicle whose link is not in ``quiet``, the clock, the links' URLs, message subscriptions;
    ``commands`` answer after a short delay, or time out ("no answer") on a quiet link."""

    def __init__(
        self, cut_at: str, back_after_s: float | None, cut: tuple[int, ...] = (1,)
    ) -> None:
        self.fleet = Fleet(FleetConfig(position_source="local"))
        self.quiet: set[int] = set()
        self.subs: dict[str, list[Callable[..., None]]] = {}
        self.state: dict[int, dict[str, Any]] = {}
        self.calls: list[tuple[int, str]] = []
        self.cut_at, self.back_after_s, self.cut = cut_at, back_after_s, set(cut)
        self.commands = self
        for link, sysids in ((0, (1, 2)), (1, (3, 4))):
            for s in sysids:
                self.fleet.add(link, s, 1, ("127.0.0.1", 5760 + s), self.now())
                self.state[s] = {"mode": STABILIZE, "armed": False, "alt": 0.0, "target": 0.0}
        self.keys = [self.fleet.get(s).key for s in (1, 2, 3, 4)]

    def now(self) -> float:
        return time.monotonic()

    def link(self, link_id: int) -> Any:
        return SimpleNamespace(url=f"udpout:127.0.0.1:{14550 + link_id}")

    def on_message(self, kind: str, cb: Callable[..., None]) -> Callable[[], None]:
        self.subs.setdefault(kind, []).append(cb)
        return lambda: self.subs[kind].remove(cb)

    def _send(self, s: int, kind: str, msg: Any) -> None:
        self.fleet.get(s).record(kind, msg, self.now())
        for cb in list(self.subs.get(kind, ())):
            cb(msg, None)

    async def run(self) -> None:
        while True:
            for key in self.keys:
                if key.link in self.quiet:
                    continue
                st = self.state[key.sysid]
                st["alt"] = min(st["target"], st["alt"] + 5.0)  # climbs 100 m/s: at once
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (ARMED if st["armed"] else 0)
                self._send(key.sysid, "HEARTBEAT", mavlink.MAVLink_heartbeat_message(
                    2, 3, base, st["mode"], 4, 3))  # fmt: skip
                self._send(key.sysid, "SYS_STATUS", mavlink.MAVLink_sys_status_message(
                    PREARM_CHECK, PREARM_CHECK, PREARM_CHECK, *[0] * 10))  # fmt: skip
                ms = int(self.now() * 1000)
                self._send(key.sysid, "LOCAL_POSITION_NED",
                           mavlink.MAVLink_local_position_ned_message(
                               ms, 0.0, 0.0, -st["alt"], 0.0, 0.0, 0.0))  # fmt: skip
            await asyncio.sleep(TELEMETRY_S)

    async def _answer(self, key: VehicleKey, step: str) -> None:
        self.calls.append((key.sysid, step))
        if step == self.cut_at and key.link in self.cut and not self._cut:
            self._cut = True
            self.quiet |= self.cut
            if self.back_after_s is not None:
                loop = asyncio.get_running_loop()
                loop.call_later(self.back_after_s, self.quiet.difference_update, self.cut)
        await asyncio.sleep(0.02)
        if key.link in self.quiet:
            await asyncio.sleep(0.3)  # the command's retries, shortened
            raise CommandError(key.sysid, f"MAV_CMD_{step.upper()}", "TIMEOUT", "8 tries")

    _cut = False

    async def set_mode(self, key: VehicleKey, mode: str) -> None:
        await self._answer(key, mode)
        self.state[key.sysid]["mode"] = MODES[mode]

    async def arm(self, key: VehicleKey, arm: bool = True) -> None:
        await self._answer(key, "arm" if arm else "disarm")
        self.state[key.sysid]["armed"] = arm

    async def takeoff(self, key: VehicleKey, altitude_m: float) -> None:
        await self._answer(key, "takeoff")
        self.state[key.sysid]["target"] = altitude_m
        if self.cut_at == "climb" and all(self.state[s]["target"] for s in (3, 4)):
            self.quiet.add(1)  # both accepted, then quiet before they were seen climbing


async def _preflight(
    cut_at: str,
    back_after_s: float | None,
    climb_timeout_s: float = 60.0,
    cut: tuple[int, ...] = (1,),
) -> tuple[FakeNet, list[str]]:
    net = FakeNet(cut_at, back_after_s, cut)
    said: list[str] = []
    feed = asyncio.ensure_future(net.run())
    try:
        async with asyncio.timeout(30):  # less than the climb's 60 s: an early failure
            await preflight(
                net,  # type: ignore[arg-type]
                net.keys,
                30.0,
                say=said.append,
                climb_timeout_s=climb_timeout_s,
                outage=POLICY,
            )
    finally:
        feed.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await feed
    return net, said


def _sent(net: FakeNet, step: str) -> dict[int, int]:
    return {s: sum(1 for c in net.calls if c == (s, step)) for s in (1, 2, 3, 4)}


async def test_a_link_heard_again_within_the_bound_gets_the_step_again_and_flies() -> None:
    net, _ = await _preflight("GUIDED", back_after_s=0.8)
    assert _sent(net, "GUIDED") == {1: 1, 2: 1, 3: 2, 4: 2}  # sent again to link 1's
    assert all(st["armed"] and st["alt"] >= 27.0 for st in net.state.values()), net.state


async def test_a_link_quiet_past_the_bound_fails_the_arming_naming_the_link() -> None:
    with pytest.raises(PreflightError) as info:
        await _preflight("arm", back_after_s=None)
    msg = str(info.value)
    assert msg.startswith("link 1 (udpout:127.0.0.1:14551): vehicle(s) 3, 4 silent for "), msg
    assert "during arming, longer than the outage bound (1.5 s, --outage-lost-after)" in msg
    assert msg.endswith("; the others were disarmed, none took off") and msg.count("link 1") == 1
    assert "no answer" not in msg  # not one "no answer" per vehicle


async def test_a_link_quiet_through_the_climb_fails_at_the_bound_not_the_climb_timeout() -> None:
    with pytest.raises(PreflightError) as info:
        await _preflight("climb", back_after_s=None, climb_timeout_s=60.0)
    msg = str(info.value)
    assert "link 1 (udpout:127.0.0.1:14551): vehicle(s) 3, 4 silent for" in msg, msg
    assert "during the climb" in msg and msg.endswith("; the fleet is holding"), msg


async def test_every_link_quiet_together_is_one_group_all_links() -> None:
    """Both links quiet at once (the ground station's own reception): one line for "all
    links" and its four vehicles, not one per link or per vehicle."""
    with pytest.raises(PreflightError) as info:
        await _preflight("GUIDED", back_after_s=None, cut=(0, 1))
    msg = str(info.value)
    assert msg.startswith("all links: vehicle(s) 1, 2, 3, 4 silent for "), msg
    assert "during the switch to GUIDED" in msg and msg.endswith("; no vehicle was armed"), msg


async def _upload(back_after_s: float | None, monkeypatch: pytest.MonkeyPatch) -> list[list[int]]:
    """The fallback upload of the four vehicles (``prepare_failsafe`` faked: link 1 goes quiet
    during the first one and its two uploads fail "no answer"); the sysids of each call."""
    from gcs_alliance.missionproto.protocol import UploadReport
    from gcs_alliance.orchestrator import preflight_outage

    net = FakeNet("never", back_after_s=None)
    calls: list[list[int]] = []

    async def prepare(_: Any, sysids: Any, __: Any, *, refs: Any, **kw: Any) -> Any:
        calls.append(list(sysids))
        first = len(calls) == 1
        if first:
            net.quiet.add(1)
            if back_after_s is not None:
                asyncio.get_running_loop().call_later(back_after_s, net.quiet.discard, 1)
            await asyncio.sleep(0.4)  # the items' retries, shortened
        return {
            k: UploadReport(k, s, ok=not (first and k.link == 1), error="no MISSION_REQUEST")
            for k, s in zip(refs, sysids, strict=True)
        }

    monkeypatch.setattr(preflight_outage, "prepare_failsafe", prepare)
    feed = asyncio.ensure_future(net.run())
    try:
        async with asyncio.timeout(30):
            while not all(net.fleet.get(k).rx for k in net.keys):  # discovered, as in a run
                await asyncio.sleep(TELEMETRY_S)
            reports = await preflight_outage.prepare_failsafe_riding_out(
                net,  # type: ignore[arg-type]
                SimpleNamespace(sysids=(1, 2, 3, 4)),  # type: ignore[arg-type]
                net.keys,
                POLICY,
                policy=None,  # type: ignore[arg-type]
                geodesy="flat",
                earth_radius_m=6371e3,
            )
    finally:
        feed.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await feed
    assert sorted(k.sysid for k, r in reports.items() if r.ok) == [1, 2, 3, 4]
    return calls


async def test_a_fallback_upload_on_a_quiet_link_is_sent_again_once_it_is_heard(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    assert await _upload(0.8, monkeypatch) == [[1, 2, 3, 4], [3, 4]]


async def test_a_fallback_upload_on_a_link_quiet_past_the_bound_names_the_link(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from gcs_alliance.errors import FleetError

    with pytest.raises(FleetError) as info:
        await _upload(None, monkeypatch)
    msg = str(info.value)
    assert msg.startswith("fallback not ready on 2 vehicle(s): link 1 (udpout:127.0.0.1:14551)")
    assert "vehicle(s) 3, 4 silent for" in msg and "during the fallback upload" in msg, msg

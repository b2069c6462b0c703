"""The life cycle fed from a real Fleet (orchestrator/lifecycle.py), no sockets: the telemetry
that moves a vehicle, when it is out, and that a vehicle back is prepared exactly once."""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.phases import Event
from gcs_alliance.fleet.lifecycle import Life
from gcs_alliance.fleet.state import Fleet, FleetConfig, VehicleKey, VehicleRef
from gcs_alliance.orchestrator.lifecycle import Lives

GUIDED, RTL = 4, 6  # ArduCopter custom modes
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class FakeNet:
    """What Lives reads of a Network: the fleet, the clock, the stale threshold."""

    def __init__(self) -> None:
        self.fleet = Fleet(FleetConfig(position_source="local"))
        self.t = 100.0
        self.config = SimpleNamespace(stale_after_s=3.0)

    def now(self) -> float:
        return self.t

    def link(self, link_id: int) -> Any:
        return SimpleNamespace(url=f"udpout:127.0.0.1:{14550 + link_id}")


def _telemetry(
    net: FakeNet, sysid: VehicleRef, mode: int = GUIDED, armed: bool = True, mav_type: int = 2
) -> None:
    """Telemetry of one vehicle (a sysid, or its key when two links share the sysid)."""
    v = net.fleet.get(sysid)
    hb = mavlink.MAVLink_heartbeat_message(mav_type, 3, ARMED if armed else 0, mode, 4, 3)
    v.record("HEARTBEAT", hb, net.t)
    v.record("SYS_STATUS", mavlink.MAVLink_sys_status_message(*[0] * 13), net.t)
    lp = mavlink.MAVLink_local_position_ned_message(int(net.t * 1000), 0, 0, -30, 0, 0, 0)
    v.record("LOCAL_POSITION_NED", lp, net.t)


def _lives(
    mav_type: int = 2,
    mode: int = GUIDED,
    links: tuple[tuple[int, ...], ...] = ((1, 2),),
    ids: Sequence[int] | None = None,
    labels: Sequence[str] | None = None,
) -> tuple[FakeNet, Lives, list[Event], list[Any]]:
    """Vehicles of MAV_TYPE ``mav_type`` (2 quadrotor) in custom mode ``mode``, armed;
    ``links``: the sysids on each link (link 0, 1, ...), two on one by default; ``ids`` and
    ``labels``: each row's id in the mission and its label (default: the sysids)."""
    net = FakeNet()
    for link, sysids in enumerate(links):
        for s in sysids:
            net.fleet.add(link, s, 1, ("127.0.0.1", 5760 + 100 * link + s), net.t)
            _telemetry(net, VehicleKey(link, s), mode, mav_type=mav_type)
    events: list[Event] = []
    spawned: list[Any] = []

    def spawn(coro: Any) -> None:
        spawned.append(coro)
        coro.close()  # not run: the test checks only that it was started

    keys = [VehicleKey(link, s) for link, sysids in enumerate(links) for s in sysids]
    lives = Lives(
        net,  # type: ignore[arg-type]
        keys,
        altitude_m=30.0,
        stale_after_s=3.0,
        lost_after_s=5.0,
        climb_timeout_s=10.0,
        log=events.append,
        spawn=spawn,
        ids=ids,
        labels=labels,
    )
    return net, lives, events, spawned


def _flying(net: FakeNet, lives: Lives, t: float) -> None:
    lives.observe_tick(t, np.array([t, t]), t, np.array([True, True]))
    lives.in_formation[:] = True
    lives.observe(t, [0, 1])


def test_start_to_formation_then_a_mode_change_by_someone_else_is_out_at_once() -> None:
    net, lives, events, spawned = _lives()
    _flying(net, lives, 0.0)
    assert lives.states == [Life.IN_FORMATION] * 2
    kinds = [e.kind for e in events if e.data["sysid"] == 1]
    assert kinds == ["life_ready", "life_guided", "life_in_formation"]
    events.clear()
    # another GCS switched 2 to RTL: the heartbeat alone takes it out, before any tick
    _telemetry(net, 2, mode=RTL)
    lives.on_status(1, 3.2)
    assert lives.states[1] is Life.LEFT and lives.out[1] and not lives.in_formation[1]
    (e,) = events
    assert (e.kind, e.time, e.data["reason"]) == ("life_left", 3.2, "mode changed to RTL")
    # the same heartbeat again changes nothing (and is not read again)
    lives.on_status(1, 3.3)
    assert len(events) == 1
    # put back in GUIDED by the operator: back, and one preparation started
    _telemetry(net, 2, mode=GUIDED)
    assert spawned == []
    lives.on_status(1, 9.0)
    assert lives.states[1] is Life.BACK and lives.out[1]
    assert len(spawned) == 1


def test_a_link_drop_in_vehicle_time_is_stale_then_lost_then_back_and_prepared_once() -> None:
    net, lives, events, spawned = _lives()
    _flying(net, lives, 0.0)
    events.clear()
    # vehicle 2's last position stays at mission time 10 while the fleet's goes on
    for t in (10.0, 13.5, 15.5, 16.0):
        lives.observe_tick(t, np.array([t, 10.0]), t, np.array([True, True]))
    assert [e.kind for e in events] == ["life_stale", "life_lost"]
    assert lives.out[1] and not lives.out[0]
    # its link is back: fresh samples
    lives.observe_tick(36.0, np.array([36.0, 36.0]), 36.0, np.array([True, True]))
    assert lives.states[1] is Life.BACK and events[-1].data["reason"] == "link restored"
    lives.observe_tick(36.1, np.array([36.1, 36.1]), 36.1, np.array([True, True]))
    assert len(spawned) == 1  # prepared once, not at every tick
    # prepared: the loop re-admits it, and it is in the formation again
    lives.prepared.add(1)
    lives.admitted(1, 37.0)
    assert lives.states[1] is Life.IN_FORMATION and not lives.out[1]


def test_a_reboot_is_out_until_prepared_even_when_it_looks_ready() -> None:
    net, lives, events, spawned = _lives()
    _flying(net, lives, 0.0)
    net.fleet.get(1).guard.reboots += 1
    lives.observe_tick(5.0, np.array([5.0, 5.0]), 5.0, np.array([True, True]))
    assert [e.kind for e in events[-2:]] == ["life_rebooted", "life_back"]
    assert lives.out[0] and len(spawned) == 1

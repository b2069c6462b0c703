"""Outages in the life cycle (orchestrator/lifecycle.py ``watch_outages``, fleet/outage.py), no
sockets: two vehicles of one link quiet together for longer than the loss time are an outage,
not two losses; heard again, they carry on; an outage past its bound loses them."""

from __future__ import annotations

import numpy as np

from gcs_alliance.fleet.lifecycle import Life
from gcs_alliance.fleet.outage import OutagePolicy
from tests.orchestrator.test_lives import _flying, _lives, _telemetry


def test_a_quiet_link_is_an_outage_and_its_vehicles_carry_on() -> None:
    net, lives, events, _ = _lives()
    _flying(net, lives, 0.0)
    events.clear()
    net.t += 6.0  # 6 s of silence from both: past the 5 s loss time
    assert not lives.watch_outages(0.1, net.t, np.array([0.0, 0.0]))
    assert [e.kind for e in events] == ["outage_start"]
    start = events[0]
    assert start.data["sysids"] == [1, 2] and start.data["link"].startswith("link 0 (udpout:")
    assert start.data["duration_s"] == 6.0
    assert lives.covered.tolist() == [True, True]
    lives.observe(0.1, [0, 1])  # their machines see nothing happen
    assert lives.states == [Life.IN_FORMATION] * 2 and not lives.out.any()
    arrays, ok, clock = lives.outage_view(net.fleet.snapshot(lives.keys, net.t), np.zeros(2))
    assert arrays.alive.tolist() == [True, True] and not arrays.fresh.any()
    assert ok.tolist() == [True, True] and clock.tolist() == [True, True]
    # both heard again (heartbeat and position): over, the whole fleet's (the clock moves on)
    net.t += 1.0
    for s in (1, 2):
        _telemetry(net, s)
    assert lives.watch_outages(0.1, net.t, np.array([7.0, 7.0]))
    assert [e.kind for e in events] == ["outage_start", "outage_end"]
    assert not lives.covered.any()
    lives.observe(0.1, [0, 1])
    assert lives.states == [Life.IN_FORMATION] * 2


def test_an_outage_past_its_bound_loses_the_vehicles() -> None:
    net, lives, events, _ = _lives()
    lives.outages.policy = OutagePolicy(lost_after_s=10.0)
    _flying(net, lives, 0.0)
    events.clear()
    net.t += 4.0
    lives.watch_outages(0.1, net.t, np.zeros(2))
    net.t += 7.0  # 11 s in all
    lives.watch_outages(0.1, net.t, np.zeros(2))
    assert [e.kind for e in events] == ["outage_start", "outage_lost"]
    assert not lives.covered.any()
    lives.observe(0.1, [0, 1])
    assert lives.states == [Life.LOST] * 2 and lives.out.all()
    assert [e.kind for e in events][-2:] == ["life_lost", "life_lost"]


def test_one_vehicle_quiet_while_the_other_talks_is_lost_as_before() -> None:
    net, lives, events, _ = _lives()
    _flying(net, lives, 0.0)
    events.clear()
    for _ in range(6):
        net.t += 1.0
        _telemetry(net, 1)
        assert not lives.watch_outages(0.1, net.t, np.zeros(2))
    assert not lives.covered.any() and events == []
    lives.observe(0.1, [0, 1])
    assert lives.states == [Life.IN_FORMATION, Life.LOST]


def test_a_whole_fleet_on_two_links_gone_quiet_is_one_outage_per_link() -> None:
    """Four vehicles, two links: all quiet together is an outage of each link, not a third of
    "all links" with each vehicle in two (issue 11: each start, end and loss was logged
    twice); the loop is told once that the silence of every vehicle ended (it moves the
    mission clock on once), at the first link heard again."""
    net, lives, events, _ = _lives(links=((1, 2), (3, 4)))
    assert list(lives.outages.groups) == [
        "link 0 (udpout:127.0.0.1:14550)",
        "link 1 (udpout:127.0.0.1:14551)",
        "all links",
    ]
    lives.observe_tick(0.0, np.zeros(4), 0.0, np.ones(4, dtype=bool))
    lives.in_formation[:] = True
    lives.observe(0.0)
    events.clear()
    net.t += 6.0
    assert not lives.watch_outages(0.1, net.t, np.zeros(4))
    assert [(e.kind, e.data["sysids"]) for e in events] == [
        ("outage_start", [1, 2]),
        ("outage_start", [3, 4]),
    ]
    assert lives.covered.all()
    net.t += 1.0
    assert not lives.watch_outages(0.1, net.t, np.zeros(4))  # still quiet: nothing new
    for s in (1, 2):
        _telemetry(net, s)
    assert lives.watch_outages(0.1, net.t, np.array([7.0, 7.0, 0.0, 0.0]))  # link 0 back
    net.t += 0.5
    for s in (3, 4):
        _telemetry(net, s)
    assert not lives.watch_outages(0.1, net.t, np.full(4, 7.5))  # told once, not twice
    assert [e.kind for e in events] == ["outage_start"] * 2 + ["outage_end"] * 2
    assert [e.data["link"][:6] for e in events] == ["link 0", "link 1"] * 2
    assert not lives.covered.any()

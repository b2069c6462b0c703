"""The life cycle of ArduPlane vehicles (orchestrator/lifecycle.py): GUIDED is the mission's
mode; LOITER while the loop is paused (our hold) and TAKEOFF while we prepare a plane again
are ours too; the same modes set by anyone else take the plane out."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.phases import Event
from gcs_alliance.fleet.lifecycle import Life
from gcs_alliance.orchestrator.lifecycle import Lives
from tests.orchestrator.test_lives import FakeNet, _lives, _telemetry

GUIDED, LOITER, TAKEOFF = 15, 12, 13  # ArduPlane custom modes


def _plane(net: FakeNet, sysid: int, mode: int = GUIDED) -> None:
    _telemetry(net, sysid, mode, mav_type=mavlink.MAV_TYPE_FIXED_WING)


def _planes() -> tuple[FakeNet, Lives, list[Event]]:
    net, lives, events, _ = _lives(mavlink.MAV_TYPE_FIXED_WING, GUIDED)
    lives.observe_tick(0.0, np.array([0.0, 0.0]), 0.0, np.array([True, True]))
    lives.in_formation[:] = True
    lives.observe(0.0, [0, 1])
    return net, lives, events


def test_arduplane_in_guided_is_in_formation() -> None:
    net, lives, _ = _planes()
    assert net.fleet.get(1).mode == "GUIDED"
    assert lives.arduplane == [True, True]
    assert lives.states == [Life.IN_FORMATION] * 2


def test_loiter_of_our_hold_is_ours_and_anyone_elses_takes_it_out() -> None:
    net, lives, events = _planes()
    lives.holding = True  # the loop paused: the operator's hold is LOITER on a plane
    _plane(net, 1, LOITER)
    lives.observe(1.0, [0])
    assert lives.states[0] is Life.IN_FORMATION
    lives.holding = False
    _plane(net, 2, LOITER)  # not ours: someone else put it in LOITER
    lives.observe(2.0, [1])
    assert lives.states[1] is Life.LEFT
    assert "mode changed to LOITER" in events[-1].data["reason"]


def test_takeoff_is_ours_only_while_we_prepare_the_plane() -> None:
    net, lives, _ = _planes()
    assert lives._guided(0, "TAKEOFF") is False
    lives._preparing.add(0)
    assert lives._guided(0, "TAKEOFF") is True
    assert lives._guided(0, "RTL") is False
    _plane(net, 2, TAKEOFF)
    lives.observe(1.0, [1])
    assert lives.states[1] is Life.LEFT

"""Issue 11 acceptance, items 2 and 3, over real UDP against the mock: mid-mission, vehicle 3's
own port sends one frame with a forward-jumped time_boot_ms (4e9 ms), 5 inf and 5 NaN
positions; the mission completes, no non-finite setpoint is sent, min separation > 6 m."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.phases import Event
from gcs_alliance.link.tlog import read_records
from tests.e2e.conftest import fly_on_swarm, paper

pytestmark = [pytest.mark.network, pytest.mark.slow]

VICTIM = 3


def _bad_frames() -> list[bytes]:
    mav = mavlink.MAVLink(None, srcSystem=VICTIM, srcComponent=1)
    out = [
        mavlink.MAVLink_local_position_ned_message(4_000_000_000, 0, 0, -50, 0, 0, 0).pack(mav),
        mavlink.MAVLink_global_position_int_message(
            4_000_000_000, 470000000, 80000000, 500000, 50000, 0, 0, 0, 0
        ).pack(mav),
    ]
    for bad in [math.inf] * 5 + [math.nan] * 5:
        out.append(mavlink.MAVLink_local_position_ned_message(1, bad, bad, bad, 0, 0, 0).pack(mav))
    return out


def test_one_jumped_clock_and_non_finite_positions_do_not_stall_the_mission(
    tmp_path: Path,
) -> None:
    injected: dict[str, float] = {}

    def inject(swarm: Any, e: Event) -> None:
        if e.kind == "task_started" and not injected:
            i = [v.sysid for v in swarm.vehicles].index(VICTIM)
            link = swarm._udp_of[i]  # the vehicle's own port: it passes the identity check
            for frame in _bad_frames():
                link.send(frame)
            injected["t"] = e.time

    result, _ = asyncio.run(fly_on_swarm(paper(), tmp_path, on_event=inject))
    assert injected, "no task started"
    s = result.summary
    assert result.completed and s["mission_completed"]
    assert s["min_separation_m"] > 6.0
    assert str(VICTIM) in s["final_speeds_mps"]
    # no non-finite setpoint left the ground station
    parser = mavlink.MAVLink(None)
    n = 0
    for _, frame in read_records(tmp_path / "flight.tlog"):
        m = parser.decode(bytearray(frame)) if frame[:1] == b"\xfd" else None
        if m is not None and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            n += 1
            vals = (m.vx, m.vy, m.vz, m.afx, m.afy, m.afz)
            assert all(math.isfinite(x) for x in vals)
    assert n > 0

"""Issue 4 acceptance under faults injected by the mock: a leader killed mid-task, 10 % loss
with 50 ms latency, and a vehicle that refuses to arm. The lossy flight also carries issue 11's
items 2 and 3 (bad telemetry): mid-mission, vehicle 3's own port sends one frame with a
forward-jumped time_boot_ms (4e9 ms), 5 inf and 5 NaN positions; the mission completes, no
non-finite setpoint is sent, min separation > 6 m. (One flight for both: each paper flight is
~40 s of wall at 20x; the injected frames go out on the vehicle's socket, past the mock's
loss and latency, so all of them reach the ground station.)"""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.phases import Event
from gcs_alliance.link.tlog import read_records
from gcs_alliance.orchestrator.preflight import PreflightError
from gcs_alliance.record.run import read_run
from tests.e2e.conftest import fly_on_swarm, paper

pytestmark = [pytest.mark.network, pytest.mark.slow]


def test_leader_killed_during_task_is_replaced_and_mission_completes(tmp_path: Path) -> None:
    killed: dict[str, float] = {}

    def kill_leader_of_a(swarm: Any, e: Event) -> None:
        if e.kind == "task_started" and e.data["objective"] == "A" and not killed:
            swarm.faults(4).set(die_at=swarm.sim_time + 5.0)  # 5 s into the task
            killed["mission_time"] = e.time + 5.0

    result, _ = asyncio.run(fly_on_swarm(paper(), tmp_path, on_event=kill_leader_of_a))
    assert killed, "alliance A (led by 4) never started its task"
    run = read_run(tmp_path)
    lost = next(e for e in run.events if e["kind"] == "vehicle_lost")
    assert lost["sysid"] == 4
    # Detected once its telemetry is 5 s of vehicle time old (the default lost threshold).
    assert killed["mission_time"] < lost["time_s"] <= killed["mission_time"] + 5.0 + 1.0
    elected = next(e for e in run.events if e["kind"] == "leader_elected" and e["previous"] == 4)
    assert elected["reason"] == "leader_lost"
    assert elected["time_s"] - lost["time_s"] <= 0.1 + 1e-9  # within one control period
    # The alliance keeps its formation: its two members (the ends of the 80 m line whose middle
    # was 4) are still two slots, 160 m, apart at the end of the task, within 10 m.
    done = next(e for e in run.events if e["kind"] == "task_done" and e["objective"] == "A")
    k = int(np.searchsorted(run.time, done["time_s"]))
    rows = [run.meta["sysids"].index(s) for s in done["members"]]
    assert 4 not in done["members"] and len(rows) == 2
    p = np.stack([run.vcol("north_m")[k, rows], run.vcol("east_m")[k, rows]], axis=1)
    assert abs(float(np.linalg.norm(p[0] - p[1])) - 160.0) < 10.0
    s = result.summary
    assert result.completed and s["mission_completed"]
    assert s["min_separation_m"] > 6.0
    assert "4" not in s["final_speeds_mps"] and len(s["final_speeds_mps"]) == 4


VICTIM = 3  # of the bad telemetry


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


def test_loss_latency_and_bad_telemetry_mission_completes_with_separation(
    tmp_path: Path,
) -> None:
    def degrade(swarm: Any) -> None:
        swarm.faults(None).set(loss=0.10, latency_s=0.05)

    injected: dict[str, float] = {}

    def inject(swarm: Any, e: Event) -> None:
        if e.kind == "task_started" and not injected:
            i = [v.sysid for v in swarm.vehicles].index(VICTIM)
            link = swarm._udp_of[i]  # the vehicle's own port: it passes the identity check
            for frame in _bad_frames():
                link.send(frame)
            injected["t"] = e.time

    result, swarm = asyncio.run(fly_on_swarm(paper(), tmp_path, setup=degrade, on_event=inject))
    assert injected, "no task started"
    s = result.summary
    assert result.completed and s["mission_completed"]
    assert s["min_separation_m"] > 6.0
    assert s["alliance_count_sequence"] == [1, 2, 1]
    assert str(VICTIM) in s["final_speeds_mps"]
    dropped = sum(swarm.counters(k)["dropped_by_fault"] for k in range(1, 6))
    assert dropped > 1000  # the faults really bit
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


def test_vehicle_that_refuses_to_arm_stops_the_preflight(tmp_path: Path) -> None:
    def empty_battery(swarm: Any) -> None:
        swarm.faults(3).set(battery_drain_per_s=1.0)  # flat in 1 s: "PreArm: Battery below minimum"

    with pytest.raises(PreflightError) as info:
        asyncio.run(fly_on_swarm(paper(), tmp_path, setup=empty_battery))
    message = str(info.value)
    assert "vehicle 3" in message and "MAV_CMD_COMPONENT_ARM_DISARM" in message
    assert "MAV_RESULT_FAILED" in message and "none took off" in message
    assert '"PreArm: Battery below minimum"' in message  # the vehicle's own reason

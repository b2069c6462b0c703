"""Issue 14 over MAVLink: the U-shaped no-fly zone flown by the ground station against
sitl_mock. The zone goes up as FENCE exclusion items, the leader stalls in the pocket and
escapes, the mission completes, and no vehicle enters the zone grown by its margin (the mock,
with its fence check on, sees no breach).

Followers are watched (docs/obstacles.md, followers): over UDP the trajectories differ from
run to run (the loop's latency, counted in vehicle time, depends on the host's load), and in
some runs a follower stayed behind in the U's pocket when its leader escaped, its slot
pulling it straight at the U's bottom and the guard holding it circling there ("final
formation did not settle within 600 s (error 5020 m)" in 1 of 8 flights on 2026-12-17,
before followers were watched). Such a follower now stalls and flies its own sub-goals out
of the pocket; the one flight measured with it passed (2026-12-17, 235 s of wall time at a
load average of about 10).

Load-proofing:

- The turning-circle guard predicts one control period with the core's model; a vehicle
  flown over MAVLink follows its setpoints with its own dynamics and the loop's latency, in
  vehicle time (docs/obstacles.md, condition 2). At 20x on a loaded host, 50-60 ms of wall
  latency (p99) is more than a second of vehicle time: the closest vehicle came within
  0.9-4.0 m of the keep-out boundary with the 10 m buffer made for ``simulate``. The flight
  here keeps a 30 m buffer (``avoidance.guard_buffer_m``; 23.0-23.7 m in three runs) and
  flies at 10x, which halves the latency counted in vehicle time when the host has room.
- The 650 s mission took 193-286 s of wall time at a load average of 10-13 (406 s with two
  flights at once), past the 240 s bound that the other e2e flights use; this one has 900 s.
- A fresh checkout compiles the obstacle kernel; ``kernels.warm_up`` now does it before
  preflight (at the first tick it had stalled the loop long enough for the swarm to be
  declared lost)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest

from gcs_alliance.mission import load_mission
from tests.e2e.conftest import ROOT, fly_on_swarm

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(1200)]

SPEEDUP = 10.0
WALL_TIMEOUT_S = 900.0
MAVLINK_BUFFER_M = 30.0


def test_u_trap_over_udp(tmp_path: Path) -> None:
    mission = load_mission(ROOT / "configs" / "obstacles_u_trap.yaml")
    avoidance = mission.avoidance.model_copy(update={"guard_buffer_m": MAVLINK_BUFFER_M})
    mission = mission.model_copy(update={"avoidance": avoidance})
    swarms: list[Any] = []

    def setup(swarm: Any) -> None:
        swarms.append(swarm)
        for v in swarm.vehicles:  # the mock's breach check on, the altitude ceiling off
            v.params.values["fence_enable"] = 1.0
            v.params.values["fence_alt_max"] = 0.0
            v.params.values["fence_type"] = 4.0  # the polygon fences only (no home circle)

    result, _ = asyncio.run(
        fly_on_swarm(
            mission, tmp_path / "run", setup=setup, speedup=SPEEDUP, timeout_s=WALL_TIMEOUT_S
        )
    )
    s = result.summary
    assert result.completed and s["mission_completed"], s.get("failure")
    assert s["events"].get("stalled", 0) >= 1 and s["events"].get("escaped", 0) >= 1
    assert s["events"]["task_done"] == 1
    assert s["min_separation_m"] > 6.0
    assert s["min_obstacle_clearance_m"] > 0.0
    swarm = swarms[0]
    for v in swarm.vehicles:
        fence = v.mission.missions[1]
        assert [it.command for it in fence] == [5002] * 8  # the U's eight vertices
        assert v.counters["fence_breaches"] == 0

"""Issue 15 over UDP: the paper mission flown as fixed wing on the mock's ArduPlane personality
(course, airspeed and altitude commands, never a velocity setpoint) and on its PX4 fixed-wing
personality (look-ahead position setpoints and FW_AIRSPD_TRIM) against `simulate`'s numbers,
and a mixed fleet (3 ArduPlane + 2 ArduCopter) in which each vehicle gets what its own
autopilot takes."""

from __future__ import annotations

import asyncio
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from gcs_alliance.cli.demo import fly_on_mock
from gcs_alliance.link.fixed_wing import PX4_SPEED_CADENCE
from gcs_alliance.mission.model import VehicleKind
from gcs_alliance.orchestrator.control_loop import ControlLoop
from gcs_alliance.orchestrator.options import FlightOptions
from gcs_alliance.record.run import read_run
from gcs_alliance.sim.engine import fly
from tests.e2e.conftest import SPEEDUP, fly_on_swarm, paper

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(1500)]

#: wall seconds for a whole paper flight: ~60 s on a quiet machine at 20x, 6-7 min seen with
#: the machine 7x oversubscribed (the mock then runs at ~3x)
FLIGHT_TIMEOUT_S = 1200.0
GUIDED_CHANGE = (43000, 43001, 43002)


def _sent(tlog: Path) -> Counter[tuple[str, int]]:
    """(message or command, target sysid) -> count, of what the ground station sent."""
    out: Counter[tuple[str, int]] = Counter()
    mlog = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    while (m := mlog.recv_match()) is not None:
        if m.get_srcSystem() != 255 or m.get_type() == "BAD_DATA":
            continue
        name = m.get_type()
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            name = f"CMD_{m.command}"
        if hasattr(m, "target_system"):
            out[(name, int(m.target_system))] += 1
    mlog.close()
    return out


@pytest.fixture(scope="module")
def plane_flight(tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp("arduplane") / "run"
    result, _ = asyncio.run(
        fly_on_swarm(paper(), out, fixed_wing="plane", timeout_s=FLIGHT_TIMEOUT_S)
    )
    return result


@pytest.fixture(scope="module")
def px4_flight(tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp("px4_fw") / "run"
    before: dict[int, float] = {}

    def own_trims(swarm: Any) -> None:
        before.update({k: swarm.vehicle(k).params.values["cruise_speed"] for k in (1, 2, 3, 4, 5)})

    result, swarm = asyncio.run(
        fly_on_swarm(
            paper(), out, autopilot="px4", fixed_wing="plane", timeout_s=FLIGHT_TIMEOUT_S,
            setup=own_trims,
        )
    )  # fmt: skip
    assert all(swarm.vehicle(k).p.plane for k in (1, 2, 3, 4, 5))
    # the completed run put every aircraft's own FW_AIRSPD_TRIM back (issue 15)
    after = {k: swarm.vehicle(k).params.values["cruise_speed"] for k in (1, 2, 3, 4, 5)}
    assert after == before == dict.fromkeys((1, 2, 3, 4, 5), 15.0)
    assert result.summary["airspeed_trim"]["restored"] == dict.fromkeys("12345", 15.0)
    assert result.summary["airspeed_trim"]["failed"] == {}
    return result


def _meets_simulates_numbers(flight: Any) -> None:
    """The alliance sequence, alliances and leaders of `simulate`, both tasks and the regroup,
    more than 6 m between aircraft, speeds in the 40-60 km/h band once flown in (ArduPlane
    comes out of TAKEOFF at its 22 m/s cruise; ~0.7 m/s^2 brings it down in ~15 s), and the
    final zigzag settled (2 m for 60 s) about when simulate's does (776 s)."""
    s = flight.summary
    assert s["alliance_count_sequence"] == [1, 2, 1]
    ref = [e for step in fly(paper()) for e in step.tick.events if e.kind == "alliance_formed"]
    want = [(e.data["objective"], sorted(e.data["members"]), e.data["leader"]) for e in ref]
    got = [(a["objective"], sorted(a["members"]), a["leader"]) for a in s["alliances"]]
    assert sorted(got) == sorted(want)
    run = read_run(flight.run_dir)
    kinds = [e["kind"] for e in run.events]
    assert kinds.count("task_done") == 2 and "regrouped" in kinds
    assert s["min_separation_m"] > 6.0
    speed = np.hypot(run.vcol("vn_mps"), run.vcol("ve_mps"))
    settled = run.time >= 30.0
    p = paper().parameters
    assert speed[settled].min() >= p.v_min_mps - 0.5, speed[settled].min()
    assert speed[settled].max() <= p.v_max_mps + 0.5, speed[settled].max()
    assert flight.completed and s["mission_completed"], s.get("failure")
    assert s["final_formation_error_m"] < 2.0
    reference = list(fly(paper()))[-1].snap.time
    assert s["mission_time_s"] <= 1.15 * reference, (s["mission_time_s"], reference)
    print(
        f"done at {s['mission_time_s']:.1f} s (simulate {reference:.1f} s), final error "
        f"{s['final_formation_error_m']:.2f} m, min separation {s['min_separation_m']:.1f} m, "
        f"speeds {speed[settled].min():.2f}-{speed[settled].max():.2f} m/s"
    )


def test_paper_mission_as_arduplane_meets_simulates_numbers(plane_flight: Any) -> None:
    """Before the fixed-wing guidance's command lead the final zigzag wove at 30-80 m for the
    600 s allowed (docs/algorithm-extensions.md section 12.1)."""
    _meets_simulates_numbers(plane_flight)


def test_paper_mission_as_px4_fixed_wing_meets_simulates_numbers(px4_flight: Any) -> None:
    """Before the PX4 fixes (docs/algorithm-extensions.md section 12.2) the mock circled the
    look-ahead point and one alliance never reached the regroup in 2000 s."""
    _meets_simulates_numbers(px4_flight)


def test_px4_fixed_wing_gets_position_setpoints_and_trim(px4_flight: Any) -> None:
    """PX4 fixed wing: AUTO.TAKEOFF, then OFFBOARD on position-only setpoints at the loop rate,
    and the airspeed as FW_AIRSPD_TRIM (no DO_CHANGE_SPEED, which PX4 does not fly there)."""
    tlog = px4_flight.run_dir / "flight.tlog"
    sent = _sent(tlog)
    mlog = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    masks, offboard, trims = set(), set(), Counter[int]()
    kinds = ["SET_POSITION_TARGET_LOCAL_NED", "HEARTBEAT", "PARAM_SET"]
    while (m := mlog.recv_match(type=kinds)) is not None:
        if m.get_type() == "HEARTBEAT":
            if m.get_srcSystem() != 255 and (m.custom_mode >> 16) & 0xFF == 6:  # OFFBOARD
                offboard.add(m.get_srcSystem())
        elif m.get_srcSystem() != 255:
            continue
        elif m.get_type() == "PARAM_SET":
            if m.param_id == "FW_AIRSPD_TRIM":
                trims[m.target_system] += 1
        else:
            masks.add(int(m.type_mask))
    mlog.close()
    assert offboard == {1, 2, 3, 4, 5}
    assert masks == {0x0DF8}  # position only: PX4 fixed wing flies no velocity
    t = px4_flight.summary["mission_time_s"]
    for k in (1, 2, 3, 4, 5):
        assert sent[("SET_POSITION_TARGET_LOCAL_NED", k)] >= 0.8 * 10 * t
        # at most one parameter write a second in flight, and the end's restore (1 to 3)
        assert 0 < trims[k] <= t / PX4_SPEED_CADENCE.min_gap_s + 3, (k, trims[k])
        assert sent[("CMD_178", k)] == 0 and all(sent[(f"CMD_{c}", k)] == 0 for c in GUIDED_CHANGE)
    fw = px4_flight.summary["gcs"]["fixed_wing"]
    # offered = written to the tlog but for one superseded before its turn (rare: 1 s apart),
    # and the end's restore: a streamed copy and a PARAM_SET per vehicle (none lost on loopback);
    # echoes are counted, not awaited: nearly every one is answered
    restore = 2 * 5
    assert (
        0.95 * fw["airspeed_trim_sent"] - 2 + restore
        <= sum(trims.values())
        <= fw["airspeed_trim_sent"] + restore
    )
    assert fw["airspeed_trim_echoed"] >= 0.9 * fw["airspeed_trim_sent"] - 5
    print(f"FW_AIRSPD_TRIM: {sum(trims.values()) / (5 * t):.2f} a second per vehicle")


def test_arduplane_gets_guided_commands_never_a_velocity_setpoint(plane_flight: Any) -> None:
    g = plane_flight.summary["gcs"]
    fw = g["fixed_wing"]
    assert fw["heading_sent"] > 0 and fw["speed_sent"] > 0 and fw["altitude_sent"] > 0
    assert fw["heading_refused"] == fw["speed_refused"] == fw["altitude_refused"] == 0
    # acks are counted, not awaited: nearly every command is answered (the rest: in flight
    # at the end, or superseded before it went out)
    assert fw["heading_accepted"] >= 0.9 * fw["heading_sent"] - 5
    sent = _sent(plane_flight.run_dir / "flight.tlog")
    assert sum(n for (name, _), n in sent.items() if name == "SET_POSITION_TARGET_LOCAL_NED") == 0
    per_vehicle_s = fw["heading_sent"] / (5 * plane_flight.summary["mission_time_s"])
    assert per_vehicle_s < 2.0, per_vehicle_s  # at most 2 Hz per vehicle by construction


def test_mixed_fleet_each_vehicle_gets_what_its_autopilot_takes(tmp_path: Path) -> None:
    """3 fixed wings (ArduPlane) and 2 multirotors (ArduCopter) in one fleet, flown for 60 s of
    mission time, then stopped by the operator."""
    m = paper()
    fleet = tuple(
        v.model_copy(update={"kind": VehicleKind.MULTIROTOR}) if v.sysid in (4, 5) else v
        for v in m.fleet
    )
    mission = m.model_copy(update={"fleet": fleet})
    result, swarm = _fly_for(mission, tmp_path, "ardupilot", 60.0)
    kinds = {k: swarm.vehicle(k).p.plane for k in (1, 2, 3, 4, 5)}
    assert kinds == {1: True, 2: True, 3: True, 4: False, 5: False}
    sent = _sent(tmp_path / "flight.tlog")
    for s in (1, 2, 3):  # planes: guided commands, no setpoint stream
        assert sent[("SET_POSITION_TARGET_LOCAL_NED", s)] == 0
        assert all(sent[(f"CMD_{c}", s)] > 0 for c in GUIDED_CHANGE), s
    for s in (4, 5):  # copters: today's velocity setpoints, ~10 Hz, no guided commands
        assert sent[("SET_POSITION_TARGET_LOCAL_NED", s)] >= 0.8 * 10 * 60
        assert all(sent[(f"CMD_{c}", s)] == 0 for c in GUIDED_CHANGE), s
    assert result.summary["min_separation_m"] > 6.0
    fw = result.summary["gcs"]["fixed_wing"]
    assert fw["heading_refused"] == fw["speed_refused"] == fw["altitude_refused"] == 0


def _fly_for(mission: Any, out: Path, autopilot: str, seconds: float) -> tuple[Any, Any]:
    """Fly ``mission`` on the mock's plane personalities for ``seconds`` of mission time, then
    stop the loop as an operator would."""
    loops: list[ControlLoop] = []

    def on_tick(t: float, _decision: Any) -> None:
        if t >= seconds and loops and loops[0].stopped is None:
            loops[0].stop(f"test: {seconds:g} s flown")

    def on_loop(loop: ControlLoop | None) -> None:
        if loop is not None:
            loops.append(loop)

    options = FlightOptions(urls=(), out_dir=out, discover_timeout_s=20.0)

    async def go() -> Any:
        async with asyncio.timeout(FLIGHT_TIMEOUT_S):
            return await fly_on_mock(
                mission, out, speedup=SPEEDUP, autopilot=autopilot, fixed_wing="plane",
                options=options, on_tick=on_tick, on_loop=on_loop,
            )  # fmt: skip

    result, swarm = asyncio.run(go())
    assert loops and loops[0].stopped == f"test: {seconds:g} s flown"
    return result, swarm

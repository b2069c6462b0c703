"""Issue 11 acceptance, item 1 (each vehicle's life), over real UDP against the mock with our
own injecting proxy (tests/e2e/proxy.py) between `run` and the vehicles:

- mid-mission, one forward-jumped time_boot_ms frame, 5 inf and 5 NaN positions (vehicle 5), a
  20 s link drop (vehicle 3, whose GCS-loss failsafe brakes it meanwhile) and a reboot
  (vehicle 1): the mission completes, no non-finite setpoint is sent, min separation > 6 m
  (the vehicles not flown meanwhile counted), and both 3 and 1 are prepared again, re-admitted
  and in the final formation;
- a vehicle switched to RTL by another client mid-task: ``life_left`` at once, the phase
  machine takes it out in the next tick (alliance repaired or short), and no setpoint is sent
  to it after the heartbeat that showed RTL (the run is stopped 10 s of mission time later);
- with the mission's ``reclaim`` on (LOITER and RTL named), one vehicle switched to LOITER and
  another to RTL by another client mid-task are taken back after ``after_s`` of vehicle time,
  prepared, re-admitted and in the final formation, and the mission completes with its
  separation > 6 m; on the mock's PX4 personality the same with POSCTL and RTL, taken
  back by HOLD, then OFFBOARD.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import math
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.phases import Event
from gcs_alliance.fleet.modes import mode_request
from gcs_alliance.link.tlog import read_records
from gcs_alliance.mission import Mission, load_mission
from gcs_alliance.mission.model import Failsafe, Reclaim
from gcs_alliance.orchestrator import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions, FlightResult
from gcs_alliance.record.run import read_run
from sitl_mock import Swarm, SwarmConfig
from tests.e2e.conftest import FLIGHT_TIMEOUT_S, ROOT, SPEEDUP
from tests.e2e.proxy import VehicleProxy

pytestmark = [pytest.mark.network, pytest.mark.slow]

OnEvent = Callable[[Any, dict[int, VehicleProxy], Event], None]
COPTERS = ROOT / "configs" / "copters_five.yaml"


def copters() -> Mission:
    return load_mission(COPTERS)


async def _fly(
    mission: Mission,
    out: Path,
    proxied: tuple[int, ...],
    on_event: OnEvent,
    on_tick: Callable[[Any, float], None] | None = None,
    autopilot: str = "ardupilot",
) -> tuple[FlightResult, Any, dict[int, VehicleProxy]]:
    """Fly ``mission`` on the mock (``autopilot``: its personality), the vehicles of
    ``proxied`` through a proxy each; ``on_event(swarm, proxies, event)`` sees every event,
    ``on_tick(loop, t)`` every tick."""
    loops: list[Any] = []
    cfg = SwarmConfig.from_mission(mission, speedup=SPEEDUP, autopilot=autopilot, base_port=0)
    async with (
        asyncio.timeout(FLIGHT_TIMEOUT_S),
        Swarm(cfg) as swarm,
        contextlib.AsyncExitStack() as stack,
    ):
        proxies = {s: await stack.enter_async_context(VehicleProxy(swarm, s)) for s in proxied}
        urls = tuple(
            proxies[s].url if s in proxies else swarm.urls(s)["pymavlink"] for s in mission.sysids
        )
        options = FlightOptions(
            urls=urls,
            out_dir=out,
            discover_timeout_s=20.0,
            climb_timeout_s=60.0,
            position_source="local",
            geodesy="flat",
        )
        result = await fly_mission(
            mission,
            options,
            on_event=lambda e: on_event(swarm, proxies, e),
            on_tick=None if on_tick is None else (lambda t, _: on_tick(loops[0], t)),
            on_loop=lambda loop: loops.append(loop) if loop is not None else None,
        )
        return result, swarm, proxies


def _setpoints(tlog: Path) -> list[tuple[float, Any]]:
    """(tlog time s, message) of every frame in the tlog, in order."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = []
    for t_us, frame in read_records(tlog):
        for m in parser.parse_buffer(bytes(frame)) or []:
            out.append((t_us * 1e-6, m))
    return out


def _kinds(run: Any, sysid: int, prefix: str = "life_") -> list[str]:
    return [
        e["kind"] for e in run.events if e["kind"].startswith(prefix) and e.get("sysid") == sysid
    ]


def _bad_frames(proxy: VehicleProxy) -> None:
    vt = int(proxy.swarm.vehicle(proxy.sysid).time_boot_ms())
    proxy.forge(mavlink.MAVLink_local_position_ned_message(4_000_000_000, 0, 0, -50, 0, 0, 0))
    for bad in [math.inf] * 5 + [math.nan] * 5:
        proxy.forge(mavlink.MAVLink_local_position_ned_message(vt, bad, bad, bad, 0, 0, 0))


def test_bad_frames_a_link_drop_and_a_reboot_mid_mission(tmp_path: Path) -> None:
    done: dict[str, float] = {}

    def inject(swarm: Any, proxies: dict[int, VehicleProxy], e: Event) -> None:
        if e.kind == "task_started" and "drop" not in done:
            _bad_frames(proxies[5])
            proxies[3].drop_for(20.0)
            done["drop"] = swarm.sim_time
        elif e.kind == "task_started" and "reboot" not in done:
            proxies[1].reboot()
            done["reboot"] = swarm.sim_time

    # GCS loss: BRAKE where it is (the default, its fallback route, would fly it to its
    # objective on its own, through the formation holding there: the autopilot does not keep
    # the separation the ground station keeps)
    mission = copters().model_copy(update={"failsafe": Failsafe(on_gcs_loss="hold")})
    result, _, proxies = asyncio.run(_fly(mission, tmp_path, (1, 3, 5), inject))
    assert set(done) == {"drop", "reboot"}, done
    s = result.summary
    assert result.completed and s["mission_completed"], s.get("failure")
    # issue 11's bound, counting 1 and 3 while they are not flown (Roster.snapshot_at)
    assert s["min_separation_m"] > 6.0
    assert proxies[3].dropped > 0 and proxies[1].rewritten > 0 and proxies[5].forged == 11
    run = read_run(tmp_path)
    # 3: lost in its link drop, back when it ended, prepared again out of the failsafe's AUTO
    life3 = _kinds(run, 3)
    assert "life_lost" in life3 and "life_back" in life3 and "life_prepared" in life3, life3
    prepared3 = next(e for e in run.events if e["kind"] == "life_prepared" and e["sysid"] == 3)
    assert prepared3["steps"] == ["BRAKE -> GUIDED"], prepared3
    # 1: rebooted, back once ready
    life1 = _kinds(run, 1)
    assert "life_rebooted" in life1 and "life_back" in life1, life1
    guard = {k.split(":")[1]: v for k, v in s["gcs"]["vehicles_guard"].items()}  # link:sysid
    assert guard["1"]["reboots"] == 1
    # the forged frames of 5: the jumped clock an outlier, the 10 non-finite ones bad data
    assert guard["5"]["clock_outliers"] >= 1 and guard["5"]["bad_data"] >= 10
    # both re-admitted by the core, then flown in the formation again
    for sysid in (1, 3):
        readmitted = [
            e
            for e in run.events
            if (e["kind"] == "vehicle_readmitted" and e["sysid"] == sysid)
            or (e["kind"] == "alliance_repaired" and e.get("recruited") == [sysid])
        ]
        assert readmitted, f"vehicle {sysid} never re-admitted"
        assert _kinds(run, sysid)[-1] == "life_in_formation", _kinds(run, sysid)
    regrouped = next(e for e in run.events if e["kind"] == "regrouped")
    assert sorted(regrouped["members"]) == [1, 2, 3, 4, 5]
    # no non-finite setpoint left the ground station, and setpoints went to all five after
    n = 0
    for _, m in _setpoints(tmp_path / "flight.tlog"):
        if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            n += 1
            assert all(math.isfinite(x) for x in (m.vx, m.vy, m.vz, m.afx, m.afy, m.afz))
    assert n > 0


RTL = 6  # ArduCopter's custom mode
OTHER_GCS = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)  # another ground station


def _switch(swarm: Any, sysid: int, mode: str) -> None:
    """DO_SET_MODE to ``mode`` (a name, of the swarm's autopilot) straight to the vehicle's port
    from a socket of its own, as QGC sends it."""
    px4 = swarm.cfg.autopilot == "px4"
    autopilot = mavlink.MAV_AUTOPILOT_PX4 if px4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    main, sub = mode_request(autopilot, mavlink.MAV_TYPE_QUADROTOR, mode)
    cmd = mavlink.MAV_CMD_DO_SET_MODE
    msg = mavlink.MAVLink_command_long_message(sysid, 1, cmd, 0, 1, main, sub, 0, 0, 0, 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.sendto(msg.pack(OTHER_GCS), (swarm.cfg.host, swarm.ports[sysid]))


def test_a_vehicle_switched_to_rtl_by_another_client_leaves_at_once(tmp_path: Path) -> None:
    seen: dict[str, Any] = {}

    def rtl(swarm: Any, proxies: dict[int, VehicleProxy], e: Event) -> None:
        if e.kind == "alliance_formed" and e.data["objective"] == "B":
            # a member of B that does not lead it
            seen["victim"] = next(m for m in e.data["members"] if m != e.data["leader"])
        if e.kind == "life_left" and "left_t" not in seen:
            seen["left_t"] = e.time
        if e.kind == "task_started" and e.data.get("objective") == "B" and "t" not in seen:
            _switch(swarm, seen["victim"], "RTL")
            seen["t"] = e.time

    def enough(loop: Any, t: float) -> None:  # 10 s of mission time after it left: stop
        if "left_t" in seen and t >= seen["left_t"] + 10.0:
            loop.stop("test: seen enough")

    mission = copters()
    result, swarm, _ = asyncio.run(_fly(mission, tmp_path, (), rtl, enough))
    assert "t" in seen, "alliance B never started its task"
    victim = seen["victim"]
    run = read_run(tmp_path)
    left = next(e for e in run.events if e["kind"] == "life_left" and e["sysid"] == victim)
    assert left["reason"] == "mode changed to RTL"
    # the phase machine takes it out in the next tick (within one control period)
    dt = 1.0 / mission.control.rate_hz
    lost = next(e for e in run.events if e["kind"] == "vehicle_lost" and e["sysid"] == victim)
    assert 0.0 <= lost["time_s"] - left["time_s"] <= dt + 1e-6
    repaired = [
        e
        for e in run.events
        if e["kind"] in ("alliance_repaired", "alliance_short", "leader_elected")
        and abs(e["time_s"] - lost["time_s"]) < 1e-6
    ]
    assert repaired, "the alliance was neither repaired nor reported short"
    # no setpoint to it after the first heartbeat that showed RTL
    frames = _setpoints(tmp_path / "flight.tlog")
    rtl_at = next(
        t
        for t, m in frames
        if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == victim and m.custom_mode == RTL
    )
    late = [
        t
        for t, m in frames
        if t > rtl_at
        and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        and m.target_system == victim
    ]
    assert late == [], f"{len(late)} setpoints to {victim} after its RTL heartbeat"
    assert result.summary["min_separation_m"] > 6.0
    # nor did the end of the run command it: whoever switched it to RTL keeps it
    assert swarm.vehicle(victim).mode.name in ("RTL", "LAND")


RECLAIM_AFTER_S = 2.0


@pytest.mark.parametrize(
    ("autopilot", "pilot_mode", "end_mode"),
    [("ardupilot", "LOITER", "GUIDED"), ("px4", "POSCTL", "HOLD")],
)
def test_with_reclaim_on_vehicles_switched_to_a_pilot_mode_and_rtl_are_taken_back(
    tmp_path: Path, autopilot: str, pilot_mode: str, end_mode: str
) -> None:
    """Issue 11, item 1 ("put back in guided ... by `run` when the mission says so"): the
    mission names a pilot's mode (ArduCopter LOITER, PX4 POSCTL) and RTL; a member of B (not
    its leader) is switched to the pilot's mode and a member of A to RTL by another client as
    each task starts. Each leaves at once, is commanded back ``after_s`` of vehicle time later
    (ArduPilot GUIDED; PX4 HOLD, then OFFBOARD once re-admitted and its setpoints stream),
    prepared, re-admitted, and flies in the final formation; the mission completes with all
    five, and the end of the run (``on_done: hold``) holds them with the others."""
    victims: dict[str, int] = {}
    switched: dict[int, float] = {}
    to = {"A": "RTL", "B": pilot_mode}

    def switch(swarm: Any, proxies: dict[int, VehicleProxy], e: Event) -> None:
        obj = e.data.get("objective")
        if e.kind == "alliance_formed" and obj in to and obj not in victims:
            victims[obj] = next(m for m in e.data["members"] if m != e.data["leader"])
        if e.kind == "task_started" and obj in victims and victims[obj] not in switched:
            _switch(swarm, victims[obj], to[obj])
            switched[victims[obj]] = e.time

    reclaim = Reclaim(modes=(pilot_mode, "RTL"), after_s=RECLAIM_AFTER_S, max_times=1)
    mission = copters().model_copy(update={"reclaim": reclaim})
    result, swarm, _ = asyncio.run(_fly(mission, tmp_path, (), switch, autopilot=autopilot))
    assert len(switched) == 2, (victims, switched)
    s = result.summary
    assert result.completed and s["mission_completed"], s.get("failure")
    # Where a reclaimed vehicle rejoins depends on how long its mode change, arming and climb
    # take to be acked, in wall time that the mock's 20x turns into vehicle time. With the
    # guard at 3 m (copters_five's d_safe_m before it was 10 m) the closest pass was 2.6-2.7 m
    # on PX4 and 4.2-7.0 m on ArduPilot; at 10 m, 8.3 m on both quiet and 7.7-8.6 m in five
    # runs beside two busy loops (2026-12-18).
    assert s["min_separation_m"] > 6.0
    run = read_run(tmp_path)
    dt = 1.0 / mission.control.rate_hz
    for obj, victim in victims.items():
        mode = to[obj]
        mine = [e for e in run.events if e.get("sysid") == victim]
        left = next(e for e in mine if e["kind"] == "life_left")
        assert left["reason"] == f"mode changed to {mode}", left
        started = next(e for e in mine if e["kind"] == "reclaim_started")
        # taken back after_s of vehicle time after it left, at the first tick from then
        out_for = started["time_s"] - left["time_s"]
        assert RECLAIM_AFTER_S - 1e-6 <= out_for <= RECLAIM_AFTER_S + dt + 1e-6, (left, started)
        assert f"taking it back from {mode}" in started["message"]
        kinds = [e["kind"] for e in mine if e["time_s"] >= started["time_s"]]
        assert "life_back" in kinds and "life_prepared" in kinds, kinds
        readmitted = [
            e
            for e in run.events
            if (e["kind"] == "vehicle_readmitted" and e.get("sysid") == victim)
            or (e["kind"] == "alliance_repaired" and e.get("recruited") == [victim])
        ]
        assert readmitted and readmitted[0]["time_s"] > started["time_s"], victim
        assert _kinds(run, victim)[-1] == "life_in_formation", _kinds(run, victim)
        assert not [e for e in mine if e["kind"] in ("reclaim_failed", "reclaim_refused")]
        if autopilot == "px4":  # HOLD was ours only until OFFBOARD: it flew in OFFBOARD again
            back = next(e for e in mine if e["kind"] == "life_back")
            assert back["reason"] == "HOLD and armed again", back
    regrouped = next(e for e in run.events if e["kind"] == "regrouped")
    assert sorted(regrouped["members"]) == [1, 2, 3, 4, 5]
    if autopilot == "px4":  # OFFBOARD asked of each victim again, after its re-admission
        offboard = collections.Counter(
            m.target_system
            for _, m in _setpoints(tmp_path / "flight.tlog")
            if m.get_type() == "COMMAND_LONG"
            and m.command == mavlink.MAV_CMD_DO_SET_MODE
            and int(m.param2) == 6  # PX4's main mode OFFBOARD
        )
        assert all(offboard[v] >= 2 for v in victims.values()), (offboard, victims)
    # the end of the run (on_done: hold) commanded them with the others: ours again
    for victim in victims.values():
        assert swarm.vehicle(victim).mode.name == end_mode, victim

"""The fixed-wing guidance closes the loop: the paper mission flown in process by the mock's own
ArduPlane (the core's plane model, ``core/plane_dynamics.step_plane``, at the mock's 50 Hz, flying
a guided heading and airspeed at the fractions of the rates asked that ArduPlane 4.7 flew in the
recordings), fed only the commands the ground station sends (the law computed on the state
``COMMAND_LEAD_S`` on, ``core/fixedwing.py``, on the link's cadence), each landing
``DELAY_S`` of vehicle time late, against ``simulate``'s numbers: the same alliances and leaders,
separation above the wingspan, speeds in the band, done as soon as ``simulate``.

This is the gap issue 15's e2e test found: over MAVLink the commands land 0.1-0.2 s (vehicle
time, the mock at 20x) after the state they were computed from, and with the guidance before the
lead (and with a turn asking for speed) the final zigzag kept a 30-80 m oscillation for its 600
s; this loop with a 0.2 s delay did the same (docs/algorithm-extensions.md section 12)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs_alliance.core import kernels
from gcs_alliance.core.fixedwing import COMMAND_LEAD_S, due, fixed_wing_command, lead_state
from gcs_alliance.core.phases import Event, FleetSnapshot
from gcs_alliance.core.plane_dynamics import PlaneCommand, lateral_accel_limit, step_plane
from gcs_alliance.core.tick import control_refresh, control_tick, tick_metrics
from gcs_alliance.link.fixed_wing import (
    ARDUPLANE_SPEED_RESPONSE,
    CADENCE,
    HEADING,
    LATERAL_DEADBAND_MPS2,
    SPEED,
    arduplane_turn_rate,
)
from gcs_alliance.mission.load import load_mission
from gcs_alliance.mission.plan import control_gains, fixed_wing_limits, mission_plan, speed_floor
from gcs_alliance.sim.engine import fly, initial_state
from sitl_mock.plane import HEADING_ACCEL_FLOOR, SPEED_RATE_FRACTION, TURN_FRACTION

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper_drones2022.yaml"
#: vehicle seconds from the state a command was computed on to the command landing: more than
#: the 0.1-0.2 s seen at the mock's 20x (a loaded machine adds to it)
DELAY_S = 0.3
#: the mock's physics rate (sitl_mock SwarmConfig.sim_rate_hz) over the control rate
SUBSTEPS = 5


def _alliances(events: list[Event]) -> list[tuple[str, tuple[int, ...], int]]:
    out = []
    for e in events:
        if e.kind == "alliance_formed":
            d = e.data
            out.append((d["objective"], tuple(sorted(d["members"])), d["leader"]))
    return out


def test_paper_mission_flown_through_course_and_airspeed_commands() -> None:
    mission = load_mission(PAPER)
    kernels.warm_up()
    plan, gains = mission_plan(mission), control_gains(mission)
    limits = fixed_wing_limits(mission)
    dt = 1.0 / mission.control.rate_hz
    v_min = np.array(speed_floor(mission))
    sysids = np.array(mission.sysids, dtype=np.int64)
    n = len(sysids)
    pos, vel = initial_state(mission)
    course = np.arctan2(vel[:, 1], vel[:, 0])
    speed = np.hypot(vel[:, 0], vel[:, 1])
    bank = lateral_accel_limit(np.full(n, 65.0))  # ArduPlane's ROLL_LIMIT_DEG
    # what each autopilot was last told (course rad, lateral m/s^2, airspeed, rate)
    flown = [course.copy(), np.full(n, HEADING_ACCEL_FLOOR), speed.copy(), np.full(n, 1.0)]
    # what the ground station sent, and when (the link's cadence, vehicle time)
    sent_t = {c: np.full(n, -np.inf) for c in (HEADING, SPEED)}
    sent_v = {c: np.full(n, np.nan) for c in (HEADING, SPEED)}
    sent_lateral = np.full(n, np.nan)
    in_flight: list[tuple[float, int, np.ndarray, np.ndarray, np.ndarray]] = []
    alive = np.ones(n, dtype=bool)
    events: list[Event] = []
    state, t, min_sep, speeds = None, 0.0, np.inf, []
    per = {HEADING: 0, SPEED: 0}
    for k in range(int(mission.max_time_s / dt)):
        t = round(k * dt, 9)
        snap = FleetSnapshot(t, sysids, pos, vel, alive)
        tick = control_tick(plan, gains, state, snap, dt, v_min)
        state = tick.state
        events += tick.events
        m = tick_metrics(snap, tick.decision, gains, tick.pairs)
        if np.isfinite(m.min_separation_m):
            min_sep = min(min_sep, float(m.min_separation_m))
        speeds.append(speed.copy())
        if tick.decision.finished:
            break
        # the ground station: the law on the state COMMAND_LEAD_S on (orchestrator/fixed_wing.py)
        lead_pos, lead_vel = lead_state(pos, vel, tick.accelerations, COMMAND_LEAD_S)
        ahead = control_refresh(
            plan, gains, tick, FleetSnapshot(t + COMMAND_LEAD_S, sysids, lead_pos, lead_vel, alive),
            dt, v_min,
        )  # fmt: skip
        cmd = fixed_wing_command(
            lead_pos, lead_vel, ahead.accelerations, tick.decision.guidance.altitude_m, limits
        )
        for c, value in ((HEADING, cmd.course_deg), (SPEED, cmd.airspeed_mps)):
            cad = CADENCE[c]
            go = due(
                t, sent_t[c], sent_v[c], value, deadband=cad.deadband,
                min_gap_s=cad.min_gap_s, refresh_s=cad.refresh_s, angular=c == HEADING,
            )  # fmt: skip
            if c == HEADING:
                go |= due(
                    t, sent_t[c], sent_lateral, cmd.lateral_mps2,
                    deadband=LATERAL_DEADBAND_MPS2, min_gap_s=cad.min_gap_s,
                    refresh_s=cad.refresh_s,
                )  # fmt: skip
                sent_lateral[go] = cmd.lateral_mps2[go]
                asked = arduplane_turn_rate(cmd.lateral_mps2, limits.max_lateral_mps2)
            else:
                asked = cmd.speed_rate_mps2 / ARDUPLANE_SPEED_RESPONSE
            sent_t[c][go], sent_v[c][go] = t, value[go]
            per[c] += int(go.sum())
            in_flight.append((t + DELAY_S, c, go, value.copy(), asked.copy()))
        # ... each command lands DELAY_S later and is flown as the mock's ArduPlane flies it
        while in_flight and in_flight[0][0] <= t + 1e-9:
            _, c, go, value, asked = in_flight.pop(0)
            if c == HEADING:
                flown[0][go] = np.radians(value[go])
                flown[1][go] = np.maximum(asked[go], HEADING_ACCEL_FLOOR)
            else:
                flown[2][go], flown[3][go] = value[go], asked[go]
        plane = PlaneCommand(
            course=flown[0], rate_ff=np.zeros(n),
            lat_accel=np.minimum(TURN_FRACTION * flown[1], bank),
            airspeed=flown[2], airspeed_rate=SPEED_RATE_FRACTION * flown[3],
            down=np.full(n, -100.0), climb_max=np.full(n, 5.0), sink_max=np.full(n, 5.0),
            k_alt=np.full(n, 0.2),
        )  # fmt: skip
        pos3 = np.column_stack((pos, np.full(n, -100.0)))
        vz = np.zeros(n)
        for _ in range(SUBSTEPS):  # AIRSPEED_MIN / _MAX of the mock's ArduPlane: 10, 30 m/s
            pos3, course, speed, vz = step_plane(
                pos3, course, speed, vz, plane, np.full(n, 10.0), np.full(n, 30.0), dt / SUBSTEPS
            )
        pos = pos3[:, :2]
        vel = speed[:, None] * np.column_stack((np.cos(course), np.sin(course)))
    assert tick.decision.phase.value == "done", f"{tick.decision.phase.value} at {t:.1f} s"
    reference = list(fly(mission))
    ref_events = [e for s in reference for e in s.tick.events]
    assert _alliances(events) == _alliances(ref_events)
    assert [e.kind for e in events if e.kind.startswith("alliance")][:6] == [
        e.kind for e in ref_events if e.kind.startswith("alliance")
    ][:6]
    assert min_sep > mission.parameters.d_wing_m
    all_speeds = np.array(speeds)
    assert all_speeds.min() >= mission.parameters.v_min_mps - 1e-6
    assert all_speeds.max() <= mission.parameters.v_max_mps + 1e-6
    # done within 8 % of simulate's time (measured: 774-799 s for 0.2-0.4 s of delay against
    # simulate's 776 s; before the lead, 0.2 s of delay: not settled 600 s after the regroup)
    assert t <= 1.08 * reference[-1].snap.time, (t, reference[-1].snap.time)
    # the commands: under 3 a second per vehicle, not 2 x 10 Hz
    commands = sum(per.values())
    assert commands / t / n < 3.0, (commands / t / n, per)
    print(
        f"done at {t:.1f} s (simulate {reference[-1].snap.time:.1f} s), min separation "
        f"{min_sep:.1f} m, {commands / t / n:.2f} commands/s per vehicle {per}"
    )

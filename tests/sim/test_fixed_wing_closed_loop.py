"""The fixed-wing guidance closes the loop: the paper mission flown in process by a course /
airspeed autopilot model (what ArduPlane's GUIDED_CHANGE_HEADING / _SPEED do: slew the course
and the airspeed at 0.7 of the rate asked, as recorded), fed only the commands the
ground station would send (core/fixedwing.py, on the link's cadence), against ``simulate``'s
numbers: the same alliances and leaders, separation above the wingspan, speeds in the band."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs_alliance.core import kernels
from gcs_alliance.core.fixedwing import angle_diff_deg, due, fixed_wing_command
from gcs_alliance.core.phases import Event, FleetSnapshot
from gcs_alliance.core.tick import control_tick, tick_metrics
from gcs_alliance.link.fixed_wing import (
    ARDUPLANE_SPEED_RESPONSE,
    ARDUPLANE_TURN_RESPONSE,
    CADENCE,
    HEADING,
    SPEED,
    arduplane_turn_rate,
)
from gcs_alliance.mission.load import load_mission
from gcs_alliance.mission.plan import control_gains, fixed_wing_limits, mission_plan, speed_floor
from gcs_alliance.sim.engine import fly, initial_state

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper_drones2022.yaml"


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
    course = np.degrees(np.arctan2(vel[:, 1], vel[:, 0])) % 360.0
    speed = np.hypot(vel[:, 0], vel[:, 1])
    # what each autopilot was last told, and when (the link's cadence, vehicle time)
    want_course, want_lat = course.copy(), np.full(n, 0.5)
    want_speed, want_rate = speed.copy(), np.full(n, 0.2)
    sent_t = {c: np.full(n, -np.inf) for c in (HEADING, SPEED)}
    sent_v = {c: np.full(n, np.nan) for c in (HEADING, SPEED)}
    alive = np.ones(n, dtype=bool)
    events: list[Event] = []
    state, t, min_sep, speeds, commands = None, 0.0, np.inf, [], 0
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
        g = tick.decision.guidance
        cmd = fixed_wing_command(pos, vel, tick.accelerations, g.altitude_m, limits)
        for c, value in ((HEADING, cmd.course_deg), (SPEED, cmd.airspeed_mps)):
            cad = CADENCE[c]
            go = due(
                t, sent_t[c], sent_v[c], value, deadband=cad.deadband,
                min_gap_s=cad.min_gap_s, refresh_s=cad.refresh_s, angular=c == HEADING,
            )  # fmt: skip
            sent_t[c][go], sent_v[c][go] = t, value[go]
            commands += int(go.sum())
            per[c] += int(go.sum())
            if c == HEADING:
                asked = arduplane_turn_rate(cmd.lateral_mps2, limits.max_lateral_mps2)
                want_course[go], want_lat[go] = value[go], asked[go]
            else:
                asked = cmd.speed_rate_mps2 / ARDUPLANE_SPEED_RESPONSE
                want_speed[go], want_rate[go] = value[go], asked[go]
        # the autopilot: course slewed at the asked lateral acceleration, airspeed at its rate
        turn = angle_diff_deg(want_course, course)
        max_turn = np.degrees(ARDUPLANE_TURN_RESPONSE * want_lat / speed * dt)
        course = (course + np.clip(turn, -max_turn, max_turn)) % 360.0
        rate = ARDUPLANE_SPEED_RESPONSE * want_rate * dt
        speed = speed + np.clip(want_speed - speed, -rate, rate)
        rad = np.radians(course)
        vel = speed[:, None] * np.column_stack((np.cos(rad), np.sin(rad)))
        pos = pos + vel * dt
    assert tick.decision.phase.value == "done", f"{tick.decision.phase.value} at {t:.1f} s"
    reference = list(fly(mission))
    ref_events = [e for s in reference for e in s.tick.events]
    assert _alliances(events) == _alliances(ref_events)
    assert [e.kind for e in events if e.kind.startswith("alliance")][:6] == [
        e.kind for e in ref_events if e.kind.startswith("alliance")
    ][:6]
    assert min_sep > mission.parameters.d_wing_m
    all_speeds = np.array(speeds)
    assert all_speeds.min() >= mission.parameters.v_min_mps - 1e-9
    assert all_speeds.max() <= mission.parameters.v_max_mps + 1e-9
    # done within 15 % of simulate's time (853 s against 776 s when written)
    assert t <= 1.15 * reference[-1].snap.time
    # the commands: under 3 a second per vehicle (2.8 when written), not 2 x 10 Hz
    assert commands / t / n < 3.0, (commands / t / n, per)
    print(
        f"done at {t:.1f} s (simulate {reference[-1].snap.time:.1f} s), min separation "
        f"{min_sep:.1f} m, {commands / t / n:.2f} commands/s per vehicle {per}"
    )

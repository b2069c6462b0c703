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

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from gcs_alliance.core import kernels
from gcs_alliance.core.fixedwing import (
    COMMAND_LEAD_S,
    PX4_COMMAND_LEAD_S,
    PX4_COURSE_GAIN,
    PX4_SPEED_HORIZON_S,
    FixedWingCommand,
    due,
    fixed_wing_command,
    lead_state,
)
from gcs_alliance.core.phases import Event, FleetSnapshot
from gcs_alliance.core.plane_dynamics import PlaneCommand, lateral_accel_limit, step_plane
from gcs_alliance.core.tick import Tick, control_refresh, control_tick, tick_metrics
from gcs_alliance.link.fixed_wing import (
    ARDUPLANE_SPEED_RESPONSE,
    CADENCE,
    HEADING,
    LATERAL_DEADBAND_MPS2,
    PX4_SPEED_CADENCE,
    SPEED,
    arduplane_turn_rate,
)
from gcs_alliance.mission.load import load_mission
from gcs_alliance.mission.plan import control_gains, fixed_wing_limits, mission_plan, speed_floor
from gcs_alliance.sim.engine import fly, initial_state
from sitl_mock.plane import (
    HEADING_ACCEL_FLOOR,
    PX4_AIRSPEED_SLEW,
    SPEED_RATE_FRACTION,
    TURN_FRACTION,
)

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper_drones2022.yaml"
#: vehicle seconds from the state a command was computed on to the command landing: more than
#: the 0.1-0.2 s seen at the mock's 20x (a loaded machine adds to it)
DELAY_S = 0.3
#: the same for PX4's streamed setpoints: the link's delay at the mock's 20x (0.05-0.1 s) and
#: more
PX4_DELAY_S = 0.15
#: the mock's physics rate (sitl_mock SwarmConfig.sim_rate_hz) over the control rate
SUBSTEPS = 5


def _alliances(events: list[Event]) -> list[tuple[str, tuple[int, ...], int]]:
    out = []
    for e in events:
        if e.kind == "alliance_formed":
            d = e.data
            out.append((d["objective"], tuple(sorted(d["members"])), d["leader"]))
    return out


class _GroundStation:
    """The ground station's side of the loop: the paper mission's law each tick (with the
    metrics kept for the checks) and the fixed-wing command on the fleet ``lead_s`` on
    (orchestrator/fixed_wing.py)."""

    def __init__(self) -> None:
        self.mission = m = load_mission(PAPER)
        kernels.warm_up()
        self.plan, self.gains = mission_plan(m), control_gains(m)
        self.limits = fixed_wing_limits(m)
        self.dt = 1.0 / m.control.rate_hz
        self.v_min = np.array(speed_floor(m))
        self.sysids = np.array(m.sysids, dtype=np.int64)
        self.n = len(self.sysids)
        self.alive = np.ones(self.n, dtype=bool)
        self.steps = int(m.max_time_s / self.dt)
        self.state: Any = None
        self.events: list[Event] = []
        self.min_sep = np.inf
        self.speeds: list[np.ndarray] = []

    def tick(self, t: float, pos: np.ndarray, vel: np.ndarray) -> Tick:
        snap = FleetSnapshot(t, self.sysids, pos, vel, self.alive)
        tick = control_tick(self.plan, self.gains, self.state, snap, self.dt, self.v_min)
        self.state = tick.state
        self.events += tick.events
        m = tick_metrics(snap, tick.decision, self.gains, tick.pairs)
        if np.isfinite(m.min_separation_m):
            self.min_sep = min(self.min_sep, float(m.min_separation_m))
        self.speeds.append(np.hypot(vel[:, 0], vel[:, 1]))
        return tick

    def command(
        self, tick: Tick, t: float, pos: np.ndarray, vel: np.ndarray, lead_s: float, **kw: float
    ) -> FixedWingCommand:
        lead_pos, lead_vel = lead_state(pos, vel, tick.accelerations, lead_s)
        snap = FleetSnapshot(t + lead_s, self.sysids, lead_pos, lead_vel, self.alive)
        ahead = control_refresh(self.plan, self.gains, tick, snap, self.dt, self.v_min)
        g = tick.decision.guidance
        return fixed_wing_command(
            lead_pos, lead_vel, ahead.accelerations, g.altitude_m, self.limits, **kw
        )

    def meets_simulate(self, tick: Tick, t: float) -> None:
        """simulate's numbers: done, the same alliances and leaders in the same order,
        separation above the wingspan, speeds in the band, done within 8 % of simulate's time
        (measured for ArduPlane: 774-799 s with 0.2-0.4 s of delay against simulate's 776 s;
        before the lead, 0.2 s of delay: not settled 600 s after the regroup)."""
        mission, events = self.mission, self.events
        assert tick.decision.phase.value == "done", f"{tick.decision.phase.value} at {t:.1f} s"
        reference = list(fly(mission))
        ref_events = [e for s in reference for e in s.tick.events]
        assert _alliances(events) == _alliances(ref_events)
        assert [e.kind for e in events if e.kind.startswith("alliance")][:6] == [
            e.kind for e in ref_events if e.kind.startswith("alliance")
        ][:6]
        assert self.min_sep > mission.parameters.d_wing_m
        speeds = np.array(self.speeds)
        assert speeds.min() >= mission.parameters.v_min_mps - 1e-6
        assert speeds.max() <= mission.parameters.v_max_mps + 1e-6
        assert t <= 1.08 * reference[-1].snap.time, (t, reference[-1].snap.time)
        print(
            f"done at {t:.1f} s (simulate {reference[-1].snap.time:.1f} s), min separation "
            f"{self.min_sep:.1f} m, speeds {speeds.min():.2f}-{speeds.max():.2f} m/s"
        )


def test_paper_mission_flown_through_course_and_airspeed_commands() -> None:
    gs = _GroundStation()
    n, dt, limits = gs.n, gs.dt, gs.limits
    pos, vel = initial_state(gs.mission)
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
    t = 0.0
    per = {HEADING: 0, SPEED: 0}
    for k in range(gs.steps):
        t = round(k * dt, 9)
        tick = gs.tick(t, pos, vel)
        if tick.decision.finished:
            break
        # the ground station: the law on the state COMMAND_LEAD_S on
        cmd = gs.command(tick, t, pos, vel, COMMAND_LEAD_S)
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
    gs.meets_simulate(tick, t)
    # the commands: under 3 a second per vehicle, not 2 x 10 Hz
    commands = sum(per.values())
    assert commands / t / n < 3.0, (commands / t / n, per)
    print(f"{commands / t / n:.2f} commands/s per vehicle {per}")


def test_paper_mission_flown_by_px4_position_setpoints_and_trim() -> None:
    """The same against the mock's PX4 fixed wing (sitl_mock/plane.py): the look-ahead point
    streamed at the loop rate, each landing PX4_DELAY_S late, flown straight at by a course loop
    of PX4's gain (0.88 1/s) within FW_R_LIM (50 degrees); the airspeed FW_AIRSPD_TRIM on its
    cadence, slewed at 1 m/s^2 within FW_AIRSPD_MIN / _MAX (10, 20 m/s). Before the PX4 course
    lead and speed horizon (docs/algorithm-extensions.md 12.2) the target led by atan(c T / V)
    made PX4's loop turn K T = 8.8 times the law's rate."""
    gs = _GroundStation()
    n, dt = gs.n, gs.dt
    pos, vel = initial_state(gs.mission)
    course = np.arctan2(vel[:, 1], vel[:, 0])
    speed = np.hypot(vel[:, 0], vel[:, 1])
    target = pos + 200.0 * np.column_stack((np.cos(course), np.sin(course)))
    trim = speed.copy()
    cad = PX4_SPEED_CADENCE
    trim_t, trim_v = np.full(n, -np.inf), np.full(n, np.nan)
    in_flight: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
    plane = PlaneCommand(
        course=course, rate_ff=np.zeros(n), lat_accel=lateral_accel_limit(np.full(n, 50.0)),
        airspeed=trim, airspeed_rate=np.full(n, PX4_AIRSPEED_SLEW), down=np.full(n, -100.0),
        climb_max=np.full(n, 5.0), sink_max=np.full(n, 5.0), k_alt=np.full(n, 0.2),
        k_course=np.full(n, PX4_COURSE_GAIN),
    )  # fmt: skip
    t, trims = 0.0, 0
    for k in range(gs.steps):
        t = round(k * dt, 9)
        tick = gs.tick(t, pos, vel)
        if tick.decision.finished:
            break
        # the ground station for PX4: its lead, course and speed horizon
        cmd = gs.command(
            tick, t, pos, vel, PX4_COMMAND_LEAD_S,
            course_gain=PX4_COURSE_GAIN, speed_horizon_s=PX4_SPEED_HORIZON_S,
        )  # fmt: skip
        go = due(
            t, trim_t, trim_v, cmd.airspeed_mps, deadband=cad.deadband, min_gap_s=cad.min_gap_s,
            refresh_s=cad.refresh_s,
        )  # fmt: skip
        trim_t[go], trim_v[go] = t, cmd.airspeed_mps[go]
        trims += int(go.sum())
        in_flight.append((t + PX4_DELAY_S, cmd.target_m.copy(), go, cmd.airspeed_mps.copy()))
        while in_flight and in_flight[0][0] <= t + 1e-9:
            _, target, go, value = in_flight.pop(0)
            trim[go] = value[go]
        pos3 = np.column_stack((pos, np.full(n, -100.0)))
        vz = np.zeros(n)
        for _ in range(SUBSTEPS):  # straight at the point, from where the aircraft is
            d = target - pos3[:, :2]
            plane = dataclasses.replace(plane, course=np.arctan2(d[:, 1], d[:, 0]))
            pos3, course, speed, vz = step_plane(
                pos3, course, speed, vz, plane, np.full(n, 10.0), np.full(n, 20.0), dt / SUBSTEPS
            )
        pos = pos3[:, :2]
        vel = speed[:, None] * np.column_stack((np.cos(course), np.sin(course)))
    gs.meets_simulate(tick, t)
    # FW_AIRSPD_TRIM writes: a parameter each, so few
    print(f"{trims / t / n:.2f} FW_AIRSPD_TRIM a second per vehicle")
    assert trims / t / n < 1.0, trims / t / n

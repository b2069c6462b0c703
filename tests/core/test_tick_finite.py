"""No non-finite number reaches the core or a setpoint (issue 11 item 3): a row with NaN or
inf is treated as not alive, and every output of the control tick is finite."""

from __future__ import annotations

import math

import numpy as np

from gcs_alliance.core.control import ControlGains
from gcs_alliance.core.phases import FleetSnapshot, FormationSpec, MissionPlan, ObjectiveSpec
from gcs_alliance.core.tick import control_refresh, control_tick, finite_snapshot


def _plan() -> MissionPlan:
    return MissionPlan(
        sysids=(1, 2, 3, 4),
        objectives=(
            ObjectiveSpec(
                "far", (5000.0, 0.0), 2, zone_radius=300, task_duration=10, activation_time=0.0
            ),
        ),
        cruise_heading=0.0,
        cruise_formation=FormationSpec("line", 100.0),
        regroup_point=(0.0, 0.0),
        regroup_radius=300.0,
        final_formation=FormationSpec("line", 100.0),
        cruise_speed=12.5,
        v_max=60 / 3.6,
        d_commu=348.0,
    )


def test_non_finite_rows_are_not_alive_and_the_outputs_are_finite() -> None:
    plan, gains, dt = _plan(), ControlGains(), 0.1
    sysids = np.array([1, 2, 3, 4])
    pos = np.array([[0.0, 0.0], [0.0, 100.0], [0.0, 200.0], [0.0, 300.0]])
    vel = np.full((4, 2), 5.0)
    alive = np.ones(4, dtype=bool)
    first = control_tick(plan, gains, None, FleetSnapshot(0.0, sysids, pos, vel, alive), dt, 11)
    bad_pos, bad_vel = pos.copy(), vel.copy()
    bad_pos[1] = (math.inf, 0.0)
    bad_vel[2] = (math.nan, 1.0)
    snap = FleetSnapshot(dt, sysids, bad_pos, bad_vel, alive)
    clean = finite_snapshot(snap)
    assert clean.alive.tolist() == [True, False, False, True]
    assert np.isfinite(clean.positions).all() and np.isfinite(clean.velocities).all()
    tick = control_tick(plan, gains, first.state, snap, dt, 11)
    assert np.isfinite(tick.accelerations).all() and np.isfinite(tick.velocity_setpoints).all()
    fresh = control_refresh(plan, gains, tick, snap, dt, 11, rows=np.array([0, 1, 2]))
    assert np.isfinite(fresh.accelerations).all() and np.isfinite(fresh.velocity_setpoints).all()
    assert finite_snapshot(FleetSnapshot(0.0, sysids, pos, vel, alive)).positions is pos

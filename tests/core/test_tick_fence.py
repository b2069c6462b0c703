"""The geofence in the control tick (issue 5, item 3): a setpoint that would leave the fence is
clipped, the acceleration follows it, and the event is reported once per episode."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from gcs_alliance.core.control import ControlGains, accelerations
from gcs_alliance.core.fence import inside
from gcs_alliance.core.phases import FleetSnapshot, FormationSpec, MissionPlan, ObjectiveSpec
from gcs_alliance.core.tick import control_refresh, control_tick

FENCE = ((-1000.0, -1000.0), (-1000.0, 1000.0), (1000.0, 1000.0), (1000.0, -1000.0))


def _plan() -> MissionPlan:
    return MissionPlan(
        sysids=(1, 2),
        objectives=(
            ObjectiveSpec(
                "far", (5000.0, 0.0), 1, zone_radius=300, task_duration=10, activation_time=1e6
            ),
        ),
        cruise_heading=0.0,  # north: straight at the fence's north edge
        cruise_formation=FormationSpec("line", 100.0),
        regroup_point=(0.0, 0.0),
        regroup_radius=300.0,
        final_formation=FormationSpec("line", 100.0),
        cruise_speed=12.5,
        v_max=60 / 3.6,
        d_commu=348.0,
        fence=FENCE,
    )


def test_setpoint_leaving_the_fence_is_clipped_and_reported_once() -> None:
    plan, gains, dt = _plan(), ControlGains(), 0.1
    sysids = np.array([1, 2])
    pos = np.array([[999.0, -50.0], [999.0, 50.0]])  # 1 m from the north edge, flying north
    vel = np.array([[12.5, 0.0], [12.5, 0.0]])
    snap = FleetSnapshot(0.0, sysids, pos, vel, np.ones(2, dtype=bool))
    first = control_tick(plan, gains, None, snap, dt, 40 / 3.6)
    ends = pos + first.velocity_setpoints * dt
    assert np.all(inside(ends, FENCE))
    assert {e.kind for e in first.events} >= {"fence_clip"}
    assert sorted(e.data["sysid"] for e in first.events if e.kind == "fence_clip") == [1, 2]
    assert np.all(np.abs(first.accelerations) <= gains.u_max + 1e-9)
    # Still at the fence next tick: no new event.
    snap2 = FleetSnapshot(dt, sysids, pos, vel, np.ones(2, dtype=bool))
    second = control_tick(plan, gains, first.state, snap2, dt, 40 / 3.6)
    assert not [e for e in second.events if e.kind.startswith("fence")]
    # Back in the middle, flying south: the episode ends with one "fence_clear" per vehicle.
    pos3 = np.array([[0.0, -50.0], [0.0, 50.0]])
    vel3 = np.array([[-12.5, 0.0], [-12.5, 0.0]])
    third = control_tick(
        plan,
        gains,
        second.state,
        FleetSnapshot(2 * dt, sysids, pos3, vel3, np.ones(2, dtype=bool)),
        dt,
        40 / 3.6,
    )
    assert sorted(e.data["sysid"] for e in third.events if e.kind == "fence_clear") == [1, 2]
    assert not third.state.fence_clipped


def test_no_fence_no_clipping() -> None:
    plan = _plan()
    plan = MissionPlan(**{**plan.__dict__, "fence": None})
    pos = np.array([[999.0, -50.0], [999.0, 50.0]])
    vel = np.array([[12.5, 0.0], [12.5, 0.0]])
    tick = control_tick(
        plan,
        ControlGains(),
        None,
        FleetSnapshot(0.0, np.array([1, 2]), pos, vel, np.ones(2, dtype=bool)),
        0.1,
        40 / 3.6,
    )
    assert not [e for e in tick.events if e.kind.startswith("fence")]
    assert math.isclose(float(tick.velocity_setpoints[0, 0]), 12.5, abs_tol=0.2)


def test_refresh_recomputes_the_setpoints_on_a_newer_snapshot_without_stepping() -> None:
    """control_refresh: the tick's decision on fresher states; same snapshot, same setpoints;
    no events, the mission state untouched; the fence still clips."""
    plan, gains, dt = _plan(), ControlGains(), 0.1
    sysids = np.array([1, 2])
    alive = np.ones(2, dtype=bool)
    pos = np.array([[0.0, -60.0], [0.0, 60.0]])
    vel = np.array([[12.5, 0.0], [11.0, 2.0]])
    tick = control_tick(plan, gains, None, FleetSnapshot(0.0, sysids, pos, vel, alive), dt, 0.0)
    assert tick.events  # mission_started
    same = control_refresh(plan, gains, tick, FleetSnapshot(0.0, sysids, pos, vel, alive), dt, 0.0)
    np.testing.assert_array_equal(same.velocity_setpoints, tick.velocity_setpoints)
    assert same.events == () and same.state is tick.state
    # 40 ms later, vehicle 2 has turned: its setpoint follows its new velocity.
    vel2 = np.array([[12.5, 0.0], [9.0, 5.0]])
    newer = FleetSnapshot(0.04, sysids, pos + vel * 0.04, vel2, alive)
    fresh = control_refresh(plan, gains, tick, newer, dt, 0.0)
    assert fresh.state is tick.state and fresh.decision.guidance is tick.decision.guidance
    u = accelerations(newer.positions, vel2, tick.decision.guidance, gains, v_min=0.0)
    np.testing.assert_allclose(fresh.accelerations, u, atol=1e-12)
    np.testing.assert_allclose(fresh.velocity_setpoints, vel2 + u * dt, atol=1e-9)
    assert abs(fresh.velocity_setpoints[1, 1] - tick.velocity_setpoints[1, 1]) > 2.0
    # At the fence: clipped (inside after one period) but no clip event until the next tick.
    edge = FleetSnapshot(0.08, sysids, np.array([[999.0, -50.0], [999.0, 50.0]]), vel, alive)
    clipped = control_refresh(plan, gains, tick, edge, dt, 40 / 3.6)
    assert np.all(inside(edge.positions + clipped.velocity_setpoints * dt, FENCE))
    assert clipped.events == () and clipped.state.fence_clipped == tick.state.fence_clipped


def test_refresh_of_some_rows_equals_the_whole_fleets_on_those_rows() -> None:
    """control_refresh(rows=...): the recomputed vehicles get exactly the setpoints of a refresh
    of the whole fleet (their pairs only, in the same order); the others keep the tick's."""
    n = 40
    rng = np.random.default_rng(7)
    plan = replace(_plan(), sysids=tuple(range(1, n + 1)), fence=None)
    gains, dt = ControlGains(), 0.1
    sysids = np.arange(1, n + 1)
    alive = np.ones(n, dtype=bool)
    pos = rng.uniform(-600.0, 600.0, (n, 2))
    vel = np.column_stack([rng.uniform(10.0, 15.0, n), rng.uniform(-2.0, 2.0, n)])
    tick = control_tick(plan, gains, None, FleetSnapshot(0.0, sysids, pos, vel, alive), dt, 0.0)
    assert tick.pairs.shape[0] > 3 * n  # a dense enough neighbourhood to mean something
    newer = FleetSnapshot(0.05, sysids, pos + vel * 0.05, vel + rng.normal(0.0, 1.0, (n, 2)), alive)
    whole = control_refresh(plan, gains, tick, newer, dt, 0.0)
    rows = np.array([0, 3, 17, 18, 39])
    some = control_refresh(plan, gains, tick, newer, dt, 0.0, rows=rows)
    np.testing.assert_array_equal(some.accelerations[rows], whole.accelerations[rows])
    np.testing.assert_array_equal(some.velocity_setpoints[rows], whole.velocity_setpoints[rows])
    others = np.setdiff1d(np.arange(n), rows)
    np.testing.assert_array_equal(some.velocity_setpoints[others], tick.velocity_setpoints[others])
    np.testing.assert_array_equal(some.accelerations[others], tick.accelerations[others])
    assert not np.array_equal(whole.velocity_setpoints[rows], tick.velocity_setpoints[rows])
    assert some.pairs is tick.pairs and some.events == () and some.state is tick.state

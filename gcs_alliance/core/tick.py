"""One control period of the mission, the same for the in-process simulator and for the
ground station over MAVLink (issue 4: "the very same core code").

:func:`control_tick` takes the fleet snapshot, runs the phase machine (docs/algorithm.md §5) and the
control law (docs/algorithm.md §8) and returns the new state, the decision, the accelerations and
the velocity setpoints. :func:`tick_metrics` gives the per-step figures that runs record
(docs/algorithm.md §9).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs_alliance.core.control import ControlGains, accelerations, pair_radius, setpoints
from gcs_alliance.core.dynamics import FloatArray, norms, saturate
from gcs_alliance.core.fence import clip_setpoint_to_fence
from gcs_alliance.core.graph import neighbour_pairs
from gcs_alliance.core.metrics import (
    communications_count,
    mean_pair_formation_error,
    min_separation,
)
from gcs_alliance.core.phases import (
    Decision,
    Event,
    FleetSnapshot,
    MissionPlan,
    MissionState,
    start,
    step,
)

IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class Tick:
    """The outcome of one control period."""

    state: MissionState
    decision: Decision
    accelerations: FloatArray  # (n, 2) m/s^2, after saturation and the separation guard
    velocity_setpoints: FloatArray  # (n, 2) m/s, v + u dt clamped to [v_min, v_max]
    pairs: IntArray  # (P, 2) neighbour pairs within pair_radius(gains), for the metrics
    fence_events: tuple[Event, ...] = ()  # a vehicle's setpoint started / stopped being clipped

    @property
    def events(self) -> tuple[Event, ...]:
        """The phase machine's events, then the fence's."""
        return self.decision.events + self.fence_events


def control_tick(
    plan: MissionPlan,
    gains: ControlGains,
    state: MissionState | None,
    snap: FleetSnapshot,
    dt: float,
    v_min: ArrayLike,
) -> Tick:
    """Advance the mission to ``snap.time`` and compute every vehicle's setpoint.

    ``state`` None starts the mission. ``dt`` is the control period (s); ``v_min`` the speed
    floor, scalar or (n,). Vehicles that are lost (``snap.alive`` False) get zero acceleration
    and their current velocity. A row with a non-finite position or velocity is treated as
    lost (:func:`finite_snapshot`), and every output is finite.
    """
    snap = finite_snapshot(snap)
    if state is None:
        state, decision = start(plan, snap)
    else:
        state, decision = step(plan, state, snap)
    return _control(plan, gains, state, decision, snap, dt, v_min)


# Where a row with a non-finite position is put (far from everyone, each its own spot, so that
# it is in nobody's neighbour pairs): metres north.
_FAR_M = 1e9
_FAR_STEP_M = 1e6


def finite_snapshot(snap: FleetSnapshot) -> FleetSnapshot:
    """``snap`` with every row whose position or velocity is not finite treated as not alive:
    placed far from every other vehicle, at rest (no NaN or inf reaches the phase machine or
    the control law, whatever the ground station's sanity check let through). The same object
    when every row is finite."""
    ok = np.isfinite(snap.positions).all(axis=1) & np.isfinite(snap.velocities).all(axis=1)
    if ok.all():
        return snap
    bad = np.flatnonzero(~ok)
    pos, vel = snap.positions.copy(), snap.velocities.copy()
    pos[bad, 0] = _FAR_M + _FAR_STEP_M * np.arange(bad.size)
    pos[bad, 1] = 0.0
    vel[bad] = 0.0
    present = None if snap.present is None else snap.present & ok
    return FleetSnapshot(snap.time, snap.sysids, pos, vel, snap.alive & ok, present)


def control_refresh(
    plan: MissionPlan,
    gains: ControlGains,
    tick: Tick,
    snap: FleetSnapshot,
    dt: float,
    v_min: ArrayLike,
    rows: IntArray | None = None,
) -> Tick:
    """The control law of ``tick``'s decision (the same alliances, leaders, slots and
    navigation) on a newer snapshot, without stepping the phase machine: the setpoints a
    vehicle should get when its own telemetry is fresher than the tick's snapshot.

    The ground station ticks the mission once per control period and refreshes the setpoints
    of the vehicles whose position arrived since (issue 4: the time from a frame's arrival to
    the setpoint that used it). The returned Tick has ``tick``'s state, decision, pairs and no
    events; the geofence still clips, its clip events wait for the next tick. The neighbour
    pairs are the tick's: within a period a vehicle moves at most v_max dt (1.7 m at 10 Hz),
    which the guard radius's margin of 2 v_max T (370 m) covers many times over.

    ``rows``: only these vehicles are recomputed, over the pairs that touch them (a vehicle's
    acceleration sums its own pairs only, docs/algorithm.md §8, so theirs come out exactly as from
    the whole fleet); every other row keeps ``tick``'s accelerations and setpoints.
    """
    snap = finite_snapshot(snap)
    pairs = tick.pairs
    if rows is not None:
        due = np.zeros(snap.positions.shape[0], dtype=bool)
        due[rows] = True
        pairs = pairs[due[pairs[:, 0]] | due[pairs[:, 1]]]
    out = _control(plan, gains, tick.state, tick.decision, snap, dt, v_min, pairs)
    u, v_sp = out.accelerations, out.velocity_setpoints
    if rows is not None:
        u, v_sp = tick.accelerations.copy(), tick.velocity_setpoints.copy()
        u[rows] = out.accelerations[rows]
        v_sp[rows] = out.velocity_setpoints[rows]
    return Tick(tick.state, replace(tick.decision, events=()), u, v_sp, tick.pairs)


def _control(
    plan: MissionPlan,
    gains: ControlGains,
    state: MissionState,
    decision: Decision,
    snap: FleetSnapshot,
    dt: float,
    v_min: ArrayLike,
    pairs: IntArray | None = None,
) -> Tick:
    if pairs is None:
        pairs = neighbour_pairs(snap.positions, pair_radius(gains), sort=False)
    u = accelerations(
        snap.positions,
        snap.velocities,
        decision.guidance,
        gains,
        pairs,
        v_min,
        plan.obstacles,
        snap.present,
    )
    v_sp = setpoints(snap.velocities, u, dt, v_min, gains.v_max)
    uncontrolled = decision.guidance.alliance < 0
    v_sp[uncontrolled] = snap.velocities[uncontrolled]
    fence_events: tuple[Event, ...] = ()
    if plan.fence is not None:
        state, u, v_sp, fence_events = _clip_to_fence(plan, gains, state, snap, u, v_sp, dt)
    bad = ~(np.isfinite(u).all(axis=1) & np.isfinite(v_sp).all(axis=1))
    if bad.any():  # never a non-finite setpoint: such a row holds its (finite) velocity
        u, v_sp = u.copy(), v_sp.copy()
        u[bad] = 0.0
        v_sp[bad] = snap.velocities[bad]
    return Tick(state, decision, u, v_sp, pairs, fence_events)


def _clip_to_fence(
    plan: MissionPlan,
    gains: ControlGains,
    state: MissionState,
    snap: FleetSnapshot,
    u: FloatArray,
    v_sp: FloatArray,
    dt: float,
) -> tuple[MissionState, FloatArray, FloatArray, tuple[Event, ...]]:
    """Clip the setpoints that would leave the geofence within one period (issue 5); the
    acceleration follows the clipped velocity. Events on each vehicle's first and last clip."""
    assert plan.fence is not None
    # Keep the braking distance v_max^2 / (2 u_max) from the boundary: the clip acts on the
    # setpoint, and a vehicle needs that much room to turn away from the fence.
    margin = gains.v_max**2 / (2.0 * gains.u_max)
    v_new, clipped = clip_setpoint_to_fence(snap.positions, v_sp, plan.fence, dt, margin)
    clipped &= snap.alive
    if np.any(clipped):
        u = u.copy()
        u[clipped] = saturate((v_new[clipped] - snap.velocities[clipped]) / dt, gains.u_max)
        v_sp = np.where(clipped[:, None], v_new, v_sp)
    now = frozenset(int(s) for s in snap.sysids[clipped])
    events = tuple(
        Event(
            snap.time, "fence_clip", f"vehicle {s}: setpoint clipped at the geofence", {"sysid": s}
        )
        for s in sorted(now - state.fence_clipped)
    ) + tuple(
        Event(
            snap.time,
            "fence_clear",
            f"vehicle {s}: setpoint inside the geofence again",
            {"sysid": s},
        )
        for s in sorted(state.fence_clipped - now)
    )
    if now != state.fence_clipped:
        state = replace(state, fence_clipped=now)
    return state, u, v_sp, events


@dataclass(frozen=True)
class TickMetrics:
    communications: int
    formation_error_m: float  # worst alliance's mean pair formation error
    min_separation_m: float  # over the vehicles with a current position (snap.here)


def tick_metrics(
    snap: FleetSnapshot,
    decision: Decision,
    gains: ControlGains,
    pairs: IntArray | None = None,
) -> TickMetrics:
    """Per-step figures (docs/algorithm.md §4 and §9). ``pairs``: the tick's neighbour pairs (within
    at least d_commu), so that the neighbours are not searched again.

    One compiled pass (:func:`gcs_alliance.core.kernels.step_metrics`);
    :func:`tick_metrics_reference` computes the same from :mod:`gcs_alliance.core.metrics`."""
    from gcs_alliance.core import kernels  # numba: imported on first use

    g = decision.guidance
    alive = snap.alive & (g.alliance >= 0)
    if pairs is None:
        pairs = neighbour_pairs(snap.positions, gains.d_commu, sort=False)
    comms, worst, sep = kernels.step_metrics(
        np.ascontiguousarray(snap.positions, dtype=np.float64),
        np.ascontiguousarray(np.where(alive, g.alliance, -1), dtype=np.intp),
        np.ascontiguousarray(np.where(alive, g.leader, -1), dtype=np.intp),
        np.ascontiguousarray(g.offsets, dtype=np.float64),
        np.ascontiguousarray(snap.here, dtype=np.bool_),
        np.ascontiguousarray(pairs, dtype=np.intp).reshape(-1, 2),
        gains.d_commu,
        len(decision.alliance_ids),
    )
    if not np.isfinite(sep):  # no two live vehicles within the pair radius
        sep = _min_separation(snap, None)
    return TickMetrics(int(comms), float(worst), float(sep))


def tick_metrics_reference(
    snap: FleetSnapshot,
    decision: Decision,
    gains: ControlGains,
    pairs: IntArray | None = None,
) -> TickMetrics:
    """:func:`tick_metrics` from the metrics functions of docs/algorithm.md §4 and §9 (the tests'
    oracle for the compiled pass)."""
    g = decision.guidance
    alive = snap.alive & (g.alliance >= 0)
    comms = communications_count(
        snap.positions,
        np.where(alive, g.alliance, -1),
        np.where(alive, g.leader, -1),
        gains.d_commu,
        pairs=pairs,
    )
    worst = 0.0
    for k in range(len(decision.alliance_ids)):
        rows = np.flatnonzero((g.alliance == k) & alive)
        if rows.size >= 2:
            worst = max(worst, mean_pair_formation_error(snap.positions[rows], g.offsets[rows]))
    return TickMetrics(int(comms), float(worst), _min_separation(snap, pairs))


def _min_separation(snap: FleetSnapshot, pairs: IntArray | None) -> float:
    """Smallest distance between two vehicles with a current position (flown or not:
    ``snap.here``); from the pairs when one is among them."""
    live = snap.here
    if np.count_nonzero(live) < 2:
        return float("inf")
    if pairs is not None and pairs.shape[0]:
        both = live[pairs[:, 0]] & live[pairs[:, 1]]
        if np.any(both):
            p = pairs[both]
            return float(norms(snap.positions[p[:, 0]] - snap.positions[p[:, 1]]).min())
    return float(min_separation(snap.positions[live]))

"""Turn a validated :class:`Mission` into the core's plain parameters (degrees -> radians,
model -> frozen dataclasses), so that the core never imports the mission layer."""

from __future__ import annotations

import math

from gcs_alliance.core.control import ControlGains
from gcs_alliance.core.fixedwing import FixedWingLimits
from gcs_alliance.core.obstacles import ObstacleField
from gcs_alliance.core.obstacles import obstacle_field as _field
from gcs_alliance.core.phases import FormationSpec, MissionPlan, ObjectiveSpec
from gcs_alliance.mission.model import Formation, Mission, VehicleKind


def formation_spec(f: Formation) -> FormationSpec:
    return FormationSpec(
        shape=f.shape,
        spacing=f.spacing_m,
        heading=math.radians(f.heading_deg),
        arm_angle=math.radians(f.arm_angle_deg),
        offsets=f.offsets_m,
    )


def mission_plan(m: Mission) -> MissionPlan:
    p = m.parameters
    objectives = tuple(
        ObjectiveSpec(
            name=o.name,
            position=o.position_m,
            required=o.required_uavs,
            zone_radius=o.zone_radius_m,
            task_duration=o.task.duration_s,
            detection_radius=o.detection_radius_m,
            activation_time=o.activation_time_s,
            task_kind=o.task.kind,
            orbit_radius=o.task.orbit_radius_m,
            orbit_direction=1 if o.task.orbit_direction == "clockwise" else -1,
            formation=formation_spec(o.formation),
        )
        for o in m.objectives
    )
    return MissionPlan(
        sysids=m.sysids,
        objectives=objectives,
        cruise_heading=math.radians(m.cruise.heading_deg),
        cruise_formation=formation_spec(m.cruise.formation),
        regroup_point=m.regroup.position_m,
        regroup_radius=m.regroup.radius_m,
        final_formation=formation_spec(m.regroup.formation),
        cruise_speed=p.cruise_speed_mps,
        v_max=p.v_max_mps,
        d_commu=p.d_commu_m,
        fixed_wing=tuple(v.kind is VehicleKind.FIXED_WING for v in m.fleet),
        settle_time=m.regroup.settle_time_s,
        formation_tolerance=m.regroup.formation_tolerance_m,
        max_final_time=m.regroup.max_final_time_s,
        max_time=m.max_time_s,
        sigma_1=p.sigma_1,
        sigma_2=p.sigma_2,
        alpha=p.alpha,
        beta=p.beta,
        ants=m.acppa.ants,
        max_rounds=m.acppa.max_rounds,
        iterations=m.acppa.iterations,
        seed=m.seed,
        altitude=m.flight.altitude_m,
        altitude_step=m.flight.altitude_step_m,
        fence=None if m.geofence is None else m.geofence.polygon_m,
        obstacles=obstacle_field(m),
        # stalls are watched where the file has no-fly zones or asks for it (an avoidance
        # section); without either the phase machine is the paper's, state for state
        detect_stalls=bool(m.obstacles) or "avoidance" in m.model_fields_set,
        escape=m.avoidance.escape,
        stall_time=m.avoidance.stall_time_s,
        stall_progress=m.avoidance.stall_progress_m,
        escape_accept=m.avoidance.escape_accept_m,
        escape_detour=m.avoidance.detour_m,
        cruise_turn_radius=p.cruise_speed_mps**2 / p.u_max_mps2,
    )


def obstacle_field(m: Mission) -> ObstacleField | None:
    """The file's no-fly zones for the core (None without any), names as
    :meth:`Mission.obstacle_label` gives them, with the avoidance parameters."""
    if not m.obstacles:
        return None
    circles: list[tuple[float, float, float, float]] = []
    polygons: list[tuple[tuple[tuple[float, float], ...], float]] = []
    circle_ids: list[int] = []
    polygon_ids: list[int] = []
    for k, o in enumerate(m.obstacles):
        if o.polygon_m is not None:
            polygons.append((o.polygon_m, o.margin_m))
            polygon_ids.append(k)
        else:
            assert o.center_m is not None and o.radius_m is not None
            circles.append((o.center_m[0], o.center_m[1], o.radius_m, o.margin_m))
            circle_ids.append(k)
    av = m.avoidance
    return _field(
        circles=circles,
        polygons=polygons,
        names=[m.obstacle_label(k) for k in range(len(m.obstacles))],
        order=circle_ids + polygon_ids,
        influence_m=av.influence_m,
        gain=av.repulsion_gain,
        buffer_m=av.guard_buffer_m,
        dt=1.0 / m.control.rate_hz,
    )


def control_gains(m: Mission) -> ControlGains:
    p = m.parameters
    return ControlGains(
        d_expect=p.d_expect_m,
        d_commu=p.d_commu_m,
        h=p.h,
        lambda_1=p.lambda_1,
        lambda_2=p.lambda_2,
        b_repulsion=p.b_repulsion,
        k_v=p.k_v,
        k_0=p.k_0,
        u_max=p.u_max_mps2,
        v_max=p.v_max_mps,
        d_wing=p.d_wing_m,
        d_safe=p.d_safe,
        nav_gain=p.nav_gain_per_s,
        velocity_consensus=p.velocity_consensus,
        guard_dodge=m.avoidance.escape,
    )


def speed_floor(m: Mission) -> list[float]:
    """Each vehicle's minimum speed (docs/algorithm.md §3): v_min for fixed-wing, 0 for
    multirotors."""
    return [m.parameters.v_min_mps if v.kind is VehicleKind.FIXED_WING else 0.0 for v in m.fleet]


def fixed_wing_limits(m: Mission) -> FixedWingLimits:
    """The fixed-wing envelope for the guidance (docs/algorithm.md §12): the speed band, the
    bank limit and the look-ahead. A band starting at 0 (a file written for multirotors)
    becomes 1 m/s: an aircraft's autopilot is never asked to fly slower than that."""
    p = m.parameters
    return FixedWingLimits(
        v_min_mps=max(p.v_min_mps, 1.0),
        v_max_mps=max(p.v_max_mps, 1.0),
        max_bank_deg=p.max_bank_deg,
        lookahead_s=p.guidance_lookahead_s,
    )

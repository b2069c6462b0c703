"""Turn a validated :class:`Mission` into the core's plain parameters (degrees -> radians,
model -> frozen dataclasses), so that the core never imports the mission layer."""

from __future__ import annotations

import math

from gcs_alliance.core.control import ControlGains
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
    )


def speed_floor(m: Mission) -> list[float]:
    """Each vehicle's minimum speed (docs/algorithm.md §3): v_min for fixed-wing, 0 for
    multirotors."""
    return [m.parameters.v_min_mps if v.kind is VehicleKind.FIXED_WING else 0.0 for v in m.fleet]

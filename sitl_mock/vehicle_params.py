"""A mock vehicle's parameter values at boot (the internal keys of :mod:`sitl_mock.params`):
what every personality shares and ArduPlane's / PX4 fixed-wing's recorded defaults (split out of
:mod:`sitl_mock.vehicle`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle


def initial_params(v: Vehicle) -> dict[str, float]:
    """The vehicle's parameters at boot (internal keys): the common set, then ArduPlane's or
    PX4 fixed-wing's recorded defaults."""
    values = _common_params(v)
    if v.p.param_table == "arduplane":  # ArduPlane 4.7 SITL defaults, as recorded
        values.update(
            takeoff_alt=50.0, takeoff_dist=200.0, loiter_radius=80.0, wp_radius=50.0,
            rtl_radius=0.0, rtl_alt=100.0, v_min=10.0, v_max=30.0, cruise_speed=22.0,
            bank_limit_deg=65.0, climb_rate=5.0, descent_rate=5.0, fs_long_action=0.0,
            gcs_timeout=5.0, setpoint_timeout=math.inf,
        )  # fmt: skip
    elif v.p.param_table == "px4_fw":  # PX4 v1.15 fixed-wing defaults
        values.update(
            loiter_radius=80.0, v_min=10.0, v_max=20.0, cruise_speed=15.0,
            bank_limit_deg=50.0, climb_rate=5.0, descent_rate=5.0, takeoff_dist=0.0,
        )  # fmt: skip
    return values


def _common_params(v: Vehicle) -> dict[str, float]:
    cfg = v.ctx.cfg
    s = v.ctx.state
    i = v.index
    return {
        "sysid": float(v.sysid),
        "gcs_sysid": 255.0,
        "takeoff_alt": 10.0 if v.p.name == "ardupilot" else 2.5,
        "setpoint_timeout": v.p.setpoint_timeout_s,
        "cruise_speed": float(s.cruise[i]),
        "climb_rate": 5.0 if v.init.kind == "fixed_wing" else 2.5,
        "descent_rate": 1.5,
        "wp_radius": 30.0 if v.init.kind == "fixed_wing" else 2.0,
        "rtl_alt": 15.0,
        "gcs_failsafe": 0.0,
        "gcs_timeout": 5.0 if v.p.name == "ardupilot" else 10.0,
        # ArduPilot FENCE_ENABLE 0; PX4 GF_ACTION 1 (warning only: nothing to enforce
        # without fence items or GF_MAX_*)
        "fence_enable": 0.0 if v.p.name == "ardupilot" else 1.0,
        "fence_alt_max": 100.0 if v.p.name == "ardupilot" else 0.0,
        "fence_action": 1.0,
        # ArduCopter SITL's defaults (docs/mavlink.md); PX4: GF_MAX_HOR_DIST 0 = no circle
        "fence_type": 7.0,
        "fence_radius": 150.0 if v.p.name == "ardupilot" else 0.0,
        "fence_margin": 2.0,
        "avoid_enable": 3.0,
        "battery_capacity": 5000.0,
        "v_min": float(s.v_min[i]),
        "v_max": cfg.v_max,
        "u_max": cfg.u_max,
        "speedup": cfg.speedup if math.isfinite(cfg.speedup) else 0.0,
    }

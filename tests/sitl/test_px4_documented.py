"""The mock's PX4 personality against PX4's documentation (docs/mavlink.md, "PX4: what its
documentation says"): GF_ACTION's values (1 warning, the default, changes no mode; 4
terminates), GF_MAX_HOR_DIST and GF_MAX_VER_DIST about home, the default COM_OF_LOSS_T and
COM_DL_LOSS_T and their types. No sockets: frames go straight into the swarm, one physics step
at a time."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.params import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32, encode_value
from sitl_mock.personality import PERSONALITIES
from sitl_mock.physics import Ctrl
from sitl_mock.vehicle import Vehicle

GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


def px4() -> tuple[Swarm, Vehicle]:
    sw = Swarm(SwarmConfig(count=2, autopilot="px4"))
    return sw, sw.vehicle(2)


def set_param(sw: Swarm, name: str, value: float, integer: bool) -> None:
    wire = encode_value(value, integer=integer, bytewise=True)  # PX4's encoding
    ptype = MAV_PARAM_TYPE_INT32 if integer else MAV_PARAM_TYPE_REAL32
    msg = mavlink.MAVLink_param_set_message(2, 1, name.encode(), wire, ptype)
    sw._deliver(1, bytes(msg.pack(GCS)))


def fly_to(sw: Swarm, v: Vehicle, n: float, e: float, alt: float) -> None:
    """Vehicle 2 armed, holding in OFFBOARD at (n, e, alt above home); one slow step."""
    v.mode = v.p.guided_mode
    v.armed = True
    hn, he, _ = v.home_ned
    sw.state.ctrl[1] = Ctrl.HOLD
    sw.state.pos[1] = (hn + n, he + e, -alt)
    sw.state.hold_xy[1] = (hn + n, he + e)
    sw.state.hold_z[1] = -alt
    sw._step(1.0 / sw.cfg.sim_rate_hz, slow=True)


def test_defaults_as_documented() -> None:
    """GF_ACTION 1 (warning), GF_MAX_HOR_DIST / GF_MAX_VER_DIST 0 (off), COM_OF_LOSS_T 1.0 s,
    COM_DL_LOSS_T 10 s as an INT32."""
    _, v = px4()
    values = v.params.values
    assert values["fence_enable"] == 1.0  # GF_ACTION
    assert values["fence_radius"] == values["fence_alt_max"] == 0.0
    assert PERSONALITIES["px4"].setpoint_timeout_s == values["setpoint_timeout"] == 1.0
    assert values["gcs_timeout"] == 10.0
    k = v.params.index_of("COM_DL_LOSS_T")
    assert k is not None and v.params.wire(k)[2] == MAV_PARAM_TYPE_INT32
    k = v.params.index_of("COM_OF_LOSS_T")
    assert k is not None and v.params.wire(k)[2] == MAV_PARAM_TYPE_REAL32


def test_default_gf_action_only_warns() -> None:
    """GF_ACTION 1 with a 100 m GF_MAX_HOR_DIST: beyond it a warning, and the vehicle stays in
    OFFBOARD where it is (before, any unknown action was a Return)."""
    sw, v = px4()
    set_param(sw, "GF_MAX_HOR_DIST", 100.0, integer=False)
    assert v.params.values["fence_radius"] == 100.0
    fly_to(sw, v, 60.0, 60.0, 20.0)  # 85 m out: inside
    assert v.counters["fence_breaches"] == 0
    fly_to(sw, v, 80.0, 80.0, 20.0)  # 113 m out
    assert v.counters["fence_breaches"] == 1
    assert v.mode.name == "OFFBOARD" and v.armed
    assert "Geofence violated" in v.statustexts


@pytest.mark.parametrize(("gf_action", "mode"), [(2, "HOLD"), (3, "RTL"), (5, "LAND")])
def test_max_horizontal_distance_takes_the_action(gf_action: int, mode: str) -> None:
    sw, v = px4()
    set_param(sw, "GF_ACTION", gf_action, integer=True)
    set_param(sw, "GF_MAX_HOR_DIST", 100.0, integer=False)
    fly_to(sw, v, 0.0, 101.0, 20.0)
    assert v.counters["fence_breaches"] == 1 and v.mode.name == mode


def test_max_vertical_distance_above_home_and_terminate() -> None:
    """GF_MAX_VER_DIST is metres above home; GF_ACTION 4 (Terminate) stops the motors: the
    mock's vehicle is disarmed and on the ground."""
    sw, v = px4()
    set_param(sw, "GF_ACTION", 4, integer=True)
    set_param(sw, "GF_MAX_VER_DIST", 50.0, integer=False)
    fly_to(sw, v, 0.0, 0.0, 49.0)
    assert v.counters["fence_breaches"] == 0
    fly_to(sw, v, 0.0, 0.0, 51.0)
    assert v.counters["fence_breaches"] == 1
    assert not v.armed and not v.airborne and v.counters["crashes"] == 1


def test_gf_action_0_enforces_nothing() -> None:
    sw, v = px4()
    set_param(sw, "GF_ACTION", 0, integer=True)
    set_param(sw, "GF_MAX_HOR_DIST", 100.0, integer=False)
    fly_to(sw, v, 0.0, 500.0, 20.0)
    assert v.counters["fence_breaches"] == 0 and v.mode.name == "OFFBOARD"
    assert math.isclose(float(sw.state.pos[1, 1]), v.home_ned[1] + 500.0, abs_tol=1.0)

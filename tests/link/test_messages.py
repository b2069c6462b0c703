"""Outgoing messages are data: built by pure functions, checked field by field, no sockets."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import messages as m
from gcs_alliance.link.codec import Encoder, decode_all


def roundtrip(msg: m.OutMessage) -> object:
    (decoded,) = decode_all(Encoder(255, 190).encode(msg))
    return decoded


def test_gcs_heartbeat() -> None:
    hb = m.heartbeat()
    assert hb.name == "HEARTBEAT"
    assert (hb["type"], hb["autopilot"], hb["base_mode"], hb["custom_mode"]) == (6, 8, 0, 0)
    d = roundtrip(hb)
    assert d.get_srcSystem() == 255 and d.get_srcComponent() == 190  # type: ignore[attr-defined]
    assert d.type == 6 and d.autopilot == 8  # type: ignore[attr-defined]


def test_out_message_is_frozen_data() -> None:
    hb = m.heartbeat()
    with pytest.raises(AttributeError):
        hb.name = "X"  # type: ignore[misc]
    assert hb.as_dict()["mavlink_version"] == 3
    assert dict(iter(hb)) == hb.as_dict()
    assert hb.get("nope") is None
    with pytest.raises(KeyError, match="HEARTBEAT has no field 'nope'"):
        hb["nope"]
    assert m.heartbeat() == hb


def test_command_long_pads_params_and_counts_confirmation() -> None:
    c = m.command_long(3, 400, (1.0,))
    assert [c[f"param{i}"] for i in range(1, 8)] == [1.0, 0, 0, 0, 0, 0, 0]
    assert (c["target_system"], c["target_component"], c["confirmation"]) == (3, 1, 0)
    c2 = m.with_confirmation(c, 2)
    assert c2["confirmation"] == 2 and c["confirmation"] == 0
    assert m.with_confirmation(m.heartbeat(), 5) == m.heartbeat()
    with pytest.raises(ValueError, match="at most 7"):
        m.command_long(1, 1, (0.0,) * 8)


def test_command_int() -> None:
    c = m.command_int(2, 192, frame=6, params=(1.0, 2.0), x=473977420, y=85455940, z=50.0)
    d = roundtrip(c)
    assert (d.x, d.y, d.z, d.frame, d.param2) == (473977420, 85455940, 50.0, 6, 2.0)  # type: ignore[attr-defined]
    with pytest.raises(ValueError):
        m.command_int(1, 1, frame=0, params=(0.0,) * 5)


def test_arm_takeoff_land_set_mode() -> None:
    assert m.arm(1)["param1"] == 1.0 and m.arm(1, arm=False)["param1"] == 0.0
    assert m.arm(1, force=True)["param2"] == 21196.0
    t = m.takeoff(4, 30.0)
    assert t["command"] == 22 and t["param7"] == 30.0 and math.isnan(float(t["param4"]))
    assert all(math.isnan(float(m.takeoff(4, None)[f"param{i}"])) for i in range(1, 8))
    assert m.land(4)["command"] == 21
    s = m.do_set_mode(1, 6, 0)
    assert (s["command"], s["param1"], s["param2"], s["param3"]) == (176, 1.0, 6.0, 0.0)


@pytest.mark.parametrize(
    ("hz", "us"),
    [(10.0, 100000.0), (1.0, 1e6), (None, 0.0), (0.0, -1.0), (-5, -1.0), (3.0, 333333.0)],
)
def test_set_message_interval(hz: float | None, us: float) -> None:
    c = m.set_message_interval(2, 32, hz)
    assert (c["command"], c["param1"], c["param2"]) == (511, 32.0, us)


def test_request_message() -> None:
    c = m.request_message(2, 148)
    assert (c["command"], c["param1"]) == (512, 148.0)


@pytest.mark.parametrize(
    ("kw", "mask"),
    [
        ({"velocity": (1.0, 2.0, 0.0)}, m.TYPE_MASK_VELOCITY),
        ({"acceleration": (1.0, 0.0, 0.0)}, m.TYPE_MASK_ACCELERATION),
        (
            {"position": (1.0, 2.0, -3.0), "velocity": (1.0, 0.0, 0.0)},
            m.TYPE_MASK_POSITION_VELOCITY,
        ),
        (
            {
                "position": (1.0, 2.0, -3.0),
                "velocity": (1.0, 0.0, 0.0),
                "acceleration": (0.0, 0.0, 0.0),
            },
            m.TYPE_MASK_POSITION_VELOCITY_ACCELERATION,
        ),
        (
            {"velocity": (1.0, 0.0, 0.0), "acceleration": (0.0, 1.0, 0.0)},
            m.TYPE_MASK_VELOCITY_ACCELERATION,
        ),
        ({"position": (1.0, 2.0, 3.0)}, m.TYPE_MASK_POSITION),
        ({"z": -50.0, "velocity": (1.0, 0.0, 0.0), "acceleration": (0.0, 1.0, 0.0)}, 0x0C03),
        ({"velocity": (1.0, 0.0, 0.0), "yaw": 0.5}, 0x09C7),
        ({"velocity": (1.0, 0.0, 0.0), "yaw_rate": 0.1}, 0x05C7),
    ],
)
def test_setpoint_type_masks(kw: dict[str, object], mask: int) -> None:
    sp = m.set_position_target_local_ned(3, time_boot_ms=1234, **kw)  # type: ignore[arg-type]
    assert sp["type_mask"] == mask
    assert sp["coordinate_frame"] == 1
    d = roundtrip(sp)
    assert d.type_mask == mask and d.time_boot_ms == 1234 and d.target_system == 3  # type: ignore[attr-defined]


def test_documented_masks_match_mavlink_md() -> None:
    assert m.TYPE_MASK_VELOCITY == 0x0DC7 and m.TYPE_MASK_ACCELERATION == 0x0C3F
    assert m.TYPE_MASK_POSITION_VELOCITY == 0x0DC0
    assert m.TYPE_MASK_POSITION_VELOCITY_ACCELERATION == 0x0C00
    assert m.TYPE_MASK_VELOCITY & m.FORCE_SET == 0


def test_setpoint_fields_and_explicit_mask() -> None:
    sp = m.set_position_target_local_ned(
        1,
        time_boot_ms=2**32 + 5,
        velocity=(1.0, 2.0, 3.0),
        acceleration=(4.0, 5.0, 6.0),
        z=-7.0,
        type_mask=0x0C00,
    )
    d = roundtrip(sp)
    assert (d.vx, d.vy, d.vz, d.afx, d.afy, d.afz, d.z) == (1, 2, 3, 4, 5, 6, -7)  # type: ignore[attr-defined]
    assert d.type_mask == 0x0C00 and d.time_boot_ms == 5  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="either position or z"):
        m.set_position_target_local_ned(1, time_boot_ms=0, position=(0, 0, 0), z=1.0)


def test_param_messages() -> None:
    r = roundtrip(m.param_request_read(1, "SYSID_THISMAV"))
    assert r.param_id == "SYSID_THISMAV" and r.param_index == -1  # type: ignore[attr-defined]
    r = roundtrip(m.param_request_read(1, index=7))
    assert r.param_id == "" and r.param_index == 7  # type: ignore[attr-defined]
    with pytest.raises(ValueError):
        m.param_request_read(1)
    with pytest.raises(ValueError, match="longer than 16"):
        m.param_set(1, "X" * 17, 1.0)
    s = roundtrip(m.param_set(1, "WPNAV_SPEED", 500.0))
    assert s.param_id == "WPNAV_SPEED" and s.param_value == 500.0  # type: ignore[attr-defined]
    assert s.param_type == mavlink.MAV_PARAM_TYPE_REAL32  # type: ignore[attr-defined]
    assert roundtrip(m.param_request_list(2)).target_system == 2  # type: ignore[attr-defined]


def test_mission_messages() -> None:
    assert roundtrip(m.mission_count(1, 20, 1)).count == 20  # type: ignore[attr-defined]
    assert roundtrip(m.mission_request_list(1, 2)).mission_type == 2  # type: ignore[attr-defined]
    assert roundtrip(m.mission_request_int(1, 5)).seq == 5  # type: ignore[attr-defined]
    item = roundtrip(
        m.mission_item_int(
            1, 3, frame=6, command=16, x=473977420, y=85455940, z=100.0, params=(0.0, 2.0)
        )
    )
    assert (item.seq, item.frame, item.command, item.x, item.y, item.z, item.param2) == (  # type: ignore[attr-defined]
        3,
        6,
        16,
        473977420,
        85455940,
        100.0,
        2.0,
    )
    with pytest.raises(ValueError):
        m.mission_item_int(1, 0, frame=6, command=16, x=0, y=0, z=0, params=(0.0,) * 5)
    assert roundtrip(m.mission_ack(1, 0, 1)).mission_type == 1  # type: ignore[attr-defined]
    assert roundtrip(m.mission_clear_all(1)).target_system == 1  # type: ignore[attr-defined]
    assert roundtrip(m.mission_set_current(1, 4)).seq == 4  # type: ignore[attr-defined]

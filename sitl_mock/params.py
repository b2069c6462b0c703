"""The vehicle's parameter set: a few real parameters of each autopilot, in their own units,
and the PARAM_* protocol that serves them.

Each :class:`ParamSpec` maps a wire name (``WPNAV_SPEED``, in cm/s) to one internal quantity
(``cruise_speed``, in m/s): ``wire = internal * scale``. Integer parameters travel as
their autopilot's integer type (ArduPilot: INT8, INT16 or INT32 per parameter, as ArduCopter
4.7 typed them; PX4: INT32) encoded the autopilot's way: ArduPilot casts the integer to the
float field (C cast), PX4 copies its bytes (bytewise), as MAVSDK expects of each.

Protocol: PARAM_REQUEST_LIST sends every PARAM_VALUE, PARAM_REQUEST_READ one (by name, or by
index when it is >= 0); PARAM_SET answers with the value now in force (unchanged if refused).
Unknown names are counted (``params_unknown``) and not answered.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle

MAV_PARAM_TYPE_INT8: Final[int] = mavlink.MAV_PARAM_TYPE_INT8
MAV_PARAM_TYPE_INT16: Final[int] = mavlink.MAV_PARAM_TYPE_INT16
MAV_PARAM_TYPE_INT32: Final[int] = mavlink.MAV_PARAM_TYPE_INT32
MAV_PARAM_TYPE_REAL32: Final[int] = mavlink.MAV_PARAM_TYPE_REAL32
#: What ArduCopter says when the parameter list is asked for (its banner), before the list.
AP_BANNER: Final[tuple[str, ...]] = ("ArduCopter V4.7.0 (sitl_mock)", "Frame: QUAD/PLUS")


@dataclass(frozen=True)
class ParamSpec:
    name: str
    key: str  # internal quantity
    scale: float = 1.0
    integer: bool = False
    lo: float = -math.inf
    hi: float = math.inf
    read_only: bool = False
    int_type: int = MAV_PARAM_TYPE_INT32  # the MAV_PARAM_TYPE of an integer parameter


I8, I16 = MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16

_AP: tuple[ParamSpec, ...] = (
    # ArduCopter 4.7 names (SYSID_THISMAV / SYSID_MYGCS no longer exist)
    ParamSpec("MAV_SYSID", "sysid", integer=True, lo=1, hi=255, read_only=True, int_type=I16),
    ParamSpec("MAV_GCS_SYSID", "gcs_sysid", integer=True, lo=1, hi=255, int_type=I16),
    ParamSpec("PILOT_TKOFF_ALT", "takeoff_alt", 100.0, lo=0, hi=1_000_000),
    ParamSpec("GUID_TIMEOUT", "setpoint_timeout", lo=0.1, hi=5.0),
    ParamSpec("WPNAV_SPEED", "cruise_speed", 100.0, lo=10, hi=10_000),
    ParamSpec("WPNAV_SPEED_UP", "climb_rate", 100.0, lo=10, hi=1_000),
    ParamSpec("WPNAV_SPEED_DN", "descent_rate", 100.0, lo=10, hi=500),
    ParamSpec("WPNAV_RADIUS", "wp_radius", 100.0, lo=5, hi=100_000),
    ParamSpec("RTL_ALT", "rtl_alt", 100.0, integer=True, lo=200, hi=800_000),
    ParamSpec("FS_GCS_ENABLE", "gcs_failsafe", integer=True, lo=0, hi=7, int_type=I8),
    ParamSpec("FS_GCS_TIMEOUT", "gcs_timeout", lo=2, hi=120),
    ParamSpec("FENCE_ENABLE", "fence_enable", integer=True, lo=0, hi=1, int_type=I8),
    ParamSpec("FENCE_ALT_MAX", "fence_alt_max", lo=10, hi=1000),
    ParamSpec("FENCE_ACTION", "fence_action", integer=True, lo=0, hi=7, int_type=I8),
    ParamSpec("FENCE_TYPE", "fence_type", integer=True, lo=0, hi=15, int_type=I8),
    ParamSpec("FENCE_RADIUS", "fence_radius", lo=30, hi=10_000),
    ParamSpec("FENCE_MARGIN", "fence_margin", lo=1, hi=10),
    ParamSpec("AVOID_ENABLE", "avoid_enable", integer=True, lo=0, hi=7, int_type=I8),
    ParamSpec("BATT_CAPACITY", "battery_capacity", integer=True, lo=0, hi=1_000_000),
    ParamSpec("SIM_V_MIN", "v_min", lo=0, hi=100),
    ParamSpec("SIM_V_MAX", "v_max", lo=0.1, hi=200),
    ParamSpec("SIM_U_MAX", "u_max", lo=0.01, hi=50),
    ParamSpec("SIM_SPEEDUP", "speedup", read_only=True),
)

_PX4: tuple[ParamSpec, ...] = (
    ParamSpec("MAV_SYS_ID", "sysid", integer=True, lo=1, hi=255, read_only=True),
    ParamSpec("MIS_TAKEOFF_ALT", "takeoff_alt", lo=0, hi=10_000),
    ParamSpec("COM_OF_LOSS_T", "setpoint_timeout", lo=0.1, hi=60),
    ParamSpec("MPC_XY_CRUISE", "cruise_speed", lo=0.1, hi=100),
    ParamSpec("MPC_Z_VEL_MAX_UP", "climb_rate", lo=0.1, hi=10),
    ParamSpec("MPC_Z_VEL_MAX_DN", "descent_rate", lo=0.1, hi=5),
    ParamSpec("NAV_ACC_RAD", "wp_radius", lo=0.05, hi=1000),
    ParamSpec("RTL_RETURN_ALT", "rtl_alt", lo=0, hi=10_000),
    ParamSpec("NAV_DLL_ACT", "gcs_failsafe", integer=True, lo=0, hi=7),
    ParamSpec("COM_DL_LOSS_T", "gcs_timeout", integer=True, lo=1, hi=300),  # INT32 in PX4
    ParamSpec("GF_ACTION", "fence_enable", integer=True, lo=0, hi=5),
    ParamSpec("GF_MAX_VER_DIST", "fence_alt_max", lo=0, hi=10_000),
    ParamSpec("GF_MAX_HOR_DIST", "fence_radius", lo=0, hi=10_000),
    ParamSpec("BAT1_CAPACITY", "battery_capacity", lo=-1, hi=100_000),
    ParamSpec("SIM_V_MIN", "v_min", lo=0, hi=100),
    ParamSpec("SIM_V_MAX", "v_max", lo=0.1, hi=200),
    ParamSpec("SIM_U_MAX", "u_max", lo=0.01, hi=50),
    ParamSpec("SIM_SPEEDUP", "speedup", read_only=True),
)

#: ArduPlane 4.7 names and SITL defaults as recorded (docs/sitl-mock.md, "Fixed-wing
#: personalities"); RTL_ALTITUDE is ALT_HOLD_RTL's successor since 4.5 (the old name got no
#: answer, RTL flew at 100 m). No GUID_TIMEOUT: ArduPlane has none.
_PLANE: tuple[ParamSpec, ...] = (
    ParamSpec("MAV_SYSID", "sysid", integer=True, lo=1, hi=255, read_only=True),
    ParamSpec("MAV_GCS_SYSID", "gcs_sysid", integer=True, lo=1, hi=255),
    ParamSpec("TKOFF_ALT", "takeoff_alt", lo=0, hi=1000),
    ParamSpec("TKOFF_DIST", "takeoff_dist", lo=0, hi=10_000),
    ParamSpec("WP_LOITER_RAD", "loiter_radius", lo=-32767, hi=32767),
    ParamSpec("WP_RADIUS", "wp_radius", lo=1, hi=32767),
    ParamSpec("RTL_RADIUS", "rtl_radius", lo=-32767, hi=32767),
    ParamSpec("RTL_ALTITUDE", "rtl_alt", lo=-1, hi=32767),
    ParamSpec("AIRSPEED_MIN", "v_min", lo=5, hi=100),
    ParamSpec("AIRSPEED_MAX", "v_max", lo=5, hi=100),
    ParamSpec("AIRSPEED_CRUISE", "cruise_speed", lo=5, hi=100),
    ParamSpec("ROLL_LIMIT_DEG", "bank_limit_deg", lo=0, hi=90),
    ParamSpec("TECS_CLMB_MAX", "climb_rate", lo=0.1, hi=20),
    ParamSpec("TECS_SINK_MAX", "descent_rate", lo=0, hi=20),
    ParamSpec("FS_GCS_ENABL", "gcs_failsafe", integer=True, lo=0, hi=2),
    ParamSpec("FS_LONG_ACTN", "fs_long_action", integer=True, lo=0, hi=5),
    ParamSpec("FS_LONG_TIMEOUT", "gcs_timeout", lo=1, hi=300),
    # the fence, battery and speedup as on ArduCopter (the same libraries)
    *(p for p in _AP if p.name.startswith(("FENCE_", "BATT_", "SIM_SPEEDUP"))),
)

#: PX4 v1.15 fixed-wing names and defaults (docs/sitl-mock.md): the PX4 table with the
#: fixed-wing speed, loiter and climb parameters in place of the multicopter ones.
_MULTICOPTER_KEYS = frozenset({"cruise_speed", "climb_rate", "descent_rate", "v_min", "v_max"})
_PX4_FW: tuple[ParamSpec, ...] = (
    *(p for p in _PX4 if p.key not in _MULTICOPTER_KEYS | {"u_max"}),
    ParamSpec("FW_AIRSPD_MIN", "v_min", lo=0.5, hi=40),
    ParamSpec("FW_AIRSPD_MAX", "v_max", lo=0.5, hi=40),
    ParamSpec("FW_AIRSPD_TRIM", "cruise_speed", lo=0.5, hi=40),
    ParamSpec("NAV_LOITER_RAD", "loiter_radius", lo=25, hi=1000),
    ParamSpec("FW_R_LIM", "bank_limit_deg", lo=35, hi=65),
    ParamSpec("FW_T_CLMB_MAX", "climb_rate", lo=1, hi=15),
    ParamSpec("FW_T_SINK_MAX", "descent_rate", lo=2, hi=15),
)

PARAM_TABLES: Mapping[str, tuple[ParamSpec, ...]] = {
    "ardupilot": _AP, "px4": _PX4, "arduplane": _PLANE, "px4_fw": _PX4_FW,
}  # fmt: skip


def encode_value(value: float, integer: bool, bytewise: bool) -> float:
    """The float that carries ``value`` in PARAM_VALUE.param_value."""
    if integer and bytewise:
        return float(struct.unpack("<f", struct.pack("<i", round(value)))[0])
    return float(round(value)) if integer else float(value)


def decode_value(wire: float, integer: bool, bytewise: bool) -> float:
    """Inverse of :func:`encode_value` for a PARAM_SET's param_value."""
    if integer and bytewise:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)


class ParamStore:
    """One vehicle's parameters: internal values by key, served by wire name and index."""

    def __init__(self, table: tuple[ParamSpec, ...], values: Mapping[str, float], bytewise: bool):
        self.table = table
        self.bytewise = bytewise
        self._by_name = {p.name: i for i, p in enumerate(table)}
        # every internal quantity, served or not (a personality may hide some: ArduPlane has
        # no setpoint timeout parameter)
        self.values: dict[str, float] = {k: float(x) for k, x in values.items()}
        missing = [p.key for p in table if p.key not in self.values]
        if missing:
            raise KeyError(f"no initial value for {missing}")

    def __len__(self) -> int:
        return len(self.table)

    def index_of(self, name: str) -> int | None:
        return self._by_name.get(name)

    def wire(self, index: int) -> tuple[str, float, int]:
        """(name, encoded value, MAV_PARAM_TYPE) of parameter ``index``."""
        p = self.table[index]
        value = self.values[p.key] * p.scale
        ptype = p.int_type if p.integer else MAV_PARAM_TYPE_REAL32
        return p.name, encode_value(value, p.integer, self.bytewise), ptype

    def set_wire(self, index: int, wire_value: float) -> bool:
        """Set from a PARAM_SET value; False (unchanged) if read-only or not a finite number."""
        p = self.table[index]
        value = decode_value(wire_value, p.integer, self.bytewise)
        if p.read_only or not math.isfinite(value):
            return False
        value = min(max(value, p.lo), p.hi)
        if p.integer:
            value = float(round(value))
        self.values[p.key] = value / p.scale
        return True


# -- the PARAM_* protocol -----------------------------------------------------------------------
def send_param(v: Vehicle, index: int) -> None:
    name, value, ptype = v.params.wire(index)
    v.send(mavlink.MAVLink_param_value_message(
        name.encode(), value, ptype, len(v.params), index))  # fmt: skip


def on_param_request_list(v: Vehicle, msg: Any) -> None:
    if v.p.name == "ardupilot":
        for text in AP_BANNER:
            v.statustext(text, mavlink.MAV_SEVERITY_INFO)
    for k in range(len(v.params)):
        send_param(v, k)


def on_param_request_read(v: Vehicle, msg: Any) -> None:
    idx: int | None = msg.param_index
    if idx is None or idx < 0:
        idx = v.params.index_of(_param_name(msg.param_id))
    if idx is None or not 0 <= idx < len(v.params):
        v.counters["params_unknown"] += 1
        return
    send_param(v, idx)


def on_param_set(v: Vehicle, msg: Any) -> None:
    idx = v.params.index_of(_param_name(msg.param_id))
    if idx is None:
        v.counters["params_unknown"] += 1
        return
    if v.params.set_wire(idx, msg.param_value):
        v.counters["params_set"] += 1
        v.apply_params()
    send_param(v, idx)  # the echo carries the value now in force


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.rstrip("\x00")

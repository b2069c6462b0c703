"""One mock vehicle's protocol: dispatch of inbound messages, commands, modes, setpoints,
parameters, missions, failsafes, and the telemetry it sends (issue 3, "Behaviour on the wire").

Per-vehicle Python only handles protocol; the flight itself is the swarm's vectorised
:mod:`sitl_mock.physics` state, row ``index`` of which belongs to this vehicle. Time is the
simulation clock (``ctx.now()``, seconds since boot) everywhere except the mission upload's
resend timer (wall clock, see :mod:`sitl_mock.missions`).
"""

from __future__ import annotations

import math
import random
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import missions as ms
from sitl_mock.codec import Encoder
from sitl_mock.config import SwarmConfig, VehicleInit
from sitl_mock.faults import FaultConfig
from sitl_mock.geo import FlatEarth
from sitl_mock.params import PARAM_TABLES, ParamStore
from sitl_mock.personality import Behaviour, CopterMode, Mode, Personality
from sitl_mock.physics import Ctrl, FleetState, attitude
from sitl_mock.streams import DATA_STREAM_GROUPS, STREAM_INDEX, StreamTable

if TYPE_CHECKING:
    from collections.abc import Iterable

ACCEPTED: Final[int] = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED: Final[int] = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED: Final[int] = mavlink.MAV_RESULT_DENIED
UNSUPPORTED: Final[int] = mavlink.MAV_RESULT_UNSUPPORTED

# MAV_SYS_STATUS sensor bits (MAVLINK.md, Telemetry)
SENSORS_PRESENT = (
    0x1 | 0x2 | 0x4 | 0x8 | 0x20 | 0x8000 | 0x100000 | 0x200000 | 0x2000000 | 0x10000000
)
SENSOR_GPS = 0x20
SENSOR_PREARM = 0x10000000
# MAV_PROTOCOL_CAPABILITY: MISSION_FLOAT 1, PARAM_FLOAT 2, MISSION_INT 4, COMMAND_INT 8,
# SET_POSITION_TARGET_LOCAL_NED 128, SET_POSITION_TARGET_GLOBAL_INT 256, MAVLINK2 8192,
# MISSION_FENCE 16384, MISSION_RALLY 32768; PX4 also PARAM_ENCODE_BYTEWISE 4096... no: 0x1000
CAPABILITIES = 1 | 2 | 4 | 8 | 128 | 256 | 8192 | 16384 | 32768
CAP_PARAM_ENCODE_BYTEWISE = 1 << 12
CAP_PARAM_ENCODE_C_CAST = 1 << 17

MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 3, 4, 5
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 1, 2, 3, 4
FORCE_MAGIC = 21196
MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED = (
    1,
    7,
    8,
    9,
)
GLOBAL_SETPOINT_FRAMES = frozenset({5, 6, 11})  # GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, TERRAIN


#: Enum members as plain values for the setpoint path (an enum class attribute lookup costs
#: about a microsecond, and that path runs 10,000 times a second at 1000 vehicles).
_GROUND, _TAKEOFF, _VELOCITY, _ACCEL, _GOTO, _TRACK = (
    int(c) for c in (Ctrl.GROUND, Ctrl.TAKEOFF, Ctrl.VELOCITY, Ctrl.ACCEL, Ctrl.GOTO, Ctrl.TRACK)
)
_GUIDED = Behaviour.GUIDED


def _yaw_rotate(yaw: float, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """A body-frame vector in the local NED frame (rotation by ``yaw`` about down)."""
    c, sn = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - sn * v[1], sn * v[0] + c * v[1], v[2])


def _add(a: list[float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


#: Setpoints beyond these are absurd and refused (m, m/s, m/s^2).
ABSURD_POS_M, ABSURD_VEL_MPS, ABSURD_ACC_MPS2 = 1e6, 500.0, 100.0
#: Battery: a full one lasts this long armed (sim s); empty forces LAND.
BATTERY_ENDURANCE_S = 3600.0
CELLS = 4


@dataclass
class SimContext:
    """What a vehicle needs of its swarm (no back-reference to the Swarm object itself)."""

    cfg: SwarmConfig
    personality: Personality
    state: FleetState
    streams: StreamTable
    geo: FlatEarth
    now: Callable[[], float]
    wall: Callable[[], float]
    battery: np.ndarray  # (N,) remaining fraction
    drain: np.ndarray  # (N,) extra drain per sim second (fault)
    sp_deadline: np.ndarray  # (N,) sim time of the setpoint timeout (inf: none pending)
    wp_active: np.ndarray  # (N,) bool: a mission/RTL target whose arrival is watched
    wp_radius: np.ndarray  # (N,) arrival radius, m
    armed: np.ndarray  # (N,) bool


CommandHandler = Callable[["Vehicle", list[float], int], int]


class Vehicle:
    """Protocol state of one vehicle (row ``index`` of the swarm's state)."""

    def __init__(
        self,
        index: int,
        key: int,
        init: VehicleInit,
        ctx: SimContext,
        emit: Callable[[bytes], None],
        rng: random.Random,
    ) -> None:
        self.index = index
        self.key = key
        self.sysid = init.sysid
        self.init = init
        self.ctx = ctx
        self.p = ctx.personality
        self._emit = emit
        self.rng = rng
        self.encoder = Encoder(init.sysid, 1)
        self.counters: Counter[str] = Counter()
        self.faults = FaultConfig()
        self.mode: Mode = self.p.default_mode
        self.dead = False
        s = ctx.state
        i = index
        s.pos[i] = init.start_ned
        s.pos[i, 2] = 0.0
        s.hold_xy[i] = init.start_ned[:2]
        s.fixed_wing[i] = init.kind == "fixed_wing"
        s.yaw[i] = math.radians(init.heading_deg)
        cfg = ctx.cfg
        s.v_min[i] = cfg.v_min if init.kind == "fixed_wing" else 0.0
        s.v_max[i] = cfg.v_max
        s.u_max[i] = cfg.u_max
        s.cruise[i] = min(cfg.cruise_speed, cfg.v_max)
        s.loiter_radius[i] = (
            max(1.2 * cfg.v_max**2 / cfg.u_max, 50.0) if init.kind == "fixed_wing" else 0.0
        )
        self.home_ned = (float(init.start_ned[0]), float(init.start_ned[1]), 0.0)
        self.home_global = ctx.geo.point_to_global(*self.home_ned)
        self.params = ParamStore(
            PARAM_TABLES[self.p.name],
            self._initial_params(),
            bytewise=self.p.name == "px4",
        )
        self.apply_params()
        self.mission = ms.MissionServer(
            fault=lambda: self.faults.mission_fault,
            on_changed=self._mission_changed,
            first_current=self.p.mission_starts_at,
        )
        self.last_setpoint: Any = None  # last accepted SET_POSITION_TARGET_* (for the echo)
        self.last_setpoint_t = -math.inf  # sim time of the last setpoint seen in any mode
        self.mission_running = False
        self.loiter_until = math.inf
        self.rtl_phase = ""
        self.gcs_peers: set[tuple[int, int]] = set()
        self.gcs_last_contact = -math.inf
        self.failsafe = ""
        self.fence_breached = False
        self.statustexts: list[str] = []

    # -- parameters -------------------------------------------------------------------------
    def _initial_params(self) -> dict[str, float]:
        cfg = self.ctx.cfg
        s = self.ctx.state
        i = self.index
        return {
            "sysid": float(self.sysid),
            "takeoff_alt": 10.0 if self.p.name == "ardupilot" else 2.5,
            "setpoint_timeout": self.p.setpoint_timeout_s,
            "cruise_speed": float(s.cruise[i]),
            "climb_rate": 5.0 if self.init.kind == "fixed_wing" else 2.5,
            "descent_rate": 1.5,
            "wp_radius": 30.0 if self.init.kind == "fixed_wing" else 2.0,
            "rtl_alt": 15.0,
            "gcs_failsafe": 0.0,
            "gcs_timeout": 5.0 if self.p.name == "ardupilot" else 10.0,
            "fence_enable": 0.0,
            "fence_alt_max": 100.0 if self.p.name == "ardupilot" else 0.0,
            "fence_action": 1.0,
            "battery_capacity": 5000.0,
            "v_min": float(s.v_min[i]),
            "v_max": cfg.v_max,
            "u_max": cfg.u_max,
            "speedup": cfg.speedup if math.isfinite(cfg.speedup) else 0.0,
        }

    def apply_params(self) -> None:
        """Push parameter values into the physics state."""
        v = self.params.values
        s = self.ctx.state
        i = self.index
        s.cruise[i] = v["cruise_speed"]
        s.climb_rate[i] = v["climb_rate"]
        s.descent_rate[i] = v["descent_rate"]
        s.v_min[i] = v["v_min"] if self.init.kind == "fixed_wing" else 0.0
        s.v_max[i] = v["v_max"]
        s.u_max[i] = v["u_max"]
        self.ctx.wp_radius[i] = v["wp_radius"]

    # -- output -----------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        self._emit(self.encoder.pack(msg))

    def send_frame(self, frame: bytes) -> None:
        self._emit(frame)

    def statustext(self, text: str, severity: int = 4) -> None:
        self.statustexts.append(text)
        del self.statustexts[:-20]
        self.send(mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    # -- state queries ----------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return bool(self.ctx.armed[self.index])

    @armed.setter
    def armed(self, value: bool) -> None:
        self.ctx.armed[self.index] = value

    @property
    def ready(self) -> bool:
        """GPS fix and pre-arm checks pass (after ``ready_after_s`` of sim time)."""
        return self.ctx.now() >= self.ctx.cfg.ready_after_s

    @property
    def airborne(self) -> bool:
        return int(self.ctx.state.ctrl[self.index]) != _GROUND

    def time_boot_ms(self) -> int:
        return int(self.ctx.now() * 1000.0) & 0xFFFFFFFF

    def landed_state(self) -> int:
        c = int(self.ctx.state.ctrl[self.index])
        if c == Ctrl.GROUND:
            return LANDED_ON_GROUND
        if c == Ctrl.TAKEOFF:
            return LANDED_TAKEOFF
        if c == Ctrl.LAND:
            return LANDED_LANDING
        return LANDED_IN_AIR

    # -- inbound ----------------------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        """Dispatch one decoded message (STYLE 10: table, ignored types no-op, errors counted)."""
        name = msg.get_type()
        handler = _HANDLERS.get(name)
        if handler is None:
            self.counters["rx_ignored"] += 1
            return
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.sysid):
            self.counters["rx_wrong_target"] += 1
            return
        tcomp = getattr(msg, "target_component", None)
        if target == self.sysid and tcomp is not None and tcomp not in (0, 1):
            self.counters["rx_wrong_target"] += 1
            return
        self._note_sender(msg)
        try:
            handler(self, msg)
        except Exception:  # a handler bug must not stop the link (STYLE 10)
            self.counters["handler_errors"] += 1

    def _note_sender(self, msg: Any) -> None:
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if peer in self.gcs_peers:
            self.gcs_last_contact = self.ctx.now()

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.type == 6:  # MAV_TYPE_GCS
            self.gcs_peers.add((msg.get_srcSystem(), msg.get_srcComponent()))
            self.gcs_last_contact = self.ctx.now()

    # -- commands ---------------------------------------------------------------------------
    def _on_command_long(self, msg: Any) -> None:
        params = [
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        ]
        self._command(msg, msg.command, params, -1)

    def _on_command_int(self, msg: Any) -> None:
        scale = 1e-7 if msg.frame in GLOBAL_SETPOINT_FRAMES | {0, 3} else 1e-4
        params = [
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.x * scale,
            msg.y * scale,
            msg.z,
        ]
        if msg.x == 0 and msg.y == 0:
            params[4] = params[5] = math.nan  # COMMAND_INT: 0 lat/lon means "unset" (e.g. 192)
        self._command(msg, msg.command, params, msg.frame)

    def _command(self, msg: Any, command: int, params: list[float], frame: int) -> None:
        handler = _COMMANDS.get(command)
        if handler is None:
            self.counters["commands_unsupported"] += 1
            result = UNSUPPORTED
        else:
            result = handler(self, params, frame)
        self.counters["commands"] += 1
        if result != ACCEPTED:
            self.counters["commands_refused"] += 1
        self.send(mavlink.MAVLink_command_ack_message(
            command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))  # fmt: skip

    def _refuse(self, why: str) -> int:
        self.statustext(why)
        return self.p.refusal

    def cmd_arm(self, p: list[float], frame: int) -> int:
        force = p[1] == FORCE_MAGIC
        if p[0] == 1.0:
            if self.armed:
                return ACCEPTED
            if not self.ready and not force:
                return self._refuse("PreArm: Need Position Estimate")
            if self.mode.behaviour in (Behaviour.RTL, Behaviour.LAND) and not force:
                return self._refuse(f"Arm: Mode {self.mode.name} not armable")
            if self.battery_fraction() <= 0.0:
                return self._refuse("PreArm: Battery empty")
            self.armed = True
            self.statustext("Arming motors", 6)
            if self.mode.behaviour == Behaviour.AUTO:
                self.start_mission()
            elif self.mode.behaviour == Behaviour.TAKEOFF:
                self.start_takeoff(self.params.values["takeoff_alt"])
            return ACCEPTED
        if p[0] == 0.0:
            if not self.armed:
                return ACCEPTED
            if self.airborne and not force:
                return self._refuse("Disarm: vehicle in flight")
            self.disarm(crash=self.airborne)
            return ACCEPTED
        return DENIED

    def disarm(self, crash: bool = False) -> None:
        s = self.ctx.state
        i = self.index
        self.armed = False
        self.mission_running = False
        self.ctx.wp_active[i] = False
        self.ctx.sp_deadline[i] = math.inf
        if crash:
            self.counters["crashes"] += 1
            s.pos[i, 2] = 0.0
        s.ctrl[i] = Ctrl.GROUND
        s.vel[i] = 0.0
        s.flying_fw[i] = False
        s.hold_xy[i] = s.pos[i, :2]

    def cmd_takeoff(self, p: list[float], frame: int) -> int:
        if not self.armed:
            return self._refuse("Takeoff: not armed")
        if self.airborne:
            return self._refuse("Takeoff: already flying")
        alt = p[6]
        if self.p.name == "px4":
            alt = (
                alt - self.ctx.geo.alt0 if math.isfinite(alt) else self.params.values["takeoff_alt"]
            )
        else:
            if self.mode.behaviour != Behaviour.GUIDED:
                return self._refuse("Takeoff: not in GUIDED")
            if not math.isfinite(alt) or alt <= 0:
                alt = self.params.values["takeoff_alt"]
        if not math.isfinite(alt) or alt <= 0.0 or alt > 10_000.0:
            return self._refuse("Takeoff: bad altitude")
        if self.p.takeoff_mode is not None:
            self.mode = self.p.takeoff_mode
        self.start_takeoff(alt)
        return ACCEPTED

    def start_takeoff(self, alt_m: float) -> None:
        s = self.ctx.state
        i = self.index
        s.ctrl[i] = Ctrl.TAKEOFF
        s.hold_xy[i] = s.pos[i, :2]
        s.hold_z[i] = -alt_m
        s.use_vz[i] = False

    def cmd_land(self, p: list[float], frame: int) -> int:
        return self.change_mode(self.p.land_mode)

    def cmd_rtl(self, p: list[float], frame: int) -> int:
        return self.change_mode(self.p.rtl_mode)

    def cmd_set_mode(self, p: list[float], frame: int) -> int:
        if not math.isfinite(p[0]) or not (int(p[0]) & 1):
            return DENIED  # only custom modes (base mode flag 1) are supported
        mode = self.p.decode_set_mode(p[1], p[2])
        if mode is None:
            return self._refuse("Unknown mode")
        return self.change_mode(mode)

    def _on_set_mode(self, msg: Any) -> None:
        mode = self.p.mode_by_number(msg.custom_mode) if msg.base_mode & 1 else None
        result = self.change_mode(mode) if mode is not None else self.p.refusal
        if self.p.acks_set_mode_message:
            self.send(mavlink.MAVLink_command_ack_message(
                11, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))  # fmt: skip

    def change_mode(self, mode: Mode) -> int:
        """Switch to ``mode`` if allowed; ACCEPTED or the refusal's MAV_RESULT."""
        if mode == self.mode:
            return ACCEPTED
        b = mode.behaviour
        if mode.needs_position and not self.ready:
            return self._refuse(f"Mode change to {mode.name} failed: requires position")
        if b == Behaviour.AUTO and len(self.mission.missions[0]) <= self.p.mission_starts_at:
            return self._refuse("Mission: no mission")
        if b == Behaviour.GUIDED and self.p.leaves_guided_on_timeout and not self.offboard_signal():
            return TEMPORARILY_REJECTED  # PX4: OFFBOARD needs a setpoint stream first
        self.set_mode(mode)
        return ACCEPTED

    def offboard_signal(self) -> bool:
        """PX4: is there a setpoint stream (one within the timeout) to switch OFFBOARD on?"""
        return self.ctx.now() - self.last_setpoint_t <= self.params.values["setpoint_timeout"]

    def set_mode(self, mode: Mode) -> None:
        """Enter ``mode`` and set the flight targets its behaviour needs (no checks)."""
        self.mode = mode
        s = self.ctx.state
        i = self.index
        self.mission_running = False
        self.ctx.wp_active[i] = False
        self.rtl_phase = ""
        if self.mode.behaviour != Behaviour.GUIDED:
            self.ctx.sp_deadline[i] = math.inf
        b = mode.behaviour
        if not self.airborne:
            if b == Behaviour.AUTO and self.armed:
                self.start_mission()
            if b == Behaviour.TAKEOFF and self.armed:
                self.start_takeoff(self.params.values["takeoff_alt"])
            return
        if b == Behaviour.HOLD:
            self.hold_here()
        elif b == Behaviour.GUIDED:
            if self.p.leaves_guided_on_timeout and self.last_setpoint is not None:
                self._apply_setpoint(self.last_setpoint)
            else:
                self.hold_here()
        elif b == Behaviour.AUTO:
            self.start_mission()
        elif b == Behaviour.RTL:
            self.start_rtl()
        elif b == Behaviour.LAND:
            s.ctrl[i] = Ctrl.LAND
            s.hold_xy[i] = s.pos[i, :2]
        elif b == Behaviour.TAKEOFF:
            self.hold_here()

    def hold_here(self) -> None:
        """Hold the current position (multirotor) or loiter about it (fixed-wing)."""
        s = self.ctx.state
        i = self.index
        if not self.airborne:
            return
        s.ctrl[i] = Ctrl.HOLD
        s.use_vz[i] = False
        s.hold_z[i] = s.pos[i, 2]
        if s.fixed_wing[i]:
            yaw = s.yaw[i]
            r = s.loiter_radius[i]
            s.hold_xy[i] = s.pos[i, :2] + r * np.array([-math.sin(yaw), math.cos(yaw)])
        else:
            s.hold_xy[i] = s.pos[i, :2]

    def cmd_set_message_interval(self, p: list[float], frame: int) -> int:
        if not math.isfinite(p[0]):
            return DENIED
        ok = self.ctx.streams.set_interval(self.index, int(p[0]), p[1], self.ctx.now())
        return ACCEPTED if ok else self.p.refusal

    def cmd_get_message_interval(self, p: list[float], frame: int) -> int:
        if not math.isfinite(p[0]) or int(p[0]) not in STREAM_INDEX:
            return self.p.refusal
        msgid = int(p[0])
        self.send(mavlink.MAVLink_message_interval_message(
            msgid, self.ctx.streams.interval_us(self.index, msgid)))  # fmt: skip
        return ACCEPTED

    def cmd_request_message(self, p: list[float], frame: int) -> int:
        if not math.isfinite(p[0]):
            return DENIED
        msgid = int(p[0])
        if msgid == 148:
            self.send(self.autopilot_version())
            return ACCEPTED
        if msgid == 22:  # PARAM_VALUE, p2 = index
            if math.isfinite(p[1]) and 0 <= int(p[1]) < len(self.params):
                self.send_param(int(p[1]))
                return ACCEPTED
            return self.p.refusal
        msg = self.build(msgid, force=True)
        if msg is None:
            return self.p.refusal
        self.send(msg)
        return ACCEPTED

    def cmd_autopilot_capabilities(self, p: list[float], frame: int) -> int:
        self.send(self.autopilot_version())
        return ACCEPTED

    def cmd_get_home(self, p: list[float], frame: int) -> int:
        self.send(self.home_position())
        return ACCEPTED

    def cmd_set_home(self, p: list[float], frame: int) -> int:
        if p[0] == 1.0:
            pos = self.ctx.state.pos[self.index]
            self.home_ned = (float(pos[0]), float(pos[1]), float(pos[2]))
        else:
            lat, lon, alt = p[4], p[5], p[6]
            if (
                not all(math.isfinite(v) for v in (lat, lon, alt))
                or abs(lat) > 90
                or abs(lon) > 180
            ):
                return DENIED
            self.home_ned = self.ctx.geo.to_ned(lat, lon, alt)
        self.home_global = self.ctx.geo.point_to_global(*self.home_ned)
        self.send(self.home_position())
        return ACCEPTED

    def cmd_change_speed(self, p: list[float], frame: int) -> int:
        speed = p[1]
        if not math.isfinite(speed) or speed <= 0 or speed > ABSURD_VEL_MPS:
            return DENIED
        self.params.values["cruise_speed"] = min(speed, self.params.values["v_max"])
        self.apply_params()
        return ACCEPTED

    def cmd_set_mission_current(self, p: list[float], frame: int) -> int:
        if not math.isfinite(p[0]) or not self.mission.set_current(int(p[0])):
            return DENIED
        self.send(self.mission.current_message(self.mission_running))
        if self.mission_running:
            self.fly_current_item()
        return ACCEPTED

    def cmd_mission_start(self, p: list[float], frame: int) -> int:
        first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
        if first is not None and first < len(self.mission.missions[0]):
            self.mission.current = first
        return self.change_mode(self.p.auto_mode)

    def cmd_reposition(self, p: list[float], frame: int) -> int:
        """DO_REPOSITION: fly to lat/lon/alt (p5..p7, NaN keeps the current value)."""
        if not self.airborne or not self.armed:
            return self._refuse("Reposition: not flying")
        s = self.ctx.state
        i = self.index
        n, e, d = (float(v) for v in s.pos[i])
        lat, lon, alt = p[4], p[5], p[6]
        if math.isfinite(lat) and math.isfinite(lon):
            if abs(lat) > 90 or abs(lon) > 180:
                return DENIED
            n, e, _ = self.ctx.geo.to_ned(lat, lon, self.ctx.geo.alt0)
        if math.isfinite(alt):
            d = -alt if frame in (3, 6) else self.ctx.geo.alt0 - alt
        mode = self.p.guided_mode if self.p.name == "ardupilot" else self.p.hold_mode
        self.mode = mode
        self.mission_running = False
        self.ctx.sp_deadline[i] = math.inf
        self.goto(n, e, d)
        return ACCEPTED

    def goto(self, n: float, e: float, d: float, watch: bool = False) -> None:
        s = self.ctx.state
        i = self.index
        s.ctrl[i] = Ctrl.GOTO
        s.target_pos[i] = (n, e, d)
        s.hold_z[i] = d
        s.use_vz[i] = False
        self.ctx.wp_active[i] = watch

    # -- setpoints --------------------------------------------------------------------------
    def _on_set_position_target_local_ned(self, msg: Any) -> None:
        self._on_setpoint(msg, is_global=False)

    def _on_set_position_target_global_int(self, msg: Any) -> None:
        self._on_setpoint(msg, is_global=True)

    def _on_setpoint(self, msg: Any, is_global: bool) -> None:
        c = self.counters
        if not self._setpoint_valid(msg, is_global):
            c["setpoints_rejected"] += 1
            return
        self.last_setpoint_t = self.ctx.now()
        if self.mode.behaviour != _GUIDED:
            if self.p.leaves_guided_on_timeout:
                self.last_setpoint = msg  # PX4 keeps it for the switch to OFFBOARD
            c["setpoints_ignored_mode"] += 1
            return
        c["setpoints_accepted"] += 1
        self._apply_setpoint(msg)

    def _setpoint_valid(self, msg: Any, is_global: bool) -> bool:
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if is_global:
            if frame not in GLOBAL_SETPOINT_FRAMES:
                return False
        elif frame not in self.p.accepts_setpoint_frames:
            return False
        if mask & 512 and self.p.rejects_force_bit:
            return False
        if is_global:
            pos_vals = [msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt]
            if not (mask & 1) and not (-90 <= pos_vals[0] <= 90 and -180 <= pos_vals[1] <= 180):
                return False
        else:
            pos_vals = [msg.x, msg.y, msg.z]
        vel_vals = [msg.vx, msg.vy, msg.vz]
        acc_vals = [msg.afx, msg.afy, msg.afz]
        for bit, (vals, limit) in enumerate(
            ((pos_vals, ABSURD_POS_M), (vel_vals, ABSURD_VEL_MPS), (acc_vals, ABSURD_ACC_MPS2))
        ):
            for k, v in enumerate(vals):
                if mask & (1 << (3 * bit + k)):
                    continue
                if not math.isfinite(v):
                    return False
                if (not is_global or bit > 0) and abs(v) > limit:
                    return False
        if not (mask & 1024) and not math.isfinite(msg.yaw):
            return False
        ignored_all = (mask & 0x1FF) == 0x1FF
        return not (ignored_all and mask & 1024)  # nothing to follow at all

    def _apply_setpoint(self, msg: Any) -> None:
        """Turn an (already validated) setpoint into flight targets.

        Plain float arithmetic, one row write per state array: at 1000 vehicles and 10 Hz this
        runs 10,000 times a second (numpy temporaries for 3-vectors cost ~3x as much).
        """
        s = self.ctx.state
        i = self.index
        mask = msg.type_mask
        is_global = msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
        frame = msg.coordinate_frame
        use_pos_xy = not (mask & 0x3)
        use_pos_z = not (mask & 0x4)
        use_vel_xy = not (mask & 0x18)
        use_vz = not (mask & 0x20)
        use_acc_xy = not (mask & 0xC0)
        if is_global:
            geo = self.ctx.geo
            tn, te, _ = geo.to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, geo.alt0)
            td = -msg.alt if frame in (6, 11) else geo.alt0 - msg.alt
            target = (tn, te, td)
        else:
            target = (msg.x, msg.y, msg.z)
        vel = (msg.vx, msg.vy, msg.vz)
        acc = (msg.afx, msg.afy, msg.afz)
        if not is_global and frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
            yaw = float(s.yaw[i])
            vel, acc = _yaw_rotate(yaw, vel), _yaw_rotate(yaw, acc)
            if frame == MAV_FRAME_BODY_OFFSET_NED:
                target = _add(s.pos[i].tolist(), _yaw_rotate(yaw, target))
        elif not is_global and frame == MAV_FRAME_LOCAL_OFFSET_NED:
            target = _add(s.pos[i].tolist(), target)
        self.last_setpoint = msg
        self.ctx.wp_active[i] = False
        s.use_acc_ff[i] = use_acc_xy
        ax, ay, az = (a if math.isfinite(a) else 0.0 for a in acc)
        vx, vy, vz = (v if math.isfinite(v) else 0.0 for v in vel)
        if use_pos_xy and not use_vel_xy:
            vx = vy = 0.0
        if not use_acc_xy:
            ax = ay = 0.0
        s.target_acc[i] = (ax, ay, az)
        s.target_vel[i] = (vx, vy, vz)
        airborne = self.airborne
        if use_pos_xy:
            s.target_pos[i] = target
            if airborne:  # a moving target, or a place
                s.ctrl[i] = _TRACK if use_vel_xy else _GOTO
        elif use_vel_xy:
            if airborne:
                s.ctrl[i] = _VELOCITY
        elif use_acc_xy:
            if airborne:
                s.ctrl[i] = _ACCEL
        elif airborne and int(s.ctrl[i]) != _TAKEOFF:
            s.target_vel[i, :2] = 0.0
            s.ctrl[i] = _VELOCITY
        if use_pos_z:
            s.hold_z[i] = target[2]
            s.use_vz[i] = False
        else:
            s.use_vz[i] = use_vz
        s.yaw_target[i] = msg.yaw if not (mask & 1024) else math.nan
        if not airborne and self.armed and self.p.name == "px4":
            climb = (use_pos_z and target[2] < -0.5) or (use_vz and vel[2] < -0.1)
            if climb:  # PX4 offboard takes off from the ground on a climbing setpoint
                s.ctrl[i] = _VELOCITY
                if use_pos_z:
                    s.hold_z[i] = target[2]
        if airborne and s.ctrl[i] == _TAKEOFF:
            s.ctrl[i] = _VELOCITY
        if self.p.name == "px4" or not use_pos_xy:
            self.ctx.sp_deadline[i] = self.ctx.now() + self.params.values["setpoint_timeout"]

    def on_setpoint_timeout(self) -> None:
        """No setpoint for the timeout: brake and hold (ArduCopter), leave OFFBOARD (PX4)."""
        self.ctx.sp_deadline[self.index] = math.inf
        self.counters["setpoint_timeouts"] += 1
        if self.p.leaves_guided_on_timeout:
            self.statustext("Offboard signal lost: Hold")
            self.set_mode(self.p.hold_mode)
        else:
            self.hold_here()

    # -- parameters protocol ----------------------------------------------------------------
    def send_param(self, index: int) -> None:
        name, value, ptype = self.params.wire(index)
        self.send(mavlink.MAVLink_param_value_message(
            name.encode(), value, ptype, len(self.params), index))  # fmt: skip

    def _on_param_request_list(self, msg: Any) -> None:
        for k in range(len(self.params)):
            self.send_param(k)

    def _on_param_request_read(self, msg: Any) -> None:
        idx: int | None = msg.param_index
        if idx is None or idx < 0:
            idx = self.params.index_of(_param_name(msg.param_id))
        if idx is None or not 0 <= idx < len(self.params):
            self.counters["params_unknown"] += 1
            return
        self.send_param(idx)

    def _on_param_set(self, msg: Any) -> None:
        idx = self.params.index_of(_param_name(msg.param_id))
        if idx is None:
            self.counters["params_unknown"] += 1
            return
        if self.params.set_wire(idx, msg.param_value):
            self.counters["params_set"] += 1
            self.apply_params()
        self.send_param(idx)  # the echo carries the value now in force

    # -- missions ---------------------------------------------------------------------------
    def _on_mission(self, msg: Any) -> None:
        before = self.mission.current
        for out in self.mission.handle(msg, self.ctx.wall()):
            self.send(out)
        if self.mission_running and self.mission.current != before:
            self.fly_current_item()

    def _mission_changed(self, mission_type: int) -> None:
        if mission_type == 0 and self.mission_running:
            self.mission_running = False
            self.hold_here()

    def start_mission(self) -> None:
        items = self.mission.missions[0]
        if self.mission.current < self.p.mission_starts_at:
            self.mission.current = min(self.p.mission_starts_at, max(len(items) - 1, 0))
        self.mission_running = True
        self.fly_current_item()

    def fly_current_item(self) -> None:
        """Start flying the current mission item (skipping the ones the mock does not fly)."""
        items = self.mission.missions[0]
        s = self.ctx.state
        i = self.index
        while self.mission.current < len(items):
            item = items[self.mission.current]
            if item.command in ms.NAV_COMMANDS:
                break
            self.mission.current += 1  # DO_* and CONDITION_* items: nothing to fly
        else:
            self.mission_running = False
            self.hold_here()
            return
        self.send(self.mission.current_message(True))
        n, e, d = self._item_ned(item)
        self.loiter_until = math.inf
        if item.command == ms.NAV_TAKEOFF:
            if not self.airborne:
                self.start_takeoff(max(-d, 1.0))
                return
            self.goto(float(s.pos[i, 0]), float(s.pos[i, 1]), d, watch=True)
            return
        if not self.airborne:
            self.start_takeoff(max(-d, self.params.values["takeoff_alt"]))  # implicit takeoff
            return
        if item.command == ms.NAV_LAND:
            if math.isfinite(n) and (item.x or item.y):
                self.rtl_phase = "land_at"
                self.goto(n, e, float(s.pos[i, 2]), watch=True)
            else:
                s.ctrl[i] = Ctrl.LAND
                s.hold_xy[i] = s.pos[i, :2]
            return
        if item.command == ms.NAV_RTL:
            self.start_rtl()
            return
        self.goto(n, e, d, watch=True)
        r = item.param2 if item.command == ms.NAV_WAYPOINT and item.param2 > 0 else None
        self.ctx.wp_radius[i] = r if r is not None else self.params.values["wp_radius"]

    def _item_ned(self, item: ms.MissionItem) -> tuple[float, float, float]:
        s = self.ctx.state
        i = self.index
        if item.frame in ms.LOCAL_FRAMES:
            return item.x * 1e-4, item.y * 1e-4, -item.z
        if item.frame in ms.GLOBAL_FRAMES and (item.x or item.y):
            n, e, _ = self.ctx.geo.to_ned(item.x * 1e-7, item.y * 1e-7, self.ctx.geo.alt0)
        else:
            n, e = float(s.pos[i, 0]), float(s.pos[i, 1])
        if item.frame in (3, 6, 10, 11):
            d = self.home_ned[2] - item.z  # relative to home
        else:
            d = self.ctx.geo.alt0 - item.z
        if item.z == 0 and item.command not in (ms.NAV_LAND, ms.NAV_TAKEOFF):
            d = float(s.pos[i, 2])  # altitude 0: keep the current altitude
        return n, e, d

    def on_target_reached(self) -> None:
        """The watched mission/RTL target is within its radius."""
        s = self.ctx.state
        i = self.index
        self.ctx.wp_active[i] = False
        if self.rtl_phase == "return":
            self.rtl_phase = ""
            if s.fixed_wing[i]:
                s.ctrl[i] = Ctrl.HOLD
                s.hold_xy[i] = self.home_ned[:2]
            else:
                s.ctrl[i] = Ctrl.LAND
                s.hold_xy[i] = self.home_ned[:2]
            return
        if self.rtl_phase == "land_at":
            self.rtl_phase = ""
            s.ctrl[i] = Ctrl.LAND
            s.hold_xy[i] = s.pos[i, :2]
            return
        if not self.mission_running:
            return
        items = self.mission.missions[0]
        seq = self.mission.current
        item = items[seq]
        if item.command == ms.NAV_LOITER_UNLIM:
            self.send(mavlink.MAVLink_mission_item_reached_message(seq))
            self._loiter_at(item)
            return
        if item.command == ms.NAV_LOITER_TIME and math.isinf(self.loiter_until):
            self._loiter_at(item)
            self.loiter_until = self.ctx.now() + max(item.param1, 0.0)
            return
        hold = item.param1 if item.command == ms.NAV_WAYPOINT else 0.0
        if hold > 0 and math.isinf(self.loiter_until):
            self._loiter_at(item)
            self.loiter_until = self.ctx.now() + hold
            return
        self.advance_mission()

    def _loiter_at(self, item: ms.MissionItem) -> None:
        s = self.ctx.state
        i = self.index
        s.ctrl[i] = Ctrl.HOLD
        s.hold_xy[i] = s.target_pos[i, :2]
        s.hold_z[i] = s.target_pos[i, 2]

    def advance_mission(self) -> None:
        seq = self.mission.current
        self.loiter_until = math.inf
        self.send(mavlink.MAVLink_mission_item_reached_message(seq))
        self.counters["mission_items_reached"] += 1
        if seq + 1 >= len(self.mission.missions[0]):
            self.mission_running = False
            self.hold_here()
            self.send(self.mission.current_message(False))
            return
        self.mission.current = seq + 1
        self.fly_current_item()

    def start_rtl(self) -> None:
        s = self.ctx.state
        i = self.index
        alt = max(self.params.values["rtl_alt"], -float(s.pos[i, 2]))
        self.rtl_phase = "return"
        self.goto(self.home_ned[0], self.home_ned[1], -alt, watch=True)
        self.ctx.wp_radius[self.index] = max(self.params.values["wp_radius"], 2.0)

    # -- events from the physics step -------------------------------------------------------
    def on_takeoff_done(self) -> None:
        s = self.ctx.state
        i = self.index
        if self.mission_running:
            seq = self.mission.current
            items = self.mission.missions[0]
            if seq < len(items) and items[seq].command == ms.NAV_TAKEOFF:
                self.advance_mission()
            else:
                self.fly_current_item()
            return
        if self.p.mode_after_takeoff is not None and self.mode.behaviour == Behaviour.TAKEOFF:
            self.mode = self.p.mode_after_takeoff
        s.ctrl[i] = Ctrl.HOLD
        s.hold_xy[i] = s.pos[i, :2]
        if s.fixed_wing[i]:
            self.hold_here()

    def on_touchdown(self) -> None:
        in_mission = self.mission_running
        self.statustext("Landed, disarming", 6)
        self.disarm()
        if in_mission:  # a NAV_LAND item is done when the vehicle is down
            seq = self.mission.current
            self.send(mavlink.MAVLink_mission_item_reached_message(seq))
            self.counters["mission_items_reached"] += 1
            self.send(self.mission.current_message(False))

    def slow_tick(self, now: float, wall: float) -> None:
        """Checks at a few Hz of sim time: loiter timers, failsafes, mission upload resend."""
        if self.mission_running and now >= self.loiter_until:
            self.advance_mission()
        for out in self.mission.tick(wall):
            self.send(out)
        if self.armed and self.airborne:
            self._check_gcs_failsafe(now)
            self._check_fence()
            if self.battery_fraction() <= 0.0 and self.mode.behaviour != Behaviour.LAND:
                self.statustext("Battery failsafe: LAND", 2)
                self.set_mode(self.p.land_mode)

    def _check_gcs_failsafe(self, now: float) -> None:
        action = int(self.params.values["gcs_failsafe"])
        if action == 0 or not self.gcs_peers or self.failsafe == "gcs":
            if self.failsafe == "gcs" and now - self.gcs_last_contact < 1.0:
                self.failsafe = ""  # contact regained: the failsafe may fire again later
            return
        if now - self.gcs_last_contact < self.params.values["gcs_timeout"]:
            return
        self.failsafe = "gcs"
        self.counters["gcs_failsafes"] += 1
        mode = self._gcs_failsafe_mode(action)
        self.statustext(f"GCS Failsafe: {mode.name}", 2)
        if (
            mode.behaviour == Behaviour.AUTO
            and len(self.mission.missions[0]) > self.p.mission_starts_at
        ):
            self.set_mode(mode)
        elif mode.behaviour == Behaviour.AUTO:
            self.set_mode(self.p.rtl_mode)
        else:
            self.set_mode(mode)

    def _gcs_failsafe_mode(self, action: int) -> Mode:
        """ArduCopter FS_GCS_ENABLE: 1 RTL, 2 continue mission (AUTO), 5 LAND, 7 BRAKE;
        PX4 NAV_DLL_ACT: 1 Hold, 2 RTL, 3 Land, 4 Mission (a mock extension)."""
        p = self.p
        table: dict[int, Mode]
        if p.name == "ardupilot":
            table = {1: p.rtl_mode, 2: p.auto_mode, 3: p.rtl_mode, 4: p.rtl_mode, 5: p.land_mode,
                     6: p.rtl_mode, 7: CopterMode.BRAKE}  # fmt: skip
        else:
            table = {1: p.hold_mode, 2: p.rtl_mode, 3: p.land_mode, 4: p.auto_mode}
        return table.get(action, p.rtl_mode)

    def _check_fence(self) -> None:
        if not self.params.values["fence_enable"] or self.fence_breached:
            return
        pos = self.ctx.state.pos[self.index]
        alt_max = self.params.values["fence_alt_max"]
        breach = alt_max > 0 and -pos[2] > alt_max
        if not breach:
            breach = not _inside_fence(
                self.mission.missions[1], self.ctx.geo, float(pos[0]), float(pos[1])
            )
        if not breach:
            return
        self.fence_breached = True
        self.counters["fence_breaches"] += 1
        action = int(self.params.values["fence_action"])
        mode: Mode | None
        if self.p.name == "ardupilot":
            mode = {0: None, 2: self.p.land_mode, 4: CopterMode.BRAKE}.get(action, self.p.rtl_mode)
        else:
            mode = {2: self.p.hold_mode, 3: self.p.rtl_mode, 5: self.p.land_mode}.get(
                int(self.params.values["fence_enable"]), self.p.rtl_mode
            )
        self.statustext("Fence breached", 2)
        if mode is not None:
            self.set_mode(mode)

    def battery_fraction(self) -> float:
        return float(self.ctx.battery[self.index])

    # -- misc inbound -----------------------------------------------------------------------
    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            now_ns = int(self.ctx.now() * 1e9)
            self.send(mavlink.MAVLink_timesync_message(now_ns, msg.ts1))

    def _on_request_data_stream(self, msg: Any) -> None:
        if self.p.name != "ardupilot":
            return
        groups = list(DATA_STREAM_GROUPS) if msg.req_stream_id == 0 else [msg.req_stream_id]
        rate = msg.req_message_rate
        for g in groups:
            for msgid in DATA_STREAM_GROUPS.get(g, ()):
                us = 1e6 / rate if msg.start_stop and rate > 0 else -1.0
                self.ctx.streams.set_interval(self.index, msgid, us, self.ctx.now())

    def _on_ftp(self, msg: Any) -> None:
        """MAVFTP is not served: NAK every request (error FileNotFound) so clients fall back."""
        payload = list(msg.payload)
        seq = payload[0] | payload[1] << 8
        reply = [0] * 251
        reply[0], reply[1] = (seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF
        reply[2] = payload[2]
        reply[3] = 129  # NAK
        reply[4] = 1  # size
        reply[5] = payload[3]  # req_opcode
        reply[12] = 10  # FileNotFound
        self.send(mavlink.MAVLink_file_transfer_protocol_message(
            0, msg.get_srcSystem(), msg.get_srcComponent(), reply))  # fmt: skip

    # -- telemetry --------------------------------------------------------------------------
    def heartbeat(self) -> Any:
        base = 1 | (128 if self.armed else 0)
        if self.mode.behaviour in (Behaviour.GUIDED, Behaviour.AUTO, Behaviour.RTL):
            base |= 8 | 16 | 4 * (self.mode.behaviour == Behaviour.AUTO)
        status = MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY
        if self.battery_fraction() < 0.1 and self.armed:
            status = MAV_STATE_CRITICAL
        return mavlink.MAVLink_heartbeat_message(
            self.p.mav_type(self.init.kind),
            self.p.autopilot,
            base,
            self.mode.custom_mode,
            status,
            3,
        )

    def sys_status(self) -> Any:
        health = SENSORS_PRESENT
        if not self.ready:
            health &= ~(SENSOR_GPS | SENSOR_PREARM)
        frac = self.battery_fraction()
        mv = int(CELLS * (3500 + 700 * frac))
        current = 1500 if self.armed else 50
        return mavlink.MAVLink_sys_status_message(
            SENSORS_PRESENT, SENSORS_PRESENT, health, 200, mv, current, round(100 * frac),
            0, 0, 0, 0, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def battery_status(self) -> Any:
        frac = self.battery_fraction()
        cell = int(3500 + 700 * frac)
        voltages = [cell] * CELLS + [65535] * (10 - CELLS)
        cap = self.params.values["battery_capacity"]
        return mavlink.MAVLink_battery_status_message(
            0, 1, 1, 32767, voltages, 1500 if self.armed else 50, int(cap * (1 - frac)), -1,
            round(100 * frac), 0, 1 if frac > 0.2 else 3, [0, 0, 0, 0], 0, 0,
        )  # fmt: skip

    def global_position(self) -> tuple[int, int, int]:
        lat, lon, alt = self.ctx.geo.point_to_global(
            *(float(v) for v in self.ctx.state.pos[self.index])
        )
        return round(lat * 1e7), round(lon * 1e7), round(alt * 1000)

    def gps_raw_int(self) -> Any:
        s = self.ctx.state
        i = self.index
        lat, lon, alt = self.global_position()
        fix = 3 if self.ready else 1
        speed = float(np.hypot(s.vel[i, 0], s.vel[i, 1]))
        cog = round(math.degrees(float(s.yaw[i])) % 360 * 100)
        return mavlink.MAVLink_gps_raw_int_message(
            int(self.ctx.now() * 1e6), fix, lat, lon, alt, 80, 120, int(speed * 100), cog,
            12 if self.ready else 3, alt, 500, 800, 200, 0, 0,
        )  # fmt: skip

    def global_position_int(self) -> Any:
        s = self.ctx.state
        i = self.index
        lat, lon, alt = self.global_position()
        rel = round((self.home_ned[2] - float(s.pos[i, 2])) * 1000)
        v = s.vel[i]
        hdg = round(math.degrees(float(s.yaw[i])) % 360 * 100) % 36000
        return mavlink.MAVLink_global_position_int_message(
            self.time_boot_ms(), lat, lon, alt, rel,
            round(v[0] * 100), round(v[1] * 100), round(v[2] * 100), hdg,
        )  # fmt: skip

    def local_position_ned(self) -> Any:
        s = self.ctx.state
        i = self.index
        p, v = s.pos[i], s.vel[i]
        return mavlink.MAVLink_local_position_ned_message(
            self.time_boot_ms(), *(float(x) for x in p), *(float(x) for x in v)
        )

    def attitude(self) -> Any:
        s = self.ctx.state
        i = self.index
        roll, pitch = attitude(s)
        return mavlink.MAVLink_attitude_message(
            self.time_boot_ms(), float(roll[i]), float(pitch[i]), float(_wrap(s.yaw[i])), 0.0, 0.0,
            float(s.yaw_rate[i]),
        )  # fmt: skip

    def attitude_quaternion(self) -> Any:
        s = self.ctx.state
        i = self.index
        half = float(_wrap(s.yaw[i])) / 2
        return mavlink.MAVLink_attitude_quaternion_message(
            self.time_boot_ms(), math.cos(half), 0.0, 0.0, math.sin(half), 0.0, 0.0,
            float(s.yaw_rate[i]), [0.0, 0.0, 0.0, 0.0],
        )  # fmt: skip

    def vfr_hud(self) -> Any:
        s = self.ctx.state
        i = self.index
        speed = float(np.hypot(s.vel[i, 0], s.vel[i, 1]))
        hdg = round(math.degrees(float(s.yaw[i]))) % 360
        alt = self.ctx.geo.alt0 - float(s.pos[i, 2])
        return mavlink.MAVLink_vfr_hud_message(
            speed, speed, hdg, 50 if self.armed else 0, alt, -float(s.vel[i, 2])
        )

    def home_position(self) -> Any:
        lat, lon, alt = self.home_global
        n, e, d = self.home_ned
        return mavlink.MAVLink_home_position_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            n, e, d, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.ctx.now() * 1e6),
        )  # fmt: skip

    def extended_sys_state(self) -> Any:
        return mavlink.MAVLink_extended_sys_state_message(0, self.landed_state())

    def system_time(self) -> Any:
        return mavlink.MAVLink_system_time_message(0, self.time_boot_ms())

    def position_target(self, want_global: bool) -> Any:
        sp = self.last_setpoint
        if sp is None or self.mode.behaviour != Behaviour.GUIDED:
            return None
        is_global = sp.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
        if is_global != want_global:
            return None
        if is_global:
            return mavlink.MAVLink_position_target_global_int_message(
                self.time_boot_ms(), sp.coordinate_frame, sp.type_mask, sp.lat_int, sp.lon_int,
                sp.alt, sp.vx, sp.vy, sp.vz, sp.afx, sp.afy, sp.afz, sp.yaw, sp.yaw_rate,
            )  # fmt: skip
        return mavlink.MAVLink_position_target_local_ned_message(
            self.time_boot_ms(), sp.coordinate_frame, sp.type_mask, sp.x, sp.y, sp.z,
            sp.vx, sp.vy, sp.vz, sp.afx, sp.afy, sp.afz, sp.yaw, sp.yaw_rate,
        )  # fmt: skip

    def autopilot_version(self) -> Any:
        caps = CAPABILITIES | (
            CAP_PARAM_ENCODE_BYTEWISE if self.p.name == "px4" else CAP_PARAM_ENCODE_C_CAST
        )
        sw = (
            (4 << 24) | (6 << 16) | (0 << 8) | 255
            if self.p.name == "ardupilot"
            else (1 << 24) | (15 << 16) | 255
        )
        return mavlink.MAVLink_autopilot_version_message(
            caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741, self.key, [0] * 18,
        )  # fmt: skip

    def build(self, msgid: int, force: bool = False) -> Any:
        """The message ``msgid`` as streamed now, or None (not available / nothing to say)."""
        builder = _BUILDERS.get(msgid)
        if builder is None:
            return None
        if msgid == 42:
            return self.mission.current_message(self.mission_running)
        return builder(self)

    def telemetry(self, msgids: Iterable[int]) -> list[Any]:
        return [m for m in (self.build(i) for i in msgids) if m is not None]


def _wrap(angle: float) -> float:
    return (float(angle) + math.pi) % (2 * math.pi) - math.pi


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.rstrip("\x00")


def _inside_fence(items: list[ms.MissionItem], geo: FlatEarth, n: float, e: float) -> bool:
    """Inside every inclusion polygon (5001) and circle (5003); outside exclusions (5002/5004)."""
    polygons: list[tuple[bool, list[tuple[float, float]]]] = []
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in (5001, 5002):
            count = max(int(it.param1), 1)
            verts = [geo.to_ned(v.x * 1e-7, v.y * 1e-7, geo.alt0)[:2] for v in items[k : k + count]]
            polygons.append((it.command == 5001, verts))
            k += count
            continue
        if it.command in (5003, 5004):
            cn, ce, _ = geo.to_ned(it.x * 1e-7, it.y * 1e-7, geo.alt0)
            inside = math.hypot(n - cn, e - ce) <= it.param1
            if inside != (it.command == 5003):
                return False
        k += 1
    return all(_point_in_polygon(n, e, verts) == inclusion for inclusion, verts in polygons)


def _point_in_polygon(x: float, y: float, verts: list[tuple[float, float]]) -> bool:
    inside = False
    j = len(verts) - 1
    for i in range(len(verts)):
        xi, yi = verts[i]
        xj, yj = verts[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi + 1e-300) + xi:
            inside = not inside
        j = i
    return inside


_MISSION_MESSAGES = (
    "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
    "MISSION_ACK",
)  # fmt: skip

_HANDLERS: dict[str, Callable[[Vehicle, Any], None]] = {
    "HEARTBEAT": Vehicle._on_heartbeat,
    "COMMAND_LONG": Vehicle._on_command_long,
    "COMMAND_INT": Vehicle._on_command_int,
    "SET_MODE": Vehicle._on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": Vehicle._on_set_position_target_local_ned,
    "SET_POSITION_TARGET_GLOBAL_INT": Vehicle._on_set_position_target_global_int,
    "PARAM_REQUEST_LIST": Vehicle._on_param_request_list,
    "PARAM_REQUEST_READ": Vehicle._on_param_request_read,
    "PARAM_SET": Vehicle._on_param_set,
    "TIMESYNC": Vehicle._on_timesync,
    "REQUEST_DATA_STREAM": Vehicle._on_request_data_stream,
    "FILE_TRANSFER_PROTOCOL": Vehicle._on_ftp,
    **{name: Vehicle._on_mission for name in _MISSION_MESSAGES},
}

_COMMANDS: dict[int, CommandHandler] = {
    400: Vehicle.cmd_arm,
    22: Vehicle.cmd_takeoff,
    21: Vehicle.cmd_land,
    20: Vehicle.cmd_rtl,
    176: Vehicle.cmd_set_mode,
    511: Vehicle.cmd_set_message_interval,
    510: Vehicle.cmd_get_message_interval,
    512: Vehicle.cmd_request_message,
    520: Vehicle.cmd_autopilot_capabilities,
    410: Vehicle.cmd_get_home,
    179: Vehicle.cmd_set_home,
    178: Vehicle.cmd_change_speed,
    224: Vehicle.cmd_set_mission_current,
    300: Vehicle.cmd_mission_start,
    192: Vehicle.cmd_reposition,
}

_BUILDERS: dict[int, Callable[[Vehicle], Any]] = {
    0: Vehicle.heartbeat,
    1: Vehicle.sys_status,
    2: Vehicle.system_time,
    24: Vehicle.gps_raw_int,
    30: Vehicle.attitude,
    31: Vehicle.attitude_quaternion,
    32: Vehicle.local_position_ned,
    33: Vehicle.global_position_int,
    42: Vehicle.heartbeat,  # placeholder; build() answers MISSION_CURRENT itself
    74: Vehicle.vfr_hud,
    85: lambda v: v.position_target(False),
    87: lambda v: v.position_target(True),
    147: Vehicle.battery_status,
    242: Vehicle.home_position,
    245: Vehicle.extended_sys_state,
}

__all__ = ["BATTERY_ENDURANCE_S", "SimContext", "Vehicle"]

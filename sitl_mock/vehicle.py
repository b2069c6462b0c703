"""One mock vehicle: its protocol state, its flight modes, and the table that dispatches what it
receives to the parts (issue 3, "Behaviour on the wire").

The parts, each a set of functions of the :class:`Vehicle`:

- :mod:`sitl_mock.commands`: COMMAND_LONG / COMMAND_INT and their COMMAND_ACK, SET_MODE, MAVFTP;
- :mod:`sitl_mock.setpoints`: SET_POSITION_TARGET_* into flight targets, and their timeout;
- :mod:`sitl_mock.mission_exec`: flying the uploaded mission (the upload protocol itself is
  :mod:`sitl_mock.missions`), RTL;
- :mod:`sitl_mock.failsafes`: GCS loss, fence, battery;
- :mod:`sitl_mock.telemetry`: the messages the vehicle streams or answers with;
- :mod:`sitl_mock.params`: the parameter set and its PARAM_* protocol
  (:mod:`sitl_mock.vehicle_params`: the values at boot);
- :mod:`sitl_mock.plane`: the ArduPlane and PX4 fixed-wing guidance and commands.

This module keeps what they share: the state, the mode machine (:meth:`Vehicle.change_mode`,
:meth:`Vehicle.set_mode` and the flight targets each behaviour sets) and the events of the
physics step. Per-vehicle Python only handles protocol; the flight itself is the swarm's
vectorised :mod:`sitl_mock.physics` state, row ``index`` of which belongs to this vehicle. Time
is the simulation clock (``ctx.now()``, seconds since boot) everywhere except the mission
upload's resend timer (wall clock, see :mod:`sitl_mock.missions`).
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

from gcs_alliance.core.plane_dynamics import PX4_COURSE_GAIN
from sitl_mock import commands, failsafes, mission_exec, params, plane, setpoints, telemetry
from sitl_mock import missions as ms
from sitl_mock.ap_missions import ArduPilotMissionServer
from sitl_mock.codec import Encoder
from sitl_mock.config import SwarmConfig, VehicleInit
from sitl_mock.faults import FaultConfig
from sitl_mock.geo import FlatEarth
from sitl_mock.params import PARAM_TABLES, ParamStore
from sitl_mock.personality import Behaviour, Mode, Personality, for_vehicle
from sitl_mock.physics import Ctrl, FleetState
from sitl_mock.signing import VehicleSigning, from_setup
from sitl_mock.streams import StreamTable
from sitl_mock.vehicle_params import initial_params

if TYPE_CHECKING:
    from collections.abc import Iterable

ACCEPTED: Final[int] = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED: Final[int] = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
MAV_SEVERITY_WARNING: Final[int] = mavlink.MAV_SEVERITY_WARNING
MAV_SEVERITY_INFO: Final[int] = mavlink.MAV_SEVERITY_INFO
#: ArduCopter's pilot modes without RC (docs/mavlink.md, Scenario 3): PILOT_SPEED_UP (m/s; used
#: for the descent since PILOT_SPEED_DN is 0), RC_OVERRIDE_TIME and DISARM_DELAY (s).
PILOT_SPEED_UP: Final[float] = 2.5
RC_OVERRIDE_TIME_S: Final[float] = 3.0
DISARM_DELAY_S: Final[float] = 10.0
PILOT_START_S: Final[float] = 1.0  # the descent started ~1 s after the switch

_GROUND = int(Ctrl.GROUND)

#: Battery: a full one lasts this long armed (sim s); empty forces LAND.
BATTERY_ENDURANCE_S = 3600.0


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
    boot: np.ndarray  # (N,) sim time of each vehicle's last boot (0, or its last reboot)
    hang_up: Callable[[int], None]  # close vehicle i's TCP connections (a SITL's reboot)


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
        self.p = for_vehicle(ctx.cfg.autopilot, init.kind, ctx.cfg.fixed_wing)
        self._emit = emit
        self.rng = rng
        self.encoder = Encoder(init.sysid, 1)
        #: MAVLink 2 signing (sitl_mock/signing.py): sign what we send, refuse what is not signed
        self.signing: VehicleSigning | None = (
            None if ctx.cfg.signing_key is None else VehicleSigning(ctx.cfg.signing_key)
        )
        self.counters: Counter[str] = Counter()
        self.faults = FaultConfig()
        self.mode: Mode = self.p.default_mode
        self.dead = False
        self.guided_speed = False  # ArduPlane: a GUIDED_CHANGE_SPEED is in force
        s = ctx.state
        i = index
        s.pos[i] = init.start_ned
        s.pos[i, 2] = 0.0
        s.hold_xy[i] = init.start_ned[:2]
        s.fixed_wing[i] = init.kind == "fixed_wing"
        s.plane[i] = self.p.plane
        if self.p.plane and self.p.name == "px4":  # PX4's NPFG course loop (sitl_mock/plane.py)
            s.course_gain[i] = PX4_COURSE_GAIN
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
            PARAM_TABLES[self.p.param_table],
            initial_params(self),
            bytewise=self.p.name == "px4",
        )
        self.apply_params()
        self.mission: ms.MissionServer
        if self.p.name == "ardupilot":
            self.mission = ArduPilotMissionServer(
                fault=lambda: self.faults.mission_fault,
                on_changed=lambda mission_type: mission_exec.mission_changed(self, mission_type),
                home=self.home_item,
                clock=ctx.now,
            )
        else:
            self.mission = ms.MissionServer(
                fault=lambda: self.faults.mission_fault,
                on_changed=lambda mission_type: mission_exec.mission_changed(self, mission_type),
                first_current=self.p.mission_starts_at,
            )
        self.statustexts: list[str] = []
        self.after_ack: list[Any] = []  # what a command handler sends after its COMMAND_ACK
        self._boot_state()

    def _boot_state(self) -> None:
        """The protocol state a vehicle starts with (at power-on and after a reboot)."""
        self.mode = self.p.default_mode
        self.last_setpoint: Any = None  # last accepted SET_POSITION_TARGET_* (for the echo)
        self.last_setpoint_t = -math.inf  # sim time of the last setpoint seen in any mode
        self.mission_running = False
        self.loiter_until = math.inf
        self.rtl_phase = ""  # "return" (RTL flying home) or "land_at" (NAV_LAND elsewhere)
        self.gcs_peers: set[tuple[int, int]] = set()
        self.gcs_last_contact = -math.inf
        self.failsafe = ""  # "gcs" while the GCS failsafe has fired and contact is not back
        self.fence_breached = False
        self.fence_breach_count = 0
        self.fence_breach_type = 0  # FENCE_STATUS breach_type of the last breach
        self.mode_since = self.ctx.now()  # sim time of the last mode change
        self.rc_override_t = -math.inf  # sim time of the last RC_CHANNELS_OVERRIDE
        self.disarm_at = math.inf  # landed in a pilot mode: DISARM_DELAY runs out then
        self._mode_heartbeat_due = False
        self.reboot_due = False  # a reboot was accepted: it happens after the COMMAND_ACK
        self.origin_sent = False  # ArduPilot: the EKF origin and home, sent once when ready
        self.guided_speed = False  # ArduPlane: a GUIDED_CHANGE_SPEED is in force

    def reboot(self) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, as ArduCopter does it (docs/mavlink.md, Scenario
        6): the clock restarts at 0 (``time_boot_ms``, readiness), the message intervals go
        back to the defaults, the boot mode and state; parameters and the stored missions are
        kept. Only accepted on the ground, disarmed."""
        i = self.index
        now = self.ctx.now()
        self.reboot_due = False
        self.ctx.boot[i] = now
        self.ctx.streams.reset(i, now)
        self.ctx.sp_deadline[i] = math.inf
        self.ctx.wp_active[i] = False
        self.ctx.state.pilot_down[i] = 0.0
        pos = self.ctx.state.pos[i]
        self.home_ned = (float(pos[0]), float(pos[1]), float(pos[2]))
        self.home_global = self.ctx.geo.point_to_global(*self.home_ned)
        self._boot_state()
        self.counters["reboots"] += 1
        self.ctx.hang_up(i)  # ArduCopter SITL re-executes itself: its TCP link closes (EOF)

    # -- parameters -------------------------------------------------------------------------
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
        if self.p.plane:
            s.v_min[i] = v["v_min"]
            s.loiter_radius[i] = max(abs(v["loiter_radius"]), 1.0)
            s.loiter_ccw[i] = v["loiter_radius"] < 0
            s.bank_limit_deg[i] = v["bank_limit_deg"]
            if not self.guided_speed:
                s.cruise[i] = v["cruise_speed"]

    def home_item(self) -> ms.MissionItem:
        """Home as ArduPilot lists it as mission item 0 (frame 0, altitude AMSL)."""
        lat, lon, alt = self.home_global
        return ms.MissionItem(
            seq=0, frame=mavlink.MAV_FRAME_GLOBAL, command=mavlink.MAV_CMD_NAV_WAYPOINT,
            current=0, autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
            x=round(lat * 1e7), y=round(lon * 1e7), z=float(alt), mission_type=0,
        )  # fmt: skip

    # -- output -----------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        self._emit(self.encoder.pack(msg))

    def send_frame(self, frame: bytes) -> None:
        self._emit(frame)

    def setup_signing(self, msg: Any) -> None:
        """SETUP_SIGNING: the key (and initial timestamp) from now on; all zero: off. Once a
        key is set, only a signed SETUP_SIGNING gets here (handle refuses the others)."""
        self.signing = from_setup(msg)
        self.statustext("Signing " + ("on" if self.signing is not None else "off"))

    def statustext(self, text: str, severity: int = MAV_SEVERITY_WARNING) -> None:
        self.statustexts.append(text)
        del self.statustexts[:-20]
        self.send(mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    def refuse(self, why: str, severity: int = MAV_SEVERITY_WARNING) -> int:
        """Say why in a STATUSTEXT; the personality's MAV_RESULT for a refused command."""
        self.statustext(why, severity)
        return self.p.refusal

    # -- state queries ----------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return bool(self.ctx.armed[self.index])

    @armed.setter
    def armed(self, value: bool) -> None:
        self.ctx.armed[self.index] = value

    @property
    def ready(self) -> bool:
        """GPS fix and pre-arm checks pass (``ready_after_s`` of sim time after boot)."""
        return self.uptime() >= self.ctx.cfg.ready_after_s

    def uptime(self) -> float:
        """Sim seconds since this vehicle booted (its clock: ``time_boot_ms``, TIMESYNC)."""
        return self.ctx.now() - float(self.ctx.boot[self.index])

    @property
    def airborne(self) -> bool:
        return int(self.ctx.state.ctrl[self.index]) != _GROUND

    def time_boot_ms(self) -> int:
        return int(self.uptime() * 1000.0) & 0xFFFFFFFF

    def battery_fraction(self) -> float:
        return float(self.ctx.battery[self.index])

    # -- inbound ----------------------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        """Dispatch one decoded message (CONTRIBUTING.md rule 10: a table, ignored types are
        no-ops, handler errors are counted)."""
        name = msg.get_type()
        sig = self.signing
        if sig is not None:
            refused = sig.verdict(msg)
            if refused is not None:  # ignored, as ArduPilot ignores it; counted
                self.counters[refused] += 1
                return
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
        failsafes.note_contact(self, msg)
        try:
            handler(self, msg)
        except Exception:  # a handler bug must not stop the link (CONTRIBUTING.md rule 10)
            self.counters["handler_errors"] += 1
        self.send_mode_heartbeat()
        if self.reboot_due:  # after its COMMAND_ACK, as ArduPilot acks before it reboots
            self.reboot()

    def send_mode_heartbeat(self) -> None:
        """ArduPilot sends a HEARTBEAT at once on every mode change (after the COMMAND_ACK)."""
        if self._mode_heartbeat_due:
            self._mode_heartbeat_due = False
            self.send(telemetry.heartbeat(self))

    # -- modes ------------------------------------------------------------------------------
    def change_mode(self, mode: Mode) -> int:
        """Switch to ``mode`` if allowed; ACCEPTED or the refusal's MAV_RESULT."""
        if mode == self.mode:
            return ACCEPTED
        b = mode.behaviour
        if mode.needs_position and not self.ready:
            return self.refuse(f"Mode change to {mode.name} failed: requires position")
        if b == Behaviour.AUTO and len(self.mission.missions[0]) <= self.p.mission_starts_at:
            return self.refuse("Mission: no mission")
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
        i = self.index
        self._mode_heartbeat_due = self.p.name == "ardupilot"
        self.mode_since = self.ctx.now()
        self.ctx.state.pilot_down[i] = 0.0
        self.mission_running = False
        self.ctx.wp_active[i] = False
        self.rtl_phase = ""
        if self.mode.behaviour != Behaviour.GUIDED:
            self.ctx.sp_deadline[i] = math.inf
        b = mode.behaviour
        if not self.airborne:
            if b == Behaviour.AUTO and self.armed:
                mission_exec.start_mission(self)
            if b == Behaviour.TAKEOFF and self.armed:
                self.takeoff_now()
            return
        if self.p.plane and b not in (Behaviour.AUTO, Behaviour.LAND):
            if b == Behaviour.GUIDED and self.p.leaves_guided_on_timeout and self.last_setpoint:
                setpoints.apply_setpoint(self, self.last_setpoint)
            else:
                plane.enter_mode(self)
            return
        if b in (Behaviour.HOLD, Behaviour.PILOT):
            self.hold_here()
            self.pilot_update(self.ctx.now())
        elif b == Behaviour.GUIDED:
            if self.p.leaves_guided_on_timeout and self.last_setpoint is not None:
                setpoints.apply_setpoint(self, self.last_setpoint)
            else:
                self.hold_here()
        elif b == Behaviour.AUTO:
            mission_exec.start_mission(self)
        elif b == Behaviour.RTL:
            mission_exec.start_rtl(self)
        elif b == Behaviour.LAND:
            self.land_here()
        elif b == Behaviour.TAKEOFF:
            self.hold_here()

    # -- flight targets ---------------------------------------------------------------------
    def hold_here(self) -> None:
        """Hold the current position (multirotor) or loiter about it (fixed-wing)."""
        s = self.ctx.state
        i = self.index
        if not self.airborne:
            return
        s.ctrl[i] = Ctrl.HOLD
        s.use_vz[i] = False
        s.hold_z[i] = s.pos[i, 2]
        if s.plane[i]:  # ArduPlane and PX4 circle the position where they were told to hold
            s.hold_xy[i] = s.pos[i, :2]
        elif s.fixed_wing[i]:
            yaw = s.yaw[i]
            r = s.loiter_radius[i]
            s.hold_xy[i] = s.pos[i, :2] + r * np.array([-math.sin(yaw), math.cos(yaw)])
        else:
            s.hold_xy[i] = s.pos[i, :2]

    def pilot_update(self, now: float) -> None:
        """A pilot mode in the air: hold while an RC override is fresh (RC_OVERRIDE_TIME),
        else descend at PILOT_SPEED_UP (SITL's throttle stick is at minimum), from
        PILOT_START_S after the mode change as recorded."""
        s = self.ctx.state
        i = self.index
        if self.mode.behaviour != Behaviour.PILOT or int(s.ctrl[i]) != Ctrl.HOLD:
            return
        pilot = now - self.rc_override_t <= RC_OVERRIDE_TIME_S
        want = 0.0 if pilot or now - self.mode_since < PILOT_START_S else PILOT_SPEED_UP
        if want == 0.0 and s.pilot_down[i] > 0.0:
            s.hold_z[i] = s.pos[i, 2]  # stop here
        s.pilot_down[i] = want

    def goto(self, n: float, e: float, d: float, watch: bool = False) -> None:
        """Fly to (n, e, d); ``watch``: report the arrival (:meth:`on_target_reached`)."""
        s = self.ctx.state
        i = self.index
        s.ctrl[i] = Ctrl.GOTO
        s.target_pos[i] = (n, e, d)
        s.hold_z[i] = d
        s.use_vz[i] = False
        s.fly_through[i] = watch
        self.ctx.wp_active[i] = watch

    def takeoff_now(self) -> None:
        """The personality's take-off from the ground (TAKEOFF mode, or armed in it)."""
        if self.p.plane:
            plane.start_takeoff(self)
        else:
            self.start_takeoff(self.params.values["takeoff_alt"])

    def start_takeoff(self, alt_m: float) -> None:
        s = self.ctx.state
        i = self.index
        self.disarm_at = math.inf
        s.ctrl[i] = Ctrl.TAKEOFF
        s.hold_xy[i] = s.pos[i, :2]
        s.hold_z[i] = -alt_m
        s.use_vz[i] = False

    def land_here(self) -> None:
        s = self.ctx.state
        i = self.index
        s.ctrl[i] = Ctrl.LAND
        s.hold_xy[i] = s.pos[i, :2]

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

    # -- events from the physics step -------------------------------------------------------
    def on_takeoff_done(self) -> None:
        s = self.ctx.state
        i = self.index
        if self.mission_running:
            mission_exec.on_takeoff_done(self)
            return
        if self.p.plane:
            if self.p.mode_after_takeoff is not None and self.mode.behaviour == Behaviour.TAKEOFF:
                self.mode = self.p.mode_after_takeoff
            plane.on_takeoff_done(self)
            return
        if self.p.mode_after_takeoff is not None and self.mode.behaviour == Behaviour.TAKEOFF:
            self.mode = self.p.mode_after_takeoff
        s.ctrl[i] = Ctrl.HOLD
        s.hold_xy[i] = s.pos[i, :2]
        if s.fixed_wing[i]:
            self.hold_here()

    def on_touchdown(self) -> None:
        s = self.ctx.state
        i = self.index
        if s.pilot_down[i] > 0.0:  # a pilot mode came down: motors on until DISARM_DELAY
            self.statustext(f"SIM Hit ground at {s.pilot_down[i]:.2f} m/s", MAV_SEVERITY_INFO)
            s.pilot_down[i] = 0.0
            s.ctrl[i] = Ctrl.GROUND
            s.vel[i] = 0.0
            self.disarm_at = self.ctx.now() + DISARM_DELAY_S
            return
        in_mission = self.mission_running
        self.statustext("Landed, disarming", mavlink.MAV_SEVERITY_INFO)
        self.disarm()
        if in_mission:
            mission_exec.on_touchdown(self)

    def on_setpoint_timeout(self) -> None:
        setpoints.on_timeout(self)

    def on_target_reached(self) -> None:
        """The watched mission/RTL target is within its radius."""
        mission_exec.on_target_reached(self)

    def slow_tick(self, now: float, wall: float) -> None:
        """Checks at a few Hz of sim time: loiter timers, failsafes, mission upload resend,
        ArduPilot's EKF origin and home once it is ready."""
        if not self.origin_sent and self.ready and self.p.name == "ardupilot":
            self.origin_sent = True  # ArduCopter: once, when its EKF origin is set
            self.send(telemetry.gps_global_origin(self))
            self.send(telemetry.home_position(self))
        if self.mission_running and now >= self.loiter_until:
            mission_exec.advance_mission(self)
        for out in self.mission.tick(wall):
            self.send(out)
        if self.armed and self.airborne:
            failsafes.check(self, now)
        self.pilot_update(now)
        if self.armed and not self.airborne and now >= self.disarm_at:
            self.disarm_at = math.inf
            self.statustext("Disarming motors", MAV_SEVERITY_INFO)
            self.disarm()
        self.send_mode_heartbeat()

    # -- telemetry --------------------------------------------------------------------------
    def build(self, msgid: int, force: bool = False) -> Any:
        """The message ``msgid`` as streamed now, or None (not available / nothing to say)."""
        return telemetry.build(self, msgid)

    def telemetry(self, msgids: Iterable[int]) -> list[Any]:
        return [m for m in (self.build(i) for i in msgids) if m is not None]


_MISSION_MESSAGES = (
    "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
    "MISSION_ACK",
)  # fmt: skip

#: What the vehicle does with each message type it handles (any other is counted and ignored).
_HANDLERS: dict[str, Callable[[Vehicle, Any], None]] = {
    "HEARTBEAT": failsafes.on_heartbeat,
    "COMMAND_LONG": commands.on_command_long,
    "COMMAND_INT": commands.on_command_int,
    "SET_MODE": commands.on_set_mode,
    "RC_CHANNELS_OVERRIDE": commands.on_rc_override,
    "SET_POSITION_TARGET_LOCAL_NED": setpoints.on_set_position_target_local_ned,
    "SET_POSITION_TARGET_GLOBAL_INT": setpoints.on_set_position_target_global_int,
    "PARAM_REQUEST_LIST": params.on_param_request_list,
    "PARAM_REQUEST_READ": params.on_param_request_read,
    "PARAM_SET": params.on_param_set,
    "TIMESYNC": telemetry.on_timesync,
    "REQUEST_DATA_STREAM": telemetry.on_request_data_stream,
    "FILE_TRANSFER_PROTOCOL": commands.on_ftp,
    "SETUP_SIGNING": lambda v, msg: v.setup_signing(msg),
    **{name: mission_exec.on_mission for name in _MISSION_MESSAGES},
}

__all__ = ["BATTERY_ENDURANCE_S", "SimContext", "Vehicle"]

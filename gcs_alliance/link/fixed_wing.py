"""Fixed-wing guidance out (docs/mavlink.md "Fixed-wing guidance"): what the control loop sends
a fixed-wing vehicle instead of the multirotor's velocity setpoint.

ArduPlane (HEARTBEAT type 1, autopilot 3) ignores velocity and acceleration setpoints and uses
only the altitude of a SET_POSITION_TARGET_*; in GUIDED it flies MAV_CMD_GUIDED_CHANGE_HEADING
(43002), _SPEED (43000) and _ALTITUDE (43001), which it acks. These are commands, not a stream,
so they are sent only when due (:func:`gcs_alliance.core.fixedwing.due`, vehicle time): when
the value moved past a deadband (2 degrees of course or 0.25 m/s^2 of its turn rate, 0.5 m/s,
2 m), at most twice a second
per command and vehicle, and again every 5 s unchanged (a lost one is repaired; ArduPlane has
no guided timeout, so nothing else needs a refresh). Each goes out as the newest sample of its
own superseded stream (an unsent older one is dropped and counted); nobody waits for the
acks in the control loop: they are counted here (``accepted``, ``refused`` per command), so a
refusal (the vehicle left GUIDED, a value out of range) is visible in the run's counters.

PX4 fixed-wing offboard (PX4 v1.14-v1.16 source, ``fw_pos_control``; docs/mavlink.md "Fixed-wing
guidance") flies a position setpoint straight at it: SET_POSITION_TARGET_LOCAL_NED, position only,
MAV_FRAME_LOCAL_NED, streamed at the loop rate (offboard needs > 2 Hz). The target is the
guidance's look-ahead point on a course led for PX4's own course loop, put in the vehicle's own
local frame by the offset between its LOCAL_POSITION_NED and its position in the mission frame.
Its airspeed in offboard is FW_AIRSPD_TRIM (PX4 rebuilds its setpoint from every offboard one
with no cruising speed, so a DO_CHANGE_SPEED lasts until the next setpoint): it goes as a
PARAM_SET of FW_AIRSPD_TRIM on its own cadence, and the PARAM_VALUE echo is counted. The value
the vehicle had is read before the run and put back at its end (``orchestrator/airspeed_trim.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.fixedwing import FixedWingCommand, due
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.codec import MAVLinkMessage
from gcs_alliance.link.link import Link

if TYPE_CHECKING:
    from gcs_alliance.link.network import Network

HEADING, SPEED, ALTITUDE = (
    mavlink.MAV_CMD_GUIDED_CHANGE_HEADING,
    mavlink.MAV_CMD_GUIDED_CHANGE_SPEED,
    mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
)
NAMES = {HEADING: "heading", SPEED: "speed", ALTITUDE: "altitude"}
#: PX4 fixed wing's airspeed in offboard: this parameter (m/s)
PX4_AIRSPEED_PARAM = "FW_AIRSPD_TRIM"
#: the superseded stream its writes go out on (``Network.stream``'s name): a later write of the
#: same vehicle, the end of the run's restore too, replaces one still queued
PX4_TRIM_STREAM = "FW_TRIM"


@dataclass(frozen=True)
class Cadence:
    """When a guided command is sent again (vehicle time): past ``deadband`` (degrees, m/s or
    m), not sooner than ``min_gap_s`` after the last, and every ``refresh_s`` regardless."""

    deadband: float
    min_gap_s: float = 0.5
    refresh_s: float = 5.0


CADENCE: dict[int, Cadence] = {
    HEADING: Cadence(2.0),
    SPEED: Cadence(0.5),
    ALTITUDE: Cadence(2.0),
}
#: PX4's FW_AIRSPD_TRIM: the value leads by PX4_SPEED_HORIZON_S only (core/fixedwing.py), so
#: a finer deadband than CHANGE_SPEED's (m/s; docs/algorithm-extensions.md 12.2), and at most
#: one write a second: PX4 autosaves every parameter it is sent (a CI run under load wrote it
#: 1.2 times a second to one vehicle at the 0.5 s gap the guided commands use)
PX4_SPEED_CADENCE = Cadence(0.1, min_gap_s=1.0)
#: CHANGE_HEADING is also re-sent when the turn rate it asks (p3) moved past this (m/s^2)
LATERAL_DEADBAND_MPS2 = 0.25
#: ArduPlane flies less than it is asked (recorded, ArduPlane 4.7 SITL: CHANGE_HEADING p3 = 5
#: m/s^2 at 22 m/s turned ~9 deg/s, 0.7 of p3 / V; CHANGE_SPEED p3 = 1 m/s^2 changed the
#: airspeed at ~0.7 m/s^2): the rates are asked divided by these, the turn never past the
#: bank limit. Without it the law's turns come 30 % short and the paper mission's final
#: formation never settles (tests/sim/test_fixed_wing_closed_loop.py).
ARDUPLANE_TURN_RESPONSE = 0.7
ARDUPLANE_SPEED_RESPONSE = 0.7
#: the climb rate (m/s) asked with CHANGE_ALTITUDE: within TECS_CLMB_MAX / SINK_MAX (5 m/s)
CLIMB_RATE_MPS = 2.0


class FixedWingOutput:
    """Per-vehicle state of the fixed-wing guidance out for the rows of ``keys``; ``net``'s
    COMMAND_ACKs for the guided commands are counted in :attr:`acks`."""

    def __init__(
        self, net: Network, keys: Sequence[VehicleKey], max_lateral_mps2: float = np.inf
    ) -> None:
        self._net = net
        self._max_lateral = max_lateral_mps2
        self._keys = list(keys)
        n = len(self._keys)
        self._last_t = {c: np.full(n, -np.inf) for c in CADENCE}
        self._last_v = {c: np.full(n, np.nan) for c in CADENCE}
        self._last_lateral = np.full(n, np.nan)
        self._trim_t, self._trim_v = np.full(n, -np.inf), np.full(n, np.nan)
        self.sent = {NAMES[c]: 0 for c in CADENCE}
        self.acks = {f"{NAMES[c]}_{r}": 0 for c in CADENCE for r in ("accepted", "refused")}
        self.position_setpoints = 0
        self.trim_sent = self.trim_echoed = 0
        self._sysids = {k.sysid for k in self._keys}
        self._unsubscribe = [
            net.on_message("COMMAND_ACK", self._on_ack),
            net.on_message("PARAM_VALUE", self._on_param),
        ]

    def close(self) -> None:
        for unsubscribe in self._unsubscribe:
            unsubscribe()

    def _on_param(self, m: MAVLinkMessage, link: Link) -> None:
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else ""
        if name == PX4_AIRSPEED_PARAM and m.get_srcSystem() in self._sysids:
            self.trim_echoed += 1

    def _on_ack(self, m: MAVLinkMessage, link: Link) -> None:
        name = NAMES.get(int(m.command))
        if name is None or getattr(m, "target_system", 0) not in (0, self._net.config.gcs_sysid):
            return
        self.acks[f"{name}_{'accepted' if int(m.result) == 0 else 'refused'}"] += 1

    def send_ardupilot(
        self, rows: npt.NDArray[np.intp], t: float, command: FixedWingCommand
    ) -> int:
        """Course, airspeed and altitude to the ArduPlane vehicles of ``rows`` (``command`` has
        one row per entry of ``rows``), each only when due at mission time ``t``; returns how
        many commands were offered."""
        net = self._net
        origin = net.config.origin
        if origin is None:  # (fly_mission always sets it: the mission's origin)
            raise ValueError("fixed-wing altitude commands need the mission origin's altitude")
        alt_amsl = origin.alt_m + command.altitude_m
        values = {HEADING: command.course_deg, SPEED: command.airspeed_mps, ALTITUDE: alt_amsl}
        turn_rate = arduplane_turn_rate(command.lateral_mps2, self._max_lateral)
        speed_rate = command.speed_rate_mps2 / ARDUPLANE_SPEED_RESPONSE
        offered = 0
        for cmd, cadence in CADENCE.items():
            last_t, last_v = self._last_t[cmd], self._last_v[cmd]
            value = values[cmd]
            ok = np.isfinite(value)
            if cmd == ALTITUDE:
                ok &= value != 0.0  # ArduPlane denies z = 0
            changed = due(
                t, last_t[rows], last_v[rows], value,
                deadband=cadence.deadband, min_gap_s=cadence.min_gap_s,
                refresh_s=cadence.refresh_s, angular=cmd == HEADING,
            )  # fmt: skip
            if cmd == HEADING:  # a new turn rate is a new command too
                changed |= due(
                    t, last_t[rows], self._last_lateral[rows], command.lateral_mps2,
                    deadband=LATERAL_DEADBAND_MPS2, min_gap_s=cadence.min_gap_s,
                    refresh_s=cadence.refresh_s,
                )  # fmt: skip
            go = ok & changed
            for j in np.flatnonzero(go):
                i = int(rows[j])
                v = net.fleet.get(self._keys[i])
                if cmd == HEADING:
                    m = msgs.guided_change_heading(
                        v.sysid, value[j], turn_rate[j], target_component=v.compid
                    )
                elif cmd == SPEED:
                    m = msgs.guided_change_speed(
                        v.sysid, value[j], speed_rate[j], target_component=v.compid
                    )
                else:
                    m = msgs.guided_change_altitude(
                        v.sysid, value[j], CLIMB_RATE_MPS, target_component=v.compid
                    )
                net.link(v.link).offer((v.sysid, f"FW_{NAMES[cmd].upper()}"), m, v.peer)
                last_t[i], last_v[i] = t, value[j]
                if cmd == HEADING:
                    self._last_lateral[i] = command.lateral_mps2[j]
                self.sent[NAMES[cmd]] += 1
                offered += 1
        return offered

    def send_px4(
        self,
        rows: npt.NDArray[np.intp],
        t: float,
        command: FixedWingCommand,
        positions: npt.NDArray[np.float64],
        altitude_now_m: npt.NDArray[np.float64],
    ) -> int:
        """The look-ahead target as a position-only SET_POSITION_TARGET_LOCAL_NED to the PX4
        vehicles of ``rows``, in each one's local frame (``positions`` ``(len(rows), 2)`` its
        mission-frame position now, ``altitude_now_m`` its altitude above the origin); a
        vehicle with no LOCAL_POSITION_NED yet gets none. The airspeed as a PARAM_SET of
        FW_AIRSPD_TRIM when due at mission time ``t`` (:data:`PX4_SPEED_CADENCE`). Returns how
        many setpoints were sent."""
        net = self._net
        cadence = PX4_SPEED_CADENCE
        speed = command.airspeed_mps
        go = due(
            t, self._trim_t[rows], self._trim_v[rows], speed, deadband=cadence.deadband,
            min_gap_s=cadence.min_gap_s, refresh_s=cadence.refresh_s,
        )  # fmt: skip
        for j in np.flatnonzero(go & np.isfinite(speed)):
            row = int(rows[j])
            v = net.fleet.get(self._keys[row])
            m = msgs.param_set(
                v.sysid, PX4_AIRSPEED_PARAM, float(speed[j]), target_component=v.compid
            )
            net.link(v.link).offer((v.sysid, PX4_TRIM_STREAM), m, v.peer)
            self._trim_t[row], self._trim_v[row] = t, speed[j]
            self.trim_sent += 1
        sent = 0
        for k, i in enumerate(rows):
            v = net.fleet.get(self._keys[int(i)])
            lp = v.message("LOCAL_POSITION_NED")
            if lp is None:
                continue
            north = float(lp.x) + float(command.target_m[k, 0] - positions[k, 0])
            east = float(lp.y) + float(command.target_m[k, 1] - positions[k, 1])
            down = float(lp.z) - float(command.altitude_m[k] - altitude_now_m[k])
            if not np.isfinite([north, east, down]).all():
                continue
            net.setpoints.send(v.key, position=(north, east, down))
            sent += 1
        self.position_setpoints += sent
        return sent

    def counters(self) -> dict[str, int]:
        return {
            **{f"{k}_sent": n for k, n in self.sent.items()},
            **self.acks,
            "position_setpoints": self.position_setpoints,
            "airspeed_trim_sent": self.trim_sent,
            "airspeed_trim_echoed": self.trim_echoed,
        }


def arduplane_turn_rate(
    lateral_mps2: npt.NDArray[np.float64], max_lateral_mps2: float
) -> npt.NDArray[np.float64]:
    """CHANGE_HEADING's p3 for the law's lateral acceleration: divided by ArduPlane's turn
    response, never past ``max_lateral_mps2`` (the bank limit's g tan(bank))."""
    return np.minimum(lateral_mps2 / ARDUPLANE_TURN_RESPONSE, max_lateral_mps2)


__all__ = [
    "ARDUPLANE_SPEED_RESPONSE",
    "ARDUPLANE_TURN_RESPONSE",
    "CADENCE",
    "PX4_AIRSPEED_PARAM",
    "PX4_SPEED_CADENCE",
    "PX4_TRIM_STREAM",
    "Cadence",
    "FixedWingOutput",
    "arduplane_turn_rate",
]

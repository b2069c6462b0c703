"""Fixed-wing guidance: from the control law's commanded velocity to what a fixed-wing
autopilot flies (docs/algorithm.md section 12).

A fixed-wing autopilot takes no velocity or acceleration vector (ArduPlane ignores them; PX4's
fixed-wing offboard takes positions). It takes a course, an airspeed and an altitude
(ArduPlane's GUIDED_CHANGE_HEADING / _SPEED / _ALTITUDE), or a target position it steers to
(PX4's position setpoint). This module turns the law's output, per vehicle, into those: the
course of the commanded velocity, limited to the turn the bank limit allows over the look-ahead
time; the commanded speed clipped to the airframe's speed band; and a look-ahead target on
that course. It also decides when a command has changed enough to be sent again
(:func:`due`), so that a ground station sends a few commands a second, not the loop rate.

Pure arrays (CONTRIBUTING.md rule 1): ``(n, 2)`` north, east; angles in degrees clockwise from
north in ``[0, 360)`` (the wire's unit); SI units otherwise. No wind: airspeed is taken as the
ground speed the law asks for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: standard gravity (m/s^2), as in R = v^2 / (g tan(bank))
GRAVITY = 9.80665
#: a commanded velocity slower than this (m/s) has no course: the vehicle's own is kept
STILL_MPS = 1e-3
#: the least turn and speed rates asked (m/s^2): a small course or speed error still closes
#: (0.5 m/s^2 is a 2.9 degree bank, 2.3 degrees/s at 12.5 m/s)
LATERAL_FLOOR_MPS2 = 0.5
SPEED_RATE_FLOOR_MPS2 = 0.2


@dataclass(frozen=True)
class FixedWingLimits:
    """An airframe's envelope: the speed band (m/s) and the bank limit (degrees) that give its
    minimum turn radius, and the look-ahead time (s) of the guidance."""

    v_min_mps: float
    v_max_mps: float
    max_bank_deg: float = 30.0
    lookahead_s: float = 10.0

    def __post_init__(self) -> None:
        if not 0.0 < self.v_min_mps <= self.v_max_mps:
            raise ValueError(
                f"fixed-wing speed band [{self.v_min_mps:g}, {self.v_max_mps:g}] m/s: "
                "need 0 < v_min <= v_max"
            )
        if not 0.0 < self.max_bank_deg < 90.0:
            raise ValueError(f"max_bank_deg {self.max_bank_deg:g}: need 0 < bank < 90 degrees")
        if not self.lookahead_s > 0.0:
            raise ValueError(f"lookahead_s {self.lookahead_s:g}: need > 0")

    @property
    def max_lateral_mps2(self) -> float:
        """The largest centripetal acceleration of a level turn at the bank limit, g tan(bank)."""
        return GRAVITY * math.tan(math.radians(self.max_bank_deg))

    def min_turn_radius_m(self, speed_mps: npt.ArrayLike) -> FloatArray:
        """R = v^2 / (g tan(bank)) for each speed (m/s)."""
        v = np.asarray(speed_mps, dtype=np.float64)
        return v * v / self.max_lateral_mps2


@dataclass(frozen=True)
class FixedWingCommand:
    """What each fixed-wing vehicle is to fly, ``(n,)`` unless said: ``course_deg`` over the
    ground, ``airspeed_mps``, ``altitude_m`` above the origin, ``lateral_mps2`` the centripetal
    acceleration to turn at (the heading slew rate), ``speed_rate_mps2`` the rate to change
    speed at, ``turn_radius_m`` the tightest turn at that airspeed, and ``target_m`` ``(n, 2)``
    the look-ahead point on the course."""

    course_deg: FloatArray
    airspeed_mps: FloatArray
    altitude_m: FloatArray
    lateral_mps2: FloatArray
    speed_rate_mps2: FloatArray
    turn_radius_m: FloatArray
    target_m: FloatArray

    def rows(self, mask: npt.NDArray[np.bool_]) -> FixedWingCommand:
        """The command of the vehicles ``mask`` selects."""
        return FixedWingCommand(
            self.course_deg[mask], self.airspeed_mps[mask], self.altitude_m[mask],
            self.lateral_mps2[mask], self.speed_rate_mps2[mask], self.turn_radius_m[mask],
            self.target_m[mask],
        )  # fmt: skip


def wrap360(deg: npt.ArrayLike) -> FloatArray:
    """Degrees into [0, 360) (``np.mod`` alone gives 360.0 for a tiny negative angle)."""
    w = np.mod(np.asarray(deg, dtype=np.float64), 360.0)
    return np.where(w >= 360.0, 0.0, w)


def course_deg(velocity: npt.ArrayLike) -> FloatArray:
    """The course (degrees clockwise from north, [0, 360)) of ``(n, 2)`` NE velocities."""
    v = np.asarray(velocity, dtype=np.float64)
    return wrap360(np.degrees(np.arctan2(v[:, 1], v[:, 0])))


def angle_diff_deg(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """``a - b`` wrapped to [-180, 180) degrees."""
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    return np.mod(d + 180.0, 360.0) - 180.0


def fixed_wing_command(
    positions: npt.ArrayLike,
    velocities: npt.ArrayLike,
    accelerations: npt.ArrayLike,
    altitude_m: npt.ArrayLike,
    limits: FixedWingLimits,
) -> FixedWingCommand:
    """The course, airspeed, altitude, turn and speed rates and look-ahead target for each
    vehicle (docs/algorithm.md section 12).

    ``positions``, ``velocities`` ``(n, 2)``: the vehicles now; ``accelerations`` ``(n, 2)``: the
    law's command u (docs/algorithm.md section 8); ``altitude_m`` ``(n,)``: the altitude each is
    to hold. The law's velocity is carried over the look-ahead time T, v_lead = v + u T: the
    airspeed is |v_lead| clipped to the speed band, the course that of v_lead, turned from the
    vehicle's own course by at most what the bank limit allows over T (a_max / V per second).
    The turn is flown at the law's own lateral acceleration |u x v|/|v| (at least
    :data:`LATERAL_FLOOR_MPS2`, at most a_max) and the speed changed at its along-track one
    (at least :data:`SPEED_RATE_FLOOR_MPS2`), so the autopilot flies the law's turn, not a
    snap to the new course. A vehicle with (nearly) no velocity takes u's direction (or keeps
    a course of 0 without one). The target is max(V T, 2 R) ahead on the course: never inside
    the turning circles of a vehicle heading elsewhere, so it is reached without circling it.
    """
    pos = np.asarray(positions, dtype=np.float64)
    vel = np.asarray(velocities, dtype=np.float64)
    u = np.asarray(accelerations, dtype=np.float64)
    alt = np.asarray(altitude_m, dtype=np.float64)
    horizon = limits.lookahead_s
    lead = vel + u * horizon
    speed_now = np.hypot(vel[:, 0], vel[:, 1])
    speed_lead = np.hypot(lead[:, 0], lead[:, 1])
    airspeed = np.clip(speed_lead, limits.v_min_mps, limits.v_max_mps)
    a_max = limits.max_lateral_mps2
    moving = speed_now > STILL_MPS
    own = course_deg(vel)
    wanted = np.where(speed_lead > STILL_MPS, course_deg(lead), own)
    reach = np.degrees(a_max / airspeed * horizon)  # the turn reachable within T
    turn = np.clip(angle_diff_deg(wanted, own), -reach, reach)
    course = np.where(moving, wrap360(own + turn), wanted)
    # the law's acceleration across and along the vehicle's track
    safe = np.where(moving, speed_now, 1.0)[:, None]
    along_unit = np.where(moving[:, None], vel / safe, 0.0)
    along = np.sum(u * along_unit, axis=1)
    across = np.abs(along_unit[:, 0] * u[:, 1] - along_unit[:, 1] * u[:, 0])
    lateral = np.clip(across, LATERAL_FLOOR_MPS2, a_max)
    speed_rate = np.maximum(np.abs(along), SPEED_RATE_FLOOR_MPS2)
    rad = np.radians(course)
    radius = limits.min_turn_radius_m(airspeed)
    ahead = np.maximum(airspeed * horizon, 2.0 * radius)[:, None]
    target = pos + ahead * np.column_stack((np.cos(rad), np.sin(rad)))
    return FixedWingCommand(
        course_deg=course,
        airspeed_mps=airspeed,
        altitude_m=alt.copy(),
        lateral_mps2=lateral,
        speed_rate_mps2=speed_rate,
        turn_radius_m=radius,
        target_m=target,
    )


def due(
    t: float,
    last_t: FloatArray,
    last_value: FloatArray,
    value: npt.ArrayLike,
    *,
    deadband: float,
    min_gap_s: float,
    refresh_s: float,
    angular: bool = False,
) -> BoolArray:
    """Which vehicles are due a command at mission time ``t`` (s, vehicle time): those whose
    ``value`` moved more than ``deadband`` from the ``last_value`` sent (wrapped in degrees if
    ``angular``), or whose last was sent ``refresh_s`` or more ago (a lost command is repaired),
    and in either case not sooner than ``min_gap_s`` after the last (the rate bound). A vehicle
    never sent one (``last_t`` -inf or NaN) is due. ``(n,)`` arrays throughout."""
    v = np.asarray(value, dtype=np.float64)
    age = t - np.nan_to_num(np.asarray(last_t, dtype=np.float64), nan=-np.inf)
    diff = angle_diff_deg(v, last_value) if angular else v - last_value
    moved = ~(np.abs(diff) <= deadband)  # NaN last value: moved
    return (age >= min_gap_s - 1e-9) & (moved | (age >= refresh_s - 1e-9))


__all__ = [
    "GRAVITY",
    "LATERAL_FLOOR_MPS2",
    "SPEED_RATE_FLOOR_MPS2",
    "FixedWingCommand",
    "FixedWingLimits",
    "angle_diff_deg",
    "course_deg",
    "due",
    "fixed_wing_command",
    "wrap360",
]

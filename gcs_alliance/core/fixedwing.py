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

from gcs_alliance.core.plane_dynamics import PX4_COURSE_GAIN

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: standard gravity (m/s^2), as in R = v^2 / (g tan(bank))
GRAVITY = 9.80665
#: a commanded velocity slower than this (m/s) has no course: the vehicle's own is kept
STILL_MPS = 1e-3
#: the least turn and speed rates asked (m/s^2). ArduPlane floors CHANGE_HEADING's p3 at 0.05
#: itself, and a p3 of 0 is "at once" for CHANGE_SPEED, so neither may reach 0; no higher: a
#: rate above the law's |u| reaches the led course or speed (u T ahead) faster than u would,
#: which multiplies the law's small-signal gain (a floor of 0.5 m/s^2 made it ~10x for
#: u < 0.05 m/s^2, and the settled formation kept a 2-8 m oscillation)
LATERAL_FLOOR_MPS2 = 0.05
SPEED_RATE_FLOOR_MPS2 = 0.05
#: the least speed rate (m/s^2) asked of a vehicle outside the speed band (an ArduPlane out of
#: TAKEOFF at its 22 m/s cruise): the law, whose point mass never leaves the band, may ask
#: nothing along track, and simulate's clamp brings it in at once; 0.7 m/s^2 was flown
BAND_RETURN_MPS2 = 1.0

#: how far ahead (s, vehicle time) the fixed-wing guidance takes each vehicle's state: a guided
#: command is flown from when it lands until the next one, at most twice a second, so on
#: average a quarter of a second after the state it was computed from, plus the link's delay
#: (0.1-0.2 s of vehicle time seen at the mock's 20x). The law's formation mode, e'' = -k_v e'
#: - w^2 e (docs/algorithm.md 8.5; w^2 ~ 1.2 s^-2 in the final zigzag), crosses over at ~1.3
#: rad/s with ~48 degrees of phase margin, and 0.45 s of delay takes 35 of them: the paper
#: mission's final formation then never settles. Computed on the state 0.5 s on, the command
#: is the one due when it is flown (docs/algorithm-extensions.md section 12).
COMMAND_LEAD_S = 0.5
#: the same for PX4's streamed position setpoint (s): it is flown from when it lands until the
#: next one, 0.1 s later at the loop rate, so on average 0.05 s after the state plus the link's
#: delay (0.05-0.1 s at the mock's 20x). Too long a lead turns more than the law asks: the led
#: course already holds the turn over the lead, so PX4's course loop (gain K) turns at
#: c / V (1 + K (lead - delay)) (docs/algorithm-extensions.md 12.2)
PX4_COMMAND_LEAD_S = 0.15
#: PX4 changes airspeed at its own rate (ASPD_SP_SLEW_RATE, 1 m/s^2), not one we give: its
#: FW_AIRSPD_TRIM is set to the speed due one command gap (0.5 s) after the state, V + a (lead +
#: this), reached within that gap for |a| <= 1 m/s^2: the law's acceleration on average. A
#: longer horizon (the 10 s of the look-ahead) makes every small a a 1 m/s^2 step
PX4_SPEED_HORIZON_S = 0.35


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
    *,
    course_gain: float | None = None,
    speed_horizon_s: float | None = None,
) -> FixedWingCommand:
    """The course, airspeed, altitude, turn and speed rates and look-ahead target for each
    vehicle (docs/algorithm.md section 12).

    ``positions``, ``velocities`` ``(n, 2)``: the vehicles now; ``accelerations`` ``(n, 2)``: the
    law's command u (docs/algorithm.md section 8); ``altitude_m`` ``(n,)``: the altitude each is
    to hold. u is split along the vehicle's track (a = u . v/|v|) and across it (c, positive to
    the right), and carried over the look-ahead time T: the airspeed is V + a T clipped to the
    speed band, and the course leads the vehicle's own by atan(c T / that airspeed), at most
    what the bank limit allows over T (a_max / V per second). So a turn asks for no speed (the
    point mass of ``simulate`` turns at c / V and keeps |v + u dt| = V + a dt to first order),
    and a braking demand below the floor is dropped as ``simulate``'s speed clamp drops it,
    never turned into a reversal of course. The turn is flown at the law's own lateral
    acceleration |c| (at least :data:`LATERAL_FLOOR_MPS2`, at most a_max) and the speed changed
    at |a| (at least :data:`SPEED_RATE_FLOOR_MPS2`; :data:`BAND_RETURN_MPS2` for a vehicle
    outside the band), so the autopilot flies the law's turn, not a snap to the new course. A
    vehicle with (nearly) no velocity takes u's direction (or keeps a course of 0 without one)
    and the airspeed |u T| in the band. The target is max(V T, 2 R)
    ahead on the course: never inside the turning circles of a vehicle heading elsewhere, so
    it is reached without circling it.

    ``course_gain`` (1/s): for an autopilot that flies its own course loop toward a position
    setpoint (PX4, :data:`PX4_COURSE_GAIN`) instead of turning at a rate it is given: the course
    then leads the vehicle's own by asin(c / (K V)), the error at which that loop turns at the
    law's rate c / V, at most the bank limit's a_max / (K V). ``speed_horizon_s``: the horizon
    the airspeed leads by (V + a T_s) instead of T, for an autopilot that changes airspeed at its
    own rate (PX4: 1 m/s^2) rather than the rate asked.
    """
    pos = np.asarray(positions, dtype=np.float64)
    vel = np.asarray(velocities, dtype=np.float64)
    u = np.asarray(accelerations, dtype=np.float64)
    alt = np.asarray(altitude_m, dtype=np.float64)
    horizon = limits.lookahead_s
    a_max = limits.max_lateral_mps2
    speed_now = np.hypot(vel[:, 0], vel[:, 1])
    moving = speed_now > STILL_MPS
    # the law's acceleration along the vehicle's track and across it (positive to the right)
    safe = np.where(moving, speed_now, 1.0)[:, None]
    along_unit = np.where(moving[:, None], vel / safe, 0.0)
    along = np.sum(u * along_unit, axis=1)
    across = along_unit[:, 0] * u[:, 1] - along_unit[:, 1] * u[:, 0]
    still_lead = u * horizon  # a vehicle with no track yet: the law's direction
    still_speed = np.hypot(still_lead[:, 0], still_lead[:, 1])
    speed_horizon = horizon if speed_horizon_s is None else speed_horizon_s
    airspeed = np.clip(
        np.where(moving, speed_now + along * speed_horizon, still_speed),
        limits.v_min_mps,
        limits.v_max_mps,
    )
    own = course_deg(vel)
    if course_gain is None:
        reach = np.degrees(a_max / airspeed * horizon)  # the turn reachable within T
        lead = np.degrees(np.arctan2(across * horizon, airspeed))
    else:  # the course error at which the autopilot's own loop turns at c / V (at most a_max)
        reach = np.degrees(np.arcsin(np.minimum(a_max / (course_gain * airspeed), 1.0)))
        lead = np.degrees(np.arcsin(np.clip(across / (course_gain * airspeed), -1.0, 1.0)))
    turn = np.clip(lead, -reach, reach)
    still = still_speed > STILL_MPS
    course = np.where(moving, wrap360(own + turn), np.where(still, course_deg(still_lead), own))
    lateral = np.clip(np.abs(across), LATERAL_FLOOR_MPS2, a_max)
    speed_rate = np.maximum(np.abs(along), SPEED_RATE_FLOOR_MPS2)
    outside = (speed_now < limits.v_min_mps) | (speed_now > limits.v_max_mps)
    speed_rate = np.where(outside, np.maximum(speed_rate, BAND_RETURN_MPS2), speed_rate)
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


def lead_state(
    positions: npt.ArrayLike, velocities: npt.ArrayLike, accelerations: npt.ArrayLike, lead_s: float
) -> tuple[FloatArray, FloatArray]:
    """Each vehicle's ``(n, 2)`` position and velocity ``lead_s`` seconds on, flying the law's
    acceleration ``accelerations`` ``(n, 2)`` meanwhile: p + v T + u T^2 / 2, v + u T. What the
    fixed-wing guidance computes the law on (:data:`COMMAND_LEAD_S`); pure arithmetic, no
    speed band (the law's own clamp applies to what it is computed from)."""
    p = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    u = np.asarray(accelerations, dtype=np.float64)
    return p + v * lead_s + 0.5 * u * lead_s**2, v + u * lead_s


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
    "BAND_RETURN_MPS2",
    "COMMAND_LEAD_S",
    "GRAVITY",
    "LATERAL_FLOOR_MPS2",
    "PX4_COMMAND_LEAD_S",
    "PX4_COURSE_GAIN",
    "PX4_SPEED_HORIZON_S",
    "SPEED_RATE_FLOOR_MPS2",
    "FixedWingCommand",
    "FixedWingLimits",
    "angle_diff_deg",
    "course_deg",
    "due",
    "fixed_wing_command",
    "lead_state",
    "wrap360",
]

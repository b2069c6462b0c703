"""Fixed-wing point mass: course, airspeed and altitude tracking within a plane's limits.

A fixed-wing aircraft cannot hover or side-step: it flies along its course at an airspeed
inside its band ``[v_min, v_max]``, turns at a rate its bank allows (a coordinated turn at
bank ``phi`` has lateral acceleration ``g tan(phi)``, so turn rate ``g tan(phi) / v`` and
minimum radius ``v^2 / (g tan(phi))``), changes airspeed at a bounded rate and climbs or
sinks within its climb limits (docs/sitl-mock.md, "Fixed-wing kinematics"). No wind: ground
speed is airspeed. This is the autopilot's inner loops seen from outside, which is what a
mock autopilot flies and what a simulation of a fixed-wing fleet needs.

Arrays are ``(k,)`` per vehicle unless noted, SI units, NED: positions ``(k, 3)`` metres,
``course`` radians from north (clockwise, as a compass), ``down`` positive downwards.
Pure numpy (CONTRIBUTING.md rule 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs_alliance.core.dynamics import FloatArray, clip

#: Standard gravity, m/s^2.
G = 9.80665
#: Gain from course error to turn rate, 1/s.
K_COURSE = 1.2
#: PX4's fixed-wing course loop: its path-following guidance (NPFG, PX4 v1.14-v1.16,
#: ``lib/npfg``) turns at p_gain x sin(course error) rad/s, p_gain = 4 pi NPFG_DAMPING /
#: NPFG_PERIOD: 0.88 1/s at PX4's defaults (0.7, 10 s). A guidance that streams PX4 a position
#: to fly straight at leads the course by asin(c / (p_gain V)) to turn at c / V
#: (core/fixedwing.py); the mock's PX4 fixed wing turns at this gain (linear in the error).
PX4_COURSE_GAIN = 4.0 * math.pi * 0.7 / 10.0
#: Gain from altitude error to climb rate, 1/s (a first-order climb with a ~5 s time
#: constant, as ArduPlane's TECS flew a 20 m step in the recordings).
K_ALT = 0.2
#: Vertical acceleration limit, m/s^2.
AZ_MAX = 3.0


def wrap_angle(a: FloatArray) -> FloatArray:
    """Angles (k,) rad into [-pi, pi)."""
    out: FloatArray = (a + np.pi) % (2.0 * np.pi) - np.pi
    return out


def lateral_accel_limit(bank_deg: FloatArray) -> FloatArray:
    """Lateral acceleration (k,) m/s^2 of a coordinated turn at bank ``bank_deg`` (k,) deg."""
    out: FloatArray = G * np.tan(np.radians(clip(bank_deg, 0.0, 89.0)))
    return out


def min_turn_radius(speed: FloatArray, bank_deg: FloatArray) -> FloatArray:
    """Smallest turn radius (k,) m at ``speed`` (k,) m/s and bank limit ``bank_deg`` (k,)."""
    out: FloatArray = speed**2 / np.maximum(lateral_accel_limit(bank_deg), 1e-9)
    return out


def loiter_course(
    pos_xy: FloatArray, center: FloatArray, radius: FloatArray, speed: FloatArray, ccw: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Course (k,) rad and feed-forward turn rate (k,) rad/s that fly a circle.

    ``pos_xy``, ``center`` (k, 2) north/east m; ``radius`` (k,) m; ``speed`` (k,) m/s; ``ccw``
    (k,) bool, True for counter-clockwise seen from above (ArduPlane's default is clockwise).
    The course is the circle's tangent turned toward the circle by the radius error (a
    plane outside the circle heads in, one inside heads out), so the path converges on it.
    """
    r = pos_xy - center
    dist = np.hypot(r[:, 0], r[:, 1])
    bearing_out = np.arctan2(r[:, 1], r[:, 0])
    sign = np.where(ccw, -1.0, 1.0)
    tangent = bearing_out + sign * (np.pi / 2.0)
    err = clip((dist - radius) / np.maximum(radius, 1.0), -1.0, 1.0)
    course = tangent + sign * err * (np.pi / 3.0)
    rate_ff = sign * speed / np.maximum(radius, 1.0) * (dist < 2.0 * radius)
    return wrap_angle(course), rate_ff


@dataclass(frozen=True)
class PlaneCommand:
    """What each plane is asked to do (every array (k,)).

    ``course`` rad and ``rate_ff`` rad/s (feed-forward turn rate); ``lat_accel`` m/s^2 the
    lateral acceleration the turn may use (bank limit, or a commanded turn rate); ``airspeed``
    m/s and ``airspeed_rate`` m/s^2; ``down`` m the target altitude (NED down), with climb and
    sink limits ``climb_max``/``sink_max`` m/s and the gain ``k_alt`` 1/s; ``k_course`` 1/s the
    gain from course error to turn rate (None: :data:`K_COURSE`; PX4's NPFG: 0.88).
    """

    course: FloatArray
    rate_ff: FloatArray
    lat_accel: FloatArray
    airspeed: FloatArray
    airspeed_rate: FloatArray
    down: FloatArray
    climb_max: FloatArray
    sink_max: FloatArray
    k_alt: FloatArray
    k_course: FloatArray | None = None


def step_plane(
    pos: FloatArray,
    course: FloatArray,
    airspeed: FloatArray,
    down_rate: FloatArray,
    cmd: PlaneCommand,
    v_min: FloatArray,
    v_max: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """One step of ``dt`` s: new (pos (k, 3), course, airspeed, down_rate).

    Airspeed moves toward ``clip(cmd.airspeed, v_min, v_max)`` at ``cmd.airspeed_rate``; the
    turn rate is the course error times ``cmd.k_course`` plus the feed-forward, limited to
    ``cmd.lat_accel / airspeed``; the climb rate follows the altitude error within the climb
    limits and :data:`AZ_MAX`. Pass ``v_min = 0`` for a plane still on its take-off run.
    """
    target_speed = clip(cmd.airspeed, v_min, v_max)
    dv = clip(target_speed - airspeed, -cmd.airspeed_rate * dt, cmd.airspeed_rate * dt)
    speed = clip(airspeed + dv, v_min, v_max)
    rate_max = cmd.lat_accel / np.maximum(speed, 1.0)
    k_course = K_COURSE if cmd.k_course is None else cmd.k_course
    rate = clip(k_course * wrap_angle(cmd.course - course) + cmd.rate_ff, -rate_max, rate_max)
    new_course = wrap_angle(course + rate * dt)
    vz_want = clip(cmd.k_alt * (cmd.down - pos[:, 2]), -cmd.climb_max, cmd.sink_max)
    vz = down_rate + clip(vz_want - down_rate, -AZ_MAX * dt, AZ_MAX * dt)
    mid = course + 0.5 * wrap_angle(new_course - course)
    out = pos.copy()
    out[:, 0] += speed * np.cos(mid) * dt
    out[:, 1] += speed * np.sin(mid) * dt
    out[:, 2] += vz * dt
    return out, new_course, speed, vz

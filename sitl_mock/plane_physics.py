"""The flight of the swarm's planes: each plane's control mode into a course, airspeed and
altitude command for :func:`gcs_alliance.core.plane_dynamics.step_plane`.

A plane (``FleetState.plane``, the ArduPlane and PX4 fixed-wing personalities) never hovers:

- ``HOLD``: circles ``hold_xy`` at ``loiter_radius`` (clockwise unless ``loiter_ccw``);
- ``GOTO`` / ``TRACK``: flies to ``target_pos``, then circles it at ``loiter_radius`` (with
  ``fly_through``, a mission waypoint or a PX4 offboard point, it is flown straight at and
  over: the mission advances on arrival);
- ``HEADING``: turns to ``course_cmd`` with lateral acceleration ``turn_accel`` and flies
  straight on (a guided heading; ArduPlane has no timeout for it);
- ``VELOCITY``: the course and speed of ``target_vel`` (no plane personality sets it: PX4
  fixed-wing offboard flies positions);
- ``TAKEOFF``: a take-off run along its heading at full throttle, lift-off at
  :data:`ROTATE_FRACTION` of cruise, a climb at up to :data:`TAKEOFF_CLIMB` m/s to ``hold_z``;
- ``LAND``: straight on, sinking at ``descent_rate``.

Turns use at most the bank limit (``bank_limit_deg``), airspeed changes at ``speed_rate``
and the target altitude ``hold_z`` slews toward ``alt_goal`` at ``alt_slew`` when one is set.
The numbers are ArduPlane 4.7 SITL's (docs/sitl-mock.md, "Fixed-wing personalities"); the
course error turns the aircraft at ``course_gain`` (PX4's own for the PX4 fixed wing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs_alliance.core.dynamics import FloatArray, clip
from gcs_alliance.core.plane_dynamics import (
    PlaneCommand,
    lateral_accel_limit,
    loiter_course,
    step_plane,
)
from sitl_mock.physics import C, FleetState

#: Take-off run: acceleration on the ground (m/s^2; 12.6 m/s after 2 s recorded), lift-off at
#: this fraction of the cruise airspeed, climb rate up to TAKEOFF_CLIMB (9.8 m/s recorded at
#: full throttle).
TAKEOFF_ACCEL = 6.0
ROTATE_FRACTION = 0.8
TAKEOFF_CLIMB = 9.8
#: Gain from altitude error to climb rate during the take-off climb, 1/s.
TAKEOFF_K_ALT = 1.0
#: Beyond this many loiter radii from a goto target the plane heads straight for it.
APPROACH_RADII = 2.0


@dataclass(frozen=True)
class PlaneStep:
    """The planes' rows after one step (arrays indexed like ``rows``)."""

    rows: np.ndarray
    pos: FloatArray
    vel: FloatArray
    acc: FloatArray
    course: FloatArray
    turn_rate: FloatArray
    hold_z: FloatArray

    def write(self, s: FleetState) -> None:
        r = self.rows
        s.pos[r] = self.pos
        s.vel[r] = self.vel
        s.acc[r] = self.acc
        s.yaw[r] = self.course
        s.yaw_rate[r] = self.turn_rate
        s.hold_z[r] = self.hold_z
        speed = np.hypot(self.vel[:, 0], self.vel[:, 1])
        s.flying_fw[r] = s.flying_fw[r] | (speed >= s.v_min[r] - 1e-6)


def step_planes(s: FleetState, dt: float) -> PlaneStep:
    """One step of every airborne plane, from the state before the step (not written)."""
    rows = np.flatnonzero(s.plane & (s.ctrl != C.GROUND))
    ctrl = s.ctrl[rows]
    pos = s.pos[rows]
    vel = s.vel[rows]
    course = s.yaw[rows].copy()
    speed = np.hypot(vel[:, 0], vel[:, 1])
    hold_z = s.hold_z[rows].copy()
    goal = s.alt_goal[rows]
    slewing = np.isfinite(goal)
    if slewing.any():
        step = clip(goal - hold_z, -s.alt_slew[rows] * dt, s.alt_slew[rows] * dt)
        hold_z = np.where(slewing, hold_z + np.where(slewing, step, 0.0), hold_z)
    radius = s.loiter_radius[rows]
    ccw = s.loiter_ccw[rows]
    bank = lateral_accel_limit(s.bank_limit_deg[rows])
    cruise = s.cruise[rows]
    n = rows.size

    want_course = course.copy()
    rate_ff = np.zeros(n)
    lat = bank.copy()
    airspeed = cruise.copy()
    speed_rate = s.speed_rate[rows].copy()
    down = hold_z.copy()
    climb = s.climb_rate[rows].copy()
    sink = s.descent_rate[rows].copy()
    k_alt = np.full(n, 0.2)
    v_min = np.where(s.flying_fw[rows], s.v_min[rows], 0.0)

    loiter = (ctrl == C.HOLD) | (ctrl == C.ACCEL)
    if loiter.any():
        c, ff = loiter_course(pos[loiter, :2], s.hold_xy[rows][loiter], radius[loiter],
                              speed[loiter], ccw[loiter])  # fmt: skip
        want_course[loiter], rate_ff[loiter] = c, ff
    goto = (ctrl == C.GOTO) | (ctrl == C.TRACK)
    if goto.any():
        tgt = s.target_pos[rows][goto, :2]
        d = tgt - pos[goto, :2]
        far = np.hypot(d[:, 0], d[:, 1]) > APPROACH_RADII * radius[goto]
        far |= s.fly_through[rows][goto]  # a mission waypoint is flown through, not circled
        c, ff = loiter_course(pos[goto, :2], tgt, radius[goto], speed[goto], ccw[goto])
        want_course[goto] = np.where(far, np.arctan2(d[:, 1], d[:, 0]), c)
        rate_ff[goto] = np.where(far, 0.0, ff)
    heading = ctrl == C.HEADING
    if heading.any():
        want_course[heading] = s.course_cmd[rows][heading]
        lat[heading] = np.minimum(s.turn_accel[rows][heading], bank[heading])
    velocity = ctrl == C.VELOCITY
    if velocity.any():
        tv = s.target_vel[rows][velocity]
        want_course[velocity] = np.arctan2(tv[:, 1], tv[:, 0])
        airspeed[velocity] = np.hypot(tv[:, 0], tv[:, 1])
    takeoff = ctrl == C.TAKEOFF
    if takeoff.any():
        speed_rate[takeoff] = TAKEOFF_ACCEL
        lifted = speed[takeoff] >= ROTATE_FRACTION * cruise[takeoff]
        down[takeoff] = np.where(lifted, hold_z[takeoff], 0.0)
        climb[takeoff] = TAKEOFF_CLIMB
        k_alt[takeoff] = TAKEOFF_K_ALT
        lat[takeoff] = 0.0  # wings level on the run and the climb
    land = ctrl == C.LAND
    if land.any():
        down[land] = 1.0  # below the ground: sink at descent_rate until touchdown
        k_alt[land] = 1e3

    cmd = PlaneCommand(course=want_course, rate_ff=rate_ff, lat_accel=lat, airspeed=airspeed,
                       airspeed_rate=speed_rate, down=down, climb_max=climb, sink_max=sink,
                       k_alt=k_alt, k_course=s.course_gain[rows])  # fmt: skip
    new_pos, new_course, new_speed, vz = step_plane(
        pos, course, speed, vel[:, 2], cmd, v_min, s.v_max[rows], dt
    )
    ground = new_pos[:, 2] > 0.0
    new_pos[ground, 2] = 0.0
    vz = np.where(ground, np.minimum(vz, 0.0), vz)
    new_vel = np.stack([new_speed * np.cos(new_course), new_speed * np.sin(new_course), vz], 1)
    acc = (new_vel - vel) / dt
    turn = ((new_course - course + np.pi) % (2 * np.pi) - np.pi) / dt
    return PlaneStep(rows, new_pos, new_vel, acc, new_course, turn, hold_z)

"""Vectorised flight of the whole swarm: one numpy state for N vehicles (docs/algorithm.md §3).

Horizontal motion is the point-mass model of docs/algorithm.md §3 in 2-D (north, east), stepped with
:func:`gcs_alliance.core.dynamics.step_point_mass`: ``|u| <= u_max``, speed clamped to
``[v_min, v_max]``, ``v_min`` applying to fixed-wing vehicles once they have reached it. The
vertical channel is separate and simpler: the climb rate follows a target altitude (or a
commanded vertical speed) within the climb/descent rate limits and a vertical acceleration
limit :data:`AZ_MAX`.

Each vehicle is in one control mode (:class:`Ctrl`), chosen by its protocol code; the step
turns every vehicle's mode and targets into an acceleration at once. Arrays are ``(N, 3)`` NED
metres and m/s unless noted; ``(N,)`` per vehicle. The state is updated in place: the vehicles'
protocol handlers write their targets into the same arrays and at N = 1000 and 50 Hz the
allocation of a fresh state every step is not free.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Final, Protocol

import numpy as np

from gcs_alliance.core.dynamics import FloatArray, clip, norms, saturate, step_point_mass
from gcs_alliance.core.plane_dynamics import K_COURSE

#: Vertical acceleration limit, m/s^2.
AZ_MAX = 3.0
#: Gain from velocity error to acceleration, 1/s.
K_VEL = 1.5
#: Gain from altitude error to climb rate, 1/s.
K_ALT = 1.0
#: Gain from horizontal position error to velocity, 1/s (multirotor hold and approach).
K_POS = 0.8
#: Gravity, m/s^2 (only for the attitude a point mass would show).
G = 9.80665
#: Takeoff is done within this many metres of its altitude.
TAKEOFF_TOLERANCE_M = 0.5
#: A descent is down (touchdown) within this many metres of the ground; it then stands at z = 0.
TOUCHDOWN_TOLERANCE_M = 1e-3

BoolArray = np.ndarray


class Ctrl(IntEnum):
    """Control mode of one vehicle in the physics step."""

    GROUND = 0  # on the ground, not moving
    TAKEOFF = 1  # climb to hold_z; fixed-wing gathers speed along its heading
    HOLD = 2  # multirotor: hold hold_xy; fixed-wing: loiter around hold_xy
    VELOCITY = 3  # track target_vel (xy), feed-forward target_acc if use_acc_ff
    ACCEL = 4  # apply target_acc (xy) as is
    GOTO = 5  # fly to target_pos at cruise speed, then hold/loiter there
    TRACK = 7  # follow a moving target: target_vel + K_POS (target_pos - pos), ff target_acc
    LAND = 6  # descend at descent_rate; disarms on touchdown
    HEADING = 8  # plane: fly course_cmd (a guided heading), straight on once there


class C:
    """:class:`Ctrl`'s members as plain ints, for the step's array comparisons: numpy compares
    an int8 array with a plain int about 5x faster than with an IntEnum member (1.8 against
    9.7 us for 5 vehicles, measured; an int subclass takes its slow path), and the step makes
    some twenty such comparisons 50 times a simulated second."""

    GROUND: Final = int(Ctrl.GROUND)
    TAKEOFF: Final = int(Ctrl.TAKEOFF)
    HOLD: Final = int(Ctrl.HOLD)
    VELOCITY: Final = int(Ctrl.VELOCITY)
    ACCEL: Final = int(Ctrl.ACCEL)
    GOTO: Final = int(Ctrl.GOTO)
    TRACK: Final = int(Ctrl.TRACK)
    LAND: Final = int(Ctrl.LAND)
    HEADING: Final = int(Ctrl.HEADING)


_N_CTRL = max(int(c) for c in Ctrl) + 1
_NONE = np.zeros(0, dtype=np.intp)


def _zeros(n: int, *shape: int) -> FloatArray:
    return np.zeros((n, *shape), dtype=np.float64)


@dataclass
class FleetState:
    """The true state of every vehicle, and its control targets."""

    n: int
    pos: FloatArray = field(init=False)
    vel: FloatArray = field(init=False)
    acc: FloatArray = field(init=False)  # acceleration applied in the last step
    yaw: FloatArray = field(init=False)  # rad, 0 = north
    yaw_rate: FloatArray = field(init=False)
    ctrl: np.ndarray = field(init=False)  # (N,) int8 Ctrl
    fixed_wing: BoolArray = field(init=False)
    flying_fw: BoolArray = field(init=False)  # fixed-wing that has reached v_min
    target_pos: FloatArray = field(init=False)
    target_vel: FloatArray = field(init=False)
    target_acc: FloatArray = field(init=False)
    use_acc_ff: BoolArray = field(init=False)
    use_vz: BoolArray = field(init=False)  # follow target_vel[:, 2] instead of hold_z
    hold_z: FloatArray = field(init=False)
    hold_xy: FloatArray = field(init=False)  # (N, 2)
    yaw_target: FloatArray = field(init=False)  # NaN = yaw follows the velocity
    v_min: FloatArray = field(init=False)
    v_max: FloatArray = field(init=False)
    u_max: FloatArray = field(init=False)
    cruise: FloatArray = field(init=False)
    climb_rate: FloatArray = field(init=False)
    descent_rate: FloatArray = field(init=False)
    loiter_radius: FloatArray = field(init=False)
    # planes (ArduPlane / PX4 fixed-wing personalities, sitl_mock/plane_physics.py)
    plane: BoolArray = field(init=False)  # flown by the fixed-wing kinematics
    loiter_ccw: BoolArray = field(init=False)
    course_cmd: FloatArray = field(init=False)  # rad, Ctrl.HEADING
    turn_accel: FloatArray = field(init=False)  # m/s^2 a guided heading turns with
    bank_limit_deg: FloatArray = field(init=False)
    speed_rate: FloatArray = field(init=False)  # m/s^2 airspeed changes at
    alt_goal: FloatArray = field(init=False)  # NaN: none; else hold_z slews to it
    alt_slew: FloatArray = field(init=False)  # m/s
    fly_through: BoolArray = field(init=False)  # plane GOTO: a mission waypoint, no circling
    course_gain: FloatArray = field(init=False)  # 1/s, course error to turn rate (planes)

    def __post_init__(self) -> None:
        n = self.n
        for name in ("pos", "vel", "acc", "target_pos", "target_vel", "target_acc"):
            setattr(self, name, _zeros(n, 3))
        self.hold_xy = _zeros(n, 2)
        for name in ("yaw", "yaw_rate", "hold_z", "v_min", "v_max", "u_max", "cruise"):
            setattr(self, name, _zeros(n))
        self.climb_rate = np.full(n, 2.5)
        self.descent_rate = np.full(n, 1.5)
        self.loiter_radius = np.full(n, 100.0)
        self.yaw_target = np.full(n, np.nan)
        self.ctrl = np.zeros(n, dtype=np.int8)
        self.fixed_wing = np.zeros(n, dtype=bool)
        self.flying_fw = np.zeros(n, dtype=bool)
        self.use_acc_ff = np.zeros(n, dtype=bool)
        self.use_vz = np.zeros(n, dtype=bool)
        self.pilot_down = np.zeros(n)  # > 0: HOLD descends at this speed (no-RC pilot modes)
        self.plane = np.zeros(n, dtype=bool)
        self.loiter_ccw = np.zeros(n, dtype=bool)
        self.course_cmd = _zeros(n)
        self.turn_accel = np.full(n, 5.0)
        self.bank_limit_deg = np.full(n, 45.0)
        self.speed_rate = np.full(n, 1.0)
        self.alt_goal = np.full(n, np.nan)
        self.alt_slew = _zeros(n)
        self.fly_through = np.zeros(n, dtype=bool)
        self.course_gain = np.full(n, K_COURSE)

    @property
    def airborne(self) -> BoolArray:
        out: BoolArray = self.ctrl != C.GROUND
        return out


@dataclass(frozen=True)
class StepEvents:
    """Indices (into the state arrays) of vehicles for which something happened in a step."""

    takeoff_done: np.ndarray
    touched_down: np.ndarray


def _unit_heading(yaw: FloatArray) -> FloatArray:
    return np.stack([np.cos(yaw), np.sin(yaw)], axis=1)


def loiter_velocity(
    pos_xy: FloatArray, center: FloatArray, radius: FloatArray, speed: FloatArray
) -> FloatArray:
    """Velocity (k, 2) that flies a clockwise circle of ``radius`` about ``center`` at ``speed``.

    Tangent plus a radial correction proportional to the radius error, scaled to ``speed``.
    """
    r = pos_xy - center
    dist = norms(r)
    u = np.zeros_like(r)
    ok = dist > 1e-6
    u[ok] = r[ok] / dist[ok, None]
    u[~ok, 0] = 1.0
    tangent = np.stack([-u[:, 1], u[:, 0]], axis=1)
    radial = clip((radius - dist) / np.maximum(radius, 1.0), -1.0, 1.0)
    d = tangent + 2.0 * radial[:, None] * u
    return d / np.maximum(norms(d), 1e-9)[:, None] * speed[:, None]


def _approach_velocity(
    pos_xy: FloatArray, target_xy: FloatArray, cruise: FloatArray, u_max: FloatArray
) -> FloatArray:
    """Velocity (k, 2) toward a target: cruise speed, slowing so as to stop at it."""
    d = target_xy - pos_xy
    dist = norms(d)
    speed = np.minimum(np.minimum(cruise, np.sqrt(u_max * dist)), K_POS * dist * 2.0)
    out = np.zeros_like(d)
    ok = dist > 1e-6
    out[ok] = d[ok] / dist[ok, None] * speed[ok, None]
    return out


def modes_present(s: FleetState) -> np.ndarray:
    """How many vehicles are in each :class:`Ctrl` mode, indexed by its value: the step
    builds a mode's mask only when some vehicle flies it (numpy's cost at small N is per call,
    not per vehicle)."""
    return np.bincount(s.ctrl, minlength=_N_CTRL)


def desired_horizontal(
    s: FleetState, present: np.ndarray | None = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per vehicle: desired velocity (N, 2), feed-forward acceleration (N, 2), gain (N,).
    ``present``: :func:`modes_present` of ``s``, if the caller has it."""
    if present is None:
        present = modes_present(s)
    n = s.n
    pxy = s.pos[:, :2]
    vd = np.zeros((n, 2))
    aff = np.zeros((n, 2))
    kv = np.full(n, K_VEL)
    ctrl = s.ctrl
    fw = s.fixed_wing

    if present[C.HOLD]:
        m = ctrl == C.HOLD
        mr = m & ~fw
        if mr.any():
            vd[mr] = _approach_velocity(pxy[mr], s.hold_xy[mr], s.cruise[mr], s.u_max[mr])
        mf = m & fw
        if mf.any():
            vd[mf] = loiter_velocity(pxy[mf], s.hold_xy[mf], s.loiter_radius[mf], s.v_min[mf])

    if present[C.VELOCITY]:
        m = ctrl == C.VELOCITY
        vd[m] = s.target_vel[m, :2]
        ff = m & s.use_acc_ff
        aff[ff] = s.target_acc[ff, :2]

    if present[C.ACCEL]:
        m = ctrl == C.ACCEL
        aff[m] = s.target_acc[m, :2]
        kv[m] = 0.0

    if present[C.GOTO]:
        m = ctrl == C.GOTO
        mr = m & ~fw
        vd[mr] = _approach_velocity(pxy[mr], s.target_pos[mr, :2], s.cruise[mr], s.u_max[mr])
        mf = m & fw
        if mf.any():
            fw_speed = np.maximum(s.v_min[mf], np.minimum(s.cruise[mf], s.v_max[mf]))
            d = s.target_pos[mf, :2] - pxy[mf]
            dist = norms(d)
            far = dist > s.loiter_radius[mf]
            v_far = d / np.maximum(dist, 1e-9)[:, None] * fw_speed[:, None]
            v_near = loiter_velocity(
                pxy[mf], s.target_pos[mf, :2], s.loiter_radius[mf], s.v_min[mf]
            )
            vd[mf] = np.where(far[:, None], v_far, v_near)

    if present[C.TRACK]:
        m = ctrl == C.TRACK
        vd[m] = s.target_vel[m, :2] + K_POS * (s.target_pos[m, :2] - pxy[m])
        ff = m & s.use_acc_ff
        aff[ff] = s.target_acc[ff, :2]

    # Takeoff and landing: a multirotor holds its spot, a fixed-wing flies its heading.
    if present[C.TAKEOFF] or present[C.LAND]:
        m = (ctrl == C.TAKEOFF) | (ctrl == C.LAND)
        mr = m & ~fw
        if mr.any():
            vd[mr] = _approach_velocity(pxy[mr], s.hold_xy[mr], s.cruise[mr], s.u_max[mr])
        mf = m & fw
        if mf.any():
            vd[mf] = _unit_heading(s.yaw[mf]) * s.v_min[mf, None]
            # gather speed at full acceleration (a runway run in the air, docs/algorithm.md has
            # no ground roll)
            kv[mf] = np.where(s.flying_fw[mf], K_VEL, 1e3)
    return vd, aff, kv


def desired_climb(s: FleetState, present: np.ndarray | None = None) -> FloatArray:
    """Desired vertical speed (N,), m/s down-positive (NED). ``present``: as for
    :func:`desired_horizontal`."""
    if present is None:
        present = modes_present(s)
    ctrl = s.ctrl
    vz = np.minimum(np.maximum(K_ALT * (s.hold_z - s.pos[:, 2]), -s.climb_rate), s.descent_rate)
    if present[C.VELOCITY]:
        m = s.use_vz & (ctrl == C.VELOCITY)
        vz[m] = s.target_vel[m, 2]
    if present[C.LAND]:
        m = ctrl == C.LAND
        vz[m] = s.descent_rate[m]
    if present[C.HOLD]:
        m = (ctrl == C.HOLD) & (s.pilot_down > 0)
        vz[m] = s.pilot_down[m]
    if present[C.GROUND]:
        vz[ctrl == C.GROUND] = 0.0
    return vz


class PlaneRows(Protocol):
    def write(self, s: FleetState) -> None: ...


def step(
    s: FleetState, dt: float, fly_planes: Callable[[FleetState, float], PlaneRows] | None = None
) -> StepEvents:
    """Advance every vehicle by ``dt`` sim seconds, in place; returns what happened.

    Planes (``s.plane``) are flown by ``fly_planes`` (the swarm passes
    :func:`sitl_mock.plane_physics.step_planes`, which builds on this module) from the state
    before the step, and their rows written over the point mass's.
    """
    planes = fly_planes(s, dt) if fly_planes is not None and s.plane.any() else None
    present = modes_present(s)
    on_ground = bool(present[C.GROUND])
    ground = s.ctrl == C.GROUND
    vd, aff, kv = desired_horizontal(s, present)
    vxy = s.vel[:, :2]
    a = saturate(aff + kv[:, None] * (vd - vxy), s.u_max)
    v_min_eff = np.where(s.fixed_wing & s.flying_fw & ~ground, s.v_min, 0.0)
    pxy, vxy_new = step_point_mass(s.pos[:, :2], vxy, a, dt, v_min_eff, s.v_max, s.u_max)

    vz_des = desired_climb(s, present)
    vz = s.vel[:, 2]
    dvz_max = AZ_MAX * dt
    vz_new = vz + np.minimum(np.maximum(vz_des - vz, -dvz_max), dvz_max)
    z_new = s.pos[:, 2] + vz_new * dt
    # the ground: z = 0 is the take-off level (the mission origin's altitude)
    below = z_new > 0.0
    vz_new = np.where(below, np.minimum(vz_new, 0.0), vz_new)
    z_new = np.minimum(z_new, 0.0)

    a_full = np.empty_like(s.acc)
    a_full[:, :2] = (vxy_new - vxy) / dt
    a_full[:, 2] = (vz_new - vz) / dt
    if on_ground:
        pxy[ground] = s.pos[ground, :2]
        vxy_new[ground] = 0.0
        vz_new[ground] = 0.0
        z_new[ground] = s.pos[ground, 2]
        a_full[ground] = 0.0

    s.pos[:, :2] = pxy
    s.pos[:, 2] = z_new
    s.vel[:, :2] = vxy_new
    s.vel[:, 2] = vz_new
    s.acc[:] = a_full

    speed = norms(vxy_new)
    s.flying_fw |= s.fixed_wing & ~ground & (speed >= s.v_min - 1e-6)
    new_yaw = np.where(speed > 0.3, np.arctan2(vxy_new[:, 1], vxy_new[:, 0]), s.yaw)
    has_target = np.isfinite(s.yaw_target) & ~s.fixed_wing & (speed <= 0.3)
    new_yaw = np.where(has_target, s.yaw_target, new_yaw)
    dyaw = (new_yaw - s.yaw + np.pi) % (2 * np.pi) - np.pi
    s.yaw_rate[:] = dyaw / dt
    s.yaw[:] = new_yaw

    if planes is not None:
        planes.write(s)
    takeoff_done = _NONE
    if present[C.TAKEOFF]:
        takeoff_done = np.flatnonzero(
            (s.ctrl == C.TAKEOFF)
            & (s.pos[:, 2] <= s.hold_z + TAKEOFF_TOLERANCE_M)
            & (~s.fixed_wing | s.flying_fw)
        )
    touched_down = _NONE
    if present[C.LAND] or present[C.HOLD]:
        descending = (s.ctrl == C.LAND) | ((s.ctrl == C.HOLD) & (s.pilot_down > 0))
        near = s.pos[:, 2] >= -TOUCHDOWN_TOLERANCE_M
        touched_down = np.flatnonzero(descending & near & (s.vel[:, 2] >= 0))
        s.pos[touched_down, 2] = 0.0  # on the ground, not where the last step stopped above it
        s.vel[touched_down, 2] = 0.0
    return StepEvents(takeoff_done=takeoff_done, touched_down=touched_down)


def attitude(s: FleetState) -> tuple[FloatArray, FloatArray]:
    """Roll and pitch (N,) rad a point mass would fly with its last acceleration."""
    c, sn = np.cos(s.yaw), np.sin(s.yaw)
    a_fwd = s.acc[:, 0] * c + s.acc[:, 1] * sn
    a_lat = -s.acc[:, 0] * sn + s.acc[:, 1] * c
    return np.arctan2(a_lat, G), -np.arctan2(a_fwd, G)

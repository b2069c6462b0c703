"""From a fleet's telemetry samples to what the control law and the setpoints need: each
vehicle's sample brought to the tick's time, and the vertical channel that holds altitude.

Pure arrays, NED, SI units (docs/algorithm.md section 2): positions and velocities ``(n, 2)``
north, east; ``down`` ``(n,)`` metres below the origin; times in seconds of mission time.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs_alliance.core.dynamics import clip, finite

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Vertical speed command per metre of altitude error (1/s), and its bound (m/s).
ALTITUDE_GAIN_PER_S = 0.5
MAX_VERTICAL_MPS = 3.0


def extrapolate_to(
    t: float,
    sample_t: FloatArray,
    positions: FloatArray,
    velocities: FloatArray,
    alive: BoolArray,
    max_age_s: float,
    max_lead_s: float,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Each vehicle's last sample (taken at mission time ``sample_t``) carried to time ``t``
    along its velocity, by at most ``max_lead_s`` (one control period): ``(positions,
    velocities, alive)``. A vehicle whose sample is older than ``max_age_s``, has no time
    (NaN) or is not ``alive`` is not alive; non-finite values become 0 so that nothing
    non-finite reaches the control law (their rows are not alive)."""
    ok = np.isfinite(sample_t) & alive
    age = t - sample_t
    live = ok & (age <= max_age_s)
    lead = clip(finite(age), 0.0, max_lead_s)[:, None]
    vel = finite(velocities)
    pos = finite(positions) + vel * lead
    return pos, vel, live


def vertical_velocity(
    target_altitude_m: FloatArray,
    down: FloatArray,
    gain_per_s: float = ALTITUDE_GAIN_PER_S,
    max_mps: float = MAX_VERTICAL_MPS,
) -> FloatArray:
    """The NED vertical velocity (m/s, positive down) that brings each vehicle from ``down``
    to its ``target_altitude_m`` (up above the origin): proportional, bounded by ``max_mps``.
    An unknown ``down`` (NaN) is taken as the origin's height."""
    error_down = -np.asarray(target_altitude_m, dtype=np.float64) - finite(down)
    return clip(gain_per_s * error_down, -max_mps, max_mps)

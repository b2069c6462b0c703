"""A rebooted vehicle's mission clock: its ``time_boot_ms`` started again, so its clock base
(vehicle time at the mission's start) is set anew and its mission time goes on."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gcs_alliance.fleet.guard import VehicleGuard
from gcs_alliance.fleet.state import FleetArrays


def rebase_rebooted(
    guards: Sequence[VehicleGuard],
    seen: list[int],
    base: np.ndarray,
    arrays: FleetArrays,
    wall_now: float,
    fallback_t: float,
) -> tuple[list[int], float]:
    """The rows whose guard counted a reboot since ``seen`` (updated), each given a new clock
    base in ``base`` (in place): its new clock at the reboot's instant minus the mission time
    then, the mission time now being the median of the other live vehicles' (``fallback_t``
    when there are none), less the wall time since the reboot at the vehicle's clock rate.
    Returns those rows and the mission time now."""
    rebooted = [i for i, g in enumerate(guards) if g.reboots != seen[i]]
    if not rebooted:
        return [], fallback_t
    for i in rebooted:
        seen[i] = guards[i].reboots
    others = np.ones(len(base), dtype=bool)
    others[rebooted] = False
    mission_t = arrays.vehicle_time - base
    ok = others & np.isfinite(mission_t) & arrays.alive
    now_t = float(np.median(mission_t[ok])) if np.any(ok) else fallback_t
    for i in rebooted:
        g = guards[i]
        vt = g.reboot_vehicle_time
        rate = g.rate if math.isfinite(g.rate) and g.rate > 0 else 1.0
        at_t = now_t - rate * max(0.0, wall_now - g.reboot_rx)
        base[i] = vt - at_t if math.isfinite(vt) else arrays.vehicle_time[i] - now_t
    return rebooted, now_t

"""A vehicle's telemetry guard: its clock tracked against our receive time, and the frames
dropped by the clock and sanity checks (docs/link-layer.md)."""

from __future__ import annotations

import math


class VehicleGuard:
    """One vehicle's telemetry guard: its clock tracked against our receive time, and what was
    dropped (docs/link-layer.md "Vehicle clocks" and "Sanity").

    The vehicle clock (the position message's ``time_boot_ms``, s) advances at the vehicle's
    rate against our monotonic clock (1 for a real vehicle, the speedup for the mock), measured
    over windows of at least 2 s of receive time. A frame is on the track if its time is no more
    than ``bound`` behind the last accepted one and no more than ``bound`` plus ``drx`` times
    ``max(4 rate, 20)`` ahead of it (frames queued while we were descheduled only lag, so the
    forward side may be generous and the check still catches a 4e9 ms jump); ``bound`` is
    ``max(bound_s, 5 periods)``. Off the track, a frame is

    - a **reboot** if its time is back within ``bound`` of 0, or if the next frame is
      consistent with it (back or forward, a fresh clock): the track is re-based there,
      ``reboots`` counted, ``reboot_rx`` / ``reboot_vehicle_time`` stamped (the life cycle and
      the control loop read them; the first frame of the new clock was dropped);
    - else an **outlier**: dropped, counted in ``clock_outliers``, not written anywhere.

    ``bad_data`` counts frames dropped by the sanity check (non-finite or impossible values),
    ``last_bad_rx`` when the last one came.
    """

    __slots__ = ("bad_data", "bound_s", "cand_rx", "cand_vt", "clock_outliers", "last_bad_rx",
                 "last_rx", "last_vt", "period", "rate", "reboot_rx", "reboot_vehicle_time",
                 "reboots", "ref_rx", "ref_vt")  # fmt: skip

    def __init__(self, bound_s: float = 2.0) -> None:
        nan = math.nan
        self.bound_s = bound_s
        self.bad_data = 0
        self.clock_outliers = 0
        self.reboots = 0
        self.last_bad_rx = nan
        self.reboot_rx = nan
        self.reboot_vehicle_time = nan
        self.last_vt = nan  # the last accepted frame's vehicle time (s) and receive time
        self.last_rx = nan
        self.ref_vt = nan  # the start of the rate's current window
        self.ref_rx = nan
        self.rate = nan  # vehicle s per receive s, NaN until measured
        self.period = 0.0  # vehicle s between accepted frames (moving average)
        self.cand_vt = nan  # an off-track frame that may be the start of a new clock
        self.cand_rx = nan

    @property
    def bound(self) -> float:
        return max(self.bound_s, 5.0 * self.period)

    def check(self, vt: float, now: float) -> bool:
        """Accept (True) or drop (False) a frame stamped ``vt`` (vehicle s) received at
        ``now`` (monotonic s); see the class docstring."""
        last = self.last_vt
        if last != last:  # the first frame: the track starts here
            self._rebase(vt, now)
            return True
        bound = max(self.bound_s, 5.0 * self.period)
        rate = self.rate
        fwd = 100.0 if rate != rate else max(4.0 * rate, 20.0)
        drx = now - self.last_rx
        if last - bound <= vt <= last + fwd * (drx if drx > 0.0 else 0.0) + bound:
            dvt = vt - last
            if dvt > 0.0:
                self.period += 0.1 * (dvt - self.period)
                self.last_vt = vt
            self.last_rx = now
            span = now - self.ref_rx
            if span >= 2.0:
                self.rate = (vt - self.ref_vt) / span
                self.ref_vt, self.ref_rx = vt, now
            self.cand_vt = math.nan
            return True
        cand = self.cand_vt
        if (0.0 <= vt <= bound and vt < last) or (
            cand == cand and cand - bound <= vt <= cand + fwd * max(0.0, now - self.cand_rx) + bound
        ):
            self._rebase(vt, now)
            self.reboots += 1
            self.reboot_rx = now
            self.reboot_vehicle_time = vt
            return True
        self.cand_vt, self.cand_rx = vt, now
        self.clock_outliers += 1
        return False

    def _rebase(self, vt: float, now: float) -> None:
        self.last_vt = self.ref_vt = vt
        self.last_rx = self.ref_rx = now
        self.cand_vt = math.nan

    def bad(self, now: float) -> bool:
        """Count a frame dropped by the sanity check; always False (the frame is dropped)."""
        self.bad_data += 1
        self.last_bad_rx = now
        return False

    def counts(self) -> dict[str, int]:
        return {
            "bad_data": self.bad_data,
            "clock_outliers": self.clock_outliers,
            "reboots": self.reboots,
        }

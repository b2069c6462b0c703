"""Whether ``run`` takes back a vehicle that left the formation (issue 11, item 1; the mission
file's ``reclaim`` section; docs/ground-station.md "Taking a vehicle back"). Pure: readings
in, a verdict out; ``orchestrator/reclaim.py`` acts on it.

A vehicle is taken back only when all of these hold:

- it left by a **mode change** alone: armed, not landed or landing, and its autopilot not in a
  failsafe of its own (MAV_STATE CRITICAL or EMERGENCY) when it left. One that left by
  disarming, landing or an autopilot failsafe is never taken back (for that leave);
- it has been taken back fewer than ``max_times`` times in this run;
- now: still armed, not landed or landing (else never), its autopilot not in a failsafe (else
  wait: it may clear), and in one of the modes ``reclaim.modes`` names (else wait: whoever has
  it may hand it over to one of them). A return or landing mode (``FAILSAFE_MODES``: RTL,
  SMART_RTL, AUTO_RTL, LAND, QRTL, QLAND, PRECLAND) counts only if ``modes`` names it;
- ``after_s`` of vehicle time have passed since it left.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum

from gcs_alliance.fleet.lifecycle import (
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
    Reading,
    leave_reason,
)
from gcs_alliance.mission.model import FAILSAFE_MODES, Reclaim

MAV_STATE_ACTIVE = 4


class Verdict(StrEnum):
    TAKE = "take"  # command it back into the mission's mode now
    WAIT = "wait"  # not now; ask again at the next tick
    NEVER = "never"  # not for this leave


@dataclass(frozen=True)
class Decision:
    verdict: Verdict
    reason: str


def _ended(r: Reading) -> str | None:
    """Why ``r`` ends the vehicle's flight, so no reclaim (disarmed, landed, landing), or None:
    the life cycle's own rule (:func:`leave_reason`) with the mode and a failsafe set aside."""
    return leave_reason(replace(r, guided=True, system_status=MAV_STATE_ACTIVE))


def _in_failsafe(r: Reading) -> bool:
    return r.system_status in (MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY)


def decide(cfg: Reclaim, left: Reading, now: Reading, out_for_s: float, taken: int) -> Decision:
    """The verdict on a vehicle that left with reading ``left``, reads ``now`` now, has been out
    for ``out_for_s`` seconds of vehicle time and was taken back ``taken`` times already."""
    why = _ended(left)
    if why is not None:
        return Decision(Verdict.NEVER, f"it left {why}")
    if _in_failsafe(left):
        return Decision(Verdict.NEVER, f"it left in an autopilot failsafe ({left.mode})")
    if taken >= cfg.max_times:
        return Decision(
            Verdict.NEVER, f"taken back {taken} time(s) already (reclaim.max_times {cfg.max_times})"
        )
    why = _ended(now)
    if why is not None:
        return Decision(Verdict.NEVER, f"it is {why} now")
    if _in_failsafe(now):
        return Decision(Verdict.WAIT, f"its autopilot is in a failsafe ({now.mode})")
    if now.guided:
        return Decision(Verdict.WAIT, f"it is in {now.mode} already")
    if now.mode not in cfg.modes:
        kind = "a failsafe mode" if now.mode in FAILSAFE_MODES else "a mode"
        return Decision(
            Verdict.WAIT,
            f"it is in {now.mode}, {kind} reclaim.modes does not name ({', '.join(cfg.modes)})",
        )
    if out_for_s < cfg.after_s - 1e-9:  # tick times are sums of periods: 8.2 - 3.2 < 5
        return Decision(Verdict.WAIT, f"out for {out_for_s:.1f} s of {cfg.after_s:g} s")
    return Decision(
        Verdict.TAKE,
        f"from {now.mode} after {out_for_s:.1f} s out ({taken + 1} of {cfg.max_times})",
    )

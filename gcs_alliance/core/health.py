"""A vehicle's link health as an explicit state machine (CONTRIBUTING.md rule 4), decided from
timestamps.

States: ``OK`` (heartbeat and position telemetry recent), ``STALE`` (heartbeat recent, but no
position telemetry for ``stale_after_s``), ``LOST`` (no heartbeat for ``lost_after_s``).
The state is a *query* on the receive times the fleet keeps (:func:`classify`), never a flag
that someone must remember to clear; :class:`HealthTracker` only remembers the last answer per
vehicle to report transitions (events such as "vehicle lost" and "vehicle regained").

Transitions (any state can reach any other; the event names the edge)::

    OK    -> STALE  "telemetry stale"      STALE -> OK     "telemetry resumed"
    OK    -> LOST   "lost"                 STALE -> LOST   "lost"
    LOST  -> OK     "regained"             LOST  -> STALE  "regained (telemetry stale)"

Defaults follow docs/mavlink.md "Link health": MAVProxy's 5 s for a lost link, 3 s for telemetry.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt


class LinkHealth(StrEnum):
    OK = "ok"
    STALE = "stale"
    LOST = "lost"


@dataclass(frozen=True)
class HealthPolicy:
    """Seconds of receive time (monotonic) without telemetry / heartbeat."""

    stale_after_s: float = 3.0
    lost_after_s: float = 5.0

    def __post_init__(self) -> None:
        if self.stale_after_s <= 0 or self.lost_after_s <= 0:
            raise ValueError("stale_after_s and lost_after_s must be > 0")


def health_masks(
    now: float,
    last_heartbeat: npt.NDArray[np.float64],
    last_telemetry: npt.NDArray[np.float64],
    policy: HealthPolicy,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """The rule, for many vehicles at once: ``(alive, fresh)`` at ``now`` from the receive
    times of each vehicle's last heartbeat and last position telemetry (NaN = never received).
    ``alive``: not LOST (a heartbeat within ``lost_after_s``); ``fresh``: OK (alive, and
    position telemetry within ``stale_after_s``)."""
    with np.errstate(invalid="ignore"):  # NaN (never received) compares False
        alive = (now - last_heartbeat) <= policy.lost_after_s
        fresh = alive & ((now - last_telemetry) <= policy.stale_after_s)
    return alive, fresh


def classify(
    now: float,
    last_heartbeat: float | None,
    last_telemetry: float | None,
    policy: HealthPolicy,
) -> LinkHealth:
    """The health of one vehicle by :func:`health_masks` (``None`` = never received)."""
    nan = float("nan")
    alive, fresh = health_masks(
        now,
        np.array([nan if last_heartbeat is None else last_heartbeat]),
        np.array([nan if last_telemetry is None else last_telemetry]),
        policy,
    )
    if not alive[0]:
        return LinkHealth.LOST
    return LinkHealth.OK if fresh[0] else LinkHealth.STALE


TRANSITIONS: dict[tuple[LinkHealth, LinkHealth], str] = {
    (LinkHealth.OK, LinkHealth.STALE): "telemetry stale",
    (LinkHealth.STALE, LinkHealth.OK): "telemetry resumed",
    (LinkHealth.OK, LinkHealth.LOST): "lost",
    (LinkHealth.STALE, LinkHealth.LOST): "lost",
    (LinkHealth.LOST, LinkHealth.OK): "regained",
    (LinkHealth.LOST, LinkHealth.STALE): "regained (telemetry stale)",
}


@dataclass(frozen=True)
class HealthChange:
    """A vehicle's health went from ``before`` to ``after`` (``event`` names the edge)."""

    key: Hashable
    before: LinkHealth
    after: LinkHealth
    event: str


@dataclass
class HealthTracker:
    """Remembers the last health reported per key and reports the edges taken."""

    _last: dict[Hashable, LinkHealth] = field(default_factory=dict)

    def update(self, key: Hashable, health: LinkHealth) -> HealthChange | None:
        """Record ``health`` for ``key``; the change if it differs from the last one.

        A key seen for the first time starts from ``LOST`` (not yet heard); its first state
        other than LOST is reported as "discovered" (or "discovered (telemetry stale)").
        """
        first = key not in self._last
        before = self._last.get(key, LinkHealth.LOST)
        self._last[key] = health
        if before is health:
            return None
        event = TRANSITIONS[(before, health)]
        if first:
            event = "discovered" if health is LinkHealth.OK else "discovered (telemetry stale)"
        return HealthChange(key, before, health, event)

    def last(self, key: Hashable) -> LinkHealth | None:
        return self._last.get(key)

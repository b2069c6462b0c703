"""``run`` takes back a vehicle that someone else switched out of the mission's mode, when the
mission file's ``reclaim`` section says so (issue 11, item 1; docs/ground-station.md "Taking a
vehicle back"). Off without that section: a pilot's or another station's take-over stands.

At each tick :meth:`Reclaimer.tick` asks the pure rule (``fleet/reclaim.py``) about every
vehicle whose life is ``left``; on ``take`` it commands the vehicle back into the mission's mode
(ArduPilot GUIDED; PX4 HOLD, which the life cycle counts as ours until the loop asks for
OFFBOARD, as at the start). The life cycle then sees it guided and armed (``left -> back``),
prepares it again and the loop re-admits it by the core's rule, as for a vehicle the operator
put back. Events: ``reclaim_started`` (the command), ``reclaim_failed`` (refused or not
shown), ``reclaim_refused`` (never, for this leave), ``reclaim_waiting`` (once per reason, once
``after_s`` has passed, while a condition holds it back). A vehicle the operator released (the
map's or the API's release, hold, land or RTL of one vehicle) is never taken back.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gcs_alliance.core.phases import Event
from gcs_alliance.errors import GcsAllianceError
from gcs_alliance.fleet.lifecycle import Life
from gcs_alliance.fleet.reclaim import Verdict, decide
from gcs_alliance.mission.model import FAILSAFE_MODES, Reclaim
from gcs_alliance.orchestrator.lifecycle import Lives, Spawn


def describe_reclaim(cfg: Reclaim | None) -> str:
    """One line for the operator: what ``run`` does with a vehicle someone else takes."""
    if cfg is None:
        return "a vehicle switched out of the mission's mode by someone else stays theirs"
    allowed = [m for m in cfg.modes if m in FAILSAFE_MODES]
    note = f" (failsafe modes allowed: {', '.join(allowed)})" if allowed else ""
    return (
        f"reclaim: a vehicle switched to {', '.join(cfg.modes)}{note} by someone else is taken "
        f"back after {cfg.after_s:g} s of vehicle time, at most {cfg.max_times} time(s) each"
    )


class Reclaimer:
    """The mission's ``reclaim`` over the loop's :class:`Lives`."""

    def __init__(
        self,
        lives: Lives,
        cfg: Reclaim,
        log: Callable[[Event], None],
        spawn: Spawn,
        released: np.ndarray | None = None,
    ) -> None:
        self.lives, self.cfg = lives, cfg
        #: (n,) bool, the loop's own: rows the operator released (and perhaps sent to RTL or
        #: LAND from our own map or API) are theirs, never taken back
        self.released = np.zeros(len(lives.keys), dtype=bool) if released is None else released
        self._log, self._spawn = log, spawn
        #: per row: how many times it was commanded back
        self.taken = [0] * len(lives.keys)
        self._decided: dict[int, float] = {}  # row -> the leave (its time) decided for good
        self._said: set[tuple[int, float, str]] = set()  # (row, leave, reason) logged waiting
        self._busy: set[int] = set()

    def tick(self, t: float) -> None:
        """At mission time ``t``: decide on every vehicle that is out by leaving."""
        lives, now = self.lives, self.lives.net.now()
        for i, (t_left, left) in list(lives.left_at.items()):
            if lives.states[i] is not Life.LEFT or i in self._busy:
                continue
            if self._decided.get(i) == t_left:
                continue
            if self.released[i]:
                self._decided[i] = t_left
                self._event(t, "reclaim_refused", "not taken back: the operator released it", i)
                continue
            d = decide(self.cfg, left, lives.reading(i, now), t - t_left, self.taken[i])
            if d.verdict is Verdict.TAKE:
                self.taken[i] += 1
                self._decided[i] = t_left
                self._busy.add(i)
                self._event(t, "reclaim_started", f"taking it back {d.reason}", i)
                self._spawn(self._take(i))
            elif d.verdict is Verdict.NEVER:
                self._decided[i] = t_left
                self._event(t, "reclaim_refused", f"not taken back: {d.reason}", i)
            elif t - t_left >= self.cfg.after_s - 1e-9 and (i, t_left, d.reason) not in self._said:
                self._said.add((i, t_left, d.reason))
                self._event(t, "reclaim_waiting", f"not taken back yet: {d.reason}", i)

    def _event(self, t: float, kind: str, what: str, i: int) -> None:
        lives = self.lives  # the vehicle by its id in the mission (orchestrator/lifecycle.py)
        self._log(
            Event(
                t,
                kind,
                f"vehicle {lives.labels[i]}: {what}",
                {"sysid": lives.ids[i], "reason": what, "times": self.taken[i]},
            )
        )

    async def _take(self, i: int) -> None:
        lives = self.lives
        key = lives.keys[i]
        px4 = lives.px4[i]
        mode = "HOLD" if px4 else "GUIDED"
        if px4:  # HOLD is ours until the loop asks for OFFBOARD (orchestrator/lifecycle.py)
            lives.awaiting_offboard.add(i)
        try:
            await lives.net.commands.set_mode(key, mode)
        except (GcsAllianceError, TimeoutError) as exc:
            if px4:
                lives.awaiting_offboard.discard(i)
            self._event(lives.fleet_t, "reclaim_failed", f"{mode} not reached: {exc}", i)
        finally:
            self._busy.discard(i)

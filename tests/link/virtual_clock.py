"""A clock that moves only when the test says so, for the command retry cycle's waits.

``clock.timeout`` is a drop-in for :func:`asyncio.timeout` (a
:data:`~gcs_alliance.link.commands.Timer`) whose deadlines are on this clock: pass it as
``Network(command_timer=clock.timeout)``. The test then steps time: ``await clock.waiting(d)``
returns once something waits ``d`` s from now (the cycle reached that wait), and
``clock.advance(dt)`` moves the clock, expiring at the loop's next iteration every wait whose
deadline it passed. Nothing depends on how fast the machine is.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass

_EPS = 1e-9


@dataclass(eq=False)
class _Wait:
    deadline: float
    timeout: asyncio.Timeout


class VirtualClock:
    def __init__(self) -> None:
        self.now = 0.0
        self._waits: list[_Wait] = []
        self._changed = asyncio.Event()

    def __call__(self) -> float:
        return self.now

    @contextlib.asynccontextmanager
    async def timeout(self, delay: float) -> AsyncIterator[None]:
        async with asyncio.timeout(None) as cm:
            wait = _Wait(self.now + delay, cm)
            self._waits.append(wait)
            self._changed.set()
            try:
                yield
            finally:
                if wait in self._waits:
                    self._waits.remove(wait)

    def advance(self, dt: float) -> None:
        self.now += dt
        loop_now = asyncio.get_running_loop().time()
        for wait in [w for w in self._waits if w.deadline <= self.now + _EPS]:
            self._waits.remove(wait)
            wait.timeout.reschedule(loop_now)  # expires at the loop's next iteration

    async def waiting(self, delay: float, *, within_s: float = 5.0) -> None:
        """Return once something waits on this clock until ``delay`` s from now;
        TimeoutError if nothing did within ``within_s`` real seconds."""
        async with asyncio.timeout(within_s):
            while not any(abs(w.deadline - self.now - delay) < _EPS for w in self._waits):
                self._changed.clear()
                await self._changed.wait()

"""What the page receives: one JSON frame of the fleet at the UI's own rate, shared by every
client (coalesced: a client that is slow gets the latest frame, never a queue), computed in
its own task, off the control loop's tick path, and only while a client is connected."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from typing import Any

#: Frames per second sent to the page (docs/ui.md; docs/benchmarks.md for N = 250 and 1000).
UI_RATE_HZ = 5.0


class Publisher:
    """``run()`` renders ``view()`` to JSON every ``1 / rate_hz`` s while clients listen;
    clients wait for a frame newer than the one they have (:meth:`next_frame`)."""

    def __init__(self, view: Callable[[], dict[str, Any]], rate_hz: float = UI_RATE_HZ) -> None:
        self.view = view
        self.period = 1.0 / rate_hz
        self.frame = "{}"
        self.version = 0
        self.clients = 0
        self.frames = 0
        self.closed = False
        self._new = asyncio.Event()
        self._listening = asyncio.Event()

    async def run(self) -> None:
        while not self.closed:
            if self.clients == 0:
                self._listening.clear()
                await self._listening.wait()
                continue
            self.publish()
            await asyncio.sleep(self.period)

    def publish(self) -> None:
        self.frame = json.dumps(self.view(), separators=(",", ":"))
        self.version += 1
        self.frames += 1
        new, self._new = self._new, asyncio.Event()
        new.set()

    def close(self) -> None:
        self.closed = True
        self._listening.set()
        self._new.set()

    def connect(self) -> None:
        """A client: its first frame is rendered now (the last may be old)."""
        self.clients += 1
        if self.clients == 1:
            self.publish()
        self._listening.set()

    def disconnect(self) -> None:
        self.clients -= 1

    async def next_frame(self, version: int) -> tuple[int, str] | None:
        """The newest frame once it is newer than ``version``; None once closed."""
        while self.version <= version and not self.closed:
            await self._new.wait()
        return None if self.closed else (self.version, self.frame)

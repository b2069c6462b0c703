"""What the page receives: one JSON frame of the fleet at the UI's own rate, shared by every
client (coalesced: a client that is slow gets the latest frame, never a queue), computed in
its own task, off the control loop's tick path, and only while a client is connected.

A frame of 1000 vehicles is ~100 kB of JSON, a few ms of encoding (docs/benchmarks.md, "The
map's frame"): the publisher encodes it in slices of at most :data:`SLICE_S`, giving the event
loop its turn in between, so the telemetry and the setpoints never wait for a whole frame."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from typing import Any

#: Frames per second sent to the page (docs/ui.md; docs/benchmarks.md for N = 250 and 1000).
UI_RATE_HZ = 5.0
#: The longest the publisher's encoding holds the event loop at one go (s, wall; one value,
#: a vehicle column of 1000 floats for instance, is never cut, and takes ~0.3 ms).
SLICE_S = 0.002
_SEPARATORS = (",", ":")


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
            before = self.version
            frame = await dumps_sliced(self.view())
            if self.version == before:  # else a client's first frame, newer, came meanwhile
                self._publish(frame)
            await asyncio.sleep(self.period)

    def publish(self) -> None:
        """A frame now, encoded at one go (a client's first; ``/api/state``)."""
        self._publish(json.dumps(self.view(), separators=_SEPARATORS))

    def _publish(self, frame: str) -> None:
        self.frame = frame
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


async def dumps_sliced(obj: dict[str, Any], slice_s: float = SLICE_S) -> str:
    """``json.dumps(obj, separators=(",", ":"))``, the same text, encoded one value at a time
    (a nested dict's one of its values at a time), with the event loop's turn whenever a slice
    has taken ``slice_s``."""
    parts: list[str] = []
    started = time.perf_counter()

    async def encode(d: dict[str, Any]) -> None:
        nonlocal started
        parts.append("{")
        for i, (key, value) in enumerate(d.items()):
            parts.append(("," if i else "") + json.dumps(key) + ":")
            if isinstance(value, dict):
                await encode(value)
            else:
                parts.append(json.dumps(value, separators=_SEPARATORS))
            if time.perf_counter() - started >= slice_s:
                await asyncio.sleep(0)
                started = time.perf_counter()
        parts.append("}")

    await encode(obj)
    return "".join(parts)

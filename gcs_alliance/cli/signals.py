"""SIGTERM stops a flight as Ctrl-C does (issue 11; docs/ground-station.md "Ctrl-C").

A supervisor stops a process with SIGTERM (systemd, ``docker stop``, ``kill`` with no signal
named, a CI runner's timeout), and Python's default for it is to die on the spot: no brake, no
summary.json, vehicles left on their last setpoint until their own guided timeout. While a
command that flies runs its event loop, :func:`stop_on_sigterm` turns SIGTERM into what
``asyncio.run`` makes of Ctrl-C: the main task is cancelled, so the flight's own clean-up
runs (every vehicle put in the safe hold, the record closed with its reason), then
:class:`~gcs_alliance.errors.Terminated` is raised for ``cli/main.py`` to exit 143.

The task is cancelled with the message :data:`~gcs_alliance.errors.TERMINATED`, which the
flight reads to record "terminated" rather than "interrupted". A second SIGTERM while that
clean-up runs is ignored: the safe hold is bounded (10 s) and is the one thing to finish; a
supervisor that cannot wait sends SIGKILL.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import Awaitable
from typing import TypeVar

from gcs_alliance.errors import TERMINATED, Terminated

T = TypeVar("T")


async def stop_on_sigterm(work: Awaitable[T]) -> T:
    """Await ``work`` in the current task; a SIGTERM meanwhile cancels that task (message
    :data:`TERMINATED`) and, once ``work`` has unwound, raises :class:`Terminated`. Where the
    loop cannot take signals (not the main thread, not Unix), ``work`` is awaited as is."""
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    assert task is not None
    got: list[int] = []

    def on_sigterm() -> None:
        got.append(signal.SIGTERM)
        if len(got) == 1:
            task.cancel(TERMINATED)

    try:
        loop.add_signal_handler(signal.SIGTERM, on_sigterm)
    except (NotImplementedError, RuntimeError, ValueError):
        return await work
    try:
        return await work
    except asyncio.CancelledError:
        if got:
            raise Terminated(TERMINATED) from None
        raise
    finally:
        with contextlib.suppress(Exception):
            loop.remove_signal_handler(signal.SIGTERM)

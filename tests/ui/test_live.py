"""The map's frames (gcs_alliance/ui/live.py): encoded in slices, the event loop gets its turn
between them, and the text is exactly what one ``json.dumps`` would give the page."""

from __future__ import annotations

import asyncio
import json
import math
from typing import Any

import numpy as np

from gcs_alliance.ui.live import Publisher, dumps_sliced

SEPARATORS = (",", ":")


def frame(n: int = 300) -> dict[str, Any]:
    rng = np.random.default_rng(3)
    north = np.round(rng.normal(0.0, 500.0, n), 1).tolist()
    return {
        "running": True,
        "time_s": 12.34,
        "phase": "cruise",
        "objectives": [{"name": "A é", "position_m": [1.0, 2.5], "status": None}],
        "vehicles": {
            "sysid": list(range(1, n + 1)),
            "north": north,
            "alt": [None, *north[1:]],
            "leader": [i % 7 == 0 for i in range(n)],
            "mode": ["GUIDED"] * (n - 1) + ["MODE(99)"],
            "battery_v": [12.6] * n,
            "nested": {"deeper": [math.inf, -0.0, 1e-9]},
        },
        "empty": {},
    }


async def _turns_while(coro: Any) -> tuple[Any, int]:
    """Run ``coro`` beside a task that counts the event loop's turns it gets."""
    turns = 0
    done = False

    async def count() -> None:
        nonlocal turns
        while not done:
            turns += 1
            await asyncio.sleep(0)

    counter = asyncio.create_task(count())
    await asyncio.sleep(0)  # the counter's first turn
    turns = 0
    try:
        async with asyncio.timeout(30):  # in this task: no turn is given by starting one
            out = await coro
    finally:
        done = True
        await asyncio.wait_for(counter, timeout=30)
    return out, turns


async def test_the_sliced_text_is_json_dumps_text() -> None:
    f = frame()
    for slice_s in (0.0, 1e-4, 10.0):
        assert await dumps_sliced(f, slice_s) == json.dumps(f, separators=SEPARATORS)
    assert await dumps_sliced({}) == "{}"


async def test_the_loop_gets_its_turn_between_slices() -> None:
    f = frame()
    leaves = 3 + 1 + 7 + 1 + 1  # top-level values, vehicles' columns, nested, empty dicts' ends
    text, turns = await _turns_while(dumps_sliced(f, slice_s=0.0))
    assert json.loads(text) == json.loads(json.dumps(f))
    assert turns >= leaves - 2  # a turn after (nearly) every value
    _, turns = await _turns_while(dumps_sliced(f, slice_s=60.0))
    assert turns == 0  # within the budget: one go


async def test_the_publisher_serves_what_the_view_returns() -> None:
    views = iter(range(1000))

    def view() -> dict[str, Any]:
        return {"n": next(views), "vehicles": {"north": [1.5, None]}}

    pub = Publisher(view, rate_hz=50.0)
    runner = asyncio.create_task(pub.run())
    try:
        pub.connect()  # the first frame at once, at one go
        assert pub.frame == '{"n":0,"vehicles":{"north":[1.5,null]}}'
        got = await asyncio.wait_for(pub.next_frame(pub.version), timeout=30)
        assert got is not None
        version, text = got
        assert version >= 2 and json.loads(text)["n"] >= 1
        assert text == json.dumps(json.loads(text), separators=SEPARATORS)
    finally:
        pub.close()
        await asyncio.wait_for(runner, timeout=30)

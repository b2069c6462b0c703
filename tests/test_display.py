"""Progress by mission phase, with or without a terminal (issue 12, item 6)."""

from __future__ import annotations

import asyncio
import io
import itertools

import pytest
from rich.console import Console

from gcs_alliance.cli import display as display_module
from gcs_alliance.cli.display import STEPS, FlightDisplay, progress_of
from tests.e2e.conftest import paper


def test_progress_is_by_phase_not_by_max_time() -> None:
    assert progress_of("preflight", 0, 2) == 0
    assert progress_of("cruise", 0, 2) == 1
    assert 2 < progress_of("tasking", 1, 2) < 3
    assert progress_of("done", 2, 2) == len(STEPS) - 1


def _plain() -> tuple[FlightDisplay, io.StringIO]:
    out = io.StringIO()
    console = Console(file=out, force_terminal=False, width=200)
    return FlightDisplay("demo", paper(), console=console), out


def test_without_a_terminal_a_line_at_each_phase() -> None:
    d, out = _plain()
    assert d.plain
    from gcs_alliance.core.phases import Phase

    class Decision:
        def __init__(self, phase: Phase) -> None:
            self.phase, self.alliance_count, self.events = phase, 1, ()

    for t, p in ((0.0, Phase.CRUISE), (1.0, Phase.CRUISE), (2.0, Phase.TASKING)):
        d.on_tick(t, Decision(p))  # type: ignore[arg-type]
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert "phase 2/6 cruise" in lines[0] and "phase 3/6 tasking" in lines[1]
    assert "objectives done 0/2" in lines[1]


async def test_without_a_terminal_a_line_when_nothing_else_was_printed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(display_module, "PLAIN_EVERY_S", 1000.0)
    d, out = _plain()
    d._printed_at -= 2000.0  # nothing printed for longer than PLAIN_EVERY_S
    with pytest.raises(TimeoutError):
        async with asyncio.timeout(0.5):
            await d.run()  # prints once, then waits its next 1000 s
    assert out.getvalue().count("phase 1/6 preflight") == 1


async def test_without_a_terminal_a_line_every_period_and_never_more_often(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The timer goes on printing, one line per period of silence: counted in lines and in
    the display's own clock (a sleep never ends early, however busy the machine)."""
    monkeypatch.setattr(display_module, "PLAIN_EVERY_S", 0.2)
    d, out = _plain()
    stamps: list[float] = []
    plain = d._plain

    def stamped() -> None:
        plain()
        stamps.append(d._printed_at)

    monkeypatch.setattr(d, "_plain", stamped)
    task = asyncio.ensure_future(d.run())
    try:
        async with asyncio.timeout(60):
            while len(stamps) < 4:
                await asyncio.sleep(0.05)
            d.say("preflight: arming")  # a line of its own restarts the period
            said_at = d._printed_at
            n = len(stamps)
            while len(stamps) < n + 1:
                await asyncio.sleep(0.05)
    finally:
        task.cancel()
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert min(gaps[:3]) >= 0.2, gaps
    assert stamps[n] - said_at >= 0.2
    assert out.getvalue().count("phase 1/6 preflight") == len(stamps)


def test_a_thousand_life_events_at_one_instant_print_twenty_lines_and_a_summary() -> None:
    from gcs_alliance.core.phases import Event

    d, out = _plain()
    for s in range(1, 1001):
        d.on_event(Event(0.0, "life_in_formation", f"vehicle {s}: in_formation (flown)", {}))
    d.on_event(Event(0.0, "mission_started", "mission started: 1000 UAVs", {}))
    d.on_event(Event(12.5, "life_left", "vehicle 7: left (mode changed to RTL)", {}))
    lines = out.getvalue().splitlines()
    assert sum("in_formation (flown)" in x for x in lines) == display_module.LIFE_LINES == 20
    assert sum("more vehicles: in_formation" in x for x in lines) == 1
    assert "mission started" in lines[-2] and "vehicle 7: left" in lines[-1]

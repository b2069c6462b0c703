"""Live progress of a flight: events as they happen, and the mission's progress by phase
(preflight, cruise, tasking, regroup, final, done; objectives served), not by ``max_time_s``.

On a terminal a progress bar; without one (a log file, CI) a plain line at each change of
phase and at least every :data:`PLAIN_EVERY_S` of wall time, whatever the flight is doing
(:meth:`FlightDisplay.run`, a task beside the flight)."""

from __future__ import annotations

import asyncio
import time
from types import TracebackType

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from gcs_alliance.core.phases import Decision, Event
from gcs_alliance.mission.model import Mission

#: Without a terminal: a progress line at least this often (wall seconds).
PLAIN_EVERY_S = 10.0
#: The phases in the order a mission goes through them; progress is the index of the current.
STEPS = ("preflight", "cruise", "tasking", "regroup", "final", "done")


def progress_of(phase: str, objectives_done: int, objectives: int) -> float:
    """The mission's progress in [0, len(STEPS) - 1]: the phase's index, and within tasking
    the fraction of objectives whose alliance has left for the regroup point."""
    if phase == "failed":
        return 0.0
    k = STEPS.index(phase) if phase in STEPS else 0
    if phase == "tasking" and objectives:
        return k + min(objectives_done / objectives, 1.0) * 0.99
    return float(k)


#: Life-cycle events of one kind at one instant shown one line each, up to this many.
LIFE_LINES = 20


class FlightDisplay:
    """``say``, ``on_event`` and ``on_tick`` callbacks for :func:`fly_mission`."""

    def __init__(
        self,
        title: str,
        mission: Mission | float,
        quiet: bool = False,
        console: Console | None = None,
    ) -> None:
        self.console = console or Console(stderr=True, quiet=quiet)
        self.quiet = quiet
        self.title = title
        self.objectives = len(mission.objectives) if isinstance(mission, Mission) else 0
        self.done_objectives = 0
        self.plain = not self.console.is_terminal
        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[phase]}  t={task.fields[t]:7.1f} s  {task.fields[count]}"),
            TimeElapsedColumn(),
            console=self.console,
            disable=quiet or self.plain,
            transient=True,
        )
        self.task = self.progress.add_task(
            title, total=len(STEPS) - 1, phase="preflight", t=0.0, count=""
        )
        self.phase = "preflight"
        self.t = 0.0
        self.count = 0
        self._last = -1.0
        self._clock = time.monotonic
        self._printed_at = self._clock()
        self._life_lines: dict[tuple[str, float], int] = {}  # (kind, time) -> lines so far

    def __enter__(self) -> FlightDisplay:
        self.progress.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.progress.stop()

    def say(self, text: str) -> None:
        # soft_wrap: a line is never cut at the console's width (a command must stay copyable)
        self.progress.console.print(f"[cyan]gcs[/cyan] {text}", soft_wrap=True)
        self._printed_at = self._clock()

    def on_event(self, e: Event) -> None:
        if e.kind == "task_done":
            self.done_objectives += 1
        if e.kind.startswith("life_"):  # a big fleet: one line per vehicle per edge is noise
            key = (e.kind, round(e.time, 1))
            shown = self._life_lines[key] = self._life_lines.get(key, 0) + 1
            if len(self._life_lines) > 64:
                self._life_lines = {key: shown}
            if shown > LIFE_LINES:
                if shown == LIFE_LINES + 1:
                    self.progress.console.print(
                        f"[dim]{e.time:8.1f} s[/dim] more vehicles: {e.kind[5:]} "
                        "(not shown; events.jsonl in the run directory has every one)",
                        soft_wrap=True,
                    )
                return
        self.progress.console.print(f"[dim]{e.time:8.1f} s[/dim] {e.message}", soft_wrap=True)

    def line(self) -> str:
        """The plain progress line."""
        step = STEPS.index(self.phase) + 1 if self.phase in STEPS else 0
        return (
            f"{self.title}: phase {step}/{len(STEPS)} {self.phase}, t = {self.t:.1f} s, "
            f"{self.count} alliance(s), objectives done {self.done_objectives}/{self.objectives}"
        )

    def _plain(self) -> None:
        if self.plain and not self.quiet:
            self.console.print(self.line(), highlight=False, soft_wrap=True)
            self._printed_at = self._clock()

    def on_tick(self, t: float, decision: Decision) -> None:
        phase = decision.phase.value
        changed = phase != self.phase
        self.t, self.count = t, decision.alliance_count
        self.phase = phase
        if changed:
            self._plain()
        if t - self._last >= 1.0 or decision.events or changed:
            self._last = t
            self.progress.update(
                self.task,
                completed=progress_of(phase, self.done_objectives, self.objectives),
                phase=phase,
                t=t,
                count=f"{decision.alliance_count} alliance(s)",
            )

    async def run(self) -> None:
        """Without a terminal: a line whenever :data:`PLAIN_EVERY_S` passed without one."""
        if not self.plain or self.quiet:
            return
        while True:
            wait = self._printed_at + PLAIN_EVERY_S - self._clock()
            if wait <= 0:
                self._plain()
                continue
            await asyncio.sleep(wait)

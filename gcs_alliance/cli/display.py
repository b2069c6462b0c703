"""Live progress of a flight on the terminal: events as they happen, a bar of mission time."""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from gcs_alliance.core.phases import Decision, Event


class FlightDisplay:
    """``say``, ``on_event`` and ``on_tick`` callbacks for :func:`fly_mission`."""

    def __init__(self, title: str, max_time_s: float, quiet: bool = False) -> None:
        self.console = Console(stderr=True, quiet=quiet)
        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("t={task.completed:7.1f} s  {task.fields[phase]}  {task.fields[count]}"),
            TimeElapsedColumn(),
            console=self.console,
            disable=quiet,
            transient=True,
        )
        self.task = self.progress.add_task(title, total=max_time_s, phase="preflight", count="")
        self._last = -1.0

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
        self.progress.console.print(f"[cyan]gcs[/cyan] {text}")

    def on_event(self, e: Event) -> None:
        self.progress.console.print(f"[dim]{e.time:8.1f} s[/dim] {e.message}")

    def on_tick(self, t: float, decision: Decision) -> None:
        if t - self._last >= 1.0 or decision.events:
            self._last = t
            self.progress.update(
                self.task,
                completed=t,
                phase=decision.phase.value,
                count=f"{decision.alliance_count} alliance(s)",
            )

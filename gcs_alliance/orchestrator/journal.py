"""What the control loop records and reports: each tick's events and step (with its metrics) in
the run record (``record/run.py``), the loop's statistics, and the same to the display's
callbacks; an event from outside the phase machine (an operator's command, a vehicle's life)
the same way. Split out of ``control_loop.py``."""

from __future__ import annotations

import time

import numpy as np

from gcs_alliance.core.control import ControlGains
from gcs_alliance.core.phases import Event, FleetSnapshot
from gcs_alliance.core.tick import Tick, tick_metrics
from gcs_alliance.orchestrator.options import FlightStats, OnEvent, OnTick
from gcs_alliance.record.run import RunWriter


class Journal:
    """The loop's run record, statistics and display callbacks (each may be None)."""

    def __init__(
        self,
        writer: RunWriter,
        stats: FlightStats,
        gains: ControlGains,
        on_event: OnEvent | None,
        on_tick: OnTick | None,
    ) -> None:
        self.writer, self.stats, self.gains = writer, stats, gains
        self.on_event, self.on_tick = on_event, on_tick

    def event(self, event: Event) -> None:
        """An event from outside the phase machine in the run record and the display."""
        self.writer.write_events([event])
        if self.on_event is not None:
            self.on_event(event)

    def rebooted(self, t: float, sysid: int, reboots: int, label: str | None = None) -> None:
        """A vehicle's clock restarted and its mission clock was re-based (``clocks.py``);
        ``sysid`` its id in the mission, ``label`` its name for people (default: the id)."""
        self.event(
            Event(
                t,
                "vehicle_clock_rebased",
                f"vehicle {label or sysid}: clock restarted (reboot); mission clock re-based",
                {"sysid": sysid, "reboots": reboots},
            )
        )

    def tick(
        self, t: float, tick: Tick, snap: FleetSnapshot, down: np.ndarray, started: float
    ) -> None:
        """The tick at mission time ``t`` on ``snap`` (``down``: (n,) m, each vehicle's, NED)
        recorded and reported; ``started``: ``perf_counter`` at its snapshot (the tick's
        compute time is from there to the recorded row)."""
        metrics = tick_metrics(snap, tick.decision, self.gains, tick.pairs)
        self.writer.write_events(tick.events)
        self.writer.write_step(snap, tick.decision, metrics, altitude_m=-down)
        self.stats.ticks += 1
        self.stats.mission_time_s = t
        self.stats.tick_compute_s.append(time.perf_counter() - started)
        if self.on_event is not None:
            for e in tick.events:
                self.on_event(e)
        if self.on_tick is not None:
            self.on_tick(t, tick.decision)

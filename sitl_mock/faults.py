"""Injected faults, per vehicle: link loss, latency, jitter, duplication, link down/up, death,
battery drain and mission-protocol faults (issue 3 item 5, issue 5).

Times are simulation seconds (the sim clock), probabilities per frame and per direction. A
frame's delay is ``latency_s + U(0, jitter_s)`` of sim time, kept on the sim clock: the swarm
sends (or hands to the vehicle) a delayed frame at the end of the first step at or after it is
due, so a loop that runs late stretches no latency. :func:`plan_delivery` decides a frame's
fate and is pure given its RNG.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, fields, replace
from typing import Any

from gcs_alliance.errors import UsageError
from sitl_mock.missions import MissionFault, MissionFaultKind


@dataclass(frozen=True)
class FaultConfig:
    """The faults of one vehicle. Defaults are a perfect link and a healthy vehicle."""

    loss: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    link_down_at: float | None = None
    link_up_at: float | None = None
    die_at: float | None = None
    battery_drain_per_s: float = 0.0  # extra fraction of a full battery per sim second
    mission_fault: MissionFault | None = None

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise UsageError(f"{name} must be a probability in [0, 1], got {v}")
        for name in ("latency_s", "jitter_s", "battery_drain_per_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise UsageError(f"{name} must be >= 0, got {v}")

    @property
    def perfect_link(self) -> bool:
        return (
            self.loss == 0.0
            and self.latency_s == 0.0
            and self.jitter_s == 0.0
            and self.duplicate == 0.0
            and self.link_down_at is None
            and self.die_at is None
        )

    def link_up(self, t: float) -> bool:
        """Is the link up at sim time ``t``? Down from link_down_at until link_up_at (if any)."""
        if self.link_down_at is None or t < self.link_down_at:
            return True
        return self.link_up_at is not None and t >= self.link_up_at

    def dead(self, t: float) -> bool:
        return self.die_at is not None and t >= self.die_at


_FIELDS = {f.name for f in fields(FaultConfig)}


def updated(cfg: FaultConfig, changes: dict[str, Any]) -> FaultConfig:
    """``cfg`` with ``changes``; ``mission_fault`` may be a kind name, with ``mission_fault_seq``
    and ``mission_fault_count`` beside it. Unknown names are a :class:`UsageError`."""
    changes = dict(changes)
    seq = int(changes.pop("mission_fault_seq", 0))
    count = int(changes.pop("mission_fault_count", -1))
    unknown = set(changes) - _FIELDS
    if unknown:
        raise UsageError(
            f"unknown fault(s): {', '.join(sorted(unknown))}; known: {sorted(_FIELDS)}"
        )
    mf = changes.get("mission_fault")
    if isinstance(mf, str):
        try:
            changes["mission_fault"] = MissionFault(MissionFaultKind(mf), seq=seq, count=count)
        except ValueError:
            kinds = ", ".join(k.value for k in MissionFaultKind)
            raise UsageError(f"unknown mission fault {mf!r}; known: {kinds}") from None
    elif isinstance(mf, MissionFaultKind):
        changes["mission_fault"] = MissionFault(mf, seq=seq, count=count)
    return replace(cfg, **changes)


def plan_delivery(cfg: FaultConfig, rng: random.Random, sim_now: float) -> tuple[float, ...]:
    """Sim-time delays of each copy of one frame to deliver: () lost, (d,) once, (d1, d2) twice."""
    if not cfg.link_up(sim_now) or cfg.dead(sim_now):
        return ()
    if cfg.loss and rng.random() < cfg.loss:
        return ()
    copies = 2 if cfg.duplicate and rng.random() < cfg.duplicate else 1
    return tuple(cfg.latency_s + (rng.random() * cfg.jitter_s if cfg.jitter_s else 0.0)
                 for _ in range(copies))  # fmt: skip


def parse_fault_spec(spec: str) -> tuple[int | None, dict[str, Any]]:
    """CLI ``--fault [SYSID:]name=value[,name=value...]`` -> (sysid or None for all, changes)."""
    target: int | None = None
    body = spec
    head, sep, rest = spec.partition(":")
    if sep and head.strip().isdigit():
        target, body = int(head), rest
    changes: dict[str, Any] = {}
    for part in filter(None, (p.strip() for p in body.split(","))):
        name, eq, value = part.partition("=")
        if not eq:
            raise UsageError(f"fault {part!r} needs name=value")
        name = name.strip()
        if name == "mission_fault":
            changes[name] = value.strip()
        elif name in ("mission_fault_seq", "mission_fault_count"):
            changes[name] = int(value)
        else:
            try:
                changes[name] = float(value)
            except ValueError:
                raise UsageError(f"fault {name}: not a number: {value!r}") from None
    return target, changes

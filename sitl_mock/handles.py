"""What the swarm's API hands out: a snapshot of the truth and a handle on faults."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sitl_mock.faults import FaultConfig, updated

if TYPE_CHECKING:
    from sitl_mock.swarm import Swarm
    from sitl_mock.vehicle import Vehicle


@dataclass(frozen=True)
class TrueState:
    """A snapshot of the simulation's truth. Arrays are (N, 3) NED m / m/s, or (N,)."""

    sim_time: float
    keys: tuple[int, ...]
    sysids: tuple[int, ...]
    positions: np.ndarray
    velocities: np.ndarray
    yaw: np.ndarray
    armed: np.ndarray
    alive: np.ndarray
    airborne: np.ndarray
    battery: np.ndarray
    modes: tuple[str, ...]

    def index(self, key: int) -> int:
        return self.keys.index(key)


class FaultHandle:
    """Faults of one vehicle or of all (``Swarm.faults(key_or_None)``)."""

    def __init__(self, swarm: Swarm, vehicles: list[Vehicle]) -> None:
        self._swarm = swarm
        self._vehicles = vehicles

    def set(self, **changes: Any) -> None:
        """Change faults; names as :class:`~sitl_mock.faults.FaultConfig` fields, plus
        ``mission_fault`` (a kind name), ``mission_fault_seq`` and ``mission_fault_count``."""
        for v in self._vehicles:
            new = updated(v.faults, changes)
            if new.mission_fault != v.faults.mission_fault:
                v.mission.reset_faults()
            v.faults = new
            self._swarm._ctx.drain[v.index] = new.battery_drain_per_s

    def clear(self) -> None:
        for v in self._vehicles:
            v.faults = FaultConfig()
            v.mission.reset_faults()
            self._swarm._ctx.drain[v.index] = 0.0

    @property
    def config(self) -> FaultConfig:
        return self._vehicles[0].faults

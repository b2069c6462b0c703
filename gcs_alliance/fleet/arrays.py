"""The fleet as the core wants it (:class:`FleetArrays`, what :meth:`Fleet.snapshot` returns)
and a vehicle's identity (:class:`VehicleKey`); kept apart from ``fleet/state.py`` so that
module stays about the vehicles' state."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class VehicleKey(NamedTuple):
    """A vehicle's identity: the link it is on (its index in the network) and its sysid."""

    link: int
    sysid: int


@dataclass(frozen=True)
class FleetArrays:
    """The fleet as the core wants it, rows in the order of the keys asked for.

    Shapes (n = len(keys)): ``positions`` (n, 2) north, east m in the mission frame;
    ``velocities`` (n, 2) m/s; ``down`` (n,) m below the origin (NED), ``down_rate`` (n,) m/s;
    ``yaw`` (n,) rad (ATTITUDE); ``vehicle_time`` (n,) s since the vehicle's boot, of the
    position message; ``receive_time`` (n,) monotonic s of that message; ``fresh`` (n,) the
    health is OK (position recent, heartbeat recent); ``alive`` (n,) not LOST; ``armed`` (n,).
    Rows of vehicles unknown or without position are NaN with ``fresh``/``alive`` False.
    """

    keys: tuple[VehicleKey | None, ...]
    positions: FloatArray
    velocities: FloatArray
    down: FloatArray
    down_rate: FloatArray
    yaw: FloatArray
    vehicle_time: FloatArray
    receive_time: FloatArray
    fresh: BoolArray
    alive: BoolArray
    armed: BoolArray

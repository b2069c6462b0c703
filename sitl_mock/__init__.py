"""sitl_mock: a MAVLink 2 point-mass swarm that MAVSDK, MAVProxy and pymavlink accept as real
vehicles (issue 3). See docs/sitl-mock.md.

The Python API: :class:`Swarm`, :class:`SwarmConfig`, :class:`VehicleInit`.
"""

from sitl_mock.config import SwarmConfig, VehicleInit
from sitl_mock.faults import FaultConfig
from sitl_mock.handles import FaultHandle, TrueState
from sitl_mock.missions import MissionFault, MissionFaultKind
from sitl_mock.swarm import Swarm

__all__ = [
    "FaultConfig",
    "FaultHandle",
    "MissionFault",
    "MissionFaultKind",
    "Swarm",
    "SwarmConfig",
    "TrueState",
    "VehicleInit",
]

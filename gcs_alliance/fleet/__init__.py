"""Fleet state: one Vehicle per (link, sysid), decoded on demand, and arrays for the core."""

from gcs_alliance.fleet.state import (
    Fleet,
    FleetArrays,
    FleetConfig,
    GeoOrigin,
    Vehicle,
    VehicleKey,
    VehicleRef,
)

__all__ = [
    "Fleet",
    "FleetArrays",
    "FleetConfig",
    "GeoOrigin",
    "Vehicle",
    "VehicleKey",
    "VehicleRef",
]

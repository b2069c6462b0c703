"""Fleet state: one Vehicle per (link, sysid), decoded on demand, and arrays for the core."""

# The link package first: fleet.state uses link.health and link.network uses fleet.state, so
# whichever of the two is imported first, the other must find its half already loaded.
import gcs_alliance.link  # noqa: F401, I001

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

"""The mock's geodesy is the core's flat-earth conversion (one conversion in the project)."""

from gcs_alliance.core.geodesy import EARTH_RADIUS_M, FlatEarth

__all__ = ["EARTH_RADIUS_M", "FlatEarth"]

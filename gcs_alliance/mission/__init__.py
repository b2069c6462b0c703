"""Mission files: the YAML format, its typed model and its validation."""

from gcs_alliance.mission.load import load_mission, parse_mission
from gcs_alliance.mission.model import Mission, Objective, Vehicle, VehicleKind

__all__ = ["Mission", "Objective", "Vehicle", "VehicleKind", "load_mission", "parse_mission"]

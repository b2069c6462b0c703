"""The ground station's orchestrator: preflight, the control loop in vehicle time over MAVLink,
recording, and the ``run`` and ``demo`` commands (issue 4)."""

from gcs_alliance.orchestrator.flight import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions, FlightResult

__all__ = ["FlightOptions", "FlightResult", "fly_mission"]

"""The ground station's orchestrator: preflight, the control loop in vehicle time over MAVLink,
recording, and the ``run`` and ``demo`` commands (issue 4)."""

from gcs_alliance.orchestrator.flight import FlightOptions, FlightResult, fly_mission

__all__ = ["FlightOptions", "FlightResult", "fly_mission"]

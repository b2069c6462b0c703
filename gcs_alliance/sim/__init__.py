"""The in-process simulation: the mission flown on the point-mass model, no MAVLink."""

from gcs_alliance.sim.engine import simulate

__all__ = ["simulate"]

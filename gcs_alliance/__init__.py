"""gcs-alliance: a ground station that flies the alliance formation algorithms of
Jiang, Bai and Wang, "Formation Control Algorithm of Multi-UAVs Based on Alliance"
(Drones 2022, 6, 431) over MAVLink."""

__version__ = "0.1.0"

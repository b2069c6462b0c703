"""The settings of a :class:`~gcs_alliance.link.network.Network`: one frozen
:class:`NetworkConfig` (identity, heartbeat, health thresholds, command retry policy,
telemetry rates, the fleet's mission frame, tlog, queue sizes); documented field by field in
``docs/link-layer.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from gcs_alliance.core.geodesy import EARTH_RADIUS_M, Geodesy
from gcs_alliance.core.health import HealthPolicy
from gcs_alliance.fleet.state import FleetConfig, GeoOrigin
from gcs_alliance.link.commands import RetryPolicy
from gcs_alliance.link.signing import SigningKey

DEFAULT_TELEMETRY_HZ: tuple[tuple[str, float], ...] = (
    ("LOCAL_POSITION_NED", 10.0),
    ("GLOBAL_POSITION_INT", 10.0),
    ("ATTITUDE", 10.0),
    ("SYS_STATUS", 1.0),
    ("BATTERY_STATUS", 1.0),
)


@dataclass(frozen=True)
class NetworkConfig:
    """Settings of a :class:`~gcs_alliance.link.network.Network` (seconds, hertz;
    docs/mavlink.md for the defaults).

    ``command_attempts`` counts transmissions (3 = MAVSDK's "0.5 s x 3"). ``telemetry_hz``
    is requested with SET_MESSAGE_INTERVAL from each vehicle when it is discovered (if
    ``request_telemetry``). ``origin``/``position_source`` set the mission frame of the fleet
    (see :mod:`gcs_alliance.fleet.state`). ``send_queue_size`` bounds each link's command queue.
    ``fast_parse`` enables the one-frame-datagram fast path of
    :class:`~gcs_alliance.link.codec.FrameParser`. ``signing_key``: MAVLink 2 signing on
    every link (docs/signing.md); None: off.
    """

    gcs_sysid: int = 255
    gcs_compid: int = 190
    heartbeat_hz: float = 1.0
    stale_after_s: float = 3.0
    lost_after_s: float = 5.0
    command_timeout_s: float = 0.5
    command_attempts: int = 3
    command_in_progress_timeout_s: float = 3.0
    mode_timeout_s: float = 3.0
    tlog_path: Path | None = None
    telemetry_hz: tuple[tuple[str, float], ...] = DEFAULT_TELEMETRY_HZ
    request_telemetry: bool = True
    origin: GeoOrigin | None = None
    position_source: Literal["local", "global"] | None = None
    geodesy: Geodesy = "wgs84"
    earth_radius_m: float = EARTH_RADIUS_M
    send_queue_size: int = 1024
    health_interval_s: float = 0.2
    fast_parse: bool = True
    signing_key: SigningKey | None = None

    def __post_init__(self) -> None:
        if not (1 <= self.gcs_sysid <= 255 and 0 <= self.gcs_compid <= 255):
            raise ValueError("gcs_sysid must be 1..255 and gcs_compid 0..255")
        if self.heartbeat_hz <= 0:
            raise ValueError("heartbeat_hz must be > 0")

    @property
    def retry(self) -> RetryPolicy:
        return RetryPolicy(
            self.command_timeout_s, self.command_attempts, self.command_in_progress_timeout_s
        )

    @property
    def fleet(self) -> FleetConfig:
        return FleetConfig(
            origin=self.origin,
            position_source=self.position_source,
            health=HealthPolicy(self.stale_after_s, self.lost_after_s),
            geodesy=self.geodesy,
            earth_radius_m=self.earth_radius_m,
        )


__all__ = ["DEFAULT_TELEMETRY_HZ", "NetworkConfig"]

"""The MAVLink link layer: URLs, our own asyncio transports, pymavlink codec, outgoing messages
as data, the :class:`Link` (a connection), the command retry cycle, link health, tlog, and the
:class:`Network` that ties them together, with its ``commands`` (:class:`VehicleCommands`) and
``setpoints`` (:class:`Setpoints`) (issue 4 item 1; API and module map in docs/link-layer.md)."""

from gcs_alliance.core.health import HealthChange, HealthPolicy, LinkHealth
from gcs_alliance.link.codec import LinkCounters, command_name, message_id, result_name
from gcs_alliance.link.commands import CommandPhase, RetryPolicy, Timer
from gcs_alliance.link.config import DEFAULT_TELEMETRY_HZ, NetworkConfig
from gcs_alliance.link.expectation import Expectation
from gcs_alliance.link.link import Link
from gcs_alliance.link.messages import OutMessage
from gcs_alliance.link.network import Network
from gcs_alliance.link.setpoints import Setpoints
from gcs_alliance.link.tlog import TlogWriter
from gcs_alliance.link.urls import LinkUrl, parse_url
from gcs_alliance.link.vehicle_commands import VehicleCommands

__all__ = [
    "DEFAULT_TELEMETRY_HZ",
    "CommandPhase",
    "Expectation",
    "HealthChange",
    "HealthPolicy",
    "Link",
    "LinkCounters",
    "LinkHealth",
    "LinkUrl",
    "Network",
    "NetworkConfig",
    "OutMessage",
    "RetryPolicy",
    "Setpoints",
    "Timer",
    "TlogWriter",
    "VehicleCommands",
    "command_name",
    "message_id",
    "parse_url",
    "result_name",
]

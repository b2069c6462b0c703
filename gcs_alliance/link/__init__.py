"""The MAVLink link layer: URLs, our own asyncio transports, pymavlink codec, outgoing messages
as data, the command retry cycle, link health, tlog, and the :class:`Network` that ties them
together (issue 4 item 1; API in docs/link-layer.md)."""

from gcs_alliance.link.codec import LinkCounters, command_name, message_id, result_name
from gcs_alliance.link.commands import CommandPhase, RetryPolicy
from gcs_alliance.link.health import HealthChange, HealthPolicy, LinkHealth
from gcs_alliance.link.link import Link
from gcs_alliance.link.messages import OutMessage
from gcs_alliance.link.network import DEFAULT_TELEMETRY_HZ, Expectation, Network, NetworkConfig
from gcs_alliance.link.tlog import TlogWriter
from gcs_alliance.link.urls import LinkUrl, parse_url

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
    "TlogWriter",
    "command_name",
    "message_id",
    "parse_url",
    "result_name",
]

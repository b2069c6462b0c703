"""The inbound dispatch table (CONTRIBUTING.md rule 10), over an in-memory transport."""

from __future__ import annotations

import asyncio
import logging
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link.urls import LinkUrl
from tests.link.memory import MemoryTransport, ScriptedVehicle


async def test_unknown_types_logged_once_gcs_heartbeats_ignored_components_separate(
    caplog: pytest.LogCaptureFixture,
) -> None:
    made: list[MemoryTransport] = []

    def factory(url: LinkUrl, sink: Any) -> MemoryTransport:
        made.append(MemoryTransport(url, sink))
        return made[-1]

    caplog.set_level(logging.INFO, logger="gcs_alliance.link.network")
    async with (
        asyncio.timeout(5),
        Network(NetworkConfig(request_telemetry=False), transport_factory=factory) as net,
    ):
        await net.add_link("udpout:127.0.0.1:9")
        veh = ScriptedVehicle(made[0], sysid=2)
        veh.heartbeat()
        raw = bytearray(veh.frame(mavlink.MAVLink_heartbeat_message(2, 3, 1, 0, 4, 3)))
        raw[7:10] = (60000).to_bytes(3, "little")
        for _ in range(3):
            made[0].inject(bytes(raw))
        # another GCS and a camera component of vehicle 2: no new vehicles
        gcs = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
        made[0].inject(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs))
        cam = mavlink.MAVLink(None, srcSystem=2, srcComponent=100)
        made[0].inject(mavlink.MAVLink_heartbeat_message(30, 8, 0, 0, 4, 3).pack(cam))
        made[0].inject(mavlink.MAVLink_attitude_message(0, 0, 0, 1.0, 0, 0, 0).pack(cam))
        c = net.links[0].counters
        # ids not in the dialect: one counter for all of them, no entry per id (bounded)
        assert c.rx_unknown == 3
        assert "UNKNOWN_60000" not in c.rx_by_type
        assert c.rx_frames == sum(c.rx_by_type.values()) + 3
        assert c.rx_unrouted == 1  # the other GCS
        assert len(net.fleet) == 1
        v = net.fleet.get(2)
        assert v.message("ATTITUDE") is None  # the camera's frames are not the autopilot's
        assert v.heartbeat.type == 2
    logged = [r for r in caplog.records if "not in the dialect" in r.getMessage()]
    assert len(logged) == 1


async def test_unencodable_messages_are_counted_and_the_link_lives() -> None:
    from gcs_alliance.link import messages as msgs

    made: list[MemoryTransport] = []

    def factory(url: LinkUrl, sink: Any) -> MemoryTransport:
        made.append(MemoryTransport(url, sink))
        return made[-1]

    cfg = NetworkConfig(request_telemetry=False)
    async with asyncio.timeout(5), Network(cfg, transport_factory=factory) as net:
        link = await net.add_link("udpout:127.0.0.1:9")
        sent = asyncio.Event()
        made[0].on_send = lambda m: sent.set() if m.get_type() == "COMMAND_LONG" else None
        await link.send(msgs.command_long(300, 400))  # sysid 300 does not fit a uint8
        await link.send(msgs.command_long(3, 400))  # the writer lives on and sends this one
        await sent.wait()
        assert link.counters.tx_errors == 1
        assert link.counters.tx_by_type["COMMAND_LONG"] == 1


async def test_a_listening_link_without_peers_sends_nothing() -> None:
    from gcs_alliance.link import messages as msgs

    async with asyncio.timeout(5), Network(NetworkConfig(request_telemetry=False)) as net:
        link = await net.add_link("udpin:127.0.0.1:0")
        assert link.write_now(msgs.heartbeat()) is False
        assert link.counters.tx_frames == 0 and link.counters.tx_errors == 0

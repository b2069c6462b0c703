"""The forward relay (``link/forward.py``) over loopback: frames both ways byte for byte,
routing by target_system, a listening forward answering only a station that sent a heartbeat,
and signing: signed frames relayed with their signatures, unsigned ones from the station
refused when a key is set."""

from __future__ import annotations

import asyncio
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link.forward import Forwarder
from gcs_alliance.link.signing import SigningKey, timestamp_at
from tests.link.fake_vehicle import FakeVehicle

pytestmark = [pytest.mark.network]

KEY = SigningKey(bytes(range(32)))
WAIT_S = 20.0  # every wait's bound (a loaded machine)


class Station(asyncio.DatagramProtocol):
    """The other ground station: one UDP socket that sends to the forward and keeps what the
    forward relays to it (raw datagrams)."""

    def __init__(self, sysid: int = 254, key: SigningKey | None = None) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
        if key is not None:
            self.mav.signing.secret_key = key.secret
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 9
            self.mav.signing.timestamp = timestamp_at(time.time())
        self.datagrams: list[bytes] = []
        self.got = asyncio.Event()
        self.transport: Any = None

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.datagrams.append(data)
        self.got.set()

    def send(self, msg: Any, to: tuple[str, int]) -> bytes:
        frame = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.transport.sendto(frame, to)
        return frame

    async def wait_for(self, frame: bytes) -> None:
        async with asyncio.timeout(WAIT_S):
            while frame not in self.datagrams:
                self.got.clear()
                await self.got.wait()


async def station(key: SigningKey | None = None) -> Station:
    loop = asyncio.get_running_loop()
    _, proto = await loop.create_datagram_endpoint(
        lambda: Station(key=key), local_addr=("127.0.0.1", 0)
    )
    return proto


def gcs_heartbeat() -> Any:
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0, 3)


def command(target: int) -> Any:
    return mavlink.MAVLink_command_long_message(
        target, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0
    )


async def received(fake: FakeVehicle, frame: bytes) -> None:
    async with asyncio.timeout(WAIT_S):
        while not any(bytes(m.get_msgbuf()) == frame for m in fake.received):
            fake.got.clear()
            await fake.got.wait()


async def test_frames_both_ways_byte_for_byte_routed_by_target() -> None:
    fakes = [await FakeVehicle.start(1), await FakeVehicle.start(2)]
    st = await station()
    try:
        async with (
            asyncio.timeout(WAIT_S * 3),
            Network(NetworkConfig(request_telemetry=False)) as net,
        ):
            for f in fakes:
                await net.add_link(f.url)
            fwd = await Forwarder(net).add("udpin:127.0.0.1:0")
            addr = fwd.local_address
            assert addr is not None
            for f, s in zip(fakes, (1, 2), strict=True):
                await f.wait_for("HEARTBEAT")  # ours: the fake knows where we are
                f.heartbeat(s)
            await net.wait_vehicles([1, 2], timeout=WAIT_S)
            # a listening forward answers nobody before the station's HEARTBEAT
            fakes[0].heartbeat(1)
            assert st.datagrams == []
            hb = st.send(gcs_heartbeat(), addr)
            await received(fakes[0], hb)  # no target: to every vehicle
            await received(fakes[1], hb)
            up = fakes[1].heartbeat(2)
            await st.wait_for(up)  # the vehicle's frame, unchanged
            cmd = st.send(command(2), addr)
            await received(fakes[1], cmd)
            fakes[0].heartbeat(1)  # a round trip on vehicle 1's link after the command
            await st.wait_for(fakes[0].heartbeat(1))
            from_station = [m for m in fakes[0].received if m.get_srcSystem() == 254]
            assert [m.get_type() for m in from_station] == ["HEARTBEAT"]  # not the command
            st.send(command(7), addr)  # nobody's
            async with asyncio.timeout(WAIT_S):
                while fwd.counters["down_unrouted"] < 1:
                    await asyncio.sleep(0.01)
            assert fwd.counters["down_frames"] == 2 and fwd.counters["up_frames"] >= 3
    finally:
        for f in fakes:
            f.close()
        st.transport.close()


async def test_signed_frames_keep_their_signature_and_unsigned_ones_are_refused() -> None:
    fake = await FakeVehicle.start(1)
    sys1 = fake.systems[1].mav
    sys1.signing.secret_key = KEY.secret
    sys1.signing.sign_outgoing = True
    sys1.signing.link_id = 1
    sys1.signing.timestamp = timestamp_at(time.time())
    signed_station = await station(KEY)
    plain_station = await station()
    try:
        async with (
            asyncio.timeout(WAIT_S * 3),
            Network(NetworkConfig(signing_key=KEY, request_telemetry=False)) as net,
        ):
            await net.add_link(fake.url)
            fwd = await Forwarder(net).add("udpin:127.0.0.1:0")
            addr = fwd.local_address
            assert addr is not None
            await fake.wait_for("HEARTBEAT")
            fake.heartbeat(1)
            await net.wait_vehicles([1], timeout=WAIT_S)
            hb = signed_station.send(gcs_heartbeat(), addr)
            await received(fake, hb)
            assert hb[2] & 0x01 and len(hb) == 12 + 9 + 13  # signed: 13 bytes of signature
            up = fake.heartbeat(1)
            assert up[2] & 0x01
            await signed_station.wait_for(up)  # the vehicle's signature, intact
            plain_station.send(gcs_heartbeat(), addr)
            plain_station.send(command(1), addr)
            async with asyncio.timeout(WAIT_S):
                while fwd.counters["down_refused"] < 2:
                    await asyncio.sleep(0.01)
            cmd = signed_station.send(command(1), addr)
            await received(fake, cmd)
            from_station = [m for m in fake.received if m.get_srcSystem() == 254]
            assert [m.get_type() for m in from_station] == ["HEARTBEAT", "COMMAND_LONG"]
            assert all(m.get_msgbuf()[2] & 0x01 for m in from_station)  # the signed ones only
            assert plain_station.datagrams == []  # never proved (its heartbeat was refused)
    finally:
        fake.close()
        signed_station.transport.close()
        plain_station.transport.close()

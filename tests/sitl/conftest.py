"""Helpers for the sitl_mock tests: a tiny asyncio MAVLink client over real loopback UDP."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig

Predicate = Callable[[Any], bool]


class Client(asyncio.DatagramProtocol):
    """A ground station (sysid 255, compid 190) talking to one vehicle's UDP port."""

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.transport: Any = None
        self.addr: tuple[str, int] = ("127.0.0.1", 0)
        self.received: list[Any] = []
        self._waiters: list[tuple[str, Predicate, asyncio.Future[Any]]] = []

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: Any) -> None:
        for m in self.parser.parse_buffer(data) or []:
            self.received.append(m)
            for w in list(self._waiters):
                name, pred, fut = w
                if not fut.done() and m.get_type() == name and pred(m):
                    fut.set_result(m)
                    self._waiters.remove(w)

    def send(self, msg: Any) -> None:
        self.transport.sendto(msg.pack(self.mav), self.addr)
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_raw(self, data: bytes) -> None:
        self.transport.sendto(data, self.addr)

    def expect(self, name: str, pred: Predicate = lambda m: True) -> asyncio.Future[Any]:
        """Register a wait for the next ``name`` message matching ``pred`` (before sending)."""
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        self._waiters.append((name, pred, fut))
        return fut

    async def request(
        self, msg: Any, name: str, pred: Predicate = lambda m: True, timeout: float = 5.0
    ) -> Any:
        fut = self.expect(name, pred)
        self.send(msg)
        async with asyncio.timeout(timeout):
            return await fut

    async def wait(self, name: str, pred: Predicate = lambda m: True, timeout: float = 5.0) -> Any:
        fut = self.expect(name, pred)
        async with asyncio.timeout(timeout):
            return await fut

    async def command(
        self, command: int, *params: float, target: int = 0, timeout: float = 5.0
    ) -> int:
        p = [*params, *([0.0] * (7 - len(params)))]
        msg = mavlink.MAVLink_command_long_message(target, 1, command, 0, *p)
        ack = await self.request(msg, "COMMAND_ACK", lambda m: m.command == command, timeout)
        return int(ack.result)

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


async def connect(swarm: Swarm, key: int) -> Client:
    loop = asyncio.get_running_loop()
    _, client = await loop.create_datagram_endpoint(Client, local_addr=("127.0.0.1", 0))
    client.addr = ("127.0.0.1", swarm.ports[key])
    hb = client.expect("HEARTBEAT")
    client.heartbeat()
    async with asyncio.timeout(5):
        await hb
    return client


@pytest.fixture(params=["ardupilot", "px4"])
def autopilot(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
async def swarm(autopilot: str) -> Any:
    async with Swarm(SwarmConfig(count=3, speedup=20.0, autopilot=autopilot)) as s:  # type: ignore[arg-type]
        yield s


@pytest.fixture
async def client(swarm: Swarm) -> Any:
    c = await connect(swarm, 2)
    try:
        yield c
    finally:
        c.close()

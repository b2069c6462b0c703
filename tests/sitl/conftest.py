"""Helpers for the sitl_mock tests: a tiny asyncio MAVLink client over real loopback UDP.

Timing rule: the mock runs on the sim clock, and on a loaded machine the client may read a
burst of telemetry long (in sim time) after it was sent. So a test never samples what it has
received after a fixed delay: it counts by the messages' own stamps (``time_boot_ms``, sim
time) once a message stamped past the window has arrived (:meth:`Client.count_in_window`,
:meth:`Client.flush`), or waits for a condition under a timeout (:func:`until`).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.streams import STREAMS

Predicate = Callable[[Any], bool]
#: The client's receive buffer: a burst the loop reads late is delayed, never dropped.
RCVBUF = 1 << 20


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
        transport.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)

    def datagram_received(self, data: bytes, addr: Any) -> None:
        for m in self.parser.parse_buffer(data) or []:
            self.received.append(m)
            for w in list(self._waiters):
                name, pred, fut = w
                if not fut.done() and name in ("", m.get_type()) and pred(m):
                    fut.set_result(m)
                    self._waiters.remove(w)

    def send(self, msg: Any) -> None:
        self.transport.sendto(msg.pack(self.mav), self.addr)
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_raw(self, data: bytes) -> None:
        self.transport.sendto(data, self.addr)

    def expect(self, name: str, pred: Predicate = lambda m: True) -> asyncio.Future[Any]:
        """Register a wait for the next ``name`` message (``""``: any) matching ``pred``
        (before sending)."""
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

    async def request_raw(
        self, data: bytes, name: str, pred: Predicate = lambda m: True, timeout: float = 5.0
    ) -> Any:
        """Send a ready-made frame (a recorded one) and wait for the answer."""
        fut = self.expect(name, pred)
        self.send_raw(data)
        async with asyncio.timeout(timeout):
            return await fut

    async def wait(self, name: str, pred: Predicate = lambda m: True, timeout: float = 5.0) -> Any:
        fut = self.expect(name, pred)
        async with asyncio.timeout(timeout):
            return await fut

    async def seen(self, name: str, pred: Predicate = lambda m: True, timeout: float = 5.0) -> Any:
        """The first ``name`` (``""``: any) message received so far matching ``pred``, else the
        next one."""
        for m in self.received:
            if name in ("", m.get_type()) and pred(m):
                return m
        return await self.wait(name, pred, timeout)

    async def wait_stamped(self, t_ms: float, timeout: float = 10.0) -> Any:
        """A message stamped (``time_boot_ms``) at ``t_ms`` or later, received so far or next.

        The vehicle sends in stamp order over one socket, and loopback keeps the order: once
        it is here, every message the vehicle sent before it is here too (unless a latency or
        jitter fault is delaying frames).
        """
        return await self.seen("", lambda m: getattr(m, "time_boot_ms", -1) >= t_ms, timeout)

    async def flush(self, swarm: Swarm, timeout: float = 10.0) -> None:
        """Until everything the vehicle has sent up to now (sim time) has been received."""
        await self.wait_stamped(swarm.sim_time * 1000.0, timeout)

    async def count_in_window(self, name: str, t0: float, t1: float, timeout: float = 10.0) -> int:
        """How many ``name`` messages are stamped in [t0, t1) sim seconds: counted once a
        message stamped at t1 or later has arrived, so the window is complete."""
        await self.wait_stamped(t1 * 1000.0, timeout)
        lo, hi = t0 * 1000.0, t1 * 1000.0
        return sum(1 for m in self.received if m.get_type() == name and lo <= m.time_boot_ms < hi)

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


async def until(swarm: Swarm, pred: Callable[[], bool], timeout: float = 10.0) -> float:
    """Wait, one sim step at a time, until ``pred()`` holds (checked between steps, before the
    next one runs); the sim time at which it first did. TimeoutError after ``timeout`` wall s."""
    async with asyncio.timeout(timeout):
        while not pred():
            await swarm.wait_sim_time(swarm.sim_time + 1e-9)
    return swarm.sim_time


#: What a ground station asks of an ArduPilot vehicle on connect (ArduCopter streams nothing
#: unasked): the mock's PX4 defaults, so the tests see the same telemetry on both.
GCS_STREAMS: tuple[tuple[int, float], ...] = tuple(
    (s.msgid, s.default_hz) for s in STREAMS if s.default_hz > 0 and s.name != "HEARTBEAT"
)


async def connect(swarm: Swarm, key: int, ask_streams: bool = True) -> Client:
    """A client that has heard the vehicle's HEARTBEAT and, on ArduPilot (``ask_streams``),
    asked for :data:`GCS_STREAMS` with SET_MESSAGE_INTERVAL, every one acknowledged."""
    loop = asyncio.get_running_loop()
    _, client = await loop.create_datagram_endpoint(Client, local_addr=("127.0.0.1", 0))
    client.addr = ("127.0.0.1", swarm.ports[key])
    try:
        hb = client.expect("HEARTBEAT")
        client.heartbeat()
        async with asyncio.timeout(5):
            await hb
        if ask_streams and swarm.personality.name == "ardupilot":
            sysid = hb.result().get_srcSystem()
            for msgid, hz in GCS_STREAMS:
                ack = await client.command(
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz, target=sysid, timeout=10
                )
                assert ack == mavlink.MAV_RESULT_ACCEPTED, msgid
    except BaseException:
        client.close()  # a failed connect leaves no socket behind for the next test
        raise
    return client


@contextlib.asynccontextmanager
async def swarm_client(cfg: SwarmConfig, key: int = 1) -> AsyncIterator[tuple[Swarm, Client]]:
    """A swarm of ``cfg`` and a client connected to vehicle ``key``."""
    async with Swarm(cfg) as swarm:
        c = await connect(swarm, key)
        try:
            yield swarm, c
        finally:
            c.close()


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

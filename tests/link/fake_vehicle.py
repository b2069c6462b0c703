"""A tiny pymavlink-based fake vehicle for loopback tests (not the project's mock SITL).

One UDP socket on 127.0.0.1 (port 0) speaks for one or more sysids. It answers COMMAND_LONG
with COMMAND_ACK from compid 1 according to ``results`` (a per-command list of MAV_RESULTs to
answer in turn; a ``None`` entry means "stay silent"), applies arm and DO_SET_MODE to its
heartbeat, and records every message it receives. Replies go to the last address that sent to
it (or to ``gcs_addr`` if given).
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any

import pytest_asyncio
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock.loopback import LoopbackPeer


@dataclass
class FakeSystem:
    sysid: int
    autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    mav_type: int = mavlink.MAV_TYPE_QUADROTOR
    base_mode: int = 1
    custom_mode: int = 0
    mav: Any = None
    apply_modes: bool = True


@dataclass
class FakeVehicle(LoopbackPeer, asyncio.DatagramProtocol):
    systems: dict[int, FakeSystem] = field(default_factory=dict)
    gcs_addr: tuple[str, int] | None = None
    results: dict[int, list[int | None]] = field(default_factory=dict)
    received: list[Any] = field(default_factory=list)
    transport: asyncio.DatagramTransport | None = None
    got: asyncio.Event = field(default_factory=asyncio.Event)
    hooks: dict[str, Any] = field(default_factory=dict)  # msg type -> callable(fake, msg)

    def __post_init__(self) -> None:
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True

    @classmethod
    async def start(
        cls,
        *sysids: int,
        gcs_addr: tuple[str, int] | None = None,
        autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    ) -> FakeVehicle:
        fake = cls(gcs_addr=gcs_addr)
        for s in sysids:
            fake.systems[s] = FakeSystem(
                s, autopilot=autopilot, mav=mavlink.MAVLink(None, srcSystem=s, srcComponent=1)
            )
        loop = asyncio.get_running_loop()
        await loop.create_datagram_endpoint(lambda: fake, local_addr=("127.0.0.1", 0))
        _OPEN.append((fake, loop))
        return fake

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
        _OPEN[:] = [(f, loop) for f, loop in _OPEN if f is not self]

    # --- sending -----------------------------------------------------------------------------

    def send(self, sysid: int, msg: Any) -> bytes:
        frame: bytes = msg.pack(self.systems[sysid].mav)
        self.systems[sysid].mav.seq = (self.systems[sysid].mav.seq + 1) % 256
        self.send_raw(frame)
        return frame

    def send_raw(self, data: bytes) -> None:
        assert self.transport is not None and self.gcs_addr is not None
        self.transport.sendto(data, self.gcs_addr)

    def heartbeat(self, sysid: int) -> bytes:
        s = self.systems[sysid]
        return self.send(
            sysid,
            mavlink.MAVLink_heartbeat_message(
                s.mav_type, s.autopilot, s.base_mode, s.custom_mode, 4, 3
            ),
        )

    def local_position(
        self,
        sysid: int,
        t_ms: int,
        x: float,
        y: float,
        z: float,
        vx: float = 0.0,
        vy: float = 0.0,
        vz: float = 0.0,
    ) -> bytes:
        return self.send(
            sysid, mavlink.MAVLink_local_position_ned_message(t_ms, x, y, z, vx, vy, vz)
        )

    # --- receiving ---------------------------------------------------------------------------

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:  # type: ignore[override]
        if self.gcs_addr is None or self.gcs_addr != addr:
            self.gcs_addr = addr
        for m in self._parser.parse_buffer(data) or []:
            if m.get_type() == "BAD_DATA":
                continue
            self.received.append(m)
            self.got.set()
            hook = self.hooks.get(m.get_type())
            if hook is not None:
                hook(self, m)
            elif m.get_type() == "COMMAND_LONG":
                self._on_command(m)

    def _on_command(self, m: Any) -> None:
        s = self.systems.get(m.target_system)
        if s is None:
            return
        plan = self.results.get(m.command)
        result: int | None = mavlink.MAV_RESULT_ACCEPTED
        if plan:
            result = plan.pop(0) if len(plan) > 1 else plan[0]
        if result is None:
            return
        if result == mavlink.MAV_RESULT_ACCEPTED:
            if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                s.base_mode = (s.base_mode | 128) if m.param1 == 1 else (s.base_mode & ~128)
            elif m.command == mavlink.MAV_CMD_DO_SET_MODE and s.apply_modes:
                if s.autopilot == mavlink.MAV_AUTOPILOT_PX4:
                    s.custom_mode = (int(m.param2) << 16) | (int(m.param3) << 24)
                else:
                    s.custom_mode = int(m.param2)
        self.send(s.sysid, mavlink.MAVLink_command_ack_message(m.command, result, 0, 0, 255, 190))
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self.heartbeat(s.sysid)

    def of_type(self, msg_type: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == msg_type]

    async def wait_for(self, msg_type: str, count: int = 1, timeout: float = 5.0) -> list[Any]:
        async with asyncio.timeout(timeout):
            while len(self.of_type(msg_type)) < count:
                self.got.clear()
                await self.got.wait()
        return self.of_type(msg_type)


#: Every started fake not yet closed, with the event loop it runs in.
_OPEN: list[tuple[FakeVehicle, asyncio.AbstractEventLoop]] = []


@pytest_asyncio.fixture(autouse=True)
async def close_leftover_fakes() -> AsyncIterator[None]:
    """After each test, in its own event loop, close the fakes it left open. A test that fails
    before its ``close()`` would otherwise leave the socket to the garbage collector, whose
    ResourceWarning (an error in this suite) then fails whichever later test on the same worker
    happens to be running; seen once as two such knock-on failures. Autouse where imported:
    tests/link/conftest.py, tests/orchestrator/conftest.py, tests/e2e/test_fleet_cli.py."""
    yield
    here = asyncio.get_running_loop()
    for fake, loop in list(_OPEN):
        if loop is here:
            fake.close()
        elif loop.is_closed():  # started under an asyncio.run() of its own: out of reach
            _OPEN[:] = [(f, lp) for f, lp in _OPEN if f is not fake]

"""A man-in-the-middle for tests: a small asyncio UDP proxy between the ground station and one
vehicle of the mock, which can drop both directions for a span of sim time, rewrite the
vehicle's frames (its clock, for a reboot) and forge frames as the vehicle (from the proxy's
own port, so they pass the ground station's identity check as the real vehicle's do).

The ground station connects to ``proxy.url`` (``udpout:``) instead of the vehicle's port.
Everything happens on 127.0.0.1 with ephemeral ports.
"""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

Address = tuple[str, int]


class _Side(asyncio.DatagramProtocol):
    """Hands each datagram on, and the ones queued behind it (asyncio reads one per wake-up of
    the event loop: too few for a shared port carrying five vehicles at 20x, whose mission
    uploads then fail on the frames the full socket dropped)."""

    def __init__(self, on: Callable[[bytes, Address], None], sock: socket.socket) -> None:
        self.on, self.sock = on, sock

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.on(data, addr)
        for _ in range(255):
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            self.on(data, addr)


async def _endpoint(on: Callable[[bytes, Address], None]) -> asyncio.DatagramTransport:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    sock.bind(("127.0.0.1", 0))
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(lambda: _Side(on, sock), sock=sock)
    return transport


class VehicleProxy:
    """Between the ground station and the mock vehicle at ``port`` (sim time from ``swarm``)."""

    def __init__(self, swarm: Any, sysid: int) -> None:
        self.swarm, self.sysid = swarm, sysid
        self.target: Address = (swarm.cfg.host, swarm.ports[sysid])
        self.gcs: Address | None = None
        self.down_until = -1.0  # sim time: both directions dropped before it
        self.down_from = float("inf")
        self.clock_shift_ms = 0  # subtracted from the vehicle's time_boot_ms from now on
        self.dropped = 0
        self.rewritten = 0
        self.forged = 0
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._out = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._front: asyncio.DatagramTransport | None = None
        self._back: asyncio.DatagramTransport | None = None

    @property
    def url(self) -> str:
        assert self._front is not None
        return f"udpout:127.0.0.1:{self._front.get_extra_info('sockname')[1]}"

    async def __aenter__(self) -> VehicleProxy:
        self._front = await _endpoint(self._from_gcs)
        self._back = await _endpoint(self._from_vehicle)
        return self

    async def __aexit__(self, *exc: object) -> None:
        for tr in (self._front, self._back):
            if tr is not None:
                tr.close()

    def _down(self) -> bool:
        t = self.swarm.sim_time
        return self.down_from <= t < self.down_until

    def drop_for(self, sim_s: float) -> None:
        """Drop everything both ways from now for ``sim_s`` seconds of sim time."""
        self.down_from = self.swarm.sim_time
        self.down_until = self.down_from + sim_s

    def _from_gcs(self, data: bytes, addr: Address) -> None:
        self.gcs = addr
        if self._down():
            self.dropped += 1
            return
        assert self._back is not None
        self._back.sendto(data, self.target)

    def _from_vehicle(self, data: bytes, addr: Address) -> None:
        if self._down() or self.gcs is None:
            self.dropped += 1
            return
        if self.clock_shift_ms:
            data = self._shift_clock(data)
        assert self._front is not None
        self._front.sendto(data, self.gcs)

    def _shift_clock(self, data: bytes) -> bytes:
        out = b""
        for m in self._parser.parse_buffer(data) or []:
            if hasattr(m, "time_boot_ms"):
                m.time_boot_ms = max(0, int(m.time_boot_ms) - self.clock_shift_ms)
                self.rewritten += 1
            mav = mavlink.MAVLink(
                None, srcSystem=m.get_srcSystem(), srcComponent=m.get_srcComponent()
            )
            mav.seq = m.get_seq()
            out += m.pack(mav)
        return out

    def reboot(self) -> None:
        """From now on the vehicle's clock reads as if it had booted 1 s ago (a reboot as the
        ground station sees it: time_boot_ms jumps back and counts on from there)."""
        now_ms = int(self.swarm.vehicle(self.sysid).time_boot_ms())
        self.clock_shift_ms = max(0, now_ms - 1000)

    def forge(self, msg: Any) -> None:
        """``msg`` to the ground station as the vehicle sent it (through this proxy's port)."""
        assert self._front is not None and self.gcs is not None
        self._front.sendto(msg.pack(self._out), self.gcs)
        self.forged += 1

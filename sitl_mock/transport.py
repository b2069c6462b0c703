"""The mock's sockets: asyncio UDP endpoints and TCP servers of its own (no mavutil).

A UDP link answers and streams to every client address that sent it a datagram within the
last ``client_timeout_s`` of *wall* time (link timing is about real sockets, not the sim clock),
so a ground station, MAVSDK and MAVProxy can watch one vehicle at once. A TCP link sends to every
connected client.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import socket
import time
from collections.abc import Callable
from typing import Any

from gcs_alliance.errors import LinkError, bind_failure

Address = tuple[str, int]
OnData = Callable[[bytes, Any], None]

#: A shared port's receive buffer and datagrams read per wake-up (as the ground station's,
#: gcs_alliance/link/transports.py): a port may carry a network of 255 vehicles.
RECEIVE_BUFFER_BYTES = 4 << 20
READ_BATCH = 256
#: A TCP client whose send buffer grows beyond this is too slow and is dropped.
TCP_HIGH_WATER = 1 << 20
#: What to do when a port of the mock is taken (sitl_mock/cli.py's options).
PORT_HINT = "stop what holds it or choose another --base-port (0: free ports)"


class UdpLink(asyncio.DatagramProtocol):
    """One UDP port; ``on_datagram(data, addr)`` for every datagram received."""

    def __init__(
        self, on_datagram: OnData, client_timeout_s: float, sock: socket.socket | None = None
    ) -> None:
        self.on_datagram = on_datagram
        self.client_timeout_s = client_timeout_s
        self._sock = sock
        self.clients: dict[Address, float] = {}
        self.transport: asyncio.DatagramTransport | None = None
        self.port = 0
        self.send_errors = 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        self.port = int(transport.get_extra_info("sockname")[1])

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.clients[addr] = time.monotonic()
        self.on_datagram(data, addr)
        # asyncio reads one datagram per wake-up; a shared port takes a network's setpoints
        # in one burst per control tick, so read what is queued behind this one too
        sock = self._sock
        if sock is None:
            return
        for _ in range(READ_BATCH - 1):
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.send_errors += 1
                return
            self.clients[addr] = time.monotonic()
            self.on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable from a client that went away: keep serving the others
        self.send_errors += 1

    def expire_clients(self, now: float) -> None:
        stale = [a for a, t in self.clients.items() if now - t > self.client_timeout_s]
        for a in stale:
            del self.clients[a]

    def send(self, data: bytes) -> int:
        """Send to every recent client; returns how many copies went out."""
        tr = self.transport
        if tr is None or tr.is_closing():
            return 0
        for addr in self.clients:
            tr.sendto(data, addr)
        return len(self.clients)

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


async def open_udp(host: str, port: int, on_datagram: OnData, client_timeout_s: float) -> UdpLink:
    loop = asyncio.get_running_loop()
    infos = await loop.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setblocking(False)
        with contextlib.suppress(OSError):  # best effort; the kernel caps it at rmem_max
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        sock.bind(addr)
        _, proto = await loop.create_datagram_endpoint(
            lambda: UdpLink(on_datagram, client_timeout_s, sock), sock=sock
        )
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise LinkError(bind_failure("UDP", host, port, exc, PORT_HINT)) from exc
        raise
    return proto


class TcpLink:
    """One TCP server port; ``on_data(data, conn)`` per read, frames may span reads."""

    def __init__(self, on_data: OnData) -> None:
        self.on_data = on_data
        self.writers: set[asyncio.StreamWriter] = set()
        self.server: asyncio.Server | None = None
        self.port = 0

    async def start(self, host: str, port: int) -> None:
        try:
            self.server = await asyncio.start_server(self._serve, host, port)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise LinkError(bind_failure("TCP", host, port, exc, PORT_HINT)) from exc
            raise
        self.port = int(self.server.sockets[0].getsockname()[1])

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.writers.add(writer)
        try:
            while data := await reader.read(65536):
                self.on_data(data, writer)
        except (ConnectionError, OSError):
            pass
        finally:
            self.writers.discard(writer)
            writer.close()

    def send(self, data: bytes) -> int:
        n = 0
        for w in list(self.writers):
            if w.transport.is_closing():
                continue
            if w.transport.get_write_buffer_size() > TCP_HIGH_WATER:
                w.close()
                continue
            w.write(data)
            n += 1
        return n

    async def close(self) -> None:
        for w in list(self.writers):
            w.close()
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()

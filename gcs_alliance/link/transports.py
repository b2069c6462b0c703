"""Our own asyncio transports (CONTRIBUTING.md rule 2): UDP in/out, TCP client/server, serial.

Every transport delivers received bytes to a ``sink(data, peer)`` callback and sends with
``send(data, peer)``. A *peer* is who sent the bytes: the ``(host, port)`` address on a
listening UDP link (one per vehicle or mock process talking to us), the connection's address
on a TCP server, and :data:`SINGLE_PEER` on the point-to-point kinds (udpout, tcp client,
serial). ``send(data, None)`` sends to every known peer (our heartbeat).

Life cycle: ``await open()`` binds or connects (raising :class:`LinkError` with the URL on
failure), ``await run()`` serves until cancelled (the TCP client reconnects when the connection
drops) and closes in ``finally``.
"""

from __future__ import annotations

import abc
import asyncio
import contextlib
import ipaddress
import logging
import os
import socket
from collections.abc import Callable, Hashable
from typing import Any

from gcs_alliance.errors import LinkError
from gcs_alliance.link.urls import LinkUrl

log = logging.getLogger(__name__)

Peer = Hashable
Sink = Callable[[bytes, Peer], None]
SINGLE_PEER: Peer = "peer"
#: at most this many udpin sources are answered (and parsed, docs/link-layer.md "Bounds")
MAX_PEERS = 64


class Transport(abc.ABC):
    """Bytes in and out of one link."""

    def __init__(self, url: LinkUrl, sink: Sink) -> None:
        self.url = url
        self.sink = sink

    @abc.abstractmethod
    async def open(self) -> None: ...

    @abc.abstractmethod
    def send(self, data: bytes, peer: Peer | None = None) -> bool:
        """Send ``data`` to ``peer`` (None: every peer); False if it could not be sent."""

    @abc.abstractmethod
    def close(self) -> None: ...

    @property
    def peers(self) -> list[Peer]:
        return [SINGLE_PEER]

    def prove(self, peer: Peer) -> None:  # noqa: B027 - only udpin answers proven sources
        """``peer`` sent a HEARTBEAT (a listening UDP link answers it from now on)."""

    def forget(self, peer: Peer) -> None:  # noqa: B027
        """``peer`` went idle (a listening UDP link stops answering it)."""

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None

    async def run(self) -> None:
        try:
            await asyncio.Event().wait()
        finally:
            self.close()


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes, Any], None]) -> None:
        self.datagram_received = on_datagram  # type: ignore[method-assign,assignment]

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable after a sendto to a peer that went away: not fatal.
        log.debug("udp error: %s", exc)


class UdpTransport(Transport):
    """``udpin`` listens and answers every address that sent to it; ``udpout`` sends to the
    remote address from an ephemeral port (``udpbcast``: to a broadcast address until the first
    reply, then to the replier, as pymavlink does)."""

    def __init__(self, url: LinkUrl, sink: Sink) -> None:
        super().__init__(url, sink)
        self._transport: asyncio.DatagramTransport | None = None
        self._remote: tuple[str, int] | None = None
        self._replied = False
        self._peers: dict[Peer, None] = {}  # udpin: the proven sources we answer

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        host, port = str(self.url.host), int(self.url.port or 0)
        listening = self.url.kind == "udpin"
        on_datagram = self._on_listen if listening else self._on_reply
        try:
            if listening:
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _Datagrams(on_datagram), local_addr=(host, port)
                )
            else:
                infos = await loop.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
                family, _, _, _, addr = infos[0]
                self._remote = (str(addr[0]), int(addr[1]))
                # Rule 20: a loopback peer is answered from loopback, never from every
                # interface (0.0.0.0 would take datagrams from the whole network).
                loopback = ipaddress.ip_address(self._remote[0].split("%")[0]).is_loopback
                if family == socket.AF_INET6:
                    local = "::1" if loopback else "::"
                else:
                    local = "127.0.0.1" if loopback else "0.0.0.0"
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _Datagrams(on_datagram),
                    local_addr=(local, 0),
                    allow_broadcast=self.url.broadcast,
                )
        except (OSError, UnicodeError) as exc:
            raise LinkError(f"cannot open {self.url.original!r}: {exc}") from exc
        self._transport = transport

    def _on_listen(self, data: bytes, addr: Any) -> None:
        self.sink(data, (addr[0], addr[1]))

    def _on_reply(self, data: bytes, addr: Any) -> None:
        remote = self._remote
        if remote is not None and (addr[0], addr[1]) != remote:
            if not self.url.broadcast or self._replied:
                # not the peer we send to: its own address, so the network can refuse it
                self.sink(data, (addr[0], addr[1]))
                return
            self._remote = (addr[0], addr[1])
        self._replied = True
        self.sink(data, SINGLE_PEER)

    def prove(self, peer: Peer) -> None:
        """A udpin source proved to speak MAVLink (it sent a HEARTBEAT): answer it from now on
        (``peers``, and a ``send`` to every peer). At most :data:`MAX_PEERS` are answered: the
        oldest proven one is forgotten when more come."""
        if self.url.kind != "udpin" or peer in self._peers:
            return
        if len(self._peers) >= MAX_PEERS:
            del self._peers[next(iter(self._peers))]
        self._peers[peer] = None

    def forget(self, peer: Peer) -> None:
        self._peers.pop(peer, None)

    @property
    def peers(self) -> list[Peer]:
        return list(self._peers) if self.url.kind == "udpin" else [SINGLE_PEER]

    @property
    def local_address(self) -> tuple[str, int] | None:
        if self._transport is None:
            return None
        addr = self._transport.get_extra_info("sockname")
        return (str(addr[0]), int(addr[1]))

    def send(self, data: bytes, peer: Peer | None = None) -> bool:
        t = self._transport
        if t is None or t.is_closing():
            return False
        try:
            if self.url.kind != "udpin":
                t.sendto(data, self._remote)
            elif peer is None:
                if not self._peers:
                    return False
                for p in self._peers:
                    t.sendto(data, p)  # type: ignore[arg-type]
            else:
                t.sendto(data, peer)  # type: ignore[arg-type]
        except OSError as exc:
            log.debug("udp send failed: %s", exc)
            return False
        return True

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


class _Stream(asyncio.Protocol):
    def __init__(self, on_data: Callable[[bytes, Peer], None], on_lost: Callable[[Peer], None]):
        self._on_data = on_data
        self._on_lost = on_lost
        self.transport: asyncio.Transport | None = None
        self.peer: Peer = SINGLE_PEER

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        name = transport.get_extra_info("peername")
        self.peer = (str(name[0]), int(name[1])) if name else SINGLE_PEER

    def data_received(self, data: bytes) -> None:
        self._on_data(data, self.peer)

    def connection_lost(self, exc: Exception | None) -> None:
        self._on_lost(self.peer)


class TcpClientTransport(Transport):
    """``tcpout``: one connection to the remote; reconnects every ``retry_s`` when it drops."""

    def __init__(self, url: LinkUrl, sink: Sink, retry_s: float = 1.0) -> None:
        super().__init__(url, sink)
        self._proto: _Stream | None = None
        self._lost = asyncio.Event()
        self._retry_s = retry_s

    async def _connect(self) -> None:
        loop = asyncio.get_running_loop()
        self._lost.clear()
        _, proto = await loop.create_connection(
            lambda: _Stream(lambda d, _p: self.sink(d, SINGLE_PEER), lambda _p: self._lost.set()),
            str(self.url.host),
            int(self.url.port or 0),
        )
        self._proto = proto

    async def open(self) -> None:
        try:
            await self._connect()
        except OSError as exc:
            raise LinkError(f"cannot connect to {self.url.original!r}: {exc}") from exc

    async def run(self) -> None:
        try:
            while True:
                await self._lost.wait()
                self._proto = None
                log.warning("%s: connection lost, reconnecting", self.url.original)
                while self._proto is None:
                    await asyncio.sleep(self._retry_s)
                    with contextlib.suppress(OSError):
                        await self._connect()
        finally:
            self.close()

    def send(self, data: bytes, peer: Peer | None = None) -> bool:
        p = self._proto
        if p is None or p.transport is None or p.transport.is_closing():
            return False
        p.transport.write(data)
        return True

    def close(self) -> None:
        if self._proto is not None and self._proto.transport is not None:
            self._proto.transport.close()


class TcpServerTransport(Transport):
    """``tcpin``: accepts any number of clients; each connection is a peer."""

    def __init__(self, url: LinkUrl, sink: Sink) -> None:
        super().__init__(url, sink)
        self._server: asyncio.Server | None = None
        self._conns: dict[Peer, _Stream] = {}

    async def open(self) -> None:
        loop = asyncio.get_running_loop()

        def factory() -> _Stream:
            proto = _Stream(self.sink, self._forget)
            original = proto.connection_made

            def made(transport: asyncio.BaseTransport) -> None:
                original(transport)
                self._conns[proto.peer] = proto

            proto.connection_made = made  # type: ignore[method-assign]
            return proto

        try:
            self._server = await loop.create_server(
                factory, str(self.url.host), int(self.url.port or 0)
            )
        except OSError as exc:
            raise LinkError(f"cannot listen on {self.url.original!r}: {exc}") from exc

    def _forget(self, peer: Peer) -> None:
        self._conns.pop(peer, None)

    @property
    def peers(self) -> list[Peer]:
        return list(self._conns)

    @property
    def local_address(self) -> tuple[str, int] | None:
        if self._server is None or not self._server.sockets:
            return None
        addr = self._server.sockets[0].getsockname()
        return (str(addr[0]), int(addr[1]))

    def send(self, data: bytes, peer: Peer | None = None) -> bool:
        targets = list(self._conns.values()) if peer is None else [self._conns.get(peer)]
        sent = False
        for proto in targets:
            if proto is not None and proto.transport is not None:
                proto.transport.write(data)
                sent = True
        return sent

    def close(self) -> None:
        for proto in list(self._conns.values()):
            if proto.transport is not None:
                proto.transport.close()
        if self._server is not None:
            self._server.close()


class SerialTransport(Transport):
    """A serial device through pyserial, read with ``loop.add_reader`` on its fd."""

    def __init__(self, url: LinkUrl, sink: Sink) -> None:
        super().__init__(url, sink)
        self._port: Any = None

    async def open(self) -> None:
        import serial  # pyserial; imported here so that network-only use never needs it

        try:
            self._port = serial.Serial(
                str(self.url.device), int(self.url.baud or 115200), timeout=0, write_timeout=1.0
            )
        except (OSError, ValueError, serial.SerialException) as exc:
            raise LinkError(f"cannot open {self.url.original!r}: {exc}") from exc
        asyncio.get_running_loop().add_reader(self._port.fileno(), self._on_readable)

    def _on_readable(self) -> None:
        try:
            data = os.read(self._port.fileno(), 65536)
        except OSError as exc:
            log.warning("%s: read failed: %s", self.url.original, exc)
            return
        if data:
            self.sink(data, SINGLE_PEER)

    def send(self, data: bytes, peer: Peer | None = None) -> bool:
        if self._port is None:
            return False
        try:
            self._port.write(data)
        except Exception as exc:  # pyserial raises its own SerialException/SerialTimeoutException
            log.warning("%s: write failed: %s", self.url.original, exc)
            return False
        return True

    def close(self) -> None:
        if self._port is not None:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(self._port.fileno())
            self._port.close()
            self._port = None


def make_transport(url: LinkUrl, sink: Sink) -> Transport:
    """The transport for a parsed URL (not yet opened)."""
    if url.kind in ("udpin", "udpout"):
        return UdpTransport(url, sink)
    if url.kind == "tcpout":
        return TcpClientTransport(url, sink)
    if url.kind == "tcpin":
        return TcpServerTransport(url, sink)
    return SerialTransport(url, sink)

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
import errno
import ipaddress
import logging
import os
import socket
from collections.abc import Callable, Hashable
from typing import Any

from gcs_alliance.errors import LinkError, bind_failure
from gcs_alliance.link.bandwidth import line_bytes_per_s
from gcs_alliance.link.urls import PYMAVLINK_DEFAULT_BAUD, STANDARD_BAUDS, LinkUrl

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


#: The receive buffer a UDP link asks for (the kernel caps it at net.core.rmem_max, often
#: 4 MB). One socket may carry a whole network: 250 vehicles behind one shared port send
#: thousands of datagrams a second, and while a control tick runs the kernel holds them; the
#: default (~200 KB: a few hundred small datagrams on Linux) overflows within one tick.
RECEIVE_BUFFER_BYTES = 4 << 20
#: Datagrams read per wake-up of the event loop (asyncio's own UDP transport reads one).
READ_BATCH = 256


class _Datagrams(asyncio.DatagramProtocol):
    """Hands each datagram on, and reads the ones queued behind it: asyncio's UDP transport
    reads one datagram per wake-up of the event loop, too few when one shared port carries a
    network of up to 255 vehicles and the same loop runs the control tick. ``sock`` is the
    (non-blocking) socket the transport was made from; up to :data:`READ_BATCH` are read."""

    def __init__(self, on_datagram: Callable[[bytes, Any], None], sock: socket.socket) -> None:
        self._on = on_datagram
        self._sock = sock

    def datagram_received(self, data: bytes, addr: Any) -> None:
        on, sock = self._on, self._sock
        on(data, addr)
        for _ in range(READ_BATCH - 1):
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.error_received(exc)
                return
            on(data, addr)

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
        sock: socket.socket | None = None
        try:
            infos = await loop.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
            family, _, _, _, addr = infos[0]
            if listening:
                local: tuple[Any, ...] = addr
            else:
                self._remote = (str(addr[0]), int(addr[1]))
                # Rule 20: a loopback peer is answered from loopback, never from every
                # interface (0.0.0.0 would take datagrams from the whole network).
                loopback = ipaddress.ip_address(self._remote[0].split("%")[0]).is_loopback
                if family == socket.AF_INET6:
                    local = ("::1" if loopback else "::", 0)
                else:
                    local = ("127.0.0.1" if loopback else "0.0.0.0", 0)
            sock = socket.socket(family, socket.SOCK_DGRAM)
            sock.setblocking(False)
            if self.url.broadcast:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            with contextlib.suppress(OSError):  # best effort; the kernel caps it
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            sock.bind(local)
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagrams(on_datagram, sock), sock=sock
            )
        except OSError as exc:
            if sock is not None:
                sock.close()
            if listening and exc.errno == errno.EADDRINUSE:
                raise LinkError(
                    f"cannot open {self.url.original!r}: {_in_use('UDP', host, port, exc)}"
                ) from exc
            raise LinkError(f"cannot open {self.url.original!r}: {exc}") from exc
        except UnicodeError as exc:
            if sock is not None:
                sock.close()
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


#: The receive buffer a UDP link asks for. One socket may carry a whole network (255 vehicles
#: behind one shared port), and asyncio reads one datagram per wake-up of the event loop: while
#: a control tick runs, the kernel holds what arrives, and the default buffer (~200 KB, a few
#: hundred small datagrams on Linux) overflows within a tick at 250 vehicles x 10 Hz. The
#: kernel caps it at net.core.rmem_max (often 4 MB; 200 KB elsewhere).
RECEIVE_BUFFER_BYTES = 4 << 20


def receive_buffer(transport: asyncio.BaseTransport, size: int = RECEIVE_BUFFER_BYTES) -> None:
    """Ask for a ``size`` byte receive buffer on the transport's socket (best effort)."""
    sock = transport.get_extra_info("socket")
    if sock is None:
        return
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)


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
            why: object = exc
            if exc.errno == errno.EADDRINUSE:
                why = _in_use("TCP", str(self.url.host), int(self.url.port or 0), exc)
            raise LinkError(f"cannot listen on {self.url.original!r}: {why}") from exc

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


#: How long the serial transport buffers output the device cannot take yet, in seconds of the
#: line's time (57600 baud: 5760 bytes); beyond that a frame is dropped (``send`` is False).
SERIAL_OUT_BUFFER_S = 1.0
SERIAL_OUT_BUFFER_MIN = 4096


def serial_open_error(url: LinkUrl, exc: BaseException) -> LinkError:
    """A one-line :class:`LinkError` for a serial device that cannot be opened: what is wrong
    and what to do (``exc`` is pyserial's SerialException, an OSError or a ValueError)."""
    dev, baud = url.device, url.baud
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code is None:  # pyserial's "could not open port X: [Errno 2] ...": the errno is inside
        for c in (errno.ENOENT, errno.EACCES, errno.EBUSY, errno.EAGAIN, errno.ENOTTY, errno.EIO):
            if f"[Errno {c}]" in text or f"({c}," in text:
                code = c
                break
    where = f"cannot open {url.original!r}"
    if code == errno.ENOENT:
        hint = ""
        if ":" in str(dev) or "," in str(dev):
            hint = " (a baud rate is written DEVICE,BAUD or DEVICE:BAUD with digits only)"
        return LinkError(
            f"{where}: no such serial device {dev}{hint}; is the radio or autopilot plugged in? "
            "List the ports with: ls /dev/serial/by-id/ /dev/ttyUSB* /dev/ttyACM*"
        )
    if code == errno.EACCES:
        return LinkError(
            f"{where}: permission denied on {dev}; add your user to the group that owns it "
            "(Debian/Ubuntu: sudo usermod -aG dialout $USER, then log in again)"
        )
    if code in (errno.EBUSY, errno.EAGAIN):
        return LinkError(
            f"{where}: {dev} is in use by another program (a ground station, MAVProxy, "
            f"ModemManager, another gcs-alliance); close it first (fuser -v {dev} shows which)"
        )
    if code == errno.ENOTTY:
        return LinkError(f"{where}: {dev} is not a serial device")
    if code == errno.EINVAL or isinstance(exc, ValueError):
        standard = ", ".join(map(str, STANDARD_BAUDS))
        return LinkError(
            f"{where}: the device refused baud rate {baud} ({text}); use the rate the radio or "
            f"autopilot is set to, one of {standard}"
        )
    return LinkError(f"{where}: {text}")


class SerialTransport(Transport):
    """A serial device: opened and configured (raw, 8N1, the URL's baud, RTS/CTS if asked) by
    pyserial, then read and written as a non-blocking fd on the event loop (``add_reader``,
    ``add_writer``; no thread, no blocking call). Opened exclusively (a second program gets a
    "busy" error). Output the device cannot take yet is buffered up to
    :data:`SERIAL_OUT_BUFFER_S` of line time, then frames are dropped. A device that goes away
    (a USB radio unplugged: EIO or end of file) is reopened every ``retry_s`` by :meth:`run`."""

    def __init__(self, url: LinkUrl, sink: Sink, retry_s: float = 1.0) -> None:
        super().__init__(url, sink)
        self._port: Any = None
        self._fd = -1
        self._out = bytearray()
        self._out_limit = max(
            SERIAL_OUT_BUFFER_MIN,
            int(SERIAL_OUT_BUFFER_S * line_bytes_per_s(url.baud or PYMAVLINK_DEFAULT_BAUD)),
        )
        self._lost = asyncio.Event()
        self._retry_s = retry_s
        self.dropped_bytes = 0

    async def open(self) -> None:
        try:
            import serial  # pyserial
        except ImportError as exc:  # a dependency, but say so if an install lacks it
            raise LinkError(
                f"cannot open {self.url.original!r}: pyserial is not installed "
                "(pip install pyserial)"
            ) from exc
        try:
            port = serial.Serial(
                str(self.url.device),
                int(self.url.baud or PYMAVLINK_DEFAULT_BAUD),
                timeout=0,
                write_timeout=0,
                rtscts=self.url.flow_control,
                dsrdtr=False,
                xonxoff=False,
                exclusive=True,
            )
        except (OSError, ValueError, serial.SerialException) as exc:
            raise serial_open_error(self.url, exc) from None
        import fcntl  # POSIX only, as add_reader on a device is
        import termios

        fd = port.fileno()
        os.set_blocking(fd, False)
        with contextlib.suppress(OSError):  # others opening it after us get EBUSY (not root)
            fcntl.ioctl(fd, termios.TIOCEXCL)
        self._port, self._fd = port, fd
        self._out.clear()
        self._lost.clear()
        asyncio.get_running_loop().add_reader(fd, self._on_readable)

    def _on_readable(self) -> None:
        try:
            data = os.read(self._fd, 65536)
        except BlockingIOError:
            return
        except OSError as exc:
            self._gone(str(exc))
            return
        if not data:
            self._gone("end of file")
            return
        self.sink(data, SINGLE_PEER)

    def _gone(self, why: str) -> None:
        log.warning("%s: serial device lost (%s); reopening it", self.url.original, why)
        self.close()
        self._lost.set()

    def _on_writable(self) -> None:
        self._flush()

    def _flush(self) -> None:
        try:
            n = os.write(self._fd, self._out)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            self._gone(str(exc))
            return
        del self._out[:n]
        loop = asyncio.get_running_loop()
        if self._out:
            loop.add_writer(self._fd, self._on_writable)
        else:
            loop.remove_writer(self._fd)

    def send(self, data: bytes, peer: Peer | None = None) -> bool:
        if self._port is None:
            return False
        if len(self._out) + len(data) > self._out_limit:
            self.dropped_bytes += len(data)
            return False
        pending = bool(self._out)
        self._out += data
        if not pending:  # else the writer callback is already waiting for the device
            self._flush()
        return True

    async def run(self) -> None:
        try:
            while True:
                await self._lost.wait()
                while self._port is None:
                    await asyncio.sleep(self._retry_s)
                    with contextlib.suppress(LinkError):
                        await self.open()
                log.warning("%s: serial device reopened", self.url.original)
        finally:
            self.close()

    def close(self) -> None:
        port, fd = self._port, self._fd
        self._port, self._fd = None, -1
        if port is None:
            return
        with contextlib.suppress(Exception):  # no running loop at interpreter exit
            loop = asyncio.get_running_loop()
            loop.remove_reader(fd)
            loop.remove_writer(fd)
        with contextlib.suppress(Exception):
            port.close()


def make_transport(url: LinkUrl, sink: Sink) -> Transport:
    """The transport for a parsed URL (not yet opened)."""
    if url.kind in ("udpin", "udpout"):
        return UdpTransport(url, sink)
    if url.kind == "tcpout":
        return TcpClientTransport(url, sink)
    if url.kind == "tcpin":
        return TcpServerTransport(url, sink)
    return SerialTransport(url, sink)


def _in_use(proto: str, host: str, port: int, exc: OSError) -> str:
    """The reason a listening URL could not bind, naming the port when it is taken."""
    return bind_failure(
        proto,
        host,
        port,
        exc,
        "stop what holds it or put another port in the URL (0: any free port)",
    )

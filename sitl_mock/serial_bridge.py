"""A serial link without a radio: a pseudo-terminal bridged to a UDP vehicle, with the
bandwidth of a serial line.

The bridge opens a pty pair and relays between its master side and a vehicle's UDP port
(sitl_mock's, or any MAVLink endpoint that answers the address that sent to it). A ground
station opens the slave side as a serial device (``/dev/pts/N,57600``) and talks to the
vehicle through it as it would through a telemetry radio on ``/dev/ttyUSB0``.

A pty has no baud rate: bytes pass as fast as the processes move them. To behave like a
SiK-style radio link, each direction is a *line* of ``baud / 10`` bytes per second (8N1: ten
bits a byte) of the line's clock: a frame leaves the line when its last byte has been clocked
out, frames queue behind each other, and a frame that finds more than ``buffer_s`` seconds of
line time queued is dropped (a radio that cannot keep up loses data; nothing pushes back).
The clock is the vehicles' own: wall time times ``time_scale`` (the mock's speedup) from the
command line, or the mock's simulation clock in process (``clock=lambda: swarm.sim_time``), so
that the line carries ``baud`` per vehicle second even when a busy CPU slows the mock down.
Uplink bytes are cut into MAVLink frames (v1 and v2, signed or not) and each frame is one
datagram to the vehicle; each datagram from the vehicle is queued whole for the pty.

Command line::

    python -m sitl_mock.serial_bridge udpout:127.0.0.1:14540 [--baud 57600] [--time-scale K]
        [--buffer-s S] [--unlimited]

prints the device and the URL to give the ground station, then relays until Ctrl-C. See
docs/link-layer.md, "Serial links".
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import contextlib
import os
import signal
import sys
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

MAVLINK_V2 = 0xFD
MAVLINK_V1 = 0xFE
SIGNED = 0x01  # MAVLink 2 incompat flag: 13 signature bytes follow the checksum


def split_frames(buf: bytearray) -> list[bytes]:
    """Cut the whole MAVLink frames off the front of ``buf`` (bytes before a start marker are
    skipped; an incomplete frame is left in ``buf`` for the next read)."""
    out: list[bytes] = []
    i, n = 0, len(buf)
    while True:
        while i < n and buf[i] != MAVLINK_V2 and buf[i] != MAVLINK_V1:
            i += 1
        if n - i < 3:
            break
        if buf[i] == MAVLINK_V2:
            size = 12 + buf[i + 1] + (13 if buf[i + 2] & SIGNED else 0)
        else:
            size = 8 + buf[i + 1]
        if n - i < size:
            break
        out.append(bytes(buf[i : i + size]))
        i += size
    del buf[:i]
    return out


@dataclass
class LineStats:
    """What one direction of the line carried; times are the line's clock (vehicle s)."""

    frames: int = 0
    bytes: int = 0
    dropped_frames: int = 0
    dropped_bytes: int = 0
    first_at: float | None = None
    last_at: float | None = None
    #: (time, bytes) of every delivered frame, to measure a rate over a window
    log: collections.deque[tuple[float, int]] = field(
        default_factory=lambda: collections.deque(maxlen=100_000)
    )

    def rate(self, since: float | None = None, until: float | None = None) -> float:
        """Bytes per second delivered in [since, until] (default: first to last frame)."""
        t0 = self.first_at if since is None else since
        t1 = self.last_at if until is None else until
        if t0 is None or t1 is None or t1 <= t0:
            return 0.0
        total = sum(b for t, b in self.log if t0 <= t <= t1)
        return total / (t1 - t0)


class Line:
    """One direction of a serial line: frames queued, clocked out at ``bytes_per_s`` of
    ``clock`` (None: unlimited), delivered whole, dropped when more than ``limit_bytes`` are
    waiting. ``clock`` runs ``time_scale`` times faster than the wall clock (about)."""

    def __init__(
        self,
        bytes_per_s: float | None,
        limit_bytes: int,
        deliver: Callable[[bytes], None],
        clock: Callable[[], float],
        time_scale: float,
    ) -> None:
        self.bytes_per_s = bytes_per_s
        self.limit_bytes = limit_bytes
        self.deliver = deliver
        self.clock = clock
        self.time_scale = time_scale
        self.stats = LineStats()
        self._queue: collections.deque[tuple[float, bytes]] = collections.deque()
        self._queued = 0
        self._ready = asyncio.Event()
        self._free_at = 0.0  # loop time the line finishes what it is sending

    def put(self, frame: bytes) -> bool:
        if self._queued + len(frame) > self.limit_bytes:
            self.stats.dropped_frames += 1
            self.stats.dropped_bytes += len(frame)
            return False
        self._queue.append((self.clock(), frame))
        self._queued += len(frame)
        self._ready.set()
        return True

    async def run(self) -> None:
        while True:
            while not self._queue:
                self._ready.clear()
                await self._ready.wait()
            arrived, frame = self._queue[0]
            if self.bytes_per_s is not None:
                # The line's own schedule: a frame starts when it arrived or when the one
                # before it was through, whichever is later; a late wake-up (a busy CPU, a
                # clock that moves in steps) does not lower the rate.
                self._free_at = max(arrived, self._free_at) + len(frame) / self.bytes_per_s
                while (ahead := self._free_at - self.clock()) > 0:
                    await asyncio.sleep(ahead / self.time_scale)
            self._queue.popleft()
            self._queued -= len(frame)
            self.deliver(frame)
            s = self.stats
            t = self.clock()
            s.frames += 1
            s.bytes += len(frame)
            s.first_at = t if s.first_at is None else s.first_at
            s.last_at = t
            s.log.append((t, len(frame)))


class _Udp(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes], object]) -> None:
        self.on_datagram = on_datagram

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.on_datagram(data)

    def error_received(self, exc: Exception) -> None:
        pass  # the vehicle is not (yet) listening: a radio whose other end is off


class SerialBridge:
    """A pty whose slave side is a serial device relayed to the UDP vehicle at
    ``host:port``. ``baud`` sets the line's rate (``throttle=False``: no limit) in seconds of
    ``clock`` (default: the wall clock times ``time_scale``, the vehicles' speedup; ``clock``
    must run about ``time_scale`` times faster than the wall clock), ``buffer_s`` bounds each
    queue in seconds of line time. ``async with SerialBridge(...) as b: b.device, b.url``."""

    def __init__(
        self,
        host: str,
        port: int,
        *,
        baud: int = 57600,
        time_scale: float = 1.0,
        buffer_s: float = 1.0,
        throttle: bool = True,
        clock: Callable[[], float] | None = None,
    ) -> None:
        if baud <= 0 or time_scale <= 0 or buffer_s <= 0:
            raise ValueError("baud, time_scale and buffer_s must be > 0")
        self.host, self.port, self.baud = host, port, baud
        self.time_scale = time_scale
        if clock is None:

            def clock() -> float:
                return time.monotonic() * time_scale

        self.clock = clock
        rate = baud / 10.0 if throttle else None
        limit = max(512, int(buffer_s * baud / 10.0))
        # vehicle -> ground station, and ground station -> vehicle
        self.down = Line(rate, limit, self._to_pty, clock, time_scale)
        self.up = Line(rate, limit, self._to_udp, clock, time_scale)
        self.pty_dropped_bytes = 0
        self._master = self._slave = -1
        self._udp: asyncio.DatagramTransport | None = None
        self._uplink = bytearray()
        self._pty_out = bytearray()
        self._tasks: list[asyncio.Task[None]] = []
        self.device = ""

    @property
    def url(self) -> str:
        """The ground station's URL for this link (pymavlink form)."""
        return f"{self.device},{self.baud}"

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._master, self._slave = os.openpty()
        # Raw at once: a cooked pty would echo the downlink back as uplink. The bridge keeps
        # the slave open so that the master never sees EIO while no ground station has it.
        tty.setraw(self._slave)
        self.device = os.ttyname(self._slave)
        os.set_blocking(self._master, False)
        self._udp, _ = await loop.create_datagram_endpoint(
            lambda: _Udp(self.down.put), remote_addr=(self.host, self.port)
        )
        loop.add_reader(self._master, self._from_pty)
        self._tasks = [loop.create_task(self.down.run()), loop.create_task(self.up.run())]

    async def stop(self) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        self._tasks = []
        loop = asyncio.get_running_loop()
        if self._master >= 0:
            loop.remove_reader(self._master)
            loop.remove_writer(self._master)
            os.close(self._master)
            os.close(self._slave)
            self._master = self._slave = -1
        if self._udp is not None:
            self._udp.close()
            self._udp = None

    async def __aenter__(self) -> SerialBridge:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    def _from_pty(self) -> None:
        try:
            data = os.read(self._master, 65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: no slave open (cannot happen while the bridge holds it)
            return
        self._uplink += data
        for frame in split_frames(self._uplink):
            self.up.put(frame)

    def _to_udp(self, frame: bytes) -> None:
        if self._udp is not None and not self._udp.is_closing():
            self._udp.sendto(frame)

    def _to_pty(self, frame: bytes) -> None:
        if self._master < 0:
            return
        if self._pty_out:  # the pty is full: nobody is reading the device
            if len(self._pty_out) + len(frame) > 65536:
                self.pty_dropped_bytes += len(frame)
                return
            self._pty_out += frame
            return
        self._pty_out += frame
        self._flush_pty()

    def _flush_pty(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            n = os.write(self._master, self._pty_out)
        except BlockingIOError:
            n = 0
        except OSError:
            n = len(self._pty_out)
            self.pty_dropped_bytes += n
        del self._pty_out[:n]
        if self._pty_out:
            loop.add_writer(self._master, self._flush_pty)
        else:
            loop.remove_writer(self._master)


def _host_port(text: str) -> tuple[str, int]:
    rest = text.split(":", 1)[1] if text.startswith(("udpout:", "udp:")) else text
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise SystemExit(f"serial_bridge: expected udpout:HOST:PORT, got {text!r}")
    return host, int(port)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m sitl_mock.serial_bridge",
        description="Relay between a new pseudo-terminal and a UDP vehicle at a serial line's "
        "speed; prints the device to open as a serial link.",
    )
    p.add_argument("vehicle", help="the vehicle's UDP address, udpout:HOST:PORT")
    p.add_argument("--baud", type=int, default=57600, help="line rate (57600)")
    p.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="vehicle seconds per wall second: the mock's --speedup (1)",
    )
    p.add_argument("--buffer-s", type=float, default=1.0, help="queue bound, line seconds (1)")
    p.add_argument("--unlimited", action="store_true", help="no rate limit (a plain relay)")
    return p


async def _serve(args: argparse.Namespace) -> int:
    host, port = _host_port(args.vehicle)
    bridge = SerialBridge(
        host,
        port,
        baud=args.baud,
        time_scale=args.time_scale,
        buffer_s=args.buffer_s,
        throttle=not args.unlimited,
    )
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    async with bridge:
        speed = "unlimited" if args.unlimited else f"{args.baud} baud x{args.time_scale:g}"
        print(f"serial_bridge: {bridge.device} <-> udp {host}:{port} ({speed})", flush=True)
        print(f"  url {bridge.url}", flush=True)
        await stop.wait()
    down, up = bridge.down.stats, bridge.up.stats
    print(
        f"serial_bridge: stopped; down {down.bytes} B ({down.dropped_frames} frames dropped), "
        f"up {up.bytes} B ({up.dropped_frames} dropped)",
        flush=True,
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.baud <= 0 or args.time_scale <= 0 or args.buffer_s <= 0:
        print("serial_bridge: --baud, --time-scale and --buffer-s must be > 0", file=sys.stderr)
        return 2
    return asyncio.run(_serve(args))


if __name__ == "__main__":
    raise SystemExit(main())

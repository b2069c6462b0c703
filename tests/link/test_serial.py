"""Serial links over real pseudo-terminals (no stand-in for pyserial or the tty layer): the
transport's errors, its non-blocking writes and its reopening of a device that went away, and
the pty-to-UDP bridge of sitl_mock that gives a pty a serial line's bandwidth."""

from __future__ import annotations

import asyncio
import contextlib
import errno
import os
import socket
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.cli.main import main
from gcs_alliance.errors import EXIT_BAD_INPUT, LinkError
from gcs_alliance.link.transports import SerialTransport, serial_open_error
from gcs_alliance.link.urls import parse_url
from sitl_mock.serial_bridge import SerialBridge, split_frames

pytestmark = pytest.mark.network


def _heartbeat(sysid: int = 1, seq: int = 0) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    mav.seq = seq
    return bytes(mavlink.MAVLink_heartbeat_message(2, 3, 1, 0, 4, 3).pack(mav))


async def _until(cond: Callable[[], bool], timeout: float, what: str) -> None:
    async with asyncio.timeout(timeout):
        while not cond():
            await asyncio.sleep(0.01)
    assert cond(), what


def _sink(into: bytearray) -> Callable[[bytes, object], None]:
    return lambda data, _peer: into.extend(data)


# --- frames ---------------------------------------------------------------------------------


def test_split_frames_cuts_whole_frames_and_skips_garbage() -> None:
    hb = _heartbeat()
    v1 = bytes([0xFE, 9, 0, 1, 1, 0]) + bytes(9) + b"\x00\x00"
    signed = bytes([0xFD, 2, 0x01]) + bytes(7) + b"ab" + b"cc" + bytes(13)
    buf = bytearray(b"\x00junk" + hb + v1 + signed + hb[:5])
    assert split_frames(buf) == [hb, v1, signed]
    assert bytes(buf) == hb[:5]  # the incomplete frame waits for the rest
    buf += hb[5:]
    assert split_frames(buf) == [hb] and not buf


# --- the transport ------------------------------------------------------------------------


async def test_missing_device_says_what_to_do() -> None:
    async with asyncio.timeout(10):
        t = SerialTransport(parse_url("/dev/ttyNOSUCH0,57600"), _sink(bytearray()))
        with pytest.raises(LinkError) as info:
            await t.open()
        text = str(info.value)
        assert "no such serial device /dev/ttyNOSUCH0" in text and "plugged in" in text
        assert "ls /dev/serial/by-id/" in text and "\n" not in text
        assert info.value.exit_code == EXIT_BAD_INPUT


async def test_a_busy_device_is_refused_and_named() -> None:
    async with asyncio.timeout(10):
        master, slave = os.openpty()
        name = os.ttyname(slave)
        first = SerialTransport(parse_url(f"{name},57600"), _sink(bytearray()))
        second = SerialTransport(parse_url(f"serial://{name}:57600"), _sink(bytearray()))
        try:
            await first.open()
            with pytest.raises(LinkError) as info:
                await second.open()
            assert f"{name} is in use by another program" in str(info.value)
            assert f"fuser -v {name}" in str(info.value)
        finally:
            first.close()
            os.close(master)
            os.close(slave)


async def test_not_a_serial_device() -> None:
    async with asyncio.timeout(10):
        t = SerialTransport(parse_url("/dev/null,57600"), _sink(bytearray()))
        with pytest.raises(LinkError, match="/dev/null is not a serial device"):
            await t.open()


def test_permission_and_baud_errors_say_what_to_do() -> None:
    url = parse_url("/dev/ttyUSB0,57601")
    denied = serial_open_error(url, OSError(errno.EACCES, "Permission denied"))
    assert "permission denied on /dev/ttyUSB0" in str(denied) and "dialout" in str(denied)
    refused = serial_open_error(url, OSError(errno.EINVAL, "Invalid argument"))
    assert "refused baud rate 57601" in str(refused) and "57600, 115200" in str(refused)
    # pyserial's own wording carries the errno in its text
    wrapped = serial_open_error(url, OSError("could not open port: [Errno 16] Device busy"))
    assert "in use by another program" in str(wrapped)


def test_status_on_a_missing_device_is_exit_2_without_traceback(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["status", "/dev/ttyNOSUCH0,57600", "--once", "--wait", "1"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "no such serial device /dev/ttyNOSUCH0" in err and "Traceback" not in err


async def test_writes_never_block_and_are_bounded_while_nobody_reads() -> None:
    async with asyncio.timeout(10):
        master, slave = os.openpty()
        name = os.ttyname(slave)
        t = SerialTransport(parse_url(f"{name},57600"), _sink(bytearray()))
        await t.open()
        try:
            frame = _heartbeat()
            t0 = time.perf_counter()
            results = [t.send(frame) for _ in range(2000)]  # 42 kB, far more than a pty holds
            assert time.perf_counter() - t0 < 0.5  # no blocking write anywhere
            assert results[0] and not results[-1] and t.dropped_bytes > 0
            # once the other end reads, what was buffered flows out
            os.set_blocking(master, False)
            got = bytearray()

            def read() -> bool:
                with contextlib.suppress(BlockingIOError):
                    got.extend(os.read(master, 65536))
                return len(got) >= sum(results) * len(frame)

            await _until(read, 10.0, "the buffered frames reach the other end")
            assert bytes(got[: len(frame)]) == frame
        finally:
            t.close()
            os.close(master)
            os.close(slave)


async def test_a_device_that_goes_away_is_reopened_when_it_comes_back(tmp_path: Path) -> None:
    """A USB radio unplugged and plugged in again: its /dev/serial/by-id link points to the
    new device node; the transport reopens it by name (a symlink to one pty, then another)."""
    async with asyncio.timeout(10):
        link = tmp_path / "radio"
        m1, s1 = os.openpty()
        link.symlink_to(os.ttyname(s1))
        got = bytearray()
        t = SerialTransport(parse_url(f"{link},57600"), _sink(got), retry_s=0.05)
        await t.open()
        runner = asyncio.get_running_loop().create_task(t.run())
        m2 = s2 = -1
        try:
            os.write(m1, b"before")
            await _until(lambda: bytes(got) == b"before", 5.0, "data through the first device")
            os.close(m1)
            os.close(s1)  # unplugged: the transport's reads fail (EIO)
            m1 = s1 = -1
            await _until(lambda: t._port is None, 5.0, "the lost device is closed, not polled")
            m2, s2 = os.openpty()
            link.unlink()
            link.symlink_to(os.ttyname(s2))
            await _until(lambda: t._port is not None, 5.0, "reopened by its name")
            os.write(m2, b"after")
            await _until(lambda: bytes(got) == b"beforeafter", 5.0, "data through the new device")
            assert t.send(b"up")
            os.set_blocking(m2, False)
            back = bytearray()

            def read_back() -> bool:
                with contextlib.suppress(BlockingIOError):
                    back.extend(os.read(m2, 16))
                return bytes(back) == b"up"

            await _until(read_back, 5.0, "and back")
        finally:
            runner.cancel()
            with pytest.raises(asyncio.CancelledError):
                await runner
            for fd in (m1, s1, m2, s2):
                if fd >= 0:
                    os.close(fd)


# --- the bridge ---------------------------------------------------------------------------


async def test_bridge_relays_frames_and_clocks_them_at_the_baud_rate() -> None:
    """A UDP 'vehicle' floods the bridge; what reaches the serial side comes at 57600 baud
    (5760 B/s), the excess is dropped at the queue bound; uplink frames reach the vehicle."""
    async with asyncio.timeout(10):
        vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        vehicle.bind(("127.0.0.1", 0))
        vehicle.setblocking(False)
        loop = asyncio.get_running_loop()
        async with SerialBridge("127.0.0.1", vehicle.getsockname()[1], baud=57600) as bridge:
            got = bytearray()
            t = SerialTransport(parse_url(bridge.url), _sink(got))
            await t.open()
            try:
                hb = _heartbeat(255)
                assert t.send(hb)
                async with asyncio.timeout(5):
                    data, addr = await loop.sock_recvfrom(vehicle, 1024)
                assert data == hb  # one frame, one datagram
                frame = _heartbeat(1)
                stop = False

                async def flood() -> None:  # ~2x the line: 2 x 5760 B/s in 21-byte frames
                    while not stop:
                        for _ in range(11):
                            vehicle.sendto(frame, addr)
                        await asyncio.sleep(0.02)

                flooding = loop.create_task(flood())
                await _until(lambda: len(got) >= 1000, 5.0, "the first bytes")
                start, t0 = len(got), time.monotonic()
                await _until(lambda: len(got) - start >= 11520, 10.0, "2 s of line time")
                rate = (len(got) - start) / (time.monotonic() - t0)
                stop = True
                await flooding
                assert 0.85 * 5760 <= rate <= 1.05 * 5760, rate
                assert bridge.down.stats.dropped_frames > 0
                assert bridge.down.stats.rate() <= 5760 * 1.05
                assert got[: len(frame)] == frame
            finally:
                t.close()
        vehicle.close()

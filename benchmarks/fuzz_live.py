"""Fuzzed frames into a LIVE ground station over UDP (issue 11 acceptance: 1,000,000 fuzzed frames
incl. 400,000 distinct unknown ids into ``status`` and into ``run``: no crash, RSS growth < 10 MB,
every frame counted).

A fake vehicle (sysid 7 of ``bench_fuzz``) listens on an ephemeral loopback port; the ground
station, a real ``gcs-alliance status`` or ``gcs-alliance run`` process, is given
``udpout:127.0.0.1:PORT`` for it and sends first, which tells the fake vehicle where it is. The
fake vehicle answers with a heartbeat (so that it is discovered), then the fuzzed datagrams of
``bench_fuzz.fuzzed`` (40 % unknown ids, each once; the rest ATTITUDE and position messages with
random payloads), paced at ``rate`` frames per second. The ground station's RSS is read from
``/proc/PID/status`` after a warm-up and after the last datagram was read (its socket's receive
queue empty in ``/proc/net/udp``); the frames the kernel dropped because that queue was full are
that socket's ``drops`` there. So "every frame counted" is exact: what the ground station shows
for the link (``status``' link line, ``run``'s summary.json ``gcs.links``) is every datagram
sent less the kernel's drops.

Used by ``benchmarks/bench_fuzz.py --live`` (1 M) and ``tests/e2e/test_fuzz_live.py`` (fewer).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import signal
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from benchmarks.bench_fuzz import SYSID, fuzzed
from sitl_mock.loopback import LoopbackPeer

Address = tuple[str, int]
ROOT = Path(__file__).resolve().parents[1]


def rss_bytes(pid: int) -> int:
    """The resident set of process ``pid`` (``VmRSS`` of /proc/PID/status), bytes."""
    text = Path(f"/proc/{pid}/status").read_text()
    m = re.search(r"^VmRSS:\s+(\d+) kB", text, re.MULTILINE)
    if m is None:
        raise RuntimeError(f"no VmRSS for process {pid}")
    return int(m.group(1)) * 1024


def udp_socket_state(port: int) -> tuple[int, int]:
    """(receive queue bytes, datagrams dropped) of the IPv4 UDP socket bound to 127.0.0.1:port
    (/proc/net/udp: ``rx_queue`` and ``drops``, the datagrams the kernel dropped because the
    socket's queue was full)."""
    want = f"0100007F:{port:04X}"
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        if f[1] == want:
            return int(f[4].split(":")[1], 16), int(f[-1])
    raise RuntimeError(
        f"no UDP socket on 127.0.0.1:{port} in /proc/net/udp: the ground station ended (for "
        "run: before the fuzzing did; a faster --rate or a slower --speedup)"
    )


class _Proto(asyncio.DatagramProtocol):
    def __init__(self, owner: FakeVehicle) -> None:
        self.owner = owner

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.owner.on_gcs(data, (addr[0], addr[1]))


@dataclass
class FakeVehicle(LoopbackPeer):
    """A vehicle that only talks: it learns the ground station's address from its first datagram
    and sends it a heartbeat and fuzzed frames."""

    transport: asyncio.DatagramTransport | None = None
    gcs: Address | None = None
    heard: asyncio.Event = field(default_factory=asyncio.Event)
    sent: int = 0  # datagrams sent to the ground station, the heartbeats included
    received: int = 0

    async def __aenter__(self) -> FakeVehicle:
        loop = asyncio.get_running_loop()
        self.transport, _ = await loop.create_datagram_endpoint(
            lambda: _Proto(self), local_addr=("127.0.0.1", 0)
        )
        return self

    async def __aexit__(self, *exc: object) -> None:
        if self.transport is not None:
            self.transport.close()

    def on_gcs(self, data: bytes, addr: Address) -> None:
        self.received += 1
        if self.gcs is None:
            self.gcs = addr
            self.heard.set()

    def heartbeat(self) -> None:
        mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=1)
        self._send(mavlink.MAVLink_heartbeat_message(2, 3, 129, 4, 4, 3).pack(mav))

    def _send(self, datagram: bytes) -> None:
        assert self.transport is not None and self.gcs is not None
        self.transport.sendto(datagram, self.gcs)
        self.sent += 1

    async def send(self, datagrams: Iterable[bytes], rate_hz: float, chunk: int = 100) -> int:
        """Send ``datagrams`` at ``rate_hz`` on average (``chunk`` at a time); how many."""
        loop = asyncio.get_running_loop()
        t0, n = loop.time(), 0
        for d in datagrams:
            self._send(d)
            n += 1
            if n % chunk == 0:
                await asyncio.sleep(max(0.0, t0 + n / rate_hz - loop.time()))
        return n

    async def drained(self, timeout_s: float) -> int:
        """Wait until the ground station's socket has read everything queued; its drops."""
        assert self.gcs is not None
        async with asyncio.timeout(timeout_s):
            while True:
                queued, drops = udp_socket_state(self.gcs[1])
                if queued == 0:
                    return drops
                await asyncio.sleep(0.05)


@dataclass
class Fuzzed:
    """What one live fuzzing measured."""

    sent: int = 0  # datagrams to the ground station (heartbeat, warm-up and fuzzed)
    unknown_sent: int = 0  # of them, unknown ids
    kernel_drops: int = 0
    rss_before: int = 0
    rss_after: int = 0
    seconds: float = 0.0
    counted: dict[str, int] = field(default_factory=dict)  # what the ground station shows

    @property
    def rss_growth_mb(self) -> float:
        return (self.rss_after - self.rss_before) / 2**20

    @property
    def accounted(self) -> bool:
        """Every datagram sent is a frame the ground station counted, or a kernel drop."""
        got = self.counted.get("rx_frames", -1) + self.counted.get("rx_malformed", 0)
        return got + self.kernel_drops == self.sent

    def as_dict(self) -> dict[str, float]:
        return {
            "sent": self.sent,
            "unknown_sent": self.unknown_sent,
            "kernel_drops": self.kernel_drops,
            **{f"gcs_{k}": v for k, v in self.counted.items()},
            "rss_before_mb": self.rss_before / 2**20,
            "rss_growth_mb": self.rss_growth_mb,
            "seconds": self.seconds,
            "frames_per_s": self.sent / self.seconds if self.seconds else 0.0,
        }


async def _fuzz(
    fake: FakeVehicle, pid: int, frames: int, seed: int, rate_hz: float, warm: int
) -> Fuzzed:
    """Heartbeat, warm-up, RSS, the fuzzed frames, RSS once all were read (the ground station
    is process ``pid``)."""
    out = Fuzzed()
    fake.heartbeat()
    await fake.send(fuzzed(warm, seed), rate_hz)
    await fake.drained(60.0)
    out.rss_before = rss_bytes(pid)
    t0 = time.perf_counter()
    await fake.send(fuzzed(frames, seed, start=warm), rate_hz)
    out.kernel_drops = await fake.drained(120.0)
    out.seconds = time.perf_counter() - t0
    out.rss_after = rss_bytes(pid)
    out.sent = fake.sent
    out.unknown_sent = sum(1 for i in range(warm + frames) if i % 5 < 2)
    return out


_LINK_LINE = re.compile(
    r"link \d+ (?P<url>\S+): rx (?P<total>\d+) frames: (?P<known>\d+) known, "
    r"(?P<unknown>\d+) unknown ids, (?P<malformed>\d+) malformed; dropped (?P<rejected>\d+) "
    r"rejected, (?P<impostor>\d+) impostor, (?P<unrouted>\d+) unrouted"
)


def parse_link_lines(text: str, url: str) -> dict[str, int]:
    """The last link line ``status`` printed for ``url``, as counters."""
    found = [m for m in _LINK_LINE.finditer(text) if m.group("url") == url]
    if not found:
        raise RuntimeError(f"status printed no link line for {url}:\n{text[-2000:]}")
    m = found[-1]
    known, unknown = int(m.group("known")), int(m.group("unknown"))
    return {
        "rx_frames": known + unknown,
        "rx_malformed": int(m.group("malformed")),
        "rx_unknown": unknown,
        "rx_rejected": int(m.group("rejected")),
        "rx_impostor": int(m.group("impostor")),
        "rx_unrouted": int(m.group("unrouted")),
    }


async def fuzz_status(
    frames: int, seed: int = 11, rate_hz: float = 20_000.0, warm: int = 5_000
) -> Fuzzed:
    """``frames`` fuzzed frames into a live ``gcs-alliance status`` (ended by SIGINT, after
    which it prints its link lines)."""
    async with FakeVehicle() as fake:
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "gcs_alliance", "status", fake.url, "--no-request",
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE, cwd=ROOT,
        )  # fmt: skip
        try:
            async with asyncio.timeout(60.0):
                await fake.heard.wait()
            result = await _fuzz(fake, proc.pid, frames, seed, rate_hz, warm)
            proc.send_signal(signal.SIGINT)
            async with asyncio.timeout(60.0):
                stdout, stderr = await proc.communicate()
        finally:
            if proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()
    text = stdout.decode(errors="replace")
    if proc.returncode != 130 or "Traceback" in stderr.decode(errors="replace"):
        raise RuntimeError(f"status ended {proc.returncode}: {stderr.decode()[-2000:]}")
    result.counted = parse_link_lines(text, fake.url)
    return result


async def fuzz_run(
    frames: int,
    out: Path,
    seed: int = 11,
    rate_hz: float = 20_000.0,
    warm: int = 5_000,
    speedup: float = 20.0,
    mission: Path = ROOT / "configs" / "copters_five.yaml",
) -> tuple[Fuzzed, dict[str, Any]]:
    """``frames`` fuzzed frames into a live ``gcs-alliance run`` flying ``mission`` on a mock
    (its own process) at ``speedup``; the fuzzing must end before the mission does. Returns the
    measure and the run's summary.json."""
    py = (sys.executable, "-m")
    mock = await asyncio.create_subprocess_exec(
        *py, "sitl_mock", "--mission", str(mission), "--base-port", "0", "--speedup",
        str(speedup), "--quiet", stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    gcs = None
    try:
        async with FakeVehicle() as fake:
            assert mock.stdout is not None
            urls: list[str] = []
            async with asyncio.timeout(60.0):
                while len(urls) < 5:
                    line = (await mock.stdout.readline()).decode()
                    if not line:
                        raise RuntimeError("the mock ended before printing its URLs")
                    urls += re.findall(r"pymavlink (udpout:\S+)", line)
            gcs = await asyncio.create_subprocess_exec(
                *py, "gcs_alliance", "run", "--mission", str(mission), *urls, fake.url,
                "--position-source", "local", "--out", str(out), "--no-ui", "--no-plots",
                stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE, cwd=ROOT,
            )  # fmt: skip
            assert gcs.stderr is not None
            log: list[str] = []
            async with asyncio.timeout(180.0):  # the mission flies: fuzz it from now on
                await fake.heard.wait()
                while not re.search(r"phase 2/\d", log[-1] if log else ""):
                    line = (await gcs.stderr.readline()).decode(errors="replace")
                    if not line:
                        raise RuntimeError("run ended before flying:\n" + "".join(log[-30:]))
                    log.append(line)
            result = await _fuzz(fake, gcs.pid, frames, seed, rate_hz, warm)
            if gcs.returncode is not None:
                raise RuntimeError("the run ended before the fuzzing did (slow it down)")
            async with asyncio.timeout(600.0):
                _, rest = await gcs.communicate()
            err = "".join(log) + rest.decode(errors="replace")
            if gcs.returncode != 0 or "Traceback" in err:
                raise RuntimeError(f"run ended {gcs.returncode}: {err[-3000:]}")
            summary = json.loads((out / "summary.json").read_text())
            result.counted = dict(summary["gcs"]["links"][fake.url])
    finally:
        for p in (gcs, mock):
            if p is not None and p.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
                await p.wait()
    return result, summary

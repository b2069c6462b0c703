"""Fuzzed frames into the ground station (issue 11 acceptance: 1,000,000 fuzzed frames incl.
400,000 distinct unknown message ids: no crash, RSS growth < 10 MB, every frame counted).

A vehicle (sysid 7) is discovered, then the link layer's receive path (from the transport's
sink, as in bench_ingest, so that no frame is lost to a socket buffer and the count is exact)
takes ``--frames`` one-frame datagrams from it, seeded: 40 % carry a message id the dialect does
not know, each id once (100,000 upwards); the others are ATTITUDE, LOCAL_POSITION_NED or
GLOBAL_POSITION_INT with random payload bytes (NaN, inf, huge and plain values among them), all
with a valid CRC, so that they reach the decoder, the fleet state and the telemetry guard. Every
frame must be counted exactly once (unknown, by type, or malformed), the counters and the
dispatch table must stay bounded, and the process's RSS growth is reported against the 10 MB
bound (after a warm-up of 20,000 frames, so that the first allocations of each path are in the
baseline). A baseline in the same run: the bare ``parse_buffer`` loop over the same frames.

``--live``: the same frames over real UDP into a live ``gcs-alliance status`` process and into a
live ``gcs-alliance run`` flying copters_five on the mock (``benchmarks/fuzz_live.py``): RSS of
the ground station's process from /proc, every frame counted in what it shows less the
kernel's drops for its socket (/proc/net/udp), paced at ``--rate`` frames per second.

``python -m benchmarks.bench_fuzz [--frames 1000000] [--seed 11] [--live [--rate HZ]]``
"""

from __future__ import annotations

import argparse
import asyncio
import os
import random
import sys
import time
from collections.abc import Iterator

import psutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator.mavcrc import x25crc

from benchmarks.bench_ingest import _NullTransport
from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link.transports import SINGLE_PEER, Sink, Transport
from gcs_alliance.link.urls import LinkUrl

SYSID = 7
UNKNOWN_FROM = 100_000
RSS_BOUND_MB = 10.0


def _recrc(frame: bytearray) -> bytes:
    n = frame[1]
    msgid = int.from_bytes(frame[7:10], "little")
    crc = x25crc(bytes(frame[1 : 10 + n]))
    extra = mavlink.mavlink_map[msgid].crc_extra if msgid in mavlink.mavlink_map else 0
    crc.accumulate(bytes([extra]))
    frame[10 + n : 12 + n] = crc.crc.to_bytes(2, "little")
    return bytes(frame)


def fuzzed(frames: int, seed: int, start: int = 0) -> Iterator[bytes]:
    """``frames`` fuzzed datagrams (see the module docstring), numbered from ``start``."""
    rng = random.Random(seed + start)
    mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=1)
    templates = [
        mavlink.MAVLink_attitude_message(0, 0, 0, 0.1, 0, 0, 0).pack(mav),
        mavlink.MAVLink_local_position_ned_message(0, 1, 2, -50, 0, 0, 0).pack(mav),
        mavlink.MAVLink_global_position_int_message(0, 473977420, 85455940, 1, 1, 0, 0, 0, 0).pack(
            mav
        ),
    ]
    for i in range(start, start + frames):
        frame = bytearray(templates[i % 3])
        frame[4] = i & 0xFF  # sequence
        if i % 5 < 2:  # 40 %: an id the dialect does not know, each once
            frame[7:10] = (UNKNOWN_FROM + i).to_bytes(3, "little")
        else:
            n = frame[1]
            frame[10 : 10 + n] = rng.randbytes(n)
        yield _recrc(frame)


async def run(frames: int, seed: int) -> dict[str, float]:
    sinks: list[Sink] = []

    def factory(url: LinkUrl, sink: Sink) -> Transport:
        sinks.append(sink)
        return _NullTransport(url, sink)

    proc = psutil.Process(os.getpid())
    cfg = NetworkConfig(request_telemetry=False)
    async with Network(cfg, transport_factory=factory) as net:
        link = await net.add_link("udpin:127.0.0.1:0")
        sink = sinks[0]
        hb = mavlink.MAVLink_heartbeat_message(2, 3, 129, 4, 4, 3)
        sink(hb.pack(mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=1)), SINGLE_PEER)
        assert len(net.fleet) == 1
        c = link.counters

        def counted() -> int:
            known = sum(v for k, v in c.rx_by_type.items() if k != "HEARTBEAT")
            return c.rx_unknown + known + c.rx_malformed

        warm = 20_000
        for d in fuzzed(warm, seed):
            sink(d, SINGLE_PEER)
        rss0 = proc.memory_info().rss
        base, unknown0 = counted(), c.rx_unknown
        t0 = time.perf_counter()
        for d in fuzzed(frames, seed, start=warm):
            sink(d, SINGLE_PEER)
        elapsed = time.perf_counter() - t0
        growth = proc.memory_info().rss - rss0
        guard = net.fleet.get(SYSID).guard
        out = {
            "frames": float(frames),
            "counted": float(counted() - base),
            "unknown_ids": float(c.rx_unknown - unknown0),
            "types_counted": float(len(c.rx_by_type)),
            "dispatch_entries": float(len(net._dispatch)),
            "bad_data": float(guard.bad_data),
            "clock_outliers": float(guard.clock_outliers),
            "rss_growth_mb": growth / 2**20,
            "frames_per_s": frames / elapsed,
            "seconds": elapsed,
        }
    bare = mavlink.MAVLink(None)
    bare.robust_parsing = True
    t0 = time.perf_counter()
    for d in fuzzed(min(frames, 200_000), seed, start=warm):
        bare.parse_buffer(d)
    out["bare_frames_per_s"] = min(frames, 200_000) / (time.perf_counter() - t0)
    return out


def live(frames: int, seed: int, rate_hz: float, speedup: float) -> None:
    """The ``--live`` benchmark: into ``status``, then into ``run``."""
    import tempfile
    from pathlib import Path

    from benchmarks.fuzz_live import fuzz_run, fuzz_status

    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    ok = True
    for name in ("status", "run"):
        if name == "status":
            r = asyncio.run(fuzz_status(frames, seed, rate_hz))
        else:
            with tempfile.TemporaryDirectory() as tmp:
                r, summary = asyncio.run(
                    fuzz_run(frames, Path(tmp), seed, rate_hz, speedup=speedup)
                )
            print(f"  run: mission completed {summary.get('mission_completed')}")
        print(f"{name}:")
        for k, v in r.as_dict().items():
            print(f"  {k:18s} {v:,.2f}")
        good = r.accounted and r.rss_growth_mb < RSS_BOUND_MB
        if r.kernel_drops == 0:  # then each unknown id sent is one counted
            good &= r.counted["rx_unknown"] == r.unknown_sent
        print(f"  {'OK' if good else 'FAILED'}: every frame counted (sent = counted + kernel "
              f"drops), RSS growth < {RSS_BOUND_MB:g} MB")  # fmt: skip
        ok &= good
    if not ok:
        raise SystemExit(1)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--live", action="store_true", help="into live status and run processes")
    p.add_argument(
        "--rate", type=float, default=12_000.0,
        help="--live: frames per second (12,000: none dropped by the kernel on 2 cores)",
    )  # fmt: skip
    p.add_argument(
        "--speedup", type=float, default=1.0,
        help="--live: the mock's, for run (the mission must outlast the fuzzing: ~200 s at 1x)",
    )  # fmt: skip
    args = p.parse_args(argv if argv is not None else [])
    if args.live:
        live(args.frames, args.seed, args.rate, args.speedup)
        return
    r = asyncio.run(run(args.frames, args.seed))
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    for k, v in r.items():
        print(f"  {k:18s} {v:,.2f}")
    ok = (
        r["counted"] == r["frames"]
        and r["unknown_ids"] == round(0.4 * r["frames"])
        and r["types_counted"] < 10
        and r["rss_growth_mb"] < RSS_BOUND_MB
    )
    print("OK: every frame counted once, counters bounded, RSS growth < 10 MB" if ok else "FAILED")
    if not ok:
        raise SystemExit(1)


if __name__ == "__main__":
    main(sys.argv[1:])

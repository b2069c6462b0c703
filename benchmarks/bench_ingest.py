"""Ground-station telemetry ingest rate (issue 4 acceptance: >= 0.7 x a bare pymavlink loop).

The same datagrams (one MAVLink frame each, as a mock or an autopilot sends them) go through

1. the **bare loop**: ``MAVLink.parse_buffer`` of one pymavlink parser, results discarded;
2. **ours**: the link layer's receive path, from the transport's sink: per-peer parser (with
   its one-frame-datagram fast path into pymavlink's ``decode``), malformed check, counters
   per type, routing by sysid to the vehicle, the record of the last message of its type with
   the receive time (the fleet state), the dispatch table;
3. ours with the fast path off (every datagram through ``parse_buffer``, like the bare loop);
4. ours with the ``.tlog`` writer on (every frame also written to a file);
5. ours with MAVLink 2 signing on (the same telemetry signed by pymavlink with the key: every
   frame's signature and timestamp checked, docs/signing.md).

Rates are frames per second of one core; each variant runs ``--repeats`` times, interleaved;
the table gives the best run of each (the least disturbed) and the median over the repeats of
the ratio to the bare loop of the same repeat (robust to other jobs sharing the cores).
Also: ``Fleet.snapshot`` time for all vehicles.

Over a real socket (``--socket-s``, 0 to skip): a sender process blasts the same datagrams at
127.0.0.1 for that long, first at a bare asyncio datagram endpoint that calls ``parse_buffer`` on
each datagram, then at a Network's ``udpin`` link; the receiver's rate (frames taken in per second)
is its ceiling, since the sender outruns both (the kernel drops the excess).

``python -m benchmarks.bench_ingest [--vehicles 100] [--frames 200000] [--repeats 5]``
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link.signing import SigningKey, timestamp_at
from gcs_alliance.link.transports import SINGLE_PEER, Peer, Sink, Transport
from gcs_alliance.link.urls import LinkUrl

# telemetry mix per vehicle per "tick": the control loop's streams (docs/mavlink.md, Telemetry)
_MIX = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE", "LOCAL_POSITION_NED",
        "ATTITUDE", "HEARTBEAT", "SYS_STATUS")  # fmt: skip


KEY = SigningKey(bytes(range(32)))


def telemetry(vehicles: int, frames: int, signed: bool = False) -> list[bytes]:
    """``frames`` datagrams of one frame each from ``vehicles`` sysids, round-robin; signed
    with :data:`KEY` by pymavlink if ``signed``."""
    mavs = [mavlink.MAVLink(None, srcSystem=s, srcComponent=1) for s in range(1, vehicles + 1)]
    if signed:
        for mav in mavs:
            mav.signing.secret_key, mav.signing.sign_outgoing = KEY.secret, True
            mav.signing.timestamp = timestamp_at(time.time())
    out: list[bytes] = []
    t = 0
    while len(out) < frames:
        t += 100
        for kind in _MIX:
            for s, mav in enumerate(mavs, start=1):
                if kind == "LOCAL_POSITION_NED":
                    m = mavlink.MAVLink_local_position_ned_message(t, s, -s, -100.0, 12.5, 0.1, 0.0)
                elif kind == "GLOBAL_POSITION_INT":
                    m = mavlink.MAVLink_global_position_int_message(
                        t, 473977420 + s, 85455940 - s, 588000, 100000, 1250, 10, 0, 9000
                    )
                elif kind == "ATTITUDE":
                    m = mavlink.MAVLink_attitude_message(t, 0.01, 0.02, 1.5, 0.0, 0.0, 0.0)
                elif kind == "HEARTBEAT":
                    m = mavlink.MAVLink_heartbeat_message(2, 3, 129, 4, 4, 3)
                else:
                    m = mavlink.MAVLink_sys_status_message(
                        0, 0, 0, 0, 12600, 0, 80, 0, 0, 0, 0, 0, 0
                    )
                out.append(m.pack(mav))
                mav.seq = (mav.seq + 1) % 256
    return out[:frames]


def bare_loop(datagrams: list[bytes]) -> float:
    parse = mavlink.MAVLink(None).parse_buffer
    t0 = time.perf_counter()
    for d in datagrams:
        parse(d)
    return time.perf_counter() - t0


class _NullTransport(Transport):
    async def open(self) -> None:
        pass

    def send(self, data: bytes, peer: Peer | None = None) -> bool:
        return True

    def close(self) -> None:
        pass


async def _ours(
    datagrams: list[bytes],
    vehicles: int,
    tlog: Path | None,
    fast: bool = True,
    key: SigningKey | None = None,
) -> tuple[float, Network]:
    sinks: list[Sink] = []

    def factory(url: LinkUrl, sink: Sink) -> Transport:
        sinks.append(sink)
        return _NullTransport(url, sink)

    cfg = NetworkConfig(request_telemetry=False, tlog_path=tlog, fast_parse=fast, signing_key=key)
    async with Network(cfg, transport_factory=factory) as net:
        await net.add_link("udpin:127.0.0.1:0")
        sink = sinks[0]
        for d in datagrams[: vehicles * len(_MIX)]:  # warm up: every vehicle discovered
            sink(d, SINGLE_PEER)
        assert len(net.fleet) == vehicles, len(net.fleet)
        t0 = time.perf_counter()
        for d in datagrams:
            sink(d, SINGLE_PEER)
        elapsed = time.perf_counter() - t0
    return elapsed, net


def _blast(port: int, datagrams: list[bytes], seconds: float) -> None:
    """Sender process: send the datagrams round-robin at 127.0.0.1:port for ``seconds``."""
    import socket

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", port)
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        for i in range(0, len(datagrams), 1000):
            for d in datagrams[i : i + 1000]:
                sock.sendto(d, addr)
            if time.perf_counter() >= end:
                break
    sock.close()


async def _socket_rate(datagrams: list[bytes], seconds: float, ours: bool) -> float:
    import multiprocessing

    loop = asyncio.get_running_loop()
    count = [0]
    if ours:
        net = Network(NetworkConfig(request_telemetry=False))
        await net.__aenter__()
        link = await net.add_link("udpin:127.0.0.1:0")
        assert link.local_address is not None
        port = link.local_address[1]
    else:
        parse = mavlink.MAVLink(None).parse_buffer

        class Bare(asyncio.DatagramProtocol):
            def datagram_received(self, data: bytes, addr: Any) -> None:
                count[0] += len(parse(data) or ())

        transport, _ = await loop.create_datagram_endpoint(Bare, local_addr=("127.0.0.1", 0))
        port = transport.get_extra_info("sockname")[1]
    sender = multiprocessing.get_context("spawn").Process(
        target=_blast, args=(port, datagrams, seconds + 1.0)
    )
    sender.start()
    await asyncio.sleep(0.5)  # the sender is up and the receiver saturated
    start = net.counters["total"]["rx_frames"] if ours else count[0]
    t0 = time.perf_counter()
    await asyncio.sleep(seconds)
    elapsed = time.perf_counter() - t0
    got = (net.counters["total"]["rx_frames"] if ours else count[0]) - start
    sender.join()
    if ours:
        await net.__aexit__(None, None, None)
    else:
        transport.close()
    return got / elapsed


def bare_pack(vehicles: int, rounds: int) -> float:
    """Baseline of the send path: pymavlink builds and packs the same setpoints."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    t0 = time.perf_counter()
    for r in range(rounds):
        for s in range(1, vehicles + 1):
            m = mavlink.MAVLink_set_position_target_local_ned_message(
                r, s, 1, 1, 0x0C07, 0, 0, 0, 12.5, 0.1, 0.0, 0.5, 0.0, 0.0, 0, 0
            )
            m.pack(mav)
            mav.seq = (mav.seq + 1) & 0xFF
    return time.perf_counter() - t0


async def _ours_send(
    vehicles: int, rounds: int, batch: bool = False, key: SigningKey | None = None
) -> float:
    """Ours: ``setpoints.send`` (pure builder + superseded-stream offer) for every vehicle, then
    the writer encodes and hands each to the (null) transport, ``rounds`` times; ``batch``: the
    control loop's ``setpoints.send_batch`` (one numpy pack of the round, sent at once)."""
    sinks: list[Sink] = []

    def factory(url: LinkUrl, sink: Sink) -> Transport:
        sinks.append(sink)
        return _NullTransport(url, sink)

    cfg = NetworkConfig(request_telemetry=False, signing_key=key)
    async with Network(cfg, transport_factory=factory) as net:
        link = await net.add_link("udpout:127.0.0.1:9")
        for d in telemetry(vehicles, vehicles * len(_MIX), signed=key is not None):
            sinks[0](d, SINGLE_PEER)
        keys = [v.key for v in net.fleet]
        await asyncio.sleep(0)
        t0 = time.perf_counter()
        values = np.zeros((len(keys), 11))
        values[:, 3:5], values[:, 6] = (12.5, 0.1), 0.5
        for _ in range(rounds):
            if batch:
                net.setpoints.send_batch(keys, values, type_mask=0x0C07)
                continue
            for k in keys:
                net.setpoints.send(k, velocity=(12.5, 0.1, 0.0), acceleration=(0.5, 0.0, 0.0))
            await asyncio.sleep(0)  # the writer drains the round
        elapsed = time.perf_counter() - t0
        assert link.counters.tx_by_type["SET_POSITION_TARGET_LOCAL_NED"] == rounds * vehicles
    return elapsed


def snapshot_time(net: Network, vehicles: int) -> float:
    refs = list(range(1, vehicles + 1))
    now = net.now()
    best = float("inf")
    for _ in range(20):
        t0 = time.perf_counter()
        net.fleet.snapshot(refs, now)
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=100)
    ap.add_argument("--frames", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--socket-s", type=float, default=3.0)
    args = ap.parse_args([] if argv is None else argv)
    datagrams = telemetry(args.vehicles, args.frames)
    signed = telemetry(args.vehicles, args.frames, signed=True)
    n = len(datagrams)
    names = ("bare", "ours", "ours-nofast", "ours+tlog", "ours+signing")
    times: dict[str, list[float]] = {k: [] for k in names}
    net: Network | None = None
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            times["bare"].append(bare_loop(datagrams))
            elapsed, net = asyncio.run(_ours(datagrams, args.vehicles, None))
            times["ours"].append(elapsed)
            elapsed, _ = asyncio.run(_ours(datagrams, args.vehicles, None, fast=False))
            times["ours-nofast"].append(elapsed)
            elapsed, _ = asyncio.run(_ours(datagrams, args.vehicles, Path(tmp) / f"{r}.tlog"))
            times["ours+tlog"].append(elapsed)
            elapsed, snet = asyncio.run(_ours(signed, args.vehicles, None, key=KEY))
            assert snet.counters["total"]["rx_frames"] >= n, snet.counters["total"]
            times["ours+signing"].append(elapsed)
    assert net is not None
    rates = {k: n / min(v) for k, v in times.items()}
    ratio = {
        k: statistics.median(b / t for b, t in zip(times["bare"], v, strict=True))
        for k, v in times.items()
    }
    counters = net.counters["total"]
    assert counters["rx_malformed"] == 0
    snap = snapshot_time(net, args.vehicles)
    print(f"{n} datagrams (one frame each) from {args.vehicles} vehicles; best of {args.repeats}")
    print("| receive path | frames/s (best) | ratio to bare loop: best / median |")
    print("|---|---:|---:|")
    for k, label in (
        ("bare", "bare `parse_buffer` loop"),
        ("ours", "ours: datagram -> parse (fast path) -> fleet state"),
        ("ours-nofast", "ours, fast path off (every datagram through `parse_buffer`)"),
        ("ours+tlog", "ours + tlog writer (every frame to a file)"),
        ("ours+signing", "ours, signing on (every frame's signature checked)"),
    ):
        print(f"| {label} | {rates[k]:,.0f} | {rates[k] / rates['bare']:.2f} / {ratio[k]:.2f} |")
    print(f"Fleet.snapshot of {args.vehicles} vehicles: {snap * 1e3:.3f} ms")
    rounds = 200
    sends = rounds * args.vehicles
    pack_t = min(bare_pack(args.vehicles, rounds) for _ in range(3))
    send_t = min(asyncio.run(_ours_send(args.vehicles, rounds)) for _ in range(3))
    batch_t = min(asyncio.run(_ours_send(args.vehicles, rounds, batch=True)) for _ in range(3))
    rates["send-bare"], rates["send-ours"] = sends / pack_t, sends / send_t
    rates["send-batch"] = sends / batch_t
    ssend_t = min(asyncio.run(_ours_send(args.vehicles, rounds, key=KEY)) for _ in range(3))
    sbatch_t = min(
        asyncio.run(_ours_send(args.vehicles, rounds, batch=True, key=KEY)) for _ in range(3)
    )
    rates["send-ours-signed"], rates["send-batch-signed"] = sends / ssend_t, sends / sbatch_t
    print(f"send path, {sends} setpoints (best of 3):")
    print(f"| pymavlink build + pack | {sends / pack_t:,.0f}/s | 1.00 |")
    print(f"| ours: setpoints.send -> writer -> transport | {sends / send_t:,.0f}/s | "
          f"{pack_t / send_t:.2f} |")  # fmt: skip
    print(f"| ours, batch: setpoints.send_batch (control loop) | {sends / batch_t:,.0f}/s | "
          f"{pack_t / batch_t:.2f} |")  # fmt: skip
    print(f"| ours, signed: setpoints.send -> writer -> transport | {sends / ssend_t:,.0f}/s | "
          f"{pack_t / ssend_t:.2f} |")  # fmt: skip
    print(f"| ours, signed batch: setpoints.send_batch | {sends / sbatch_t:,.0f}/s | "
          f"{pack_t / sbatch_t:.2f} |")  # fmt: skip
    print(f"per setpoint, batch: {batch_t / sends * 1e6:.2f} us unsigned, "
          f"{sbatch_t / sends * 1e6:.2f} us signed")  # fmt: skip
    if args.socket_s > 0:
        bare = asyncio.run(_socket_rate(datagrams[:20_000], args.socket_s, ours=False))
        ours = asyncio.run(_socket_rate(datagrams[:20_000], args.socket_s, ours=True))
        rates["socket-bare"], rates["socket-ours"] = bare, ours
        print(f"over UDP 127.0.0.1 ({args.socket_s:g} s, sender in another process):")
        print("| receiver | frames/s | ratio |")
        print("|---|---:|---:|")
        print(f"| asyncio endpoint + `parse_buffer` | {bare:,.0f} | 1.00 |")
        print(f"| Network udpin link -> fleet state | {ours:,.0f} | {ours / bare:.2f} |")
    return {"rates": rates, "median_ratio": ratio, "snapshot_s": snap}


if __name__ == "__main__":
    main(sys.argv[1:])

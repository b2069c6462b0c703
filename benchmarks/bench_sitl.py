"""Benchmark of sitl_mock: simulated seconds per wall second and CPU for N vehicles streaming
LOCAL_POSITION_NED and ATTITUDE at 10 Hz each (plus the 1 Hz HEARTBEAT) to one client.

Two runs per N: as fast as possible (speedup = inf: sim s per wall s, the real-time margin),
and at speedup 1 (CPU% of one core needed to run in real time). The client is a separate
process with one UDP socket that sends a heartbeat to every vehicle's port and counts the
datagrams it gets back. Baseline, measured in the same run: a bare pymavlink loop that builds
and packs the same messages (one sim second of the N-vehicle traffic) with message objects
and ``msg.pack()``, no sockets, no physics; figures are given as ratios against it.

Second table, the other direction: the mock's cost per setpoint received (a ground station's
SET_POSITION_TARGET_LOCAL_NED, velocity + acceleration, one per datagram, through the port's
datagram handler: decode, dispatch, validation, the flight targets), no sockets, against a bare
pymavlink ``parse_buffer`` loop over the same datagrams in the same run. At 1000 vehicles and
10 Hz the mock receives 10,000 of them a second.

Run: ``python -m benchmarks.bench_sitl [--counts 10,100,500,1000] [--seconds 4]``.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import multiprocessing as mp
import socket
import sys
import time
from multiprocessing.connection import Connection

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.physics import Ctrl

RATES = {name: 0.0 for name in (
    "SYS_STATUS", "SYSTEM_TIME", "GPS_RAW_INT", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT",
    "MISSION_CURRENT", "VFR_HUD", "POSITION_TARGET_LOCAL_NED", "POSITION_TARGET_GLOBAL_INT",
    "BATTERY_STATUS", "HOME_POSITION", "EXTENDED_SYS_STATE",
)}  # fmt: skip
RATES.update({"LOCAL_POSITION_NED": 10.0, "ATTITUDE": 10.0, "HEARTBEAT": 1.0})
MSGS_PER_VEHICLE_SIM_S = 21


def client_process(ports: list[int], conn: Connection) -> None:
    """Say hello to every port, then count datagrams until told to stop."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 24)
    s.bind(("127.0.0.1", 0))
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mavlink.MAVLink(None, 255, 190))
    for p in ports:
        s.sendto(hb, ("127.0.0.1", p))
    s.settimeout(0.05)
    count = 0
    conn.send("ready")
    while True:
        if conn.poll():
            msg = conn.recv()
            if msg == "reset":
                count = 0
                conn.send("ok")
                continue
            if msg == "stop":
                conn.send(count)
                return
            if msg == "count":
                conn.send(count)
                continue
        try:
            for _ in range(1000):  # then look at the pipe again
                s.recv(2048)
                count += 1
        except (TimeoutError, BlockingIOError):
            pass


def baseline_sim_rate(n: int) -> float:
    """Sim seconds per wall second of a bare pymavlink pack loop of the same traffic."""
    mavs = [mavlink.MAVLink(None, 1 + i % 255, 1) for i in range(n)]
    t0 = time.perf_counter()
    sim_s = 0
    while time.perf_counter() - t0 < 1.0:
        for step in range(10):
            for i, mav in enumerate(mavs):
                tb = sim_s * 1000 + step * 100
                mavlink.MAVLink_local_position_ned_message(tb, i, 1.0, -10.0, 1.0, 0.0, 0.0).pack(
                    mav
                )
                mavlink.MAVLink_attitude_message(tb, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0).pack(mav)
                if step == 0:
                    mavlink.MAVLink_heartbeat_message(2, 3, 1, 4, 3, 3).pack(mav)
        sim_s += 1
    return sim_s / (time.perf_counter() - t0)


async def run_swarm(n: int, speedup: float, seconds: float) -> dict[str, float]:
    cfg = SwarmConfig(count=n, speedup=speedup, stream_rates=RATES, ready_after_s=0.0)
    async with Swarm(cfg) as swarm:
        ports = sorted(set(swarm.ports.values()))
        parent, child = mp.Pipe()
        proc = mp.Process(target=client_process, args=(ports, child), daemon=True)
        proc.start()
        try:
            async with asyncio.timeout(30):
                while not parent.poll():
                    await asyncio.sleep(0.01)
                assert parent.recv() == "ready"
                while int(swarm.connected.sum()) < n:
                    await asyncio.sleep(0.01)
            await asyncio.sleep(0.5)  # warm up: every stream has started
            parent.send("reset")
            async with asyncio.timeout(10):
                while not parent.poll():
                    await asyncio.sleep(0.01)
            parent.recv()
            t_sim0, t_wall0, cpu0 = swarm.sim_time, time.perf_counter(), time.process_time()
            await asyncio.sleep(seconds)
            t_sim, t_wall, cpu = (
                swarm.sim_time - t_sim0,
                time.perf_counter() - t_wall0,
                time.process_time() - cpu0,
            )
            parent.send("count")
            async with asyncio.timeout(10):
                while not parent.poll():
                    await asyncio.sleep(0.01)
            received = parent.recv()
            parent.send("stop")
        finally:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
        return {
            "sim_per_wall": t_sim / t_wall,
            "cpu": cpu / t_wall,
            "delivered": received / max(t_sim * n * MSGS_PER_VEHICLE_SIM_S, 1.0),
            "msgs_per_s": received / t_wall,
        }


def setpoint_ingest(n: int, per_vehicle: int = 20, repeats: int = 7) -> tuple[float, float]:
    """(mock, bare parse_buffer) microseconds per setpoint, best of ``repeats``."""
    swarm = Swarm(SwarmConfig(count=n))
    for v in swarm.vehicles:  # guided and airborne, so every setpoint is applied
        v.mode = v.p.mode(v.p.guided_mode)
        v.armed = True
        swarm.state.ctrl[v.index] = Ctrl.VELOCITY
    handlers = [swarm._datagram_handler(i) for i in range(n)]
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    frames = [
        (handlers[v.index], bytes(mavlink.MAVLink_set_position_target_local_ned_message(
            100 * k, v.sysid, 1, 1, 0x0C07, 0, 0, 0, 12.5, 0.3 * k, -0.1, 0.2, -0.4, 0, 0, 0
        ).pack(gcs)))
        for k in range(per_vehicle) for v in swarm.vehicles
    ]  # fmt: skip

    def mock() -> float:
        t0 = time.perf_counter()
        for handler, data in frames:
            handler(data, None)
        return time.perf_counter() - t0

    bare_mav = mavlink.MAVLink(None)
    bare_mav.robust_parsing = True
    parse = bare_mav.parse_buffer

    def bare() -> float:
        t0 = time.perf_counter()
        for _, data in frames:
            parse(data)
        return time.perf_counter() - t0

    mock_s = min(mock() for _ in range(repeats))
    bare_s = min(bare() for _ in range(repeats))
    accepted = sum(v.counters["setpoints_accepted"] for v in swarm.vehicles)
    assert accepted == repeats * len(frames), (accepted, repeats * len(frames))
    return 1e6 * mock_s / len(frames), 1e6 * bare_s / len(frames)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--counts", default="10,100,500,1000")
    ap.add_argument("--seconds", type=float, default=4.0)
    args = ap.parse_args([] if argv is None else argv)
    counts = [int(c) for c in args.counts.split(",")]
    print("| N | baseline pack loop, sim s/wall s | mock as fast as possible, sim s/wall s "
          "| ratio to baseline | msgs/s received | delivered | CPU at speedup 1 |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for n in counts:
        base = baseline_sim_rate(n)
        fast = asyncio.run(run_swarm(n, math.inf, args.seconds))
        real = asyncio.run(run_swarm(n, 1.0, args.seconds))
        print(
            f"| {n} | {base:.1f} | {fast['sim_per_wall']:.2f} | {fast['sim_per_wall'] / base:.2f} "
            f"| {fast['msgs_per_s']:.0f} | {fast['delivered']:.3f} "
            f"| {100 * real['cpu']:.0f}% (sim/wall {real['sim_per_wall']:.2f}) |",
            flush=True,
        )
    print("\n| N | mock, per setpoint received (us) | bare parse_buffer (us) | mock / bare |")
    print("|---|---|---|---|")
    for n in counts:
        mock_us, bare_us = setpoint_ingest(n)
        print(f"| {n} | {mock_us:.2f} | {bare_us:.2f} | {mock_us / bare_us:.2f} |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])

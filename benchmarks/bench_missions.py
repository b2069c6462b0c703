"""Benchmark of the mission-protocol client (issue 5): wall time of a 100-item upload to N
vehicles at once, and under 20 % loss, against sitl_mock on loopback (the mock runs in the
same process, so its CPU is in the figures too).

Baseline, measured in the same run: a 100-item upload to one vehicle on a perfect link. The
other figures are ratios against it (N vehicles: the ratio / N is the per-vehicle cost).

Run: ``python -m benchmarks.bench_missions [--counts 1,5,20,50] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import time

from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.mission.items import Item
from gcs_alliance.missionproto.protocol import upload_fleet
from gcs_alliance.missionproto.transaction import Policy
from sitl_mock import Swarm, SwarmConfig

ITEMS = tuple(
    Item(k, 6, 16, int(k == 0), 1, 0.0, 2.0, 0.0, 0.0, 473977420 + 100 * k, 85455940, 20.0)
    for k in range(100)
)


async def one_run(count: int, loss: float, policy: Policy) -> tuple[float, int, bool]:
    cfg = SwarmConfig(count=count, base_port=0, speedup=1.0, seed=11)
    async with Swarm(cfg) as swarm, Network(NetworkConfig(request_telemetry=False)) as net:
        for k in swarm.keys:
            await net.add_link(swarm.urls(k)["pymavlink"])
        await net.wait_vehicles(list(swarm.keys), timeout=10)
        if loss:
            swarm.faults(None).set(loss=loss)
        t0 = time.perf_counter()
        reports = await upload_fleet(net, {k: {0: ITEMS} for k in swarm.keys}, policy)
        dt = time.perf_counter() - t0
    return dt, sum(r.resends for r in reports.values()), all(r.ok for r in reports.values())


def median_run(count: int, loss: float, policy: Policy, repeat: int) -> tuple[float, int, int]:
    runs = [asyncio.run(one_run(count, loss, policy)) for _ in range(repeat)]
    return (
        statistics.median(r[0] for r in runs),
        int(statistics.median(r[1] for r in runs)),
        sum(r[2] for r in runs),
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--counts", default="1,5,20,50")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args([] if argv is None else argv)
    policy = Policy()
    base, _, _ = median_run(1, 0.0, policy, args.repeat)
    print(f"baseline: 100 items to 1 vehicle, perfect link: {base * 1e3:.1f} ms (median of "
          f"{args.repeat})")  # fmt: skip
    print(f"{'vehicles':>8} {'loss':>5} {'wall ms':>9} {'x base':>7} {'/vehicle':>9} "
          f"{'resends':>8} {'ok runs':>8}")  # fmt: skip
    for n in [int(c) for c in args.counts.split(",")]:
        dt, resends, ok = median_run(n, 0.0, policy, args.repeat)
        print(f"{n:>8} {0:>5.0%} {dt * 1e3:>9.1f} {dt / base:>7.2f} {dt / base / n:>9.2f} "
              f"{resends:>8} {ok:>5}/{args.repeat}")  # fmt: skip
    lossy = Policy(timeout_s=0.15, retries=5)
    for n in (1, 5):
        dt, resends, ok = median_run(n, 0.2, lossy, args.repeat)
        print(f"{n:>8} {0.2:>5.0%} {dt * 1e3:>9.1f} {dt / base:>7.2f} {dt / base / n:>9.2f} "
              f"{resends:>8} {ok:>5}/{args.repeat}   (Policy 0.15 s x 5)")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])

"""ACPPA benchmarks (docs/algorithm.md §6; issue 2 acceptance): speed and partition quality.

1. Wall time of :func:`acppa_partition` at N = 1000 UAVs, K = 10 objectives (target <= 100 ms),
   against the exact min-makespan baseline measured in the same run (ratio), and the makespan
   gap there.
2. Makespan gap ACPPA vs exact over 500 seeded random instances of 5-50 UAVs and 1-5
   objectives (target: mean <= 5 %), with and without the local search.
3. The paper's scenario (docs/algorithm.md §10): ACPPA's partition equals the exact one.

``python -m benchmarks.bench_acppa [--instances 500]``; prints a markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_alliance.core.acppa import (
    Partition,
    acppa_partition,
    default_effort,
    eta_matrix,
    exact_min_makespan,
)

V_MAX = 16.667  # m/s, 60 km/h (docs/algorithm.md §10)
D_COMMU = 348.0  # m, 1.2 * 290 m


def instance(
    rng: np.random.Generator, n: int, k: int, box_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """n UAVs and k objectives uniform in a square box; sizes >= 1 summing to <= n."""
    positions = rng.uniform(0.0, box_m, (n, 2))
    objectives = rng.uniform(0.0, box_m, (k, 2))
    total = int(rng.integers(k, n + 1))
    required = rng.multinomial(total - k, np.ones(k) / k) + 1
    return positions, objectives, required


def timed(fn: Callable[[], Partition], repeat: int) -> tuple[list[float], Partition]:
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    assert result is not None
    return times, result


def speed(repeat: int = 7) -> dict[str, Any]:
    rng = np.random.default_rng(20261213)
    n, k = 1000, 10
    positions = rng.uniform(0.0, 10_000.0, (n, 2))
    objectives = rng.uniform(0.0, 10_000.0, (k, 2))
    required = rng.multinomial(800 - k, np.ones(k) / k) + 1
    seeds = iter(range(10_000))

    def ants(local_search: bool) -> Partition:
        return acppa_partition(
            positions,
            objectives,
            required,
            d_commu=D_COMMU,
            v_max=V_MAX,
            rng=np.random.default_rng(next(seeds)),
            local_search=local_search,
        )

    ants(True)  # warm-up (imports, caches)
    t_acppa, p_acppa = timed(lambda: ants(True), repeat)
    t_ants, p_ants = timed(lambda: ants(False), repeat)
    t_exact, p_exact = timed(
        lambda: exact_min_makespan(eta_matrix(positions, objectives, V_MAX), required), 3
    )
    return {
        "n": n,
        "k": k,
        "required": int(required.sum()),
        "effort": default_effort(n),
        "acppa_ms": 1e3 * statistics.median(t_acppa),
        "acppa_min_ms": 1e3 * min(t_acppa),
        "ants_ms": 1e3 * statistics.median(t_ants),
        "exact_ms": 1e3 * statistics.median(t_exact),
        "gap": p_acppa.makespan_s / p_exact.makespan_s - 1.0,
        "ants_gap": p_ants.makespan_s / p_exact.makespan_s - 1.0,
        "complete": p_acppa.complete and p_ants.complete,
    }


def quality(instances: int = 500) -> dict[str, Any]:
    rng = np.random.default_rng(6)
    gaps: dict[bool, list[float]] = {True: [], False: []}
    seconds: dict[str, float] = {"acppa": 0.0, "ants": 0.0, "exact": 0.0}
    incomplete = 0
    for seed in range(instances):
        n, k = int(rng.integers(5, 51)), int(rng.integers(1, 6))
        positions, objectives, required = instance(rng, n, k, 4000.0)
        start = time.perf_counter()
        exact = exact_min_makespan(eta_matrix(positions, objectives, V_MAX), required)
        seconds["exact"] += time.perf_counter() - start
        for local_search in (True, False):
            start = time.perf_counter()
            p = acppa_partition(
                positions,
                objectives,
                required,
                d_commu=D_COMMU,
                v_max=V_MAX,
                rng=np.random.default_rng(seed),
                local_search=local_search,
            )
            seconds["acppa" if local_search else "ants"] += time.perf_counter() - start
            incomplete += not p.complete
            gaps[local_search].append(p.makespan_s / exact.makespan_s - 1.0)
    out: dict[str, Any] = {"instances": instances, "incomplete": incomplete}
    for local_search, name in ((True, "acppa"), (False, "ants")):
        g = np.array(gaps[local_search])
        out[f"{name}_mean"] = float(g.mean())
        out[f"{name}_worst"] = float(g.max())
        out[f"{name}_optimal"] = float(np.mean(g < 1e-9))
        out[f"{name}_ms"] = 1e3 * seconds[name] / instances
    out["exact_ms"] = 1e3 * seconds["exact"] / instances
    return out


def paper() -> bool:
    start = np.array([(0, 0), (0, 100), (0, 200), (100, 0), (200, 0)], dtype=float)
    objectives = np.array([(3000, 1700), (1800, 3000)], dtype=float)
    exact = exact_min_makespan(eta_matrix(start, objectives, V_MAX), [3, 2])
    return all(
        np.array_equal(
            acppa_partition(
                start,
                objectives,
                [3, 2],
                d_commu=D_COMMU,
                v_max=V_MAX,
                rng=np.random.default_rng(seed),
            ).assignment,
            exact.assignment,
        )
        for seed in range(100)
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_acppa")
    parser.add_argument("--instances", type=int, default=500)
    args = parser.parse_args(argv if argv is not None else [])
    s = speed()
    q = quality(args.instances)
    equal = paper()
    ants, iterations = s["effort"]
    print(
        f"N = {s['n']}, K = {s['k']}, sum R = {s['required']}, 10 km box, "
        f"default effort {ants} ants x {iterations} iterations"
    )
    print("| figure | value | target |")
    print("|---|---|---|")
    print(
        f"| ACPPA N=1000 K=10, median (min) of 7 | {s['acppa_ms']:.1f} ms "
        f"({s['acppa_min_ms']:.1f} ms) | <= 100 ms |"
    )
    print(f"| exact baseline, same instance, median of 3 | {s['exact_ms']:.1f} ms | |")
    print(f"| ratio ACPPA / exact time | {s['acppa_ms'] / s['exact_ms']:.2f} | |")
    print(f"| ants alone (no local search), median of 7 | {s['ants_ms']:.1f} ms | |")
    print(
        f"| makespan gap at N=1000: ACPPA / ants alone | {100 * s['gap']:.1f} % / "
        f"{100 * s['ants_gap']:.1f} % | (none) |"
    )
    print(
        f"| {q['instances']} instances 5-50 UAVs, 1-5 objectives: mean gap | "
        f"{100 * q['acppa_mean']:.2f} % | <= 5 % |"
    )
    print(f"| worst gap | {100 * q['acppa_worst']:.1f} % | |")
    print(f"| instances solved optimally | {100 * q['acppa_optimal']:.1f} % | |")
    print(
        f"| ants alone: mean / worst gap, optimal | {100 * q['ants_mean']:.2f} % / "
        f"{100 * q['ants_worst']:.1f} %, {100 * q['ants_optimal']:.1f} % | |"
    )
    print(
        f"| time per instance: ACPPA / ants alone / exact | {q['acppa_ms']:.1f} / "
        f"{q['ants_ms']:.1f} / {q['exact_ms']:.1f} ms | |"
    )
    print(f"| incomplete partitions (must be 0) | {q['incomplete']} | 0 |")
    print(f"| paper scenario equals exact, 100 seeds | {equal} | True |")


if __name__ == "__main__":
    main()

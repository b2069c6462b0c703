"""Control step benchmark (docs/algorithm.md §8; issue 2 acceptance: <= 1 ms at N = 1000).

Times :func:`gcs_alliance.core.control.accelerations` (neighbour pairs by KD-tree inside the
call, formation terms, separation guard, saturation) at N = 10, 100, 1000, 5000 against a
plain dense N x N numpy implementation of the same law written here and measured in the same
run.

Layout (realistic mission density): the fleet is split into alliances of 10-50 UAVs (sizes
drawn uniformly, seeded), each a square-ish grid formation with a spacing drawn in 80-100 m and
a random heading; every member sits on its slot with +-5 m jitter and flies the alliance's
velocity (12.5 m/s along a random heading, +-0.5 m/s jitter); the leader is the member nearest
the centroid and its navigation velocity is the alliance's velocity. Alliance centres are on a
grid of 1.5 km cells with +-400 m jitter, so some alliances come within d_commu or the guard
radius of another and most do not. Gains: the reference mission's
(``configs/paper_drones2022.yaml``: d_expect 290 m, d_commu 348 m, guard radius 388 m,
u_max 1.5 m/s^2), fixed-wing speed floor.

Dense baseline (``dense_formation``): the formation terms only, as one would first write
them: the full N x N difference tensor and distance matrix, the a_ij matrix masked to the same
alliance, position coordination, repulsion (same D_wing/2 floor), velocity coordination to the
leader, pinning to the leader, leader navigation, uncontrolled vehicles zeroed, then saturation
to u_max. It has no separation guard. Before timing, the dense terms are checked against
``formation_terms`` (and the saturated output against ``accelerations`` with the guard off) with
``numpy.allclose`` at N = 10 and 100. Timed variants of ours: the full step (guard on, the
shipped default: KD-tree pairs plus the compiled pass of ``core/kernels.py``), the step with
the guard off (the like-for-like comparison with the dense baseline), the same full step in
numpy array operations over the pairs (``accelerations_reference``, the law as it shipped
before the kernel, a second baseline), and the parts: ``neighbour_pairs`` alone (unsorted, as
the step calls it), the numpy ``formation_terms`` alone. Each variant is called once before
timing, so the kernel's compilation (or cache load) is not in the figures.

``python -m benchmarks.bench_control [--counts 10,100,1000,5000]``; prints a markdown table.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_alliance.core.control import (
    ControlGains,
    Guidance,
    accelerations,
    accelerations_reference,
    formation_terms,
    pair_radius,
)
from gcs_alliance.core.graph import neighbour_pairs
from gcs_alliance.mission import load_mission
from gcs_alliance.mission.plan import control_gains

FloatArray = NDArray[np.float64]
PAPER = Path(__file__).resolve().parent.parent / "configs" / "paper_drones2022.yaml"
CRUISE = 12.5
V_MIN = 40 / 3.6


@dataclasses.dataclass(frozen=True)
class Layout:
    positions: FloatArray
    velocities: FloatArray
    guidance: Guidance
    sizes: list[int]


def alliance_sizes(rng: np.random.Generator, n: int) -> list[int]:
    """Sizes in 10..50 summing to n (one alliance of n when n < 20)."""
    if n < 20:
        return [n]
    sizes: list[int] = []
    while sum(sizes) < n:
        sizes.append(int(rng.integers(10, 51)))
    sizes[-1] -= sum(sizes) - n
    if sizes[-1] < 10 and len(sizes) > 1:
        last = sizes.pop()
        sizes[-1] += last
    return sizes


def layout(n: int, seed: int = 20261213) -> Layout:
    """The fleet described in the module docstring."""
    rng = np.random.default_rng(seed)
    sizes = alliance_sizes(rng, n)
    cells = math.ceil(math.sqrt(len(sizes)))
    pos, vel, off, nav = [], [], [], []
    alliance = np.empty(n, dtype=np.intp)
    leader = np.empty(n, dtype=np.intp)
    row = 0
    for k, m in enumerate(sizes):
        cols = math.ceil(math.sqrt(m))
        spacing = rng.uniform(80.0, 100.0)
        heading = rng.uniform(-math.pi, math.pi)
        idx = np.arange(m)
        grid = np.stack([idx // cols, idx % cols], axis=1).astype(float) * spacing
        grid -= grid.mean(axis=0)
        c, s = math.cos(heading), math.sin(heading)
        slots = grid @ np.array([[c, s], [-s, c]])
        centre = 1500.0 * np.array([k // cells, k % cells]) + rng.uniform(-400.0, 400.0, 2)
        p = centre + slots + rng.uniform(-5.0, 5.0, (m, 2))
        course = rng.uniform(-math.pi, math.pi)
        v_all = CRUISE * np.array([math.cos(course), math.sin(course)])
        v = v_all + rng.uniform(-0.5, 0.5, (m, 2))
        lead = row + int(np.argmin(np.hypot(*(p - p.mean(axis=0)).T)))
        pos.append(p)
        vel.append(v)
        off.append(slots)
        nv = np.full((m, 2), np.nan)
        nv[lead - row] = v_all
        nav.append(nv)
        alliance[row : row + m] = k
        leader[row : row + m] = lead
        row += m
    g = Guidance(alliance, leader, np.concatenate(off), np.concatenate(nav), np.full(n, 100.0))
    return Layout(np.concatenate(pos), np.concatenate(vel), g, sizes)


def _sat(u: FloatArray, limit: float) -> FloatArray:
    norm = np.sqrt((u * u).sum(axis=1))
    out: FloatArray = u * np.minimum(1.0, limit / np.maximum(norm, 1e-12))[:, None]
    return out


def dense_formation(
    positions: FloatArray,
    velocities: FloatArray,
    g: Guidance,
    gains: ControlGains,
    saturate_output: bool = True,
) -> FloatArray:
    """The formation terms of docs/algorithm.md §8 with full N x N matrices (no separation guard);
    the same law as ``formation_terms`` (velocity coordination to the leader, eq. 20)."""
    n = positions.shape[0]
    alliance = g.alliance
    dx = positions[:, None, :] - positions[None, :, :]  # x_i - x_j, (n, n, 2)
    dist = np.sqrt((dx * dx).sum(axis=2))
    same = (alliance[:, None] == alliance[None, :]) & (alliance[:, None] >= 0)
    same &= ~np.eye(n, dtype=bool)
    same &= dist <= gains.d_commu
    xi = dist / gains.d_expect
    bump = 0.5 * (1.0 + np.cos(np.pi * (xi - gains.h) / (1.0 - gains.h)))
    a = np.where(xi < gains.h, 1.0, np.where(xi <= 1.0, bump, 0.0)) * same
    dp = g.offsets[:, None, :] - g.offsets[None, :, :]
    u = -gains.lambda_1 * (a[:, :, None] * (dx - dp)).sum(axis=1)
    close = same & (dist < gains.d_expect) & (dist > 1e-9)
    dc = np.maximum(dist, gains.d_wing * 0.5)
    mag = np.where(close, gains.b_repulsion * (1.0 / dc - 1.0 / gains.d_expect) / dc**2, 0.0)
    u += gains.lambda_2 * ((mag / np.where(close, dist, 1.0))[:, :, None] * dx).sum(axis=1)
    lead = np.where(g.leader >= 0, g.leader, np.arange(n))
    u -= gains.k_v * (velocities - velocities[lead])
    u -= gains.k_0 * (positions - positions[lead] - (g.offsets - g.offsets[lead]))
    is_leader = (g.leader == np.arange(n)) & (alliance >= 0)
    nav = np.nan_to_num(g.nav_velocity[is_leader] - velocities[is_leader])
    u[is_leader] = _sat(gains.nav_gain * nav, gains.u_max)
    u[alliance < 0] = 0.0
    return _sat(u, gains.u_max) if saturate_output else u


def check_agreement(gains: ControlGains, counts: tuple[int, ...] = (10, 100)) -> float:
    """Largest absolute difference between dense and ours (m/s^2); asserts allclose."""
    worst = 0.0
    no_guard = dataclasses.replace(gains, separation_guard=False)
    for n in counts:
        lay = layout(n)
        pairs = neighbour_pairs(lay.positions, gains.d_commu)
        ours = formation_terms(lay.positions, lay.velocities, lay.guidance, gains, pairs)
        dense = dense_formation(lay.positions, lay.velocities, lay.guidance, gains, False)
        assert np.allclose(ours, dense, rtol=1e-9, atol=1e-9), np.abs(ours - dense).max()
        ours_sat = accelerations(lay.positions, lay.velocities, lay.guidance, no_guard)
        dense_sat = dense_formation(lay.positions, lay.velocities, lay.guidance, gains)
        assert np.allclose(ours_sat, dense_sat, rtol=1e-9, atol=1e-9)
        worst = max(
            worst, float(np.abs(ours - dense).max()), float(np.abs(ours_sat - dense_sat).max())
        )
    return worst


def median_ms(fn: Callable[[], object], budget_s: float, max_repeat: int = 200) -> float:
    """Median wall time of ``fn`` in ms over as many runs as fit in ``budget_s`` (>= 3)."""
    fn()  # warm-up
    times: list[float] = []
    spent = 0.0
    while len(times) < 3 or (spent < budget_s and len(times) < max_repeat):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        times.append(dt)
        spent += dt
    return 1e3 * statistics.median(times)


def measure(n: int, gains: ControlGains, budget_s: float) -> dict[str, Any]:
    lay = layout(n)
    x, v, g = lay.positions, lay.velocities, lay.guidance
    no_guard = dataclasses.replace(gains, separation_guard=False)
    pairs_guard = neighbour_pairs(x, pair_radius(gains))
    pairs_commu = neighbour_pairs(x, gains.d_commu)
    out: dict[str, Any] = {
        "n": n,
        "alliances": len(lay.sizes),
        "pairs_commu": int(pairs_commu.shape[0]),
        "pairs_guard": int(pairs_guard.shape[0]),
        "ours_ms": median_ms(lambda: accelerations(x, v, g, gains, v_min=V_MIN), budget_s),
        "ours_noguard_ms": median_ms(lambda: accelerations(x, v, g, no_guard), budget_s),
        "numpy_ms": median_ms(
            lambda: accelerations_reference(x, v, g, gains, v_min=V_MIN), budget_s
        ),
        "pairs_ms": median_ms(lambda: neighbour_pairs(x, pair_radius(gains), sort=False), budget_s),
        "formation_ms": median_ms(lambda: formation_terms(x, v, g, gains, pairs_commu), budget_s),
        "dense_ms": median_ms(lambda: dense_formation(x, v, g, gains), budget_s, 20),
    }
    return out


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--counts", default="10,100,1000,5000")
    ap.add_argument("--budget-s", type=float, default=3.0, help="timing budget per variant")
    args = ap.parse_args([] if argv is None else argv)
    gains = control_gains(load_mission(PAPER))
    worst = check_agreement(gains)
    print(f"dense vs ours at N = 10, 100: allclose, max |diff| {worst:.2e} m/s^2")
    print(f"guard radius {pair_radius(gains):.0f} m, d_commu {gains.d_commu:.0f} m")
    print(
        "| N | alliances | pairs <= d_commu / <= guard radius | ours, full step (ms) "
        "| ours, guard off (ms) | dense N x N, guard off (ms) | dense / ours full "
        "| dense / ours guard off | numpy law, full step (ms) | numpy / ours full "
        "| of which: KD-tree pairs / numpy formation terms (ms) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for n in [int(c) for c in args.counts.split(",")]:
        r = measure(n, gains, args.budget_s)
        rows.append(r)
        print(
            f"| {n} | {r['alliances']} | {r['pairs_commu']} / {r['pairs_guard']} "
            f"| {r['ours_ms']:.3f} | {r['ours_noguard_ms']:.3f} | {r['dense_ms']:.2f} "
            f"| {r['dense_ms'] / r['ours_ms']:.1f} | {r['dense_ms'] / r['ours_noguard_ms']:.1f} "
            f"| {r['numpy_ms']:.3f} | {r['numpy_ms'] / r['ours_ms']:.2f} "
            f"| {r['pairs_ms']:.3f} / {r['formation_ms']:.3f} |",
            flush=True,
        )
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])

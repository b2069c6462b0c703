"""Seeded random missions for the separation property test (issue 2: 200 missions, split in
two test files so that the test runner can fly the halves on both cores)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

MISSIONS = 200
HALF = MISSIONS // 2

SHAPES = ("v", "line", "column", "echelon", "zigzag", "wedge", "circle", "grid")


def random_mission(seed: int) -> dict[str, Any]:
    """A small valid mission: 3-8 fixed-wing UAVs near the origin in random places and headings,
    1-3 objectives 600-1100 m away in random directions, random formations, short tasks."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    starts: list[list[float]] = []
    while len(starts) < n:  # at least 60 m apart, in a 600 m box
        p = rng.uniform(-300, 300, 2)
        if all(math.dist(p, q) > 60 for q in starts):
            starts.append([round(float(p[0]), 1), round(float(p[1]), 1)])
    k = int(rng.integers(1, min(3, n) + 1))
    sizes = [1] * k
    for _ in range(int(rng.integers(0, n - k + 1))):
        sizes[int(rng.integers(0, k))] += 1
    heading = float(rng.uniform(0, 360))
    objectives = []
    for j, size in enumerate(sizes):
        bearing = math.radians(heading + rng.uniform(-80, 80))
        dist = float(rng.uniform(600, 1100))
        objectives.append(
            {
                "name": f"O{j}",
                "position_m": [
                    round(dist * math.cos(bearing), 1),
                    round(dist * math.sin(bearing), 1),
                ],
                "required_uavs": size,
                "activation_time_s": float(rng.uniform(0, 60)),
                "zone_radius_m": 350,
                "task": {"kind": "orbit", "orbit_radius_m": 250, "duration_s": 10},
                "formation": {"shape": str(rng.choice(SHAPES)), "spacing_m": 70},
            }
        )
    rb = math.radians(heading + rng.uniform(-30, 30))
    return {
        "name": f"random{seed}",
        "seed": seed,
        "origin": {"lat_deg": 47.0, "lon_deg": 8.0},
        "fleet": [{"sysid": i + 1, "start_m": s} for i, s in enumerate(starts)],
        "control": {"rate_hz": 5},
        "cruise": {
            "heading_deg": heading,
            "formation": {
                "shape": str(rng.choice(SHAPES)),
                "spacing_m": 80,
                "heading_deg": heading,
            },
        },
        "objectives": objectives,
        "regroup": {
            "position_m": [round(1600 * math.cos(rb), 1), round(1600 * math.sin(rb), 1)],
            "radius_m": 500,
            "formation": {
                "shape": str(rng.choice(SHAPES)),
                "spacing_m": 80,
                "heading_deg": float(rng.uniform(0, 360)),
            },
            "settle_time_s": 5,
            "formation_tolerance_m": 10,
            "max_final_time_s": 900,
        },
        "max_time_s": 1500,
    }


def outcome(mission: Any) -> tuple[float, bool]:
    """(minimum separation in m over the flight, completed) of ``mission`` flown in process by
    :func:`gcs_alliance.sim.engine.fly`, the loop of ``simulate``, without ``simulate``'s
    recording: the two numbers that ``simulate``'s summary gives as ``min_separation_m`` and
    ``mission_completed`` (the smallest per-step minimum separation; a ``mission_done``
    event), for ~10 % less work per mission (tests/sim/test_random_missions.py checks that
    they are the summary's)."""
    from gcs_alliance.sim.engine import fly

    closest, completed = math.inf, False
    for step in fly(mission):
        sep = step.metrics.min_separation_m
        if math.isfinite(sep):
            closest = min(closest, sep)
        completed = completed or any(e.kind == "mission_done" for e in step.tick.events)
    return closest, completed


def fly_and_check(seeds: range) -> None:
    """Fly each seeded mission in process; every one keeps the minimum separation above
    D_wing, and nearly all complete."""
    from gcs_alliance.mission import parse_mission

    too_close, completed = [], 0
    for seed in seeds:
        mission = parse_mission(random_mission(seed))
        closest, done = outcome(mission)
        if not closest > mission.parameters.d_wing_m:
            too_close.append((seed, closest))
        completed += done
    assert too_close == []
    assert completed >= 0.95 * len(seeds)

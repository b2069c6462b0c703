"""A valid N-vehicle, K-network mission, generated (``gcs-alliance mission generate``).

The fleet stands on a square grid ``spacing_m`` apart (row by row, north to south), split into
K networks of ``ceil(N / K)`` vehicles in fleet order with sysids 1.. on each, named
``net1..netK`` (the names ``gcs-alliance sitl --networks K`` prints). It cruises north in its
grid; two objectives ahead, west and east of the fleet's track, each take a quarter of the
fleet for an orbit; everyone regroups further north into a grid. The document is plain data
(what :func:`gcs_alliance.mission.load.parse_mission` takes), written by the caller.
"""

from __future__ import annotations

import math
from typing import Any

import yaml

#: Sysids per network at most (a MAVLink network's ids are 1..255).
MAX_PER_NETWORK = 255


def generate(
    count: int,
    networks: int = 1,
    *,
    name: str | None = None,
    spacing_m: float = 100.0,
    kind: str = "fixed_wing",
    urls: list[str] | None = None,
    seed: int = 0,
    ahead_m: float | None = None,
    task_s: float = 30.0,
    settle_s: float = 30.0,
    tolerance_m: float = 2.0,
) -> dict[str, Any]:
    """The mission document. ``urls``: one per network (default ``udpin:127.0.0.1:14550+k``,
    replaced at ``run`` by ``--network NAME=URL``); ``ahead_m``: how far north of the
    objectives' zones the fleet starts (default 1500 m); ``task_s``, ``settle_s``: the orbit's
    duration and the final formation's settle time (vehicle s); ``tolerance_m``: the mean pair
    error that counts as settled. ValueError for a count or a split
    that cannot be a mission, naming what to change."""
    if count < 2:
        raise ValueError(f"--count must be at least 2, got {count}")
    if networks < 1:
        raise ValueError(f"--networks must be at least 1, got {networks}")
    per = math.ceil(count / networks)
    if per > MAX_PER_NETWORK:
        need = math.ceil(count / MAX_PER_NETWORK)
        raise ValueError(
            f"{count} vehicles on {networks} network(s) is {per} per network, more than "
            f"{MAX_PER_NETWORK} sysids: give --networks {need} or more"
        )
    if networks > count:
        raise ValueError(f"--networks {networks} is more than --count {count}")
    if urls is not None and len(urls) != networks:
        raise ValueError(f"{len(urls)} URL(s) for {networks} network(s): give one per network")
    cols = math.ceil(math.sqrt(count))
    rows = math.ceil(count / cols)
    width = (cols - 1) * spacing_m
    depth = (rows - 1) * spacing_m
    fleet: list[dict[str, Any]] = []
    for i in range(count):
        v: dict[str, Any] = {"sysid": i % per + 1}
        if networks > 1:
            v["network"] = f"net{i // per + 1}"
        # + 0.0: the first row at north 0.0, not -0.0
        v["start_m"] = [-spacing_m * (i // cols) + 0.0, spacing_m * (i % cols) - width / 2]
        if kind != "fixed_wing":
            v["kind"] = kind
        fleet.append(v)
    doc: dict[str, Any] = {
        "name": name or f"generated_{count}x{networks}",
        "description": f"{count} vehicles on {networks} MAVLink network(s), generated",
        "seed": seed,
        "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
    }
    if networks > 1:
        doc["networks"] = {
            f"net{k + 1}": (urls[k] if urls else f"udpin:127.0.0.1:{14550 + k}")
            for k in range(networks)
        }
    elif urls:
        for v in fleet:
            v["url"] = urls[0]
    group = max(1, count // 4)
    # the objectives' zones grow with the alliance they hold (a grid of ~sqrt(group) a side)
    side = math.ceil(math.sqrt(group)) * 90.0
    zone = max(600.0, side + 300.0)
    ahead = (1500.0 if ahead_m is None else ahead_m) + zone
    lateral = max(width / 2, zone) + 200.0
    task = {"kind": "orbit", "orbit_radius_m": zone - 150.0, "duration_s": task_s}
    doc |= {
        "fleet": fleet,
        "parameters": {"cruise_speed_mps": 12.5},
        "control": {"rate_hz": 10},
        "flight": {"altitude_m": 120},
        "cruise": {"heading_deg": 0, "formation": {"shape": "grid", "spacing_m": spacing_m}},
        "objectives": [
            {
                "name": name_,
                "position_m": [ahead, east],
                "required_uavs": group,
                "detection_radius_m": ahead + depth + 500.0,
                "zone_radius_m": zone,
                "task": dict(task),
                "formation": {"shape": "grid", "spacing_m": 90},
            }
            for name_, east in (("west", -lateral), ("east", lateral))
        ],
        "regroup": {
            "position_m": [2 * ahead + depth, 0.0],
            "radius_m": max(900.0, width / 2 + 300.0),
            "formation": {"shape": "grid", "spacing_m": spacing_m},
            "settle_time_s": settle_s,
            "formation_tolerance_m": tolerance_m,
            "max_final_time_s": 900,
        },
        "max_time_s": 3600,
    }
    return doc


def to_yaml(doc: dict[str, Any]) -> str:
    """The document as YAML, one line per vehicle (a 1000-vehicle fleet stays readable)."""
    head = {k: v for k, v in doc.items() if k != "fleet"}
    rest = list(head)
    cut = rest.index("networks") + 1 if "networks" in head else rest.index("origin") + 1

    def dump(part: dict[str, Any]) -> str:
        return yaml.safe_dump(part, sort_keys=False, default_flow_style=None, width=100)

    lines = [
        "- " + yaml.safe_dump(v, sort_keys=False, default_flow_style=True, width=1000).strip()
        for v in doc["fleet"]
    ]
    return (
        dump({k: head[k] for k in rest[:cut]})
        + "fleet:\n"
        + "\n".join(lines)
        + "\n"
        + dump({k: head[k] for k in rest[cut:]})
    )

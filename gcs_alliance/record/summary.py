"""``summary.json``: the figures of a run, computed from its recorded rows and events, so that
a simulation and a flight over MAVLink are summarised by the same code."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from gcs_alliance.record.run import RunData


def distinct_sequence(values: np.ndarray) -> list[int]:
    """Successive distinct values: [1, 1, 2, 2, 1] -> [1, 2, 1]."""
    out: list[int] = []
    for v in values.astype(int).tolist():
        if not out or out[-1] != v:
            out.append(v)
    return out


def yaw_spread_deg(headings_rad: np.ndarray) -> float:
    """Width of the smallest arc holding every heading, degrees."""
    if headings_rad.size < 2:
        return 0.0
    a = np.sort(np.mod(headings_rad, 2 * math.pi))
    gaps = np.diff(np.concatenate([a, a[:1] + 2 * math.pi]))
    return float(math.degrees(2 * math.pi - gaps.max()))


def summarize(run: RunData, wall_time_s: float | None = None) -> dict[str, Any]:
    sysids = run.meta["sysids"]
    events = run.events
    done = [e for e in events if e["kind"] == "mission_done"]
    failed = [e for e in events if e["kind"] == "mission_failed"]
    start = run.time[0] if run.time.size else 0.0
    end_t = done[0]["time_s"] if done else (run.time[-1] if run.time.size else 0.0)
    alliances: list[dict[str, Any]] = []
    for e in events:
        if e["kind"] == "alliance_formed":
            alliances.append(
                {
                    "objective": e["objective"],
                    "alliance": e["alliance"],
                    "members": e["members"],
                    "leader": e["leader"],
                    "formed_at_s": e["time_s"] - start,
                    "arrival_spread_s": None,
                    "leaders": [e["leader"]],
                }
            )
    by_id = {a["alliance"]: a for a in alliances}
    for e in events:
        a = by_id.get(e.get("alliance", -1))
        if a is None:
            continue
        if e["kind"] == "task_done":
            a["arrival_spread_s"] = e["arrival_spread_s"]
            a["task_done_at_s"] = e["time_s"] - start
        elif e["kind"] in ("leader_elected", "alliance_repaired"):
            a["leaders"].append(e["leader"])
            a["members_final"] = e.get("members", a["members"])
    out: dict[str, Any] = {
        "mission": run.meta["mission"],
        "source": run.meta["source"],
        "seed": run.meta["seed"],
        "mission_completed": bool(done),
        "failure": failed[0]["message"] if failed else None,
        "mission_time_s": float(end_t - start),
        "steps": int(run.time.size),
        "alliance_count_sequence": distinct_sequence(run.column("alliance_count")),
        "alliances": alliances,
        "events": {
            k: sum(1 for e in events if e["kind"] == k) for k in sorted({e["kind"] for e in events})
        },
    }
    if run.time.size:
        alive_last = run.vcol("alive")[-1] > 0.5
        vn, ve = run.vcol("vn_mps")[-1], run.vcol("ve_mps")[-1]
        speeds = np.hypot(vn, ve)
        sep = run.column("min_separation_m")
        out.update(
            min_separation_m=float(np.nanmin(sep)) if np.any(np.isfinite(sep)) else None,
            final_speeds_mps={
                str(s): round(float(v), 4)
                for s, v, ok in zip(sysids, speeds, alive_last, strict=True)
                if ok
            },
            final_yaw_spread_deg=yaw_spread_deg(np.arctan2(ve, vn)[alive_last]),
            final_formation_error_m=float(run.column("formation_error_m")[-1]),
            communications_total=int(run.column("communications").sum()),
        )
    if "obstacles" in run.meta or any(e["kind"] == "stalled" for e in events):
        out.update(obstacle_summary(run, float(end_t)))
    if wall_time_s is not None:
        out["wall_time_s"] = round(wall_time_s, 3)
    return out


def obstacle_summary(run: RunData, end_t: float) -> dict[str, Any]:
    """``stalls``: each stall (docs/obstacles.md), a leader's or a follower's (``vehicle``,
    ``role``), with where, since when and for how long (until that vehicle's ``escaped``
    event, or the end of the run); ``min_obstacle_clearance_m``: the
    smallest signed distance of any live vehicle to any no-fly zone grown by its margin over
    the recorded steps (negative: inside one)."""
    start = run.time[0] if run.time.size else 0.0
    stalls: list[dict[str, Any]] = []
    open_by_vehicle: dict[tuple[Any, Any], dict[str, Any]] = {}
    for e in run.events:
        key = (e.get("alliance"), e.get("vehicle", e.get("leader")))
        if e["kind"] == "stalled":
            entry = {
                "alliance": e["alliance"],
                "objective": e.get("objective"),
                "leader": e["leader"],
                "vehicle": key[1],
                "role": e.get("role", "leader"),
                "position_m": e["position_m"],
                "distance_m": e["distance_m"],
                "since_s": e["stalled_since"] - start,
                "detected_at_s": e["time_s"] - start,
                "escaped_at_s": None,
                "duration_s": end_t - e["stalled_since"],
                "obstacle": e.get("obstacle"),
            }
            stalls.append(entry)
            open_by_vehicle[key] = entry
        elif e["kind"] == "escaped" and key in open_by_vehicle:
            entry = open_by_vehicle.pop(key)
            entry["escaped_at_s"] = e["time_s"] - start
            entry["escaped_position_m"] = e["position_m"]
            entry["duration_s"] = e["stalled_s"]
    out: dict[str, Any] = {"stalls": stalls}
    zones = run.meta.get("obstacles")
    if zones and run.time.size:
        from gcs_alliance.core.obstacles import clearance, obstacle_field

        circles = [
            (z["center_m"][0], z["center_m"][1], z["radius_m"], z["margin_m"])
            for z in zones
            if "center_m" in z
        ]
        polys = [(z["polygon_m"], z["margin_m"]) for z in zones if "polygon_m" in z]
        field = obstacle_field(circles=circles, polygons=polys)
        alive = run.vcol("alive") > 0.5
        pos = np.stack([run.vcol("north_m")[alive], run.vcol("east_m")[alive]], axis=1)
        out["min_obstacle_clearance_m"] = float(clearance(pos, field).min()) if pos.size else None
    return out


def write_summary(run: RunData, summary: dict[str, Any]) -> None:
    (run.directory / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def read_summary(run: RunData) -> dict[str, Any] | None:
    """The run's summary.json, or None if there is none (a killed run) or it is unreadable."""
    path = run.directory / "summary.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def refresh_summary(run: RunData) -> dict[str, Any]:
    """What ``plot`` writes: the summary recomputed from the record, under every key the run
    itself wrote (its ``gcs`` block, wall time, failure reason...), which are never dropped
    nor changed (issue 11, item 8)."""
    old = read_summary(run)
    return summarize(run) if old is None else {**summarize(run), **old}

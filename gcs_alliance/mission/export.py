"""Downloaded missions as readable YAML, and back (``gcs-alliance mission download``).

A document holds one vehicle: ``sysid``, ``autopilot``, then ``mission``, ``fence`` and
``rally``, each a list of items in the vehicle's own terms (documented in
docs/missions-on-vehicles.md)::

    - {seq: 1, command: NAV_TAKEOFF, frame: GLOBAL_RELATIVE_ALT_INT, lat_deg: 47.397742,
       lon_deg: 8.545594, z_m: 30.0, params: [0.0, 0.0, 0.0, .nan], current: 1,
       autocontinue: 1, north_m: 0.0, east_m: 0.0}

``lat_deg``/``lon_deg`` are the item's degE7 integers / 1e7 (exact: they convert back to the
same integers); local frames carry ``x``/``y`` as sent. ``north_m``/``east_m`` are added when a
mission origin is known. A fence also gets ``polygons`` (inclusion / exclusion vertex lists).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import yaml
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.core.geodesy import EARTH_RADIUS_M, Geodesy, to_ned
from gcs_alliance.mission.items import MISSION_TYPES, Item
from gcs_alliance.mission.model import Origin

GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})


def _enum_name(enum: str, value: int, prefix: str) -> str:
    entry = mavlink.enums[enum].get(value)
    return entry.name.removeprefix(prefix) if entry is not None else str(value)


def _enum_value(enum: str, text: str | int, prefix: str) -> int:
    if isinstance(text, int):
        return text
    for value, entry in mavlink.enums[enum].items():
        if entry.name in (text, prefix + text):
            return int(value)
    return int(text)


def _ned(it: Item, origin: Origin, geodesy: Geodesy, earth_radius_m: float) -> tuple[float, float]:
    n, e, _ = to_ned(it.x * 1e-7, it.y * 1e-7, origin.alt_m, origin.triple, geodesy, earth_radius_m)
    return round(float(n), 3), round(float(e), 3)


def item_to_dict(
    it: Item,
    origin: Origin | None = None,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
) -> dict[str, Any]:
    d: dict[str, Any] = {
        "seq": it.seq,
        "command": _enum_name("MAV_CMD", it.command, "MAV_CMD_"),
        "frame": _enum_name("MAV_FRAME", it.frame, "MAV_FRAME_"),
    }
    if it.frame in GLOBAL_FRAMES:
        d["lat_deg"] = it.x / 1e7
        d["lon_deg"] = it.y / 1e7
    else:
        d["x"] = it.x
        d["y"] = it.y
    d["z_m"] = float(it.z)
    d["params"] = [float(p) for p in (it.param1, it.param2, it.param3, it.param4)]
    d["current"] = it.current
    d["autocontinue"] = it.autocontinue
    if origin is not None and it.frame in GLOBAL_FRAMES and (it.x or it.y):
        d["north_m"], d["east_m"] = _ned(it, origin, geodesy, earth_radius_m)
    return d


def item_from_dict(d: Mapping[str, Any], mission_type: int) -> Item:
    """Inverse of :func:`item_to_dict` (``north_m``/``east_m`` are informative only)."""
    if "lat_deg" in d:
        x, y = round(float(d["lat_deg"]) * 1e7), round(float(d["lon_deg"]) * 1e7)
    else:
        x, y = int(d["x"]), int(d["y"])
    p = [float(v) for v in d["params"]]
    return Item(
        int(d["seq"]),
        _enum_value("MAV_FRAME", d["frame"], "MAV_FRAME_"),
        _enum_value("MAV_CMD", d["command"], "MAV_CMD_"),
        int(d["current"]),
        int(d["autocontinue"]),
        p[0],
        p[1],
        p[2],
        p[3],
        x,
        y,
        float(d["z_m"]),
        mission_type,
    )


def fence_polygons(items: Sequence[Item]) -> list[dict[str, Any]]:
    """Vertex items (5001 inclusion / 5002 exclusion, param1 = count) grouped into polygons."""
    out: list[dict[str, Any]] = []
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in (5001, 5002):
            count = max(int(it.param1), 1)
            verts = [[v.x / 1e7, v.y / 1e7] for v in items[k : k + count]]
            out.append({"inclusion": it.command == 5001, "vertices_deg": verts})
            k += count
            continue
        k += 1
    return out


def vehicle_document(
    sysid: int,
    autopilot: str,
    missions: Mapping[int, Sequence[Item] | str],
    origin: Origin | None = None,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
) -> dict[str, Any]:
    """One vehicle's downloaded missions: {mission_type: items, or the error text}."""
    doc: dict[str, Any] = {"sysid": sysid, "autopilot": autopilot}
    if origin is not None:
        doc["origin"] = {
            "lat_deg": origin.lat_deg,
            "lon_deg": origin.lon_deg,
            "alt_m": origin.alt_m,
        }
    for mtype, content in sorted(missions.items()):
        key = MISSION_TYPES[mtype].lower()
        if isinstance(content, str):
            doc[key] = {"error": content}
            continue
        doc[key] = [item_to_dict(it, origin, geodesy, earth_radius_m) for it in content]
        if mtype == 1 and content:
            doc["fence_polygons"] = fence_polygons(content)
    return doc


class _FlowItem(dict[str, Any]):
    """An item: written on one line."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(
    _FlowItem, lambda d, data: d.represent_mapping("tag:yaml.org,2002:map", data, flow_style=True)
)


def _flow(doc: Any) -> Any:
    if isinstance(doc, dict):
        inner = {k: _flow(v) for k, v in doc.items()}
        return _FlowItem(inner) if "seq" in doc else inner
    if isinstance(doc, list):
        return [_flow(v) for v in doc]
    return doc


def dump(documents: Sequence[dict[str, Any]], header: str = "") -> str:
    """YAML text: one document per vehicle, each item on one line."""
    lines = [f"# {line}" for line in header.splitlines()]
    parts = []
    for doc in documents:
        parts.append(
            yaml.dump(
                _flow(doc), Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=400
            )
        )
    return "\n".join(lines + ["---\n" + p for p in parts]) if parts else "\n".join(lines)


def load_items(text: str) -> dict[int, dict[int, tuple[Item, ...]]]:
    """{sysid: {mission_type: items}} back from :func:`dump`'s text."""
    out: dict[int, dict[int, tuple[Item, ...]]] = {}
    names = {v.lower(): k for k, v in MISSION_TYPES.items()}
    for doc in yaml.safe_load_all(text):
        if not isinstance(doc, dict):
            continue
        per: dict[int, tuple[Item, ...]] = {}
        for name, mtype in names.items():
            content = doc.get(name)
            if isinstance(content, list):
                per[mtype] = tuple(item_from_dict(d, mtype) for d in content)
        out[int(doc["sysid"])] = per
    return out

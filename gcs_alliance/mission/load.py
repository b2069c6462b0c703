"""Read a mission YAML into a :class:`~gcs_alliance.mission.model.Mission`, or fail with every
error named by its field path and rule (``objectives[1].required_uavs: must be >= 1, got 0``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from gcs_alliance.core.fence import circle_inside, inside, segment_inside
from gcs_alliance.errors import FieldError, MissionFileError
from gcs_alliance.mission.fallback import fallback_routes
from gcs_alliance.mission.model import Mission, VehicleKind

_RULES = {
    "greater_than": "must be > {gt}",
    "greater_than_equal": "must be >= {ge}",
    "less_than": "must be < {lt}",
    "less_than_equal": "must be <= {le}",
    "missing": "required field is missing",
    "extra_forbidden": "unknown field (see docs/mission-format.md for the fields)",
    "int_type": "must be an integer",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "finite_number": "must be a finite number",
    "string_type": "must be a string",
    "bool_type": "must be true or false",
    "tuple_type": "must be a list",
    "list_type": "must be a list",
    "too_short": "must have at least {min_length} item(s)",
    "too_long": "must have at most {max_length} item(s)",
    "string_too_short": "must not be empty",
    "string_pattern_mismatch": "must match {pattern}",
    "literal_error": "must be one of {expected}",
    "enum": "must be one of {expected}",
    "model_type": "must be a mapping of fields",
    "model_attributes_type": "must be a mapping of fields",
}


def format_path(loc: Sequence[int | str]) -> str:
    """``("objectives", 1, "required_uavs")`` -> ``objectives[1].required_uavs``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _describe(value: object) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, list | tuple):
        return f"a list of {len(value)}"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _field_errors(exc: ValidationError) -> list[FieldError]:
    errors = []
    for err in exc.errors(include_url=False):
        loc = [p for p in err["loc"] if not (isinstance(p, str) and "[" in p)]
        kind = err["type"]
        if kind in ("value_error", "assertion_error"):
            msg = str(err["msg"]).removeprefix("Value error, ")
        elif kind in _RULES:
            try:
                ctx = {
                    k: f"{v:g}" if isinstance(v, float) else v
                    for k, v in err.get("ctx", {}).items()
                }
                msg = _RULES[kind].format(**ctx)
            except (KeyError, IndexError):
                msg = str(err["msg"])
            if kind not in ("missing", "extra_forbidden"):
                msg += f", got {_describe(err['input'])}"
        else:
            msg = f"{err['msg']}, got {_describe(err.get('input'))}"
        errors.append(FieldError(format_path(loc), msg))
    return errors


def _semantic_errors(m: Mission) -> list[FieldError]:
    """Rules across fields, checked once the types are right (docs/algorithm.md §3-5)."""
    p = m.parameters
    errors: list[FieldError] = []
    bound = p.eq5_bound_m()
    if p.d_expect_m < bound:
        errors.append(
            FieldError(
                "parameters.d_expect_m",
                f"eq. (5) needs d_expect_m >= d_wing_m + v_max_mps^2/u_max_mps2 + "
                f"2*v_max_mps*dt_s = {p.d_wing_m:g} + {p.v_max_mps**2 / p.u_max_mps2:.1f} + "
                f"{2 * p.v_max_mps * p.dt_s:.1f} = {bound:.1f} m, got {p.d_expect_m:g}",
            )
        )
    has_fixed_wing = any(v.kind is VehicleKind.FIXED_WING for v in m.fleet)
    if p.v_min_mps >= p.v_max_mps:
        errors.append(
            FieldError(
                "parameters.v_min_mps",
                f"must be < v_max_mps ({p.v_max_mps:g}), got {p.v_min_mps:g}",
            )
        )
    lo = p.v_min_mps if has_fixed_wing else 0.0
    if not lo < p.cruise_speed_mps <= p.v_max_mps:
        errors.append(
            FieldError(
                "parameters.cruise_speed_mps",
                f"must be in ({lo:g}, {p.v_max_mps:g}] (v_min_mps, v_max_mps), "
                f"got {p.cruise_speed_mps:g}",
            )
        )
    if p.d_safe <= p.d_wing_m:
        errors.append(
            FieldError(
                "parameters.d_safe_m",
                f"must be > d_wing_m ({p.d_wing_m:g}), got {p.d_safe:g}",
            )
        )
    n = len(m.fleet)
    for k, obj in enumerate(m.objectives):
        if obj.required_uavs > n:
            errors.append(
                FieldError(
                    f"objectives[{k}].required_uavs",
                    f"must be <= the fleet's size ({n}), got {obj.required_uavs}",
                )
            )
    total = sum(o.required_uavs for o in m.objectives)
    if m.shortfall == "refuse" and total > n:
        errors.append(
            FieldError(
                "objectives",
                f"the objectives need {total} UAVs in all but the fleet has {n}; "
                "add vehicles, lower required_uavs, or set shortfall: queue",
            )
        )
    formations = [
        ("cruise.formation", m.cruise.formation),
        ("regroup.formation", m.regroup.formation),
    ]
    formations += [(f"objectives[{k}].formation", o.formation) for k, o in enumerate(m.objectives)]
    for path, f in formations:
        if f.shape != "offsets" and f.spacing_m <= p.d_safe:
            errors.append(
                FieldError(
                    f"{path}.spacing_m",
                    f"must be > the safety distance d_safe ({p.d_safe:g} m), got {f.spacing_m:g}",
                )
            )
        # Explicit slots of the whole-fleet formations must cover every vehicle.
        whole_fleet = path in ("cruise.formation", "regroup.formation")
        if whole_fleet and f.offsets_m is not None and len(f.offsets_m) < n:
            errors.append(
                FieldError(
                    f"{path}.offsets_m",
                    f"must have a slot per vehicle ({n}), got {len(f.offsets_m)}",
                )
            )
    for i, a in enumerate(m.fleet):
        for j in range(i + 1, n):
            b = m.fleet[j]
            d = math.dist(a.start_m, b.start_m)
            if d <= p.d_wing_m:
                errors.append(
                    FieldError(
                        f"fleet[{j}].start_m",
                        f"is {d:.1f} m from fleet[{i}] (sysid {a.sysid}); vehicles must start "
                        f"more than d_wing_m ({p.d_wing_m:g} m) apart",
                    )
                )
    return errors


def _fence_errors(m: Mission) -> list[FieldError]:
    """Issue 5: every place the mission or a fallback route goes must be inside the geofence,
    and every altitude flown below its ceiling. Checked on an otherwise valid mission."""
    g = m.geofence
    if g is None:
        return []
    poly = g.polygon_m
    errors: list[FieldError] = []

    def check(path: str, point: tuple[float, float]) -> None:
        if not inside([point], poly)[0]:
            errors.append(
                FieldError(path, f"[{point[0]:g}, {point[1]:g}] is outside the geofence polygon")
            )

    for i, v in enumerate(m.fleet):
        check(f"fleet[{i}].start_m", v.start_m)
    for k, o in enumerate(m.objectives):
        check(f"objectives[{k}].position_m", o.position_m)
        orbit = o.task.kind == "orbit" and inside([o.position_m], poly)[0]
        if orbit and not circle_inside(o.position_m, o.task.orbit_radius_m, poly):
            errors.append(
                FieldError(
                    f"objectives[{k}].task.orbit_radius_m",
                    f"the {o.task.orbit_radius_m:g} m orbit about {o.name} leaves the "
                    "geofence polygon",
                )
            )
    check("regroup.position_m", m.regroup.position_m)
    for i, r in enumerate(m.rally):
        check(f"rally[{i}]", r)
    if errors:
        return errors
    routes = fallback_routes(m)
    for sysid, route in routes.items():
        for a, b in route.legs():
            if not segment_inside([a], [b], poly)[0]:
                errors.append(
                    FieldError(
                        "geofence.polygon_m",
                        f"the fallback route of vehicle {sysid} leaves the geofence on the leg "
                        f"[{a[0]:.0f}, {a[1]:.0f}] -> [{b[0]:.0f}, {b[1]:.0f}]",
                    )
                )
                break
    top = max(r.max_altitude for r in routes.values())
    if top >= g.max_altitude_m:
        errors.append(
            FieldError(
                "geofence.max_altitude_m",
                f"must be above every altitude flown: flight.altitude_m {m.flight.altitude_m:g} "
                f"m, the fallback routes up to {top:g} m (alliance layers and 10 m between "
                f"members), got {g.max_altitude_m:g}",
            )
        )
    return errors


def parse_mission(data: Any, source: str = "<mission>") -> Mission:
    """Validate an already-parsed YAML document; raises :class:`MissionFileError`."""
    if not isinstance(data, Mapping):
        raise MissionFileError(
            source, [FieldError("", f"the file must be a mapping of fields, got {_describe(data)}")]
        )
    try:
        mission = Mission.model_validate(data)
    except ValidationError as exc:
        raise MissionFileError(source, _field_errors(exc)) from None
    errors = _semantic_errors(mission)
    if not errors:
        errors = _fence_errors(mission)
    if errors:
        raise MissionFileError(source, errors)
    return mission


def load_mission(path: str | Path) -> Mission:
    """Read and validate the mission file at ``path``; raises :class:`MissionFileError`."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionFileError(source, [FieldError("", "no such file")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(source, [FieldError("", f"cannot read: {exc}")]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = ""
        mark = getattr(exc, "problem_mark", None)
        if mark is not None:
            where = f"line {mark.line + 1}, column {mark.column + 1}: "
        problem = getattr(exc, "problem", None) or str(exc)
        raise MissionFileError(
            source, [FieldError("", f"{where}not valid YAML: {problem}")]
        ) from None
    return parse_mission(data, source)

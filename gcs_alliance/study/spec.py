"""The study file: a base mission, the axes to sweep, seeds and trials per cell; and the grid
of trials it names (docs/studies.md gives the format).

Axis names: ``loss``, ``latency_s``, ``jitter_s``, ``setpoint_latency_s``, ``setpoint_loss``
(the link faults of docs/algorithm.md §11.1), ``fleet_size`` (N vehicles in the cruise
formation), or any field of the mission file by its path (``parameters.lambda_1``,
``objectives[0].required_uavs``, ``control.rate_hz``). Every cell's mission is validated like a
mission file, so a value that breaks a rule is reported with the axis that set it.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from gcs_alliance.core.comms import LinkFaults
from gcs_alliance.core.formations import formation_offsets
from gcs_alliance.errors import FieldError, MissionFileError, StudyFileError
from gcs_alliance.mission.load import _field_errors, parse_mission
from gcs_alliance.mission.model import Mission

FAULT_AXES = ("loss", "latency_s", "jitter_s", "setpoint_latency_s", "setpoint_loss")
FLEET_AXIS = "fleet_size"
Value = bool | int | float | str
_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?)*$")


class Faults(BaseModel):
    """Link fault values for the axes not swept (docs/algorithm.md §11.1)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    loss: float = Field(default=0.0, ge=0.0, lt=1.0)
    latency_s: float = Field(default=0.0, ge=0.0)
    jitter_s: float = Field(default=0.0, ge=0.0)
    setpoint_latency_s: float | None = Field(default=None, ge=0.0)
    setpoint_loss: float | None = Field(default=None, ge=0.0, lt=1.0)


class StudyFile(BaseModel):
    """A study file as written (docs/studies.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    mission: str = Field(min_length=1, description="base mission file, relative to this file")
    seeds: tuple[int, ...] = Field(min_length=1, description="mission seeds (ACPPA's draws)")
    trials: int = Field(ge=1, description="trials per cell and seed (the link faults' draws)")
    axes: dict[str, tuple[Value, ...]] = Field(default_factory=dict)
    faults: Faults | None = None

    @field_validator("axes")
    @classmethod
    def _axes(cls, axes: dict[str, tuple[Value, ...]]) -> dict[str, tuple[Value, ...]]:
        out = {}
        for name, values in axes.items():
            if not _PATH.match(name):
                raise ValueError(f"axis {name!r}: not a field path like parameters.lambda_1")
            if not values:
                raise ValueError(f"axis {name!r}: needs at least one value")
            if len(set(values)) != len(values):
                raise ValueError(f"axis {name!r}: repeated values")
            # One type per column: integers and floats mixed become floats.
            numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
            if numeric and any(isinstance(v, float) for v in values):
                values = tuple(float(v) for v in values)
            if name in FAULT_AXES and not numeric:
                raise ValueError(f"axis {name!r}: values must be numbers")
            if name == FLEET_AXIS and not all(isinstance(v, int) and v >= 1 for v in values):
                raise ValueError(f"axis {name!r}: values must be integers >= 1")
            out[name] = values
        return out


@dataclass(frozen=True)
class TrialSpec:
    """One trial of the grid: its cell (axis -> value), seed and index within the cell."""

    key: str  # stable id of (study fingerprint, cell, seed, trial), for resuming
    cell: tuple[tuple[str, Value], ...]
    seed: int
    trial: int
    mission_index: int  # into Study.missions
    faults: LinkFaults | None


@dataclass(frozen=True)
class Study:
    """A validated study: the missions of its cells and its trials, in grid order."""

    name: str
    source: Path
    axes: dict[str, tuple[Value, ...]]
    missions: tuple[Mission, ...]
    trials: tuple[TrialSpec, ...]
    fingerprint: str


def _set_path(data: dict[str, Any], path: str, value: Value) -> None:
    parts = re.findall(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?", path)
    node: Any = data
    for i, (name, index) in enumerate(parts):
        last = i == len(parts) - 1
        if not isinstance(node, dict):
            raise KeyError(name)
        if index == "":
            if last:
                node[name] = value
                return
            node = node.setdefault(name, {})
        else:
            seq = node.get(name)
            if not isinstance(seq, list) or int(index) >= len(seq):
                raise KeyError(f"{name}[{index}]")
            if last:
                seq[int(index)] = value
                return
            node = seq[int(index)]


def _fleet(data: dict[str, Any], n: int) -> None:
    """``n`` vehicles (sysids 1..n) in the cruise formation about the base fleet's centroid."""
    fleet = data.get("fleet") or [{}]
    starts = [v.get("start_m", [0.0, 0.0]) for v in fleet if isinstance(v, dict)] or [[0.0, 0.0]]
    cn = sum(float(s[0]) for s in starts) / len(starts)
    ce = sum(float(s[1]) for s in starts) / len(starts)
    form = data.get("cruise", {}).get("formation", {})
    slots = formation_offsets(
        str(form.get("shape", "line")),
        n,
        float(form.get("spacing_m", 100.0)),
        math.radians(float(form.get("heading_deg", 0.0))),
        arm_angle=math.radians(float(form.get("arm_angle_deg", 135.0))),
        offsets=form.get("offsets_m"),
    )
    slots = slots - slots.mean(axis=0) if n else slots
    template = {k: v for k, v in fleet[0].items() if k not in ("sysid", "start_m", "url")}
    data["fleet"] = [
        {**template, "sysid": i + 1, "start_m": [round(cn + p[0], 3), round(ce + p[1], 3)]}
        for i, p in enumerate(slots.tolist())
    ]


def _cell_mission(base: dict[str, Any], cell: dict[str, Value], source: str) -> Mission:
    data = copy.deepcopy(base)
    where = ", ".join(f"{k}={v}" for k, v in cell.items()) or "the base mission"
    try:
        for name, value in cell.items():
            if name == FLEET_AXIS:
                _fleet(data, int(value))
            elif name not in FAULT_AXES:
                _set_path(data, name, value)
    except (KeyError, ValueError) as exc:
        raise StudyFileError(source, [FieldError(f"axes ({where})", f"no field {exc}")]) from None
    try:
        return parse_mission(data, f"{source} ({where})")
    except MissionFileError as exc:
        errors = [FieldError(f"axes ({where}): {e.path}", e.message) for e in exc.errors]
        raise StudyFileError(source, errors) from None


def _faults(study: StudyFile, cell: dict[str, Value]) -> LinkFaults | None:
    swept = {k: float(v) for k, v in cell.items() if k in FAULT_AXES}
    if study.faults is None and not swept:
        return None
    base = (study.faults or Faults()).model_dump()
    base.update(swept)
    try:
        return LinkFaults(**base)
    except ValueError as exc:
        raise StudyFileError("", [FieldError("axes", str(exc))]) from None


def _key(fingerprint: str, cell: dict[str, Value], seed: int, trial: int) -> str:
    text = json.dumps([fingerprint, sorted(cell.items()), seed, trial], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def cells(axes: dict[str, tuple[Value, ...]]) -> Iterator[dict[str, Value]]:
    """Every combination of the axes' values, the first axis slowest."""
    names = list(axes)
    for combo in itertools.product(*(axes[n] for n in names)):
        yield dict(zip(names, combo, strict=True))


def load_study(path: str | Path) -> Study:
    """Read and validate a study file and every mission of its grid; raises
    :class:`StudyFileError` (exit 2) naming the field, the axis values and the rule."""
    path = Path(path)
    source = str(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyFileError(source, [FieldError("", "no such file")]) from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise StudyFileError(source, [FieldError("", f"cannot read: {exc}")]) from None
    if not isinstance(data, dict):
        raise StudyFileError(source, [FieldError("", "the file must be a mapping of fields")])
    try:
        spec = StudyFile.model_validate(data)
    except ValidationError as exc:
        raise StudyFileError(source, _field_errors(exc)) from None
    mission_path = (path.parent / spec.mission).resolve()
    try:
        base_text = mission_path.read_text(encoding="utf-8")
        base = yaml.safe_load(base_text)
    except (OSError, yaml.YAMLError) as exc:
        raise StudyFileError(source, [FieldError("mission", f"cannot read: {exc}")]) from None
    if not isinstance(base, dict):
        raise StudyFileError(source, [FieldError("mission", "not a mapping of fields")])
    # What decides a trial's result besides its cell, seed and index: the base mission and
    # the fixed faults. Rows of another base never count for this study.
    fingerprint = hashlib.sha256(
        json.dumps(
            [base, spec.faults.model_dump() if spec.faults else None], sort_keys=True
        ).encode()
    ).hexdigest()[:16]
    missions: list[Mission] = []
    trials: list[TrialSpec] = []
    for cell in cells(spec.axes):
        mission_cell = {k: v for k, v in cell.items() if k not in FAULT_AXES}
        faults = _faults(spec, cell)
        for seed in spec.seeds:
            mission = _cell_mission(base, {**mission_cell, "seed": seed}, source)
            index = next((i for i, m in enumerate(missions) if m == mission), None)
            if index is None:
                missions.append(mission)
                index = len(missions) - 1
            for t in range(spec.trials):
                trials.append(
                    TrialSpec(
                        key=_key(fingerprint, cell, seed, t),
                        cell=tuple(cell.items()),
                        seed=seed,
                        trial=t,
                        mission_index=index,
                        faults=faults,
                    )
                )
    return Study(spec.name, path, dict(spec.axes), tuple(missions), tuple(trials), fingerprint)

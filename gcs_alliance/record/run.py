"""A run directory: what a simulation or a flight leaves behind (format in docs/run-format.md).

    meta.json       mission name, sysids, objectives, regroup point, seed, columns, source
    states.f64      one row per control step, little-endian float64, flushed as it goes
    events.jsonl    one JSON object per event, flushed as it goes
    summary.json    the figures of the run (written at the end, or by `gcs-alliance plot`)
    *.png           figures (see gcs_alliance.record.plots)

A row of ``states.f64`` is ``GLOBAL_COLUMNS`` then, for each vehicle in ``meta.sysids`` order,
``VEHICLE_COLUMNS``. A killed run keeps every complete row: a partial last row is ignored.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from gcs_alliance.core.phases import Decision, Event, FleetSnapshot, Phase
from gcs_alliance.core.tick import TickMetrics
from gcs_alliance.errors import GcsAllianceError
from gcs_alliance.mission.model import Mission

GLOBAL_COLUMNS = (
    "time_s",
    "phase",
    "alliance_count",
    "communications",
    "formation_error_m",
    "min_separation_m",
)
VEHICLE_COLUMNS = ("north_m", "east_m", "alt_m", "vn_mps", "ve_mps", "alliance", "leader", "alive")
PHASE_CODES = {p: i for i, p in enumerate(Phase)}


class RunDirError(GcsAllianceError):
    """A run directory that cannot be read."""

    exit_code = 2


def mission_meta(mission: Mission, source: str) -> dict[str, Any]:
    meta = _meta(mission, source)
    if mission.obstacles:  # no-fly zones (docs/obstacles.md); absent without any
        meta["obstacles"] = [
            {
                "name": mission.obstacle_label(k),
                "margin_m": o.margin_m,
                **(
                    {"polygon_m": [list(p) for p in o.polygon_m]}
                    if o.polygon_m is not None
                    else {"center_m": list(o.center_m or ()), "radius_m": o.radius_m}
                ),
            }
            for k, o in enumerate(mission.obstacles)
        ]
    return meta


def _meta(mission: Mission, source: str) -> dict[str, Any]:
    return {
        "format": 1,
        "source": source,
        "mission": mission.name,
        "seed": mission.seed,
        "sysids": list(mission.sysids),
        # each vehicle's identity beyond its id (issue 13): network (None: one network), sysid
        "networks": [mission.network_of(i) for i in range(len(mission.fleet))],
        "vehicle_sysids": [v.sysid for v in mission.fleet],
        "labels": list(mission.labels()),
        "objectives": [
            {
                "name": o.name,
                "position_m": list(o.position_m),
                "zone_radius_m": o.zone_radius_m,
                "required_uavs": o.required_uavs,
            }
            for o in mission.objectives
        ],
        "regroup": {
            "position_m": list(mission.regroup.position_m),
            "radius_m": mission.regroup.radius_m,
        },
        "origin": {
            "lat_deg": mission.origin.lat_deg,
            "lon_deg": mission.origin.lon_deg,
            "alt_m": mission.origin.alt_m,
        },
        "fence_m": None
        if mission.geofence is None
        else [list(p) for p in mission.geofence.polygon_m],
        "d_wing_m": mission.parameters.d_wing_m,
        "cruise_speed_mps": mission.parameters.cruise_speed_mps,
        "global_columns": list(GLOBAL_COLUMNS),
        "vehicle_columns": list(VEHICLE_COLUMNS),
    }


class RunWriter:
    """Appends rows and events to a run directory, flushing each so a killed run keeps data."""

    def __init__(self, directory: Path, meta: dict[str, Any]) -> None:
        self.directory = directory
        directory.mkdir(parents=True, exist_ok=True)
        self.sysids = list(meta["sysids"])
        # an event naming a vehicle by its id also names its network and sysid there
        nets, sysids = meta.get("networks"), meta.get("vehicle_sysids")
        self._identity: dict[int, dict[str, Any]] = (
            {
                vid: {"network": net, "vehicle_sysid": s, "vehicle": label}
                for vid, net, s, label in zip(
                    self.sysids, nets, sysids, meta["labels"], strict=True
                )
            }
            if nets and sysids and any(n is not None for n in nets)
            else {}
        )
        (directory / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
        self._states: IO[bytes] = open(directory / "states.f64", "wb")  # noqa: SIM115
        self._events: IO[str] = open(directory / "events.jsonl", "w")  # noqa: SIM115
        self.rows = 0

    def write_step(
        self,
        snap: FleetSnapshot,
        decision: Decision,
        metrics: TickMetrics,
        altitude_m: NDArray[np.float64] | None = None,
    ) -> None:
        n = len(self.sysids)
        g = decision.guidance
        row = np.empty(len(GLOBAL_COLUMNS) + n * len(VEHICLE_COLUMNS))
        row[: len(GLOBAL_COLUMNS)] = (
            snap.time,
            PHASE_CODES[decision.phase],
            decision.alliance_count,
            metrics.communications,
            metrics.formation_error_m,
            metrics.min_separation_m if math.isfinite(metrics.min_separation_m) else np.nan,
        )
        ids = np.asarray((*decision.alliance_ids, -1), dtype=float)
        veh = np.empty((n, len(VEHICLE_COLUMNS)))
        veh[:, 0:2] = snap.positions
        veh[:, 2] = g.altitude_m if altitude_m is None else altitude_m
        veh[:, 3:5] = snap.velocities
        veh[:, 5] = ids[g.alliance]  # index -1 picks the trailing -1
        veh[:, 6] = g.is_leader
        veh[:, 7] = snap.alive
        row[len(GLOBAL_COLUMNS) :] = veh.ravel()
        self._states.write(row.astype("<f8").tobytes())
        self._states.flush()
        self.rows += 1

    def write_events(self, events: tuple[Event, ...] | list[Event]) -> None:
        for e in events:
            rec = {"time_s": e.time, "kind": e.kind, "message": e.message, **e.data}
            if self._identity:
                self._name(rec)
            self._events.write(json.dumps(rec, default=_json_default) + "\n")
        if events:
            self._events.flush()

    def _name(self, rec: dict[str, Any]) -> None:
        """An event about a vehicle (``sysid``: its id) gains its network, its sysid there and
        its label; one about several (``sysids``: an outage's) gains their labels,
        ``vehicles``."""
        who = self._identity.get(rec.get("sysid", -1))
        if who is not None:
            rec.update(who)
        group = rec.get("sysids")
        if isinstance(group, list):
            rec["vehicles"] = [
                self._identity[s]["vehicle"] if s in self._identity else str(s) for s in group
            ]

    def close(self) -> None:
        self._states.close()
        self._events.close()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _json_default(o: object) -> object:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


@dataclass(frozen=True)
class RunData:
    """A run directory read back."""

    directory: Path
    meta: dict[str, Any]
    table: NDArray[np.float64]  # (steps, len(GLOBAL_COLUMNS))
    vehicles: NDArray[np.float64]  # (steps, n, len(VEHICLE_COLUMNS))
    events: list[dict[str, Any]]

    def column(self, name: str) -> NDArray[np.float64]:
        return self.table[:, GLOBAL_COLUMNS.index(name)]

    def vcol(self, name: str) -> NDArray[np.float64]:
        """(steps, n) of one vehicle column."""
        return self.vehicles[:, :, VEHICLE_COLUMNS.index(name)]

    @property
    def time(self) -> NDArray[np.float64]:
        return self.column("time_s")

    @property
    def labels(self) -> list[str]:
        """Each vehicle's name for people: ``17``, or ``north/17`` over several networks (a
        record from before networks: its id)."""
        return list(self.meta.get("labels") or map(str, self.meta["sysids"]))


def read_run(directory: str | Path) -> RunData:
    d = Path(directory)
    try:
        meta = json.loads((d / "meta.json").read_text())
        raw = np.fromfile(d / "states.f64", dtype="<f8")
        events = [
            json.loads(line)
            for line in (d / "events.jsonl").read_text().splitlines()
            if line.strip()
        ]
    except FileNotFoundError as exc:
        raise RunDirError(f"{d}: not a run directory (missing {Path(exc.filename).name})") from None
    except (json.JSONDecodeError, OSError) as exc:
        raise RunDirError(f"{d}: unreadable run directory: {exc}") from None
    n = len(meta["sysids"])
    width = len(GLOBAL_COLUMNS) + n * len(VEHICLE_COLUMNS)
    rows = raw.size // width
    raw = raw[: rows * width].reshape(rows, width)
    table = raw[:, : len(GLOBAL_COLUMNS)]
    vehicles = raw[:, len(GLOBAL_COLUMNS) :].reshape(rows, n, len(VEHICLE_COLUMNS))
    return RunData(d, meta, table, vehicles, events)

"""The operator's seat on a fleet that flies no mission (``status --ui``; issue 12, item 1):
what the map shows of the vehicles at some links, their life-cycle events, and the commands
that make sense without a mission, per vehicle hold, land and RTL (the commands ``gcs-alliance
fleet`` sends). It serves the page what :class:`~gcs_alliance.orchestrator.operator.Operator`
serves during a run, in the same frame layout (docs/ui.md "status --ui"), and is, with
``operator.py``, where the operator's side reaches the link layer (CONTRIBUTING.md rule 19).

- **Ids.** A vehicle's id in a frame and a command is its sysid, unless another vehicle seen
  before it has that sysid (the same sysid on two links or networks): then ``1000 * (link +
  1) + sysid``. An id, once given, never changes. Its label is the status table's:
  ``link:sysid``, or ``NAME/sysid`` on a ``--network NAME=URL`` link.
- **The map's frame.** North, east and altitude (m) of each vehicle's last GLOBAL_POSITION_INT
  about the map's origin: ``--origin`` if given, else the first position fix heard (of the
  vehicle with the lowest id among those with one), at its home altitude (the fix's altitude
  less its ``relative_alt``), so that altitudes are heights above that vehicle's home. A
  vehicle that sends no GLOBAL_POSITION_INT is in the table, not on the map.
- **Events.** ``life_seen`` when a vehicle is first heard, then the transitions of its life
  cycle (``fleet/lifecycle.py``: ready, guided, stale, lost, back, rebooted; ``left`` and
  ``in_formation`` belong to a formation, which ``status`` never flies), ``mode`` and
  ``armed`` / ``disarmed`` when its heartbeat changes, and ``operator_command`` for each
  command with its acks. Times are seconds since ``status`` started (the ground station's
  clock: there is no mission clock); the log keeps at most :data:`MAX_EVENTS`.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

import numpy as np

from gcs_alliance.core.geodesy import to_ned
from gcs_alliance.core.health import HealthChange, LinkHealth
from gcs_alliance.fleet.lifecycle import Life, Reading, advance
from gcs_alliance.fleet.modes import ModeRole, role_mode
from gcs_alliance.fleet.state import GeoOrigin, Vehicle, VehicleKey
from gcs_alliance.link.link import Link
from gcs_alliance.link.network import Network
from gcs_alliance.orchestrator.operator import (
    COMMAND_TIMEOUT_S,
    CommandRefused,
    Outcome,
    StatusCache,
    VehicleCommand,
    land_vehicles,
    outcome_of,
    rounded,
)
from gcs_alliance.orchestrator.preflight import is_ready

#: The per-vehicle actions of the page and the API without a mission.
ACTIONS = ("hold", "land", "rtl")
#: The event log's bound (a link that flaps for days must not grow it without end).
MAX_EVENTS = 50_000
_NO_HEADING = 65535  # GLOBAL_POSITION_INT.hdg when the vehicle does not know it


class FleetWatch:
    """The vehicles of ``net`` as the map shows them, their events, and their commands.

    ``names``: link id -> its network's name (``--network NAME=URL``), read when a label is
    made; ``origin``: the map's origin, None to take the first fix. :meth:`attach` subscribes
    to the network (discovery, heartbeats, health changes); nothing polls."""

    def __init__(
        self, net: Network, names: dict[int, str] | None = None, origin: GeoOrigin | None = None
    ) -> None:
        self.net = net
        self.names = names if names is not None else {}
        self.origin = origin
        self.origin_given = origin is not None
        self.events: list[dict[str, Any]] = []
        self.ids: dict[VehicleKey, int] = {}
        self._lives: dict[VehicleKey, tuple[Life, int]] = {}  # state, reboots when it moved
        self._heard: dict[VehicleKey, tuple[str, bool]] = {}  # the mode and armed last logged
        self._statuses = StatusCache()
        self._lock = asyncio.Lock()
        self._t0 = net.now()

    # --- what the network tells us ----------------------------------------------------------

    def attach(self) -> None:
        self.net.on_vehicle(self._seen)
        self.net.on_message("HEARTBEAT", self._on_heartbeat)
        self.net.on_health_change(self._on_health)
        for v in self.net.fleet:  # heard before we listened
            self._seen(v)

    def _seen(self, v: Vehicle) -> None:
        if v.key in self.ids:
            return
        taken = set(self.ids.values())
        self.ids[v.key] = v.sysid if v.sysid not in taken else 1000 * (v.link + 1) + v.sysid
        self._lives[v.key] = (Life.SEEN, v.guard.reboots)
        self._heard[v.key] = (v.mode, v.armed)
        armed = "armed" if v.armed else "disarmed"
        self.log(
            "life_seen", f"vehicle {self.label(v)}: seen ({v.autopilot_name}, {v.mode}, {armed})"
        )
        self._step(v)

    def _on_heartbeat(self, m: Any, link: Link) -> None:
        v = self.net.fleet.find(VehicleKey(link.id, m.get_srcSystem()))
        if v is not None and v.key in self.ids:
            self._step(v)

    def _on_health(self, change: HealthChange) -> None:
        v = self.net.fleet.find(change.key) if isinstance(change.key, VehicleKey) else None
        if v is not None and v.key in self.ids:
            self._step(v)

    def _step(self, v: Vehicle) -> None:
        """Log what changed of ``v``: its mode, armed state and life-cycle state."""
        mode, armed = v.mode, v.armed
        was_mode, was_armed = self._heard[v.key]
        name = self.label(v)
        if mode != was_mode:
            self.log("mode", f"vehicle {name}: mode {was_mode} -> {mode}")
        if armed != was_armed:
            self.log(
                "armed" if armed else "disarmed",
                f"vehicle {name}: {'armed' if armed else 'disarmed'}",
            )
        self._heard[v.key] = (mode, armed)
        state, reboots = self._lives[v.key]
        r = self._reading(v)
        for tr in advance(state, r, reboots):
            state, reboots = tr.after, r.reboots
            self.log(f"life_{tr.after.value}", f"vehicle {name}: {tr.after.value} ({tr.reason})")
        self._lives[v.key] = (state, reboots)
        if self.origin is None:
            self._take_origin()

    def _reading(self, v: Vehicle) -> Reading:
        try:
            guided = v.mode == role_mode(v.autopilot, "guided", v.mav_type)
        except ValueError:  # an autopilot with no guided mode we know
            guided = False
        ess = v.message("EXTENDED_SYS_STATE")
        return Reading(
            health=v.health(self.net.now()),
            ready=is_ready(self.net, v.key),
            mode=v.mode,
            guided=guided,
            armed=v.armed,
            system_status=v.system_status,
            landed_state=None if ess is None else int(ess.landed_state),
            reboots=v.guard.reboots,
        )

    def _take_origin(self) -> None:
        """The first fix heard as the map's origin, at its vehicle's home altitude."""
        for key, _ in sorted(self.ids.items(), key=lambda kv: kv[1]):
            gp = self.net.fleet.get(key).message("GLOBAL_POSITION_INT")
            if gp is not None and (gp.lat or gp.lon):
                home_alt = (gp.alt - gp.relative_alt) * 1e-3
                self.origin = GeoOrigin(gp.lat * 1e-7, gp.lon * 1e-7, home_alt)
                o = self.origin
                self.log(
                    "map_origin",
                    f"map origin: vehicle {self.label(self.net.fleet.get(key))}'s first fix, "
                    f"{o.lat_deg:.7f}, {o.lon_deg:.7f}, {o.alt_m:.1f} m",
                )
                return

    def log(self, kind: str, message: str) -> None:
        if len(self.events) >= MAX_EVENTS:
            return
        if len(self.events) == MAX_EVENTS - 1:
            kind, message = "log_full", f"event log full ({MAX_EVENTS}): later events not shown"
        t = round(self.net.now() - self._t0, 2)
        self.events.append({"time_s": t, "kind": kind, "message": message})

    def label(self, v: Vehicle) -> str:
        name = self.names.get(v.link)
        return f"{name}/{v.sysid}" if name is not None else f"{v.link}:{v.sysid}"

    # --- commands ---------------------------------------------------------------------------

    async def execute(self, command: Any) -> Outcome:
        """A per-vehicle hold, land or rtl (:class:`VehicleCommand`, ``sysid`` its id here);
        anything else is refused (no mission: nothing to pause, resume, abort or add to)."""
        if not isinstance(command, VehicleCommand):
            raise CommandRefused(
                f"{command.kind}: status flies no mission; per vehicle: {', '.join(ACTIONS)}"
            )
        if command.action not in ACTIONS:
            raise CommandRefused(
                f"{command.action}: no formation to release a vehicle from; "
                f"per vehicle: {', '.join(ACTIONS)}"
            )
        key = next((k for k, i in self.ids.items() if i == command.sysid), None)
        if key is None:
            raise CommandRefused(f"no vehicle {command.sysid} seen")
        async with self._lock, asyncio.timeout(COMMAND_TIMEOUT_S):
            if command.action == "land":
                acks = await land_vehicles(self.net, [key])
            else:
                role: ModeRole = "hold" if command.action == "hold" else "rtl"
                acks = await self.net.commands.set_role_mode([key], role)
        name = self.label(self.net.fleet.get(key))
        answer = acks[key]
        outcome = outcome_of(
            f"vehicle {name}: {command.action.upper()}: {answer}", {command.sysid: answer}
        )
        self.log("operator_command", f"operator: {outcome.message}")
        return outcome

    # --- the view ---------------------------------------------------------------------------

    def meta(self) -> dict[str, Any]:
        """What the page draws once: no mission layers; the origin if ``--origin`` gave it."""
        o = self.origin if self.origin_given else None
        return {
            "format": 1,
            "source": "status",
            "mission": "fleet status",
            "origin": None if o is None else _origin(o),
            "objectives": [],
        }

    def view(self) -> dict[str, Any]:
        """The fleet now, in the layout of :meth:`Operator.view` (no alliances, leaders,
        slots or objectives), with each vehicle's label and life state and the map's origin."""
        net = self.net
        if self.origin is None:
            self._take_origin()
        order = sorted(self.ids.items(), key=lambda kv: kv[1])
        keys = [k for k, _ in order]
        vs = [net.fleet.get(k) for k in keys]
        n = len(vs)
        geo = np.full((n, 6), np.nan)  # lat, lon, alt AMSL, vn, ve, heading (deg)
        for i, v in enumerate(vs):
            gp = v.last.get("GLOBAL_POSITION_INT")
            if gp is not None:
                hdg = math.nan if gp.hdg == _NO_HEADING else gp.hdg * 0.01
                geo[i] = (
                    gp.lat * 1e-7,
                    gp.lon * 1e-7,
                    gp.alt * 1e-3,
                    gp.vx * 0.01,
                    gp.vy * 0.01,
                    hdg,
                )
        ned = np.full((n, 3), np.nan)
        if self.origin is not None and n:
            o, cfg = self.origin, net.fleet.config
            origin = (o.lat_deg, o.lon_deg, o.alt_m)
            north, east, down = to_ned(
                geo[:, 0], geo[:, 1], geo[:, 2], origin, cfg.geodesy, cfg.earth_radius_m
            )
            ned = np.column_stack([north, east, down])
        vn, ve = geo[:, 3], geo[:, 4]
        with np.errstate(invalid="ignore"):
            course = np.degrees(np.arctan2(ve, vn)) % 360.0
        heading = np.where(np.isfinite(geo[:, 5]), geo[:, 5], course)
        links = net.fleet.health_of(keys, net.now())
        status = [self._statuses.get(v) for v in vs]
        vehicles = {
            "sysid": [i for _, i in order],
            "label": [self.label(v) for v in vs],
            "north": rounded(ned[:, 0]),
            "east": rounded(ned[:, 1]),
            "alt": rounded(-ned[:, 2]),
            "speed": rounded(np.hypot(vn, ve)),
            "heading": rounded(heading),
            "alliance": [-1] * n,
            "leader": [False] * n,
            "alive": [h is not LinkHealth.LOST for h in links],
            "mode": [s[0] for s in status],
            "armed": [s[1] for s in status],
            "battery_pct": [s[2] for s in status],
            "battery_v": [s[3] for s in status],
            "link": [h.value for h in links],
            "life": [self._lives[k][0].value for k in keys],
        }
        return {
            "running": True,
            "finished": False,
            "time_s": round(net.now() - self._t0, 2),
            "origin": None if self.origin is None else _origin(self.origin),
            "vehicles": vehicles,
        }


def _origin(o: GeoOrigin) -> dict[str, float]:
    return {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m}


__all__ = ["ACTIONS", "MAX_EVENTS", "FleetWatch"]

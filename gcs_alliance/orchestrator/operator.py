"""The operator's seat (issue 12): one typed command API for the web page, the HTTP API and the
command line (CONTRIBUTING.md rule 19), and the fleet view they all read.

Commands are pydantic models told apart by ``kind`` (:data:`Command`, :func:`parse_command`),
so a request from the page is validated once, at the edge, like a mission file. An
:class:`Operator` is attached to a flight's control loop (``fly_mission(on_loop=...)``) and
executes them: it (and ``orchestrator/watch.py``, the same seat on a fleet flying no mission,
for ``status --ui``) is where the operator's side talks to the link layer (mode changes and
LAND through :class:`Network`); a user interface only serializes what :meth:`Operator.view`
returns and posts commands to :meth:`Operator.execute`.

"Hold" (pause, a vehicle's hold) is the network's ``hold`` role (``fleet/modes.py``):
ArduPilot GUIDED with a position-hold target at the vehicle's position and altitude, PX4
AUTO.LOITER; never LOITER, which an ArduCopter without RC flies down to the ground.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from gcs_alliance.core.phases import Event
from gcs_alliance.errors import GcsAllianceError
from gcs_alliance.fleet.modes import MAV_TYPE_FIXED_WING, ModeRole
from gcs_alliance.fleet.state import Vehicle, VehicleKey
from gcs_alliance.link.network import Network
from gcs_alliance.mission.load import parse_mission
from gcs_alliance.mission.model import Mission
from gcs_alliance.mission.plan import mission_plan
from gcs_alliance.orchestrator.control_loop import ControlLoop

#: How long one command may take, every vehicle's acknowledgement included (wall seconds).
COMMAND_TIMEOUT_S = 15.0


class _Command(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Pause(_Command):
    """Every vehicle holds; the mission clock stops."""

    kind: Literal["pause"] = "pause"


class Resume(_Command):
    """Every vehicle in the formation back in its guided mode; the mission goes on."""

    kind: Literal["resume"] = "resume"


class Abort(_Command):
    """End the mission: every vehicle returns to launch or lands."""

    kind: Literal["abort"] = "abort"
    action: Literal["rtl", "land"] = "rtl"


class VehicleCommand(_Command):
    """One vehicle: out of the formation (``release``: no more setpoints, left in its mode),
    or out of it and holding, landing or returning to launch."""

    kind: Literal["vehicle"] = "vehicle"
    #: the vehicle's id in the mission (``Mission.ids``: its sysid on a one-network mission)
    sysid: int = Field(ge=1, le=65_535)
    action: Literal["release", "hold", "land", "rtl"]


class AddObjective(_Command):
    """A new objective at a point of the mission frame, active at once; validated as a mission
    file's objective (its ``task`` and ``formation`` as in the file)."""

    kind: Literal["add_objective"] = "add_objective"
    position_m: tuple[float, float]
    required_uavs: int = Field(ge=1)
    zone_radius_m: float = Field(gt=0, default=400.0)
    task: dict[str, Any] = Field(
        default_factory=lambda: {"kind": "orbit", "orbit_radius_m": 300.0, "duration_s": 60.0}
    )
    name: str | None = None


Command = Annotated[
    Pause | Resume | Abort | VehicleCommand | AddObjective, Field(discriminator="kind")
]
_COMMAND = TypeAdapter(Command)


class CommandRefused(GcsAllianceError):
    """A command that is invalid, or that cannot be carried out now."""

    exit_code = 2


def parse_command(data: Any) -> Pause | Resume | Abort | VehicleCommand | AddObjective:
    """Validate a command as sent by the page or the API (a JSON object with ``kind``)."""
    try:
        return _COMMAND.validate_python(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise CommandRefused(f"bad command: {where}: {first['msg']}") from None


@dataclass(frozen=True)
class Outcome:
    """What a command did: ``ok``, a one-line message, and each vehicle's answer."""

    ok: bool
    message: str
    vehicles: dict[int, str]

    def as_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "message": self.message, "vehicles": self.vehicles}


class Operator:
    """Executes commands on the running flight and gives the fleet's view.

    ``attach`` is the flight's ``on_loop`` hook; before the control loop starts and after it
    ends every command is refused. Commands are executed one at a time, in order.
    """

    def __init__(self, mission: Mission | None) -> None:
        self.mission = mission  # None: no objective can be added (a benchmark's bare plan)
        self.loop: ControlLoop | None = None
        self.events: list[dict[str, Any]] = []  # every event of the run, as recorded
        self.finished = False
        self._lock = asyncio.Lock()
        self._statuses = StatusCache()

    # --- hooks of the flight ----------------------------------------------------------------

    def attach(self, loop: ControlLoop | None) -> None:
        self.loop = loop
        if loop is None:
            self.finished = True

    def on_event(self, e: Event) -> None:
        self.events.append({"time_s": e.time, "kind": e.kind, "message": e.message})

    # --- commands ---------------------------------------------------------------------------

    async def execute(
        self, command: Pause | Resume | Abort | VehicleCommand | AddObjective
    ) -> Outcome:
        async with self._lock:
            loop = self.loop
            if loop is None:
                raise CommandRefused(
                    "the mission is over" if self.finished else "the mission has not started yet"
                )
            async with asyncio.timeout(COMMAND_TIMEOUT_S):
                outcome = await self._execute(loop, command)
            t = loop.mission_time
            loop.log_event(
                Event(
                    t,
                    "operator_command",
                    f"operator: {outcome.message}",
                    {"command": command.model_dump(), "ok": outcome.ok, "acks": outcome.vehicles},
                )
            )
            if isinstance(command, Abort):
                loop.stop(f"abort ({command.action})")
            return outcome

    async def _execute(
        self, loop: ControlLoop, c: Pause | Resume | Abort | VehicleCommand | AddObjective
    ) -> Outcome:
        net = loop.net
        active = self._active_keys(loop)
        if isinstance(c, Pause):
            if loop.paused:
                raise CommandRefused("already paused")
            loop.pause()
            acks = await self._modes(net, loop, active, "hold")
            return outcome_of(f"paused: {len(active)} vehicle(s) hold", acks)
        if isinstance(c, Resume):
            if not loop.paused:
                raise CommandRefused("not paused")
            acks = await self._modes(net, loop, active, "guided")
            loop.resume()
            return outcome_of(f"resumed: {len(active)} vehicle(s) guided", acks)
        if isinstance(c, Abort):
            loop.pause()  # no more setpoints; execute() stops the loop once this is logged
            if c.action == "land":
                acks = await self._land(net, loop, loop.keys)
            else:
                acks = await self._modes(net, loop, loop.keys, "rtl")
            return outcome_of(f"abort: every vehicle {c.action.upper()}", acks)
        if isinstance(c, VehicleCommand):
            key = self._key(loop, c.sysid)
            loop.release(c.sysid)
            if c.action == "release":
                return Outcome(True, f"vehicle {c.sysid} released from the formation", {})
            if c.action == "land":
                acks = await self._land(net, loop, [key])
            else:
                acks = await self._modes(net, loop, [key], c.action)
            return outcome_of(f"vehicle {c.sysid}: {c.action.upper()}", acks)
        return self._add_objective(loop, c)

    def _add_objective(self, loop: ControlLoop, c: AddObjective) -> Outcome:
        state = loop.mission_state
        if state is None or self.mission is None:
            raise CommandRefused("the mission has not started yet")
        name = c.name or f"op{len(loop.plan.objectives) + 1}"
        obj = {
            "name": name,
            "position_m": list(c.position_m),
            "required_uavs": c.required_uavs,
            "zone_radius_m": c.zone_radius_m,
            "task": c.task,
            # active now: the machine counts activation from the mission's start
            "activation_time_s": max(0.0, loop.mission_time - state.started_at),
        }
        data = self.mission.model_dump(mode="json", exclude_none=True)
        data["objectives"] = [*data["objectives"], obj]
        # An objective added in flight waits for free UAVs (the core reports it waiting), as
        # the file's "shortfall: queue" says; only the fleet's size bounds it (below).
        data["shortfall"] = "queue"
        try:
            mission = parse_mission(data, "objective")
        except GcsAllianceError as exc:
            raise CommandRefused(str(exc)) from None
        if c.required_uavs > len(loop.keys):
            raise CommandRefused(f"needs {c.required_uavs} UAVs, the fleet has {len(loop.keys)}")
        spec = mission_plan(mission).objectives[-1]
        try:
            loop.add_objective(spec)
        except ValueError as exc:
            raise CommandRefused(str(exc)) from None
        self.mission = mission
        n, e = c.position_m
        return Outcome(
            True,
            f"objective {name} added at ({n:.0f}, {e:.0f}) m, {c.required_uavs} UAV(s)",
            {},
        )

    # --- the link layer, here only ---------------------------------------------------------

    @staticmethod
    def _active_keys(loop: ControlLoop) -> list[VehicleKey]:
        return [k for k, r in zip(loop.keys, loop.released, strict=True) if not r]

    @staticmethod
    def _key(loop: ControlLoop, vid: int) -> VehicleKey:
        """The link key of the vehicle whose mission id is ``vid``."""
        ids = loop.plan.sysids
        if vid not in ids:
            raise CommandRefused(f"no vehicle {vid} in this mission")
        return loop.keys[ids.index(vid)]

    @staticmethod
    def _ids(loop: ControlLoop) -> dict[VehicleKey, int]:
        return dict(zip(loop.keys, loop.plan.sysids, strict=True))

    @classmethod
    async def _modes(
        cls, net: Network, loop: ControlLoop, keys: list[VehicleKey], role: ModeRole
    ) -> dict[int, str]:
        results = await net.commands.set_role_mode(keys, role)
        ids = cls._ids(loop)
        return {ids[k]: r for k, r in results.items()}

    @classmethod
    async def _land(cls, net: Network, loop: ControlLoop, keys: list[VehicleKey]) -> dict[int, str]:
        ids = cls._ids(loop)
        return {ids[k]: r for k, r in (await land_vehicles(net, keys)).items()}

    # --- the view ---------------------------------------------------------------------------

    def view(self) -> dict[str, Any]:
        """The fleet now, as plain data for a user interface: the last tick's snapshot and
        decision (what the run record gets) and each vehicle's mode, armed state, battery and
        link health. Arrays are gathered once; nothing here runs on the control loop's path."""
        loop = self.loop
        if loop is None or loop.last_snapshot is None or loop.last_tick is None:
            return {"running": False, "finished": self.finished}
        snap, tick = loop.last_snapshot, loop.last_tick
        g = tick.decision.guidance
        net = loop.net
        ids = np.asarray((*tick.decision.alliance_ids, -1))
        alliance = ids[g.alliance]
        vel = snap.velocities
        heading = np.degrees(np.arctan2(vel[:, 1], vel[:, 0])) % 360.0
        down = loop.last_down if loop.last_down is not None else np.zeros(len(loop.keys))
        slots = _slots(g.offsets, g.alliance, g.is_leader, snap.positions)
        links = net.fleet.health_of(loop.keys, net.now())  # one pass, not one per vehicle
        status = [self._statuses.get(net.fleet.get(k)) for k in loop.keys]
        vehicles = {
            "sysid": snap.sysids.tolist(),
            "north": rounded(snap.positions[:, 0]),
            "east": rounded(snap.positions[:, 1]),
            "alt": rounded(-down),
            "speed": rounded(np.hypot(vel[:, 0], vel[:, 1])),
            "heading": rounded(heading),
            "alliance": alliance.astype(int).tolist(),
            "leader": g.is_leader.tolist(),
            "alive": snap.alive.tolist(),
            "released": loop.released.tolist(),
            "slot_north": rounded(slots[:, 0]),
            "slot_east": rounded(slots[:, 1]),
            "mode": [s[0] for s in status],
            "armed": [s[1] for s in status],
            "battery_pct": [s[2] for s in status],
            "battery_v": [s[3] for s in status],
            "link": [h.value for h in links],
        }
        state = loop.mission_state
        return {
            "running": True,
            "finished": self.finished,
            "time_s": round(snap.time, 2),
            "phase": tick.decision.phase.value,
            "paused": loop.paused,
            "alliance_count": tick.decision.alliance_count,
            "objectives": [
                {
                    "name": o.name,
                    "position_m": list(o.position),
                    "zone_radius_m": o.zone_radius,
                    "required": o.required,
                    "status": None if state is None else state.objectives[i].value,
                }
                for i, o in enumerate(loop.plan.objectives)
            ],
            "vehicles": vehicles,
        }


_Status = tuple[str, bool, float | None, float | None]  # mode, armed, battery %, V (0.01)


class StatusCache:
    """Each vehicle's mode, armed state and battery for a user interface's frame, decoded
    again only when one of the messages they come from is new (most are not, from one frame
    to the next)."""

    def __init__(self) -> None:
        #: per vehicle, the messages its status was decoded from, and that status
        self._seen: dict[VehicleKey, tuple[Any, Any, Any, _Status]] = {}

    def get(self, v: Vehicle) -> _Status:
        last = v.last
        hb, bs, ss = last.get("HEARTBEAT"), last.get("BATTERY_STATUS"), last.get("SYS_STATUS")
        seen = self._seen.get(v.key)
        if seen is None or seen[0] is not hb or seen[1] is not bs or seen[2] is not ss:
            seen = self._seen[v.key] = (hb, bs, ss, _decode_status(v))
        return seen[3]


def _decode_status(v: Vehicle) -> _Status:
    volt, pct = v.battery
    return v.mode, v.armed, pct, None if volt is None else round(volt, 2)


async def land_vehicles(net: Network, keys: list[VehicleKey]) -> dict[VehicleKey, str]:
    """Land each vehicle where it is (MAV_CMD_NAV_LAND), concurrently; a fixed wing, which
    takes no NAV_LAND command, in its mode for the "land" role (``fleet/modes.py``: ArduPlane
    RTL). Never raises: vehicle -> "OK" or the error text."""
    planes = [k for k in keys if net.fleet.get(k).mav_type == MAV_TYPE_FIXED_WING]
    others = [k for k in keys if k not in planes]
    results = await asyncio.gather(*(net.commands.land(k) for k in others), return_exceptions=True)
    out = {
        k: "OK" if not isinstance(r, BaseException) else str(r)
        for k, r in zip(others, results, strict=True)
    }
    if planes:
        out.update(await net.commands.set_role_mode(planes, "land"))
    return out


def rounded(a: np.ndarray, digits: int = 1) -> list[float | None]:
    """``a`` (n,) rounded to ``digits``, as a JSON list (None for NaN or infinity)."""
    values = np.round(a, digits)
    if np.isfinite(values).all():  # the usual case: no pass in Python
        return values.tolist()  # type: ignore[no-any-return]
    return [None if not math.isfinite(x) else x for x in values.tolist()]


def _slots(
    offsets: np.ndarray, alliance: np.ndarray, is_leader: np.ndarray, positions: np.ndarray
) -> np.ndarray:
    """Each vehicle's planned slot in the mission frame: its formation offset moved so that its
    alliance's leader sits on its own slot (only differences within an alliance matter)."""
    out = np.full_like(positions, np.nan)
    for a in np.unique(alliance[alliance >= 0]):
        rows = np.flatnonzero(alliance == a)
        lead = rows[is_leader[rows]]
        ref = lead[0] if lead.size else rows[0]
        out[rows] = offsets[rows] - offsets[ref] + positions[ref]
    return out


def outcome_of(message: str, acks: dict[int, str]) -> Outcome:
    """``message``, with the vehicles that did not answer "OK" named; ok if none."""
    bad = {s: r for s, r in acks.items() if r != "OK"}
    if bad:
        message += f"; refused or unanswered by {sorted(bad)}"
    return Outcome(not bad, message, acks)


__all__ = [
    "Abort",
    "AddObjective",
    "Command",
    "CommandRefused",
    "Operator",
    "Outcome",
    "Pause",
    "Resume",
    "StatusCache",
    "VehicleCommand",
    "land_vehicles",
    "outcome_of",
    "parse_command",
    "rounded",
]

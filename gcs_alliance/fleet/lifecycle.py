"""A vehicle's life in the fleet as an explicit state machine (CONTRIBUTING.md rules 4 and 18;
issue 11, item 1; docs/ground-station.md "A vehicle's life").

States and what moves a vehicle between them, decided from telemetry alone (its HEARTBEAT's
mode, armed bit and system status, EXTENDED_SYS_STATE's landed state when it sends one, the link
health of ``core/health.py`` and the clock guard's reboot count)::

    seen -> ready -> guided -> in_formation
    in_formation -> left          the mode changed (anyone else: an operator, a pilot, the
                                  autopilot), disarmed, landed or landing, autopilot failsafe
    any -> stale                  heartbeat recent, position telemetry not (``health``)
    any -> lost                   no heartbeat (``health``)
    any -> rebooted               its clock started again (the guard's reboot count moved)
    stale / lost -> back          the link is healthy again
    rebooted -> back              healthy and ready to fly again (the reboot finished)
    left -> back                  in the guided mode and armed again, with no reason to leave
    back -> in_formation          prepared again and re-admitted by the control loop

:func:`next_state` is the one transition function (one edge per call, pure); :func:`advance`
follows edges until none applies and returns each as a :class:`Transition`, which the
orchestrator logs as an event ``life_<state>``. What the orchestrator does about a state (no
setpoints while out, preparation on ``back``) is :func:`is_out` and its own code
(``orchestrator/lifecycle.py``), never a second reading of the raw messages.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum

from gcs_alliance.core.health import LinkHealth

#: MAV_STATE values that mean the autopilot is in a failsafe of its own (ArduPilot sets
#: CRITICAL while a failsafe lasts; EMERGENCY is worse).
MAV_STATE_CRITICAL = 5
MAV_STATE_EMERGENCY = 6
#: MAV_LANDED_STATE values of EXTENDED_SYS_STATE that end a vehicle's part in the formation.
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_LANDING = 4


class Life(StrEnum):
    SEEN = "seen"  # heard, not (yet) ready to fly
    READY = "ready"  # pre-arm checks and position fix
    GUIDED = "guided"  # in the mode the mission flies it in, and armed
    IN_FORMATION = "in_formation"  # the control loop flies it in an alliance
    LEFT = "left"  # someone or something else took it: out until it is guided again
    STALE = "stale"  # heartbeat, but no position telemetry
    LOST = "lost"  # no heartbeat
    REBOOTED = "rebooted"  # its clock started again
    BACK = "back"  # ours again: to be prepared and re-admitted


@dataclass(frozen=True)
class Reading:
    """What telemetry says of one vehicle at one instant (the orchestrator builds it)."""

    health: LinkHealth
    ready: bool  # pre-arm checks pass and the position is fixed
    mode: str  # the HEARTBEAT's mode name
    guided: bool  # ``mode`` is a mode the mission flies it in (or prepares it in)
    armed: bool
    system_status: int = 4  # MAV_STATE (4: ACTIVE)
    landed_state: int | None = None  # EXTENDED_SYS_STATE's, None if it sends none
    reboots: int = 0  # the clock guard's count so far
    in_formation: bool = False  # the control loop flies it (set by the orchestrator)


@dataclass(frozen=True)
class Transition:
    before: Life
    after: Life
    reason: str


def leave_reason(r: Reading) -> str | None:
    """Why a vehicle in the formation is no longer ours to fly, or None."""
    if not r.armed:
        return "disarmed"
    if r.landed_state == MAV_LANDED_STATE_ON_GROUND:
        return "landed"
    if r.landed_state == MAV_LANDED_STATE_LANDING:
        return "landing"
    if r.system_status in (MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY):
        return f"autopilot failsafe ({r.mode})"
    if not r.guided:
        return f"mode changed to {r.mode}"
    return None


def next_state(state: Life, r: Reading, reboots_seen: int) -> tuple[Life, str] | None:
    """The one edge from ``state`` that ``r`` takes, with its reason, or None. ``reboots_seen``
    is the reboot count when the vehicle last took an edge (a higher ``r.reboots``: a reboot)."""
    if r.reboots > reboots_seen and state is not Life.REBOOTED:
        return Life.REBOOTED, "its clock started again"
    if r.health is LinkHealth.LOST and state not in (Life.LOST, Life.SEEN):
        return Life.LOST, "no heartbeat"
    if r.health is LinkHealth.STALE and state not in (Life.STALE, Life.LOST, Life.SEEN):
        return Life.STALE, "no position telemetry"
    if r.health is not LinkHealth.OK:
        return None
    match state:
        case Life.SEEN:
            return (Life.READY, "pre-arm checks pass") if r.ready else None
        case Life.READY:
            return (Life.GUIDED, f"{r.mode}, armed") if r.guided and r.armed else None
        case Life.GUIDED | Life.BACK:
            return (Life.IN_FORMATION, "flown by the control loop") if r.in_formation else None
        case Life.IN_FORMATION:
            why = leave_reason(r)
            return (Life.LEFT, why) if why is not None else None
        case Life.LEFT:
            return (Life.BACK, f"{r.mode} and armed again") if leave_reason(r) is None else None
        case Life.STALE | Life.LOST:
            return Life.BACK, "link restored"
        case Life.REBOOTED:
            return (Life.BACK, "reboot finished, ready to fly") if r.ready else None
    return None


def advance(state: Life, r: Reading, reboots_seen: int) -> list[Transition]:
    """Every edge ``r`` takes from ``state``, in order (at most one per state: no edge chain
    can loop, since ``left`` needs a reason to leave and ``back`` from it needs none). Once an
    edge has taken the vehicle out (left, lost, rebooted), the rest of the chain reads it as out
    of the formation (the orchestrator takes it out at once): a reboot goes on to ``back`` and
    waits there to be prepared, never straight back ``in_formation``."""
    out: list[Transition] = []
    for _ in range(len(Life)):
        edge = next_state(state, r, reboots_seen)
        if edge is None:
            break
        reboots_seen = r.reboots
        out.append(Transition(state, edge[0], edge[1]))
        state = edge[0]
        if state in (Life.LEFT, Life.LOST, Life.REBOOTED) and r.in_formation:
            r = replace(r, in_formation=False)
    return out


def is_out(state: Life) -> bool:
    """No setpoints and no place in an alliance: the vehicle is not ours to fly now (``back``
    stays out until the control loop has prepared and re-admitted it)."""
    return state in (Life.LEFT, Life.LOST, Life.REBOOTED, Life.BACK)

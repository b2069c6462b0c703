"""How a flight over MAVLink is flown and what it reports: the options, the loop's own
statistics, the result, and the telemetry the control loop asks each vehicle for."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from gcs_alliance.core.phases import (
    Decision,
    Event,
)
from gcs_alliance.fleet.outage import OutagePolicy
from gcs_alliance.link.bandwidth import UNUSED_STREAMS, LinkPlan, plan_link
from gcs_alliance.link.signing import SigningKey
from gcs_alliance.mission.model import Mission
from gcs_alliance.missionproto.transaction import Policy
from gcs_alliance.orchestrator.latency import DurationHistogram

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"


@dataclass(frozen=True)
class FlightOptions:
    """How to fly: links, identity, health thresholds, where to record."""

    urls: tuple[str, ...]
    out_dir: Path
    #: a mission with ``networks``: each network's URLs (orchestrator/networks.py
    #: ``network_urls``); a network left out opens the file's
    networks: tuple[tuple[str, tuple[str, ...]], ...] = ()
    gcs_sysid: int = 255
    gcs_compid: int = 190
    position_source: Literal["local", "global"] = "global"
    geodesy: Literal["wgs84", "flat"] = "wgs84"
    discover_timeout_s: float = 30.0
    climb_timeout_s: float = 120.0
    stale_after_s: float = 3.0
    lost_after_s: float = 5.0
    vehicle_lost_after_s: float = 5.0
    #: a link's vehicles (or all of them) gone quiet together are an outage, not as many
    #: losses; they are lost only when it lasts longer than this (s, wall or vehicle time;
    #: fleet/outage.py, docs/ground-station.md "Outages")
    outage_lost_after_s: float = 30.0
    end_action: Literal["hold", "land", "rtl"] | None = None  # None: the mission's on_done
    upload_fallback: bool = True  # fallback routes and failsafe parameters before take-off
    #: Without a ``failsafe`` section in the mission file, set each vehicle's GCS-loss
    #: failsafe anyway (continue its fallback route, or RTL without fallback routes); False:
    #: leave the vehicles' failsafe parameters as they are (``run --no-failsafe``).
    default_failsafe: bool = True
    #: Each PARAM_SET and mission-protocol message: resent after ``timeout_s``, at most
    #: ``retries`` times (None: the protocol's default).
    param_policy: Policy | None = None
    #: Each COMMAND_LONG (and PARAM_SET, mission message): resent after ``command_timeout_s``
    #: without an answer, ``command_attempts`` sends in all. 1.0 s x 8 takes a link losing 30 %
    #: each way (an exchange then fails about half the time; 8 fail together 1 time in 250).
    command_timeout_s: float = 1.0
    command_attempts: int = 8
    #: Send each vehicle's setpoint as soon as its own position arrives (the last tick's
    #: decision, the control law on that fresh sample: ``core.tick.control_refresh``), about
    #: once per control period, instead of every vehicle's at the tick; the phase machine still
    #: steps once per period. False: every vehicle's setpoint at the tick, on samples up to a
    #: telemetry period old.
    send_on_arrival: bool = True
    #: the objects made before the flight out of the garbage collector's sight while the loop
    #: runs (``gc.freeze()``; orchestrator/heap.py): no 60 ms full collection at N = 1000
    freeze_heap: bool = True
    #: MAVLink 2 signing on every link (docs/signing.md); None: off
    signing_key: SigningKey | None = None
    #: other ground stations every vehicle's traffic is relayed to, and theirs back
    #: (``link/forward.py``; ``run --forward URL``)
    forward: tuple[str, ...] = ()
    #: after a stop (Ctrl-C, a fatal error), also print the ``gcs-alliance fleet`` command to
    #: use next; False where the vehicles end with this process (``demo``'s mock)
    stop_hint: bool = True

    def outage_policy(self) -> OutagePolicy:
        """The outage watch's thresholds: quiet before anything goes stale (half the stale
        time, at most 1.5 s, of wall; the stale time of vehicle time), members within 1 s of
        each other, lost after ``outage_lost_after_s``."""
        return OutagePolicy(
            quiet_s=min(1.5, 0.5 * self.stale_after_s),
            quiet_vehicle_s=self.stale_after_s,
            window_s=1.0,
            lost_after_s=self.outage_lost_after_s,
        )


@dataclass
class FlightStats:
    """What the ground station measured of its own loop."""

    ticks: int = 0
    skipped_ticks: int = 0
    setpoints_offered: int = 0
    #: per setpoint (bounded histograms): its position frame's arrival to the setpoint handed
    #: to the socket, split into the frame's age at the tick's snapshot and the tick's start to
    #: the send
    latency: DurationHistogram = field(default_factory=DurationHistogram)
    frame_age: DurationHistogram = field(default_factory=DurationHistogram)
    processing: DurationHistogram = field(default_factory=DurationHistogram)
    tick_compute_s: list[float] = field(default_factory=list)  # per tick: snapshot to recorded
    wall_start: float = 0.0
    wall_end: float = 0.0
    mission_time_s: float = 0.0
    #: the fixed-wing guidance out (link/fixed_wing.py): commands sent, acks accepted/refused
    fixed_wing: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        wall = max(self.wall_end - self.wall_start, 1e-9)
        p50, p99 = self.latency.percentile(50), self.latency.percentile(99)
        return {
            "ticks": self.ticks,
            "skipped_ticks": self.skipped_ticks,
            "setpoints_offered": self.setpoints_offered,
            "control_rate_vehicle_hz": max(self.ticks - 1, 0) / max(self.mission_time_s, 1e-9),
            "ticks_per_wall_s": self.ticks / wall,
            "latency_p50_ms": None if p50 is None else p50 * 1e3,
            "latency_p99_ms": None if p99 is None else p99 * 1e3,
            "wall_time_s": wall,
            **({"fixed_wing": dict(self.fixed_wing)} if self.fixed_wing else {}),
        }


@dataclass(frozen=True)
class FlightResult:
    summary: dict[str, Any]
    run_dir: Path
    completed: bool


OnEvent = Callable[[Event], None]
OnTick = Callable[[float, Decision], None]
Say = Callable[[str], None]


def quiet(_: str) -> None:
    pass


#: Send on arrival: the shortest time between two refresh runs, as a fraction of the control
#: period in vehicle time (5 ms at 10 Hz), so that frames arriving together are served by one
#: run of the control law; converted to wall time with the vehicles' clock rate (a mock 20x
#: faster than real time: 0.25 ms).
REFRESH_GAP_PERIODS = 0.05

#: Position frames per second the ground station budgets for its whole fleet. One Python
#: process takes in ~35,000 frames/s over its sockets on the reference machine (bench_ingest),
#: and at N = 1000 the control tick needs about half of the process's core too; 10,000 position
#: frames/s (plus ~3 slow frames per vehicle per second) leaves it room (docs/benchmarks.md,
#: "Ground station against the mock at scale").
POSITION_FRAMES_BUDGET = 10_000.0


#: Above this many vehicles ``run`` asks for lean telemetry: the position message, SYS_STATUS
#: (pre-arm status and battery) at 1 Hz, and every other stream the loop does not read off
#: (the other position message, ATTITUDE, BATTERY_STATUS and ``UNUSED_STREAMS``). At 1000
#: vehicles the default streams are ~3 more frames per vehicle per second than the loop
#: needs, a third of the ground station's frame budget (docs/benchmarks.md).
LEAN_ABOVE = 250


def position_rate_hz(control_hz: float, vehicles: int) -> float:
    """The position message's rate: twice the control rate (at most 50 Hz), so that the
    neighbours' states a setpoint is computed from are at most half a period old, unless
    the fleet would then exceed :data:`POSITION_FRAMES_BUDGET`: then the budget's share per
    vehicle, but never below the control rate (each period a new sample). 10 Hz control:
    20 Hz up to 500 vehicles, 10 Hz at 1000."""
    fast = min(2.0 * control_hz, 50.0)
    return max(control_hz, min(fast, POSITION_FRAMES_BUDGET / max(vehicles, 1)))


def telemetry_requests(
    control_hz: float, vehicles: int, position_source: Literal["local", "global"]
) -> tuple[tuple[str, float], ...]:
    """What the control loop needs from each vehicle: its position message (by
    ``position_source``) at :func:`position_rate_hz`, and the rest slowly; lean above
    :data:`LEAN_ABOVE` vehicles."""
    fast = position_rate_hz(control_hz, vehicles)
    local = position_source == "local"
    if vehicles > LEAN_ABOVE:
        # lean (issue 13), as bench_gcs's "lean": what the control loop reads and nothing
        # more; 0 turns a stream off (interval -1)
        return (
            ("LOCAL_POSITION_NED", fast if local else 0.0),
            ("GLOBAL_POSITION_INT", 0.0 if local else fast),
            ("ATTITUDE", 0.0),
            ("SYS_STATUS", 1.0),
            ("BATTERY_STATUS", 0.0),
            *((name, 0.0) for name in UNUSED_STREAMS),
        )
    return (
        ("LOCAL_POSITION_NED", fast if local else 1.0),
        ("GLOBAL_POSITION_INT", 1.0 if local else fast),
        ("ATTITUDE", 2.0),
        ("SYS_STATUS", 1.0),
        ("BATTERY_STATUS", 1.0),
    )


def telemetry_rates(mission: Mission, options: FlightOptions) -> tuple[tuple[str, float], ...]:
    """:func:`telemetry_requests` for a mission's rate and fleet."""
    return telemetry_requests(mission.control.rate_hz, len(mission.sysids), options.position_source)


def serial_link_plan(
    mission: Mission, options: FlightOptions, baud: int, vehicles: int
) -> LinkPlan:
    """The rates for ``vehicles`` of the mission on one serial link at ``baud``: the fast
    link's :func:`telemetry_rates`, lowered to fit the line (``link.bandwidth.plan_link``)."""
    local = options.position_source == "local"
    return plan_link(
        baud,
        vehicles,
        mission.control.rate_hz,
        telemetry_rates(mission, options),
        "LOCAL_POSITION_NED" if local else "GLOBAL_POSITION_INT",
    )


def expected_on_link(mission: Mission, url: str, urls: tuple[str, ...]) -> int:
    """How many of the mission's vehicles may be on the link ``url`` before any is seen: the
    fleet members that name it (``fleet[].url``), else every member not named on another of
    ``urls`` (the worst case; the rates are raised once the vehicles are seen)."""
    named = sum(1 for v in mission.fleet if v.url == url)
    if named:
        return named
    return max(1, sum(1 for v in mission.fleet if v.url is None or v.url not in urls))

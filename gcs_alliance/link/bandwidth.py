"""What a slow link can carry: MAVLink frame sizes from the dialect, and the telemetry and
setpoint rates that fit a serial line (pure functions; docs/link-layer.md, "Serial links").

A telemetry radio on a serial port carries ``baud / 10`` bytes per second (8N1: ten bits a
byte), 5760 B/s at 57600 baud. A SiK-style radio shares one air channel between its two ends
(time-division), so the plan budgets both directions together, and it uses
:data:`LINK_SHARE` of the line: the rest is for what no rate controls (command acks,
STATUSTEXT, parameter and mission traffic, retries) and for the radio's own overhead.

Per vehicle the ground station asks for the position message at ``position_hz``, the slow
streams at their rates, and sends one setpoint per control period but never more than one per
position sample (``setpoint_hz = min(position_hz, control_hz)``: the loop runs on the vehicles'
samples); each vehicle sends its HEARTBEAT at 1 Hz and the ground station one HEARTBEAT on the
link. A frame is counted at its longest (MAVLink 2, every extension field, unsigned): a
moving vehicle's position frames have no trailing zeros to cut.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from gcs_alliance.errors import LinkError
from gcs_alliance.link.codec import MESSAGE_CLASSES

#: Fraction of the line's bytes per second the planned streams may use.
LINK_SHARE = 0.7
#: On a link too slow for the fast-link rates, every stream but the position message drops
#: to at most this rate (the battery, the attitude and the pre-arm status change slowly).
SLOW_STREAM_HZ = 0.5
#: Below this position rate a formation is not controlled: the plan is refused.
MIN_POSITION_HZ = 1.0
#: Streams ``run`` never reads that autopilots (and sitl_mock) may send unasked: turned off
#: (interval -1) on a serial link, where every byte counts.
UNUSED_STREAMS = (
    "VFR_HUD",
    "POSITION_TARGET_LOCAL_NED",
    "POSITION_TARGET_GLOBAL_INT",
    "EXTENDED_SYS_STATE",
    "MISSION_CURRENT",
)
#: Read before arming (the GPS fix check) but not in flight: kept, at the slow rate.
GPS_STREAM = "GPS_RAW_INT"
SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"
MAVLINK2_OVERHEAD = 12  # 10 header bytes + 2 checksum bytes


def frame_bytes(msg_type: str) -> int:
    """The longest MAVLink 2 frame of a message type (unsigned), from the dialect."""
    try:
        cls: Any = MESSAGE_CLASSES[msg_type]
    except KeyError:
        raise ValueError(f"unknown MAVLink message {msg_type!r}") from None
    return MAVLINK2_OVERHEAD + int(cls.unpacker.size)


def line_bytes_per_s(baud: int) -> float:
    """Bytes per second through a serial line at ``baud`` (8N1: ten bits a byte)."""
    return baud / 10.0


@dataclass(frozen=True)
class LinkPlan:
    """The rates chosen for one slow link and what they cost (bytes per second of the whole
    link, both directions, in vehicle time)."""

    baud: int
    vehicles: int
    budget_bytes_s: float
    position: str
    position_hz: float
    setpoint_hz: float
    #: per vehicle, for ``net.commands.request_telemetry`` (0 Hz = turn off)
    telemetry: tuple[tuple[str, float], ...]
    down_bytes_s: float
    up_bytes_s: float
    #: the rates a fast link gets, when the plan had to lower them
    fast_position_hz: float
    reduced: bool

    @property
    def bytes_s(self) -> float:
        return self.down_bytes_s + self.up_bytes_s

    def describe(self) -> str:
        """One line for the run's startup output: what is requested and why."""
        by_rate: dict[float, list[str]] = {}
        for name, hz in self.telemetry:
            if name != self.position and hz > 0:
                by_rate.setdefault(hz, []).append(name)
        slow = "; ".join(f"{', '.join(names)} {hz:g} Hz" for hz, names in by_rate.items())
        off = [n for n, hz in self.telemetry if hz <= 0]
        why = (
            f"{self.baud} baud carries {line_bytes_per_s(self.baud):.0f} B/s; "
            f"{LINK_SHARE:.0%} of it, {self.budget_bytes_s:.0f} B/s both ways, for "
            f"{self.vehicles} vehicle(s)"
        )
        if self.reduced:
            why += (
                f" is too little for the fast-link rates ({self.position} "
                f"{self.fast_position_hz:g} Hz, the other streams 1-2 Hz)"
            )
        return (
            f"{why}: requesting {self.position} {self.position_hz:g} Hz and sending setpoints "
            f"at {self.setpoint_hz:g} Hz per vehicle; {slow}"
            + (f"; off: {', '.join(off)}" if off else "")
            + f" (~{self.down_bytes_s:.0f} B/s down, {self.up_bytes_s:.0f} B/s up)"
        )


def plan_link(
    baud: int,
    vehicles: int,
    control_hz: float,
    wanted: Sequence[tuple[str, float]],
    position: str,
    *,
    heartbeat_hz: float = 1.0,
    share: float = LINK_SHARE,
) -> LinkPlan:
    """The telemetry and setpoint rates for ``vehicles`` on one serial link at ``baud``.

    ``wanted`` is what a fast link requests (``orchestrator.flight.telemetry_requests``),
    ``position`` the message the control loop runs on. If that fits in ``share`` of the line,
    it is kept (plus :data:`GPS_STREAM` at the slow rate and :data:`UNUSED_STREAMS` off);
    otherwise every other stream drops to :data:`SLOW_STREAM_HZ` and the position rate to what
    fits: down to the control rate with a setpoint per period, then below it with one setpoint
    per sample. Raises :class:`LinkError` if not even :data:`MIN_POSITION_HZ` fits.
    """
    if baud <= 0 or control_hz <= 0:
        raise ValueError("baud and control_hz must be > 0")
    n = max(int(vehicles), 1)
    budget = line_bytes_per_s(baud) * share
    fast = dict(wanted)
    if position not in fast:
        raise ValueError(f"{position} is not among the wanted streams {sorted(fast)}")
    p_fast = fast[position]
    hb, pos, sp = frame_bytes("HEARTBEAT"), frame_bytes(position), frame_bytes(SETPOINT)

    def slow_down(rates: dict[str, float]) -> float:
        """Bytes/s down of one vehicle's streams other than the position message."""
        return hb * 1.0 + sum(frame_bytes(k) * hz for k, hz in rates.items() if k != position)

    def build(rates: dict[str, float], p: float) -> LinkPlan:
        s = min(p, control_hz)
        down = n * (slow_down(rates) + pos * p)
        up = n * sp * s + hb * heartbeat_hz
        telemetry = {**rates, position: p, **dict.fromkeys(UNUSED_STREAMS, 0.0)}
        return LinkPlan(
            baud=baud,
            vehicles=n,
            budget_bytes_s=budget,
            position=position,
            position_hz=p,
            setpoint_hz=s,
            telemetry=tuple(telemetry.items()),
            down_bytes_s=down,
            up_bytes_s=up,
            fast_position_hz=p_fast,
            reduced=p < p_fast or any(rates[k] < fast.get(k, 0.0) for k in rates),
        )

    rates = {k: hz for k, hz in fast.items() if k != position}
    rates.setdefault(GPS_STREAM, SLOW_STREAM_HZ)
    plan = build(rates, p_fast)
    if plan.bytes_s <= budget:
        return plan
    rates = {k: min(hz, SLOW_STREAM_HZ) for k, hz in rates.items()}
    fixed = n * slow_down(rates) + hb * heartbeat_hz
    # At or above the control rate a setpoint per period; below it a setpoint per sample.
    p = (budget - fixed - n * sp * control_hz) / (n * pos)
    if p < control_hz:
        p = (budget - fixed) / (n * (pos + sp))
    p = min(p_fast, math.floor(p * 10.0 + 1e-9) / 10.0)
    if p < MIN_POSITION_HZ:
        need = build(rates, MIN_POSITION_HZ).bytes_s / share
        raise LinkError(
            f"a {baud} baud link cannot carry {n} vehicle(s): even {MIN_POSITION_HZ:g} Hz "
            f"positions and setpoints need ~{need * 10:.0f} baud; put fewer vehicles on "
            "each radio or use a faster link"
        )
    return build(rates, p)


__all__ = [
    "LINK_SHARE",
    "MIN_POSITION_HZ",
    "SLOW_STREAM_HZ",
    "UNUSED_STREAMS",
    "LinkPlan",
    "frame_bytes",
    "line_bytes_per_s",
    "plan_link",
]

"""Telemetry stream schedule of every vehicle: one (N, M) table of intervals and due times.

Rates are in simulation time. Each personality has its own defaults: PX4 streams the set
below (``Stream.default_hz``) unasked; ArduCopter streams nothing but HEARTBEAT (1 Hz) and
TIMESYNC (every 10 s) until a ground station asks, as recorded (its MAV1_* stream-rate
parameters are 0; docs/mavlink.md, Scenario 6). ``SET_MESSAGE_INTERVAL`` (p2 microseconds, -1
off, 0 default) and ArduPilot's ``REQUEST_DATA_STREAM`` (a group of messages at a rate) change
one vehicle's row; a reboot puts the row back to the defaults. Each stream starts at a random
phase so a large swarm spreads its traffic over the period instead of sending every vehicle's
frame in the same step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gcs_alliance.errors import UsageError


@dataclass(frozen=True)
class Stream:
    name: str
    msgid: int
    default_hz: float


STREAMS: tuple[Stream, ...] = (
    Stream("HEARTBEAT", 0, 1.0),
    Stream("SYS_STATUS", 1, 1.0),
    Stream("SYSTEM_TIME", 2, 0.0),
    Stream("TIMESYNC", 111, 0.0),  # ArduPilot: every 10 s, asked or not
    Stream("GPS_RAW_INT", 24, 1.0),
    Stream("ATTITUDE", 30, 4.0),
    Stream("ATTITUDE_QUATERNION", 31, 0.0),
    Stream("LOCAL_POSITION_NED", 32, 4.0),
    Stream("GLOBAL_POSITION_INT", 33, 4.0),
    Stream("MISSION_CURRENT", 42, 1.0),
    Stream("NAV_CONTROLLER_OUTPUT", 62, 0.0),  # on request
    Stream("VFR_HUD", 74, 1.0),
    Stream("POSITION_TARGET_LOCAL_NED", 85, 2.0),
    Stream("POSITION_TARGET_GLOBAL_INT", 87, 2.0),
    Stream("BATTERY_STATUS", 147, 1.0),
    Stream("FENCE_STATUS", 162, 0.0),  # ArduPilot, while FENCE_ENABLE is set
    Stream("HOME_POSITION", 242, 0.2),
    Stream("EXTENDED_SYS_STATE", 245, 1.0),
)
STREAM_INDEX: Mapping[int, int] = {s.msgid: j for j, s in enumerate(STREAMS)}
STREAM_BY_NAME: Mapping[str, Stream] = {s.name: s for s in STREAMS}

#: What each personality streams unasked (Hz of sim time); a stream not named is off.
PERSONALITY_DEFAULT_HZ: Mapping[str, Mapping[str, float]] = {
    "px4": {s.name: s.default_hz for s in STREAMS},
    "ardupilot": {"HEARTBEAT": 1.0, "TIMESYNC": 0.1},
}

#: ArduPilot REQUEST_DATA_STREAM groups (MAV_DATA_STREAM ids) -> message ids.
DATA_STREAM_GROUPS: Mapping[int, tuple[int, ...]] = {
    1: (),  # RAW_SENSORS: none simulated
    2: (1, 24, 42, 85, 87, 162),  # EXTENDED_STATUS (targets in GUIDED, fence status if on)
    3: (),  # RC_CHANNELS
    6: (32, 33),  # POSITION
    10: (30,),  # EXTRA1
    11: (74,),  # EXTRA2
    12: (2, 147),  # EXTRA3 (HOME_POSITION, EXTENDED_SYS_STATE: on request only, as recorded)
}


def _interval(hz: float) -> float:
    return 1.0 / hz if hz > 0 else math.inf


class StreamTable:
    """Intervals (N, M) in sim seconds (inf = off) and the next due time of each stream."""

    def __init__(
        self,
        n: int,
        overrides: Mapping[str, float],
        rng: np.random.Generator,
        personality: str = "px4",
    ) -> None:
        unknown = set(overrides) - set(STREAM_BY_NAME)
        if unknown:
            raise UsageError(f"unknown stream(s) {sorted(unknown)}; known: {list(STREAM_BY_NAME)}")
        base = PERSONALITY_DEFAULT_HZ[personality]
        hz = [float(overrides.get(s.name, base.get(s.name, 0.0))) for s in STREAMS]
        self.default = np.array([_interval(h) for h in hz])
        self.interval = np.tile(self.default, (n, 1))
        self._rng = rng
        phase = rng.random((n, len(STREAMS)))
        self.next_due = np.where(np.isfinite(self.interval), phase * self.interval, math.inf)

    def reset(self, i: int, now: float) -> None:
        """Vehicle ``i`` back to the default rates (a reboot: intervals set by a ground station
        are not kept), each stream at a fresh phase from ``now``."""
        self.interval[i] = self.default
        phase = self._rng.random(len(STREAMS))
        self.next_due[i] = np.where(np.isfinite(self.default), now + phase * self.default, math.inf)

    def set_interval(self, i: int, msgid: int, interval_us: float, now: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics; False if the mock cannot stream ``msgid``."""
        j = STREAM_INDEX.get(msgid)
        if j is None or not math.isfinite(interval_us):
            return False
        if interval_us < 0:
            iv = math.inf
        elif interval_us == 0:
            iv = float(self.default[j])
        else:
            iv = max(interval_us * 1e-6, 1e-3)
        self.interval[i, j] = iv
        self.next_due[i, j] = now + iv if math.isfinite(iv) else math.inf
        return True

    def interval_us(self, i: int, msgid: int) -> int:
        """MESSAGE_INTERVAL's interval_us: -1 off, 0 not available."""
        j = STREAM_INDEX.get(msgid)
        if j is None:
            return 0
        iv = float(self.interval[i, j])
        return -1 if not math.isfinite(iv) else round(iv * 1e6)

    def due(self, now: float, eligible: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Streams due at ``now`` among ``eligible`` (N,) vehicles: [(stream index, vehicles)].

        Advances their due times by one interval (or to now + interval after a stall, so a
        paused or slow loop does not burst).
        """
        mask = (self.next_due <= now) & eligible[:, None]
        if not mask.any():
            return []
        rows, cols = np.nonzero(mask)
        nd = self.next_due[rows, cols] + self.interval[rows, cols]
        late = nd <= now
        nd[late] = now + self.interval[rows[late], cols[late]]
        self.next_due[rows, cols] = nd
        out: list[tuple[int, np.ndarray]] = []
        for j in np.unique(cols):
            out.append((int(j), rows[cols == j]))
        return out

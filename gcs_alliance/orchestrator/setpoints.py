"""The control loop's setpoints out (docs/algorithm.md section 8): a tick's (or a refresh's)
velocity and acceleration for the vehicles due one, packed and sent at once, and the latency
of each. Split out of ``control_loop.py``.

A slow link's budget (``setpoint_hz`` per row) keeps a vehicle's setpoints at least 0.75 of its
period apart in mission time (the tick and the refresh of one sample would otherwise both
send); the fixed-wing rows get their commands from ``fixed_wing.py`` instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from gcs_alliance.core.dynamics import finite
from gcs_alliance.core.fixedwing import FixedWingLimits
from gcs_alliance.core.guidance import vertical_velocity
from gcs_alliance.core.phases import FleetSnapshot
from gcs_alliance.core.tick import Tick
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link.codec import setpoint_values
from gcs_alliance.link.messages import TYPE_MASK_VELOCITY_ACCELERATION
from gcs_alliance.link.network import Network
from gcs_alliance.orchestrator.clocks import LoopClocks
from gcs_alliance.orchestrator.fixed_wing import FixedWingRows, Refresh
from gcs_alliance.orchestrator.options import FlightStats


class SetpointOut:
    """Setpoints to the loop's ``keys`` (by row), counted and timed in ``stats``; the served
    and sent times kept in ``clocks``' arrays; ``fixed_wing``: the envelope of the fixed-wing
    rows (``FleetError`` if there are some and it is None); ``refresh_on(tick)``: ``tick``'s
    control law on another snapshot, for the fixed-wing rows' lead."""

    def __init__(
        self,
        net: Network,
        keys: list[VehicleKey],
        stats: FlightStats,
        clocks: LoopClocks,
        fixed_wing: FixedWingLimits | None,
        refresh_on: Callable[[Tick], Refresh],
        setpoint_hz: list[float] | None = None,
    ) -> None:
        self.net, self.keys, self.stats = net, keys, stats
        # Fixed-wing vehicles (HEARTBEAT type 1) get course/speed/altitude commands (ArduPlane)
        # or look-ahead position setpoints (PX4) instead of velocity setpoints
        self.fw = FixedWingRows(net, keys, fixed_wing)
        self._refresh_on = refresh_on
        # the clocks' own arrays, written in place here (never rebound there)
        self._served_t, self._sent_at = clocks.served_t, clocks.sent_at
        # A slow link's setpoint budget (``setpoint_hz`` per row, inf: none): no vehicle gets
        # setpoints closer than 0.75 of its period in mission time (the tick and the refresh
        # of one sample would otherwise both send).
        caps = np.asarray(setpoint_hz if setpoint_hz is not None else [math.inf] * len(keys))
        self._min_gap = np.where(np.isfinite(caps), 0.75 / caps, 0.0)
        self._capped = bool(np.any(self._min_gap > 0))

    def send(
        self,
        tick: Tick,
        t: float,
        sample_t: np.ndarray,
        down: np.ndarray,
        receive_time: np.ndarray,
        wanted: np.ndarray,
        snapshot_wall: float,
        snap: FleetSnapshot,
    ) -> None:
        """Velocity v + u dt and acceleration u (docs/algorithm.md section 8) to the ``wanted``
        vehicles that are controlled, ``t`` being the snapshot's mission time and ``sample_t`` each
        vehicle's own, with a vertical velocity that holds its alliance's altitude (no position
        fields: ArduCopter would read a partly ignored position as a target at x = y = 0), all
        packed and sent at once (``net.setpoints.send_batch``). Latency: from each used position
        frame's arrival to the moment its vehicle's setpoint was handed to the socket."""
        g = tick.decision.guidance
        if self._capped:
            wanted = wanted & (t - self._sent_at >= self._min_gap - 1e-9)
        send = np.flatnonzero(wanted & (g.alliance >= 0))
        if not send.size:
            return
        # Each vehicle's own sample time (mission time) that this setpoint used.
        self._served_t[send] = finite(sample_t[send], fill=t)
        self._sent_at[send] = t
        if self.fw.out is not None:
            fw = self.fw.mask[send]
            self.stats.setpoints_offered += self.fw.send(
                tick, t, send[fw], down, snap, self._refresh_on(tick)
            )
            send = send[~fw]
            if not send.size:
                return
        velocity, accel = tick.velocity_setpoints[send], tick.accelerations[send]
        values = setpoint_values(
            send.size,
            vx=velocity[:, 0],
            vy=velocity[:, 1],
            vz=vertical_velocity(g.altitude_m[send], down[send]),
            afx=accel[:, 0],
            afy=accel[:, 1],
        )
        sent_at = self.net.setpoints.send_batch(
            [self.keys[i] for i in send], values, type_mask=TYPE_MASK_VELOCITY_ACCELERATION
        )
        rx = receive_time[send]
        used = np.isfinite(rx) & np.isfinite(sent_at)
        self.stats.latency.add(sent_at[used] - rx[used])
        self.stats.frame_age.add(snapshot_wall - rx[used])
        self.stats.processing.add(sent_at[used] - snapshot_wall)
        self.stats.setpoints_offered += int(send.size)

    def close(self) -> None:
        """The fixed-wing output's counters into ``stats`` (when there are fixed wings)."""
        if self.fw.out is not None:
            self.stats.fixed_wing = self.fw.close()

"""The control loop's fixed-wing vehicles (issue 15): those whose HEARTBEAT says fixed wing get,
instead of velocity setpoints, the law's acceleration over the look-ahead as course, airspeed,
altitude, rates and target (core/fixedwing.py), computed on the fleet as it will be when the
command is flown, and sent as each autopilot takes them: ArduPlane's GUIDED_CHANGE_* commands,
PX4's look-ahead position setpoints (link/fixed_wing.py). Split out of ``control_loop.py``."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from gcs_alliance.core.dynamics import finite
from gcs_alliance.core.fixedwing import (
    COMMAND_LEAD_S,
    PX4_COMMAND_LEAD_S,
    PX4_COURSE_GAIN,
    PX4_SPEED_HORIZON_S,
    FixedWingCommand,
    FixedWingLimits,
    fixed_wing_command,
    lead_state,
)
from gcs_alliance.core.phases import FleetSnapshot
from gcs_alliance.core.tick import Tick
from gcs_alliance.errors import FleetError
from gcs_alliance.fleet.modes import MAV_TYPE_FIXED_WING
from gcs_alliance.fleet.state import VehicleKey
from gcs_alliance.link.fixed_wing import FixedWingOutput
from gcs_alliance.link.network import Network
from gcs_alliance.orchestrator.preflight import MAV_AUTOPILOT_PX4

#: ``tick``'s control law on another snapshot for some rows (``core/tick.py: control_refresh``)
Refresh = Callable[[FleetSnapshot, np.ndarray], Tick]


class FixedWingRows:
    """Which rows of the loop's ``keys`` are fixed wings (``mask``) and their output."""

    def __init__(
        self, net: Network, keys: Sequence[VehicleKey], limits: FixedWingLimits | None
    ) -> None:
        vs = [net.fleet.get(k) for k in keys]
        self.mask = np.array([v.mav_type == MAV_TYPE_FIXED_WING for v in vs], dtype=bool)
        self._px4 = np.array([v.autopilot == MAV_AUTOPILOT_PX4 for v in vs], dtype=bool)
        self._limits = limits
        self.out: FixedWingOutput | None = None
        if self.mask.any():
            if limits is None:
                raise FleetError("fixed-wing vehicles in the fleet but no fixed-wing limits")
            self.out = FixedWingOutput(net, list(keys), limits.max_lateral_mps2)

    def send(
        self,
        tick: Tick,
        t: float,
        rows: np.ndarray,
        down: np.ndarray,
        snap: FleetSnapshot,
        refresh: Refresh,
    ) -> int:
        """Commands to the fixed-wing ``rows`` at mission time ``t``; returns how many rows.

        The law is computed again (``refresh(snapshot, rows)``: ``tick``'s decision on another
        snapshot) on the fleet as it will be when the command is flown (``core/fixedwing.py:
        lead_state``): :data:`COMMAND_LEAD_S` on for ArduPlane's held commands,
        :data:`PX4_COMMAND_LEAD_S` for PX4's streamed setpoint, whose course leads for PX4's own
        course loop and whose airspeed for its own slew (docs/algorithm-extensions.md 12.2)."""
        if not rows.size or self.out is None or self._limits is None:
            return 0
        px4 = self._px4[rows]
        if (~px4).any():
            ap = rows[~px4]
            self.out.send_ardupilot(
                ap, t, self._command(tick, t, ap, snap, refresh, COMMAND_LEAD_S)
            )
        if px4.any():
            p = rows[px4]
            command = self._command(
                tick, t, p, snap, refresh, PX4_COMMAND_LEAD_S,
                course_gain=PX4_COURSE_GAIN, speed_horizon_s=PX4_SPEED_HORIZON_S,
            )  # fmt: skip
            alt_now = -finite(down[p])
            self.out.send_px4(p, t, command, snap.positions[p], alt_now)
        return int(rows.size)

    def _command(
        self,
        tick: Tick,
        t: float,
        rows: np.ndarray,
        snap: FleetSnapshot,
        refresh: Refresh,
        lead_s: float,
        **autopilot: float,
    ) -> FixedWingCommand:
        """The command of ``rows`` from the law on the fleet ``lead_s`` on."""
        assert self._limits is not None
        g = tick.decision.guidance
        pos, vel = lead_state(snap.positions, snap.velocities, tick.accelerations, lead_s)
        ahead = refresh(
            FleetSnapshot(t + lead_s, snap.sysids, pos, vel, snap.alive, snap.present), rows
        )
        return fixed_wing_command(
            pos[rows], vel[rows], ahead.accelerations[rows], g.altitude_m[rows], self._limits,
            **autopilot,
        )  # fmt: skip

    def close(self) -> dict[str, int]:
        """Stop listening for acks; the counters of what was sent and answered."""
        if self.out is None:
            return {}
        self.out.close()
        return self.out.counters()

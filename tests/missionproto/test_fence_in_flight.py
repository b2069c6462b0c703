"""The geofence in flight against sitl_mock: uploaded as FENCE items with FENCE_ENABLE by
prepare_failsafe, a vehicle flown straight out breaches it and the mock's fence action (RTL)
fires; a vehicle whose setpoints go through clip_setpoint_to_fence each tick stays inside."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from gcs_alliance.core.fence import clip_setpoint_to_fence, inside
from gcs_alliance.missionproto.protocol import prepare_failsafe

from .conftest import connected, mock_swarm, small_mission
from .test_gcs_loss import fly, wait_until

pytestmark = [pytest.mark.network, pytest.mark.slow]

WEST = np.array([[0.0, -8.0]])  # m/s, toward the fence's west edge at east = -100 m
MARGIN_M = 30.0  # > stopping distance v^2 / (2 u_max) = 21 m


async def test_fence_breach_and_clipped_setpoints() -> None:
    m = small_mission()
    assert m.geofence is not None
    fence = np.array(m.geofence.polygon_m)
    async with (
        mock_swarm(m, autopilot="ardupilot", speedup=10.0) as swarm,
        asyncio.timeout(60),
        connected(swarm) as net,
    ):
        await fly(net, swarm, [1, 2], "ardupilot")
        reports = await prepare_failsafe(net, [1, 2], m, geodesy="flat")
        assert reports[1].params["FENCE_ENABLE"] == 1
        clipped_ticks = 0
        t_end = swarm.sim_time + 30.0
        while swarm.sim_time < t_end:
            st = swarm.true_state()
            net.setpoints.send(1, velocity=(0.0, -8.0, 0.0))
            p2 = st.positions[[1], :2]  # vehicle 2's row
            v, clipped = clip_setpoint_to_fence(p2, WEST, fence, 1.0, margin_m=MARGIN_M)
            clipped_ticks += int(clipped[0])
            net.setpoints.send(2, velocity=(float(v[0, 0]), float(v[0, 1]), 0.0))
            await swarm.wait_sim_time(swarm.sim_time + 0.1, timeout=5)  # a 10 Hz tick
        st = swarm.true_state()
        assert swarm.counters(1)["fence_breaches"] == 1
        await wait_until(swarm, lambda: swarm.true_state().modes[0] == "RTL", sim_s=5)
        assert swarm.counters(2)["fence_breaches"] == 0
        assert st.modes[1] == "GUIDED" and inside(st.positions[[1], :2], fence)[0]
        assert clipped_ticks > 50
        assert -100.0 < st.positions[1, 1] < -100.0 + MARGIN_M + 5.0  # stopped at the margin

"""A shared UDP port carries a whole MAVLink network: the link reads every datagram queued
behind the one that woke the event loop (link/transports.py ``READ_BATCH``). Reading one per
wake-up, as asyncio's transport does, lost ~70 % of the frames of 5 vehicles at 10x and their
mission uploads failed (3 of the paper's 5 here)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from gcs_alliance.link.network import Network, NetworkConfig
from gcs_alliance.link.transports import READ_BATCH, _Datagrams
from gcs_alliance.mission import load_mission
from gcs_alliance.missionproto.protocol import fallback_plans, upload_fleet
from sitl_mock import Swarm, SwarmConfig

pytestmark = pytest.mark.network


async def test_five_vehicles_behind_one_port_take_their_uploads() -> None:
    mission = load_mission(Path(__file__).parents[2] / "configs" / "paper_drones2022.yaml")
    cfg = SwarmConfig.from_mission(mission, speedup=10.0, base_port=0, shared_port=True)
    async with asyncio.timeout(120), Swarm(cfg) as swarm:
        assert len(set(swarm.ports.values())) == 1
        async with Network(NetworkConfig(request_telemetry=False)) as net:
            await net.add_link(swarm.urls(1)["pymavlink"])
            await net.wait_vehicles(mission.sysids, timeout=30.0)
            plans = fallback_plans(net, mission.sysids, mission, geodesy="flat")
            reports = await upload_fleet(net, plans)
    assert all(r.ok for r in reports.values()), {s: r.error for s, r in reports.items()}
    for s in mission.sysids:  # what each vehicle holds is what was sent to it
        assert reports[s].items["MISSION"] == len(swarm.vehicle(s).mission.missions[0])


def test_a_wake_up_reads_the_queued_datagrams_too() -> None:
    got: list[bytes] = []

    class Queued:  # a non-blocking socket with three datagrams queued, then nothing
        def __init__(self) -> None:
            self.q = [b"b", b"c", b"d"]

        def recvfrom(self, _n: int) -> tuple[bytes, tuple[str, int]]:
            if not self.q:
                raise BlockingIOError
            return self.q.pop(0), ("127.0.0.1", 1)

    proto = _Datagrams(lambda d, a: got.append(d), Queued())  # type: ignore[arg-type]
    proto.datagram_received(b"a", ("127.0.0.1", 1))
    assert got == [b"a", b"b", b"c", b"d"] and READ_BATCH >= 64

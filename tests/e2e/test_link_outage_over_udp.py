"""Issue 11, a whole link gone quiet (fleet/outage.py; docs/ground-station.md "Outages"), over
real UDP against the mock: five copters behind one shared port, the ground station's one link
to it through our proxy (tests/e2e/proxy.py), and the proxy cutting all its traffic both ways
for 60 s of sim time mid-mission (3 s of wall at 20x, longer than the run's 2 s ``lost_after_s``:
before outages, every vehicle was lost at once and the run ended "fleet lost").

The mission completes; no vehicle is declared lost (no ``vehicle_lost``, no ``life_lost``);
``outage_start`` and ``outage_end`` name the link and its five vehicles; the mission clock
stood still through the outage (both events at about the same mission time).

One link of two (issue 11): the same five copters on two MAVLink networks (1-3 on ``net1``,
4-5 on ``net2``, a shared port each), the proxy cutting ``net2`` only for 20 s of sim time:
the mission goes on for ``net1`` (its clock moves on through the cut), ``net2``'s vehicles keep
their alliances, an ``outage_start`` and an ``outage_end`` of ``net2``'s link for the cut (and
none of net1's or of "all links"), no vehicle lost (the cut is shorter than
``--outage-lost-after``)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcs_alliance.core.phases import Event
from gcs_alliance.errors import FleetError
from gcs_alliance.mission import load_mission
from gcs_alliance.mission.load import parse_mission
from gcs_alliance.mission.model import Failsafe, Mission
from gcs_alliance.orchestrator import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions
from gcs_alliance.record.run import read_run
from sitl_mock import Swarm, SwarmConfig
from sitl_mock.config import LEAN_STREAM_RATES
from tests.e2e.conftest import FLIGHT_TIMEOUT_S, ROOT, SPEEDUP
from tests.e2e.proxy import VehicleProxy

pytestmark = [pytest.mark.network, pytest.mark.slow]

CUT_SIM_S = 60.0
COPTERS = ROOT / "configs" / "copters_five.yaml"
# the autopilots' own GCS-loss failsafe later than the cut: they hold on their setpoint
# timeout meanwhile (ArduCopter brakes after GUID_TIMEOUT) and are still ours after it
FAILSAFE = Failsafe(on_gcs_loss="hold", timeout_s=120.0)


def _two_networks() -> Mission:
    """copters_five with 1-3 on ``net1`` and 4-5 on ``net2`` (ids 1004, 1005); the URLs are
    placeholders, the test gives the mock's (and the proxy's) as ``networks``."""
    doc = yaml.safe_load(COPTERS.read_text())
    doc["networks"] = {"net1": "udpout:127.0.0.1:9", "net2": "udpout:127.0.0.1:9"}
    for v in doc["fleet"]:
        v["network"] = "net1" if v["sysid"] <= 3 else "net2"
    return parse_mission(doc, "copters_five on two networks").model_copy(
        update={"failsafe": FAILSAFE}
    )


async def _fly(
    out: Path, mission: Mission | None = None, cut_sim_s: float = CUT_SIM_S
) -> tuple[Any, VehicleProxy, dict[str, float]]:
    """Fly ``mission`` (copters_five on one shared port by default) with the proxy in front of
    its last vehicle's port (the one shared port, or the last network's), cutting it for
    ``cut_sim_s`` of sim time when the first task starts."""
    if mission is None:
        mission = load_mission(COPTERS).model_copy(update={"failsafe": FAILSAFE})
    cfg = SwarmConfig.from_mission(
        mission,
        speedup=SPEEDUP,
        autopilot="ardupilot",
        base_port=0,
        shared_port=True,
        stream_rates=LEAN_STREAM_RATES,
    )
    cut: dict[str, float] = {}
    async with (
        asyncio.timeout(FLIGHT_TIMEOUT_S),
        Swarm(cfg) as swarm,
        VehicleProxy(swarm, swarm.keys[-1]) as proxy,
    ):

        def on_event(e: Event) -> None:
            if e.kind == "task_started" and not cut:
                proxy.drop_for(cut_sim_s)
                cut["sim_t"] = swarm.sim_time

        nets: tuple[tuple[str, tuple[str, ...]], ...] = ()
        if mission.networks:
            names = [n["name"] for n in swarm.network_urls()]
            urls = [(n["pymavlink"],) for n in swarm.network_urls()]
            nets = tuple(zip(names, [*urls[:-1], (proxy.url,)], strict=True))
        options = FlightOptions(
            urls=() if nets else (proxy.url,),
            networks=nets,
            out_dir=out,
            discover_timeout_s=20.0,
            climb_timeout_s=60.0,
            position_source="local",
            geodesy="flat",
            stale_after_s=1.5,
            lost_after_s=2.0,
        )
        result = await fly_mission(mission, options, on_event=on_event)
    return result, proxy, cut


def _events(out: Path) -> list[str]:
    """The run's outage, loss and life events so far (for a failure's message)."""
    kinds = ("outage", "lost", "life", "task")
    return [
        f"{e['time_s']:.1f} {e['message']}"
        for e in read_run(out).events
        if any(k in e["kind"] for k in kinds)
    ]


def _completed(out: Path, mission: Mission | None = None, cut_sim_s: float = CUT_SIM_S) -> Any:
    """:func:`_fly`, which must complete the mission with the cut made; its run, the proxy's
    URL (its port names the cut link)."""
    try:
        result, proxy, cut = asyncio.run(_fly(out, mission, cut_sim_s))
    except FleetError as exc:
        raise AssertionError(f"{exc}; events: {_events(out)}") from exc
    assert cut, "no task started"
    s = result.summary
    assert result.completed and s["mission_completed"], s.get("failure")
    assert proxy.dropped > 0
    return read_run(out), proxy.url


def test_a_link_gone_quiet_is_an_outage_and_the_mission_carries_on(tmp_path: Path) -> None:
    run, url = _completed(tmp_path)
    kinds = [e["kind"] for e in run.events]
    assert "vehicle_lost" not in kinds and "life_lost" not in kinds, [
        e for e in run.events if e["kind"] in ("vehicle_lost", "life_lost")
    ]
    start = next(e for e in run.events if e["kind"] == "outage_start")
    end = next(e for e in run.events if e["kind"] == "outage_end")
    port = url.rsplit(":", 1)[1]
    assert port in start["link"] and start["link"] == end["link"]
    assert sorted(start["sysids"]) == [1, 2, 3, 4, 5]
    # wall seconds of silence: the 3 s cut (at 20x), seen within the run's 2 s bounds
    assert 1.0 <= end["duration_s"] <= 30.0, end
    # the mission clock stood still through 60 s of sim time
    assert end["time_s"] - start["time_s"] < 2.0, (start, end)
    assert "outage_lost" not in kinds


def test_one_link_of_two_gone_quiet_is_its_outage_and_the_others_fly_on(tmp_path: Path) -> None:
    mission = _two_networks()
    run, url = _completed(tmp_path, mission, cut_sim_s=20.0)
    outages = [e for e in run.events if e["kind"].startswith("outage")]
    port = url.rsplit(":", 1)[1]
    # every outage is net2's link's, of its two vehicles, named by their ids in the mission
    # (1004 and 1005; sysids 4 and 5 on net2) and their labels: none of net1's, none of "all
    # links"
    assert outages, "no outage"
    assert all(port in e["link"] and e["sysids"] == [1004, 1005] for e in outages), outages
    assert all(e["vehicles"] == ["net2/4", "net2/5"] for e in outages), outages
    # one start and one end per outage (the cut's; a loaded machine may add a short one: at
    # 20x, 75 ms of lag on one port are the 1.5 s of vehicle time that make it quiet)
    kinds = [e["kind"] for e in outages]
    assert kinds == ["outage_start", "outage_end"] * (len(kinds) // 2), kinds
    lost = [e for e in run.events if e["kind"] in ("vehicle_lost", "life_lost", "outage_lost")]
    assert lost == [], lost
    # the cut's: the mission clock moved on through it, on net1's clocks (about 20 s of
    # vehicle time, less the quiet time before the outage was declared)
    pairs = list(zip(outages[::2], outages[1::2], strict=True))
    start, end = max(pairs, key=lambda p: p[1]["time_s"] - p[0]["time_s"])
    assert 10.0 <= end["time_s"] - start["time_s"] <= 25.0, (start, end)
    t = run.time
    alliance, alive = run.vcol("alliance"), run.vcol("alive")
    during = (t >= start["time_s"]) & (t <= end["time_s"])
    assert np.count_nonzero(during) > 50  # ticks through the cut (10 Hz)
    before = int(np.flatnonzero(t < start["time_s"])[-1])
    # net2's vehicles kept their alliances through it (held where last seen, not lost)
    for r in [mission.sysids.index(i) for i in (1004, 1005)]:
        assert alliance[before, r] >= 0
        assert (alliance[during, r] == alliance[before, r]).all(), alliance[during, r]
    assert (alive[during] == 1).all()
